"""DVC stage: 6-DoF grasping against planar grasping in closed loop (thesis 5.2.4, Table 5.2).

Reads the ``evaluate_6dof`` params section: its ``variants``, each a model (``6dof``: the model
trained on adapted grasps, ``planar``: the planar grasp model), the cell it runs in (CellConfig
fields over ``cell``; ``lateral_hinges: true`` makes every grasp adaptive) and its scenarios.
Writes ``report.md``, ``metrics.json`` and Fig. 5.14 (from the 6-DoF model's training tuples)
to ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import polars as pl
from tqdm import tqdm

from pipeline.artifacts import load_manifest
from pipeline.tasks.six_dof.report import tilt_figure, write_report
from sim_collect.evaluate import oracle_process
from sim_collect.variants import VariantsConfig, evaluate_variant
from stages.params import load_section
from stages.timed import cpu_model

MODELS = ("6dof", "planar")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="the 6-DoF model folder")
    parser.add_argument("--planar-model", type=Path, required=True, help="the planar model folder")
    parser.add_argument("--tuples", type=Path, help="the 6-DoF model's training tuples (Fig. 5.14)")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    args = parser.parse_args(argv)
    try:
        config = VariantsConfig.from_dict(
            load_section(args.params, "evaluate_6dof"), "evaluate_6dof"
        )
        config.check_models(MODELS)
        manifests = {"6dof": load_manifest(args.model), "planar": load_manifest(args.planar_model)}
    except (ValueError, KeyError, FileNotFoundError) as error:
        parser.error(str(error))
    folders = {"6dof": args.model, "planar": args.planar_model}
    start = time.perf_counter()
    with oracle_process() as oracle_pool:
        variants = {
            v.name: evaluate_variant(v, folders[v.model], config, oracle_pool)
            for v in tqdm(config.variants, desc="variants")
        }
    args.out.mkdir(parents=True, exist_ok=True)
    figures = []
    if args.tuples is not None:
        tuples = pl.read_parquet(args.tuples, columns=["pose_b", "pose_c", "reward"])
        tilt_figure(
            *(tuples[c].to_numpy() for c in ("pose_b", "pose_c", "reward")),
            args.out / "tilt_histograms.png",
        )
        figures.append("tilt_histograms.png")
    six_dof = manifests["6dof"]
    metrics = {
        "model_id": six_dof.model_id,
        "planar_model_id": manifests["planar"].model_id,
        "training_rows": int(six_dof.metrics.get("num_train", 0))
        + int(six_dof.metrics.get("num_val", 0)),
        "backend": next(iter(variants.values()))["backend"],
        "cpu": cpu_model(),
        "repeat_guard": {"radius_m": config.repeat_guard_m} if config.repeat_guard_m else None,
        "variants": variants,
        "figures": figures,
        "evaluation_wall_s": time.perf_counter() - start,
    }
    write_report(args.out, metrics)
    for name, variant in variants.items():
        for key, s in variant["scenarios"].items():
            print(f"{name:<14} {key:<24} {100 * s['grasp_rate']:5.1f} % ({s['attempts']} attempts)")


if __name__ == "__main__":
    main()
