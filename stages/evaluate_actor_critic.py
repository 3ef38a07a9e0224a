"""DVC stage: the 6-DoF actor-critic in closed loop (thesis 5.3.3, Tables 5.5-5.7, Fig. 5.24).

Reads the ``evaluate_actor_critic`` params section: its ``variants``
(:mod:`sim_collect.variants`), each a model (``actor_critic``: the final model, collisions as
failures; ``ignore_collisions``: the same data labelled without; ``demonstrations``: round
0's, trained on the demonstrations alone; ``planar``: the planar grasp model), a cell, an
inference w_b (Fig. 5.24) and the model-based collision check (Table 5.7). Also times the
actor-critic on one scene as a non-fully-convolutional network that crops every window
(Table 5.6). Writes ``report.md``, ``metrics.json`` and ``bc_weight.png`` to ``--out``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pipeline.artifacts import load_manifest, load_torch_model
from pipeline.tasks.actor_critic.report import write_report
from pipeline.windows import crop_windows
from sim_collect.cell import Cell
from sim_collect.evaluate import EVAL_SCENE, oracle_process
from sim_collect.objects import sample_objects
from sim_collect.variants import VariantsConfig, controller_for, evaluate_variant
from stages.params import load_section
from stages.timed import cpu_model

SECTION = "evaluate_actor_critic"
MODELS = ("actor_critic", "ignore_collisions", "demonstrations", "planar")
CROP_BATCH = 512
CROP_SCENE = ("primitives", 10)
"""The scene the cropping comparison of Table 5.6 is timed on: 10 primitives in the bin."""


def time_cropped_windows(folder: Path, config: VariantsConfig, seed: int) -> dict:
    """Table 5.6's comparison on one rendered scene: the fully convolutional decision against
    the same network on every window cropped on its own (milliseconds, window count)."""
    variant = next(v for v in config.variants if v.model == "actor_critic")
    object_set, count = CROP_SCENE
    rng = np.random.default_rng([seed, 56])
    cell_config = replace(config.cell_of(variant), object_set=object_set, num_objects=count)
    cell = Cell(cell_config, sample_objects(object_set, count, rng))
    try:
        cell.drop_objects(range(count), EVAL_SCENE, rng)
        depth, color = cell.render(EVAL_SCENE, color=cell.config.render_color)
        camera, bin_geometry = cell.camera, cell.config.bin
    finally:
        cell.close()
    controller = controller_for(folder, cell_config, "torch")
    controller.infer(depth, color, camera, bin_geometry)  # warm up
    start = time.perf_counter()
    inference = controller.infer(depth, color, camera, bin_geometry)
    fully_convolutional_ms = (time.perf_counter() - start) * 1e3
    model, _ = load_torch_model(folder)
    plan = inference.plan
    image = controller.network_image(depth, color, camera, bin_geometry)[None]
    rotation, row, col = np.nonzero(plan.mask)
    poses = np.stack(
        [plan.x[rotation, row, col], plan.y[rotation, row, col], plan.angles[rotation]], 1
    )
    start = time.perf_counter()
    with torch.inference_mode():
        for i in range(0, len(poses), CROP_BATCH):
            batch = poses[i : i + CROP_BATCH]
            windows = crop_windows(image.expand(len(batch), -1, -1, -1), plan.camera, batch)
            model(windows)
    cropped_ms = (time.perf_counter() - start) * 1e3
    return {
        "windows": len(poses),
        "fully_convolutional_ms": fully_convolutional_ms,
        "cropped_ms": cropped_ms,
        "speedup": cropped_ms / fully_convolutional_ms if fully_convolutional_ms else 0.0,
        "backend": "torch",
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="the final actor-critic")
    parser.add_argument(
        "--ignore-model", type=Path, help="the actor-critic trained without collisions as failures"
    )
    parser.add_argument("--demo-model", type=Path, help="round 0's, on demonstrations alone")
    parser.add_argument("--planar-model", type=Path, help="the planar grasp model folder")
    parser.add_argument(
        "--rounds", type=Path, nargs="*", default=[], help="every round's training folder"
    )
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    args = parser.parse_args(argv)
    folders = {
        "actor_critic": args.model,
        "ignore_collisions": args.ignore_model,
        "demonstrations": args.demo_model,
        "planar": args.planar_model,
    }
    folders = {k: v for k, v in folders.items() if v is not None}
    try:
        config = VariantsConfig.from_dict(load_section(args.params, SECTION), SECTION)
        config.check_models(folders)
        manifests = {k: load_manifest(v) for k, v in folders.items()}
        rounds = [load_manifest(r) for r in args.rounds]
    except (ValueError, KeyError, FileNotFoundError) as error:
        parser.error(str(error))
    start = time.perf_counter()
    runs: dict = {}
    with oracle_process() as oracle_pool:
        variants = {
            v.name: evaluate_variant(v, folders[v.model], config, oracle_pool, runs)
            for v in tqdm(config.variants, desc="variants")
        }
    cropping = time_cropped_windows(args.model, config, config.seed)
    final = manifests["actor_critic"]
    metrics = {
        "model_id": final.model_id,
        "model_ids": {k: m.model_id for k, m in manifests.items()},
        "training_rows": int(final.metrics.get("num_train", 0))
        + int(final.metrics.get("num_val", 0)),
        "rounds": [
            {
                "model_id": m.model_id,
                "bc_weight": m.training.get("bc_weight"),
                **{
                    k: m.metrics[k]
                    for k in (
                        "num_train",
                        "num_val",
                        "val_bce",
                        "val_grasp_accuracy",
                        "val_cloning_accuracy",
                        "val_actor_loss",
                    )
                    if k in m.metrics
                },
            }
            for m in rounds
        ],
        "backend": next(iter(variants.values()))["backend"],
        "cpu": cpu_model(),
        "variants": variants,
        "cropping": cropping,
        "evaluation_wall_s": time.perf_counter() - start,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    write_report(args.out, metrics)
    for name, variant in variants.items():
        for key, s in variant["scenarios"].items():
            print(f"{name:<18} {key:<24} {100 * s['grasp_rate']:5.1f} % ({s['attempts']} attempts)")


if __name__ == "__main__":
    main()
