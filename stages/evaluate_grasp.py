"""DVC stage ``evaluate_grasp``: closed-loop evaluation of the exported grasp model.

Runs the n-out-of-m scenarios of Table 5.1 in the simulated cell through the deployable
controller, and the ground-truth oracle on the same trials (the cell's ceiling, section 5.1.1
grasps chosen from the simulator's state), sweeps the maximum grasp reward against rotational
and translational resolution (Fig. 5.7), draws heatmaps (Fig. 5.2) and the rounds' grasp rate
against dataset size (Fig. 5.5), and writes ``report.md``, PNG figures and ``metrics.json``
to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pipeline.artifacts import load_torch_model
from pipeline.config import load_config
from pipeline.controller import GraspController
from pipeline.grasp_height import DEFAULT_HEIGHT_RULE, HEIGHT_RULES
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.repeat_guard import RADIUS_M
from pipeline.tasks.grasp.evaluation import (
    HeatmapSample,
    max_reward_vs_resolution,
    percentile_summary,
    score_on_final_validation,
)
from pipeline.tasks.grasp.report import (
    dataset_size_figure,
    heatmap_figure,
    resolution_figure,
    write_report,
)
from sim_collect.config import CellConfig
from sim_collect.evaluate import (
    ORACLE_MODES,
    Scenario,
    evaluate_oracle,
    evaluate_scenario,
    oracle_process,
    share_cores_with_oracle,
)
from sim_collect.scene import gripper_model
from stages.params import load_section

HEATMAP_SAMPLES = 2


@dataclass(frozen=True)
class EvaluateGraspConfig:
    """The ``evaluate_grasp`` params section."""

    scenarios: tuple[str, ...] = ("primitives/5_of_20",)
    """Scenario keys ``<object set>/<n>_of_<m>`` (Table 5.1)."""
    trials: int = 5
    """Trials per scenario; each fills the bin anew."""
    scenario_trials: dict | None = None
    """Trials of particular scenarios instead of ``trials`` (``{key: count}``): the headline
    scenarios get enough for >= 100 attempts."""
    seed: int = 0
    backend: str = AUTO_BACKEND
    """Controller backend (``pipeline.inference.backends.BACKEND_CHOICES``; ``auto`` picks by
    CPU)."""
    cell: dict | None = None
    """CellConfig fields for the evaluation cell (object set and count come per scenario)."""
    height_rule: str = DEFAULT_HEIGHT_RULE
    """How the controller reads a grasp's z from the depth image
    (:data:`pipeline.grasp_height.HEIGHT_RULES`)."""
    compare_height_rule: tuple[str, ...] = ()
    """Scenarios run once more with the other height rule (the model only), same seeds."""
    oracle: str = "lookahead"
    """The ground-truth oracle on the same trials, the cell's ceiling beside the model
    (:data:`sim_collect.evaluate.ORACLE_MODES`): ``"lookahead"`` (tries its top candidates
    from a snapshot), ``"heuristic"`` (its best-ranked grasp) or ``"none"``."""
    repeat_guard_m: float = RADIUS_M
    """Radius of :class:`pipeline.repeat_guard.RepeatGuard`: a grasp after which the depth
    image did not change is not tried there again until the scene changes (a deviation from
    section 5.1.3's Top(1)/Top(10) protocol, as in ``evaluate_shift``); 0: no guard."""
    collision_check: bool = False
    """The model-based collision check of section 5.3.3 on the planar grasps (the cell's
    hand, :attr:`pipeline.controller.GraspController.collision_check`): a grasp whose fingers
    or palm would reach into the depth image is ruled out and the next one taken (a deviation:
    the thesis checks its 6-DoF grasps)."""
    compare_as_published: tuple[str, ...] = ()
    """Scenarios run once more as section 5.1.3 publishes them: no repeat guard, no collision
    check (the model only, same seeds)."""

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown backend {self.backend!r}; known: {list(BACKEND_CHOICES)}")
        if self.trials < 1 or any(n < 1 for n in self.trials_of.values()):
            raise ValueError("trials must be >= 1")
        unknown = sorted(set(self.trials_of) - set(self.scenarios))
        if unknown:
            raise ValueError(f"scenario_trials names scenarios not in scenarios: {unknown}")
        if self.oracle not in ORACLE_MODES:
            raise ValueError(f"unknown oracle {self.oracle!r}; known: {list(ORACLE_MODES)}")
        if self.height_rule not in HEIGHT_RULES:
            raise ValueError(f"unknown height_rule {self.height_rule!r}; known: {HEIGHT_RULES}")
        if self.repeat_guard_m < 0:
            raise ValueError(f"repeat_guard_m must be >= 0, got {self.repeat_guard_m}")
        if self.compare_as_published and not (self.repeat_guard_m or self.collision_check):
            raise ValueError("compare_as_published needs repeat_guard_m > 0 or collision_check")
        for key in (*self.scenarios, *self.compare_height_rule, *self.compare_as_published):
            Scenario.parse(key)

    @classmethod
    def from_dict(cls, values: dict) -> EvaluateGraspConfig:
        return load_config(cls, values, "evaluate_grasp")

    @property
    def trials_of(self) -> dict[str, int]:
        return dict(self.scenario_trials or {})

    def trials_for(self, key: str) -> int:
        return int(self.trials_of.get(key, self.trials))

    @property
    def other_height_rule(self) -> str:
        return next(rule for rule in HEIGHT_RULES if rule != self.height_rule)


def _round_history(pairs: list[str], tuples: Path | None, labels: Path | None) -> list[dict]:
    """``collect_metrics.json:train_folder`` pairs -> per-round rows for Fig. 5.5.

    With the final ``tuples`` and ``labels``, every round's model is also scored on the final
    dataset's validation episodes (``final_val_*``).
    """
    rows, total, folders = [], 0, []
    for number, pair in enumerate(pairs):
        collect_path, _, train_folder = pair.partition(":")
        collect = json.loads(Path(collect_path).read_text())
        row = {
            "round": number,
            "attempts_before": total,
            "collect_grasp_rate": float(collect["grasp_rate"]),
        }
        total += int(collect["attempts"])
        row["dataset_attempts"] = total
        if train_folder:
            train = json.loads((Path(train_folder) / "metrics.json").read_text())
            row.update({k: train[k] for k in ("val_bce", "val_accuracy") if k in train})
            folders.append((row, Path(train_folder)))
        rows.append(row)
    if tuples is not None and labels is not None and folders:
        scores = score_on_final_validation([f for _, f in folders], tuples, labels)
        for (row, _), score in zip(folders, scores, strict=True):
            row.update({f"final_val_{k}": v for k, v in score.items()})
    return rows


def _network_images(
    samples: list[HeatmapSample], controller: GraspController, bin_geometry
) -> tuple[list[torch.Tensor], object]:
    """The samples' images as (C, H, W) network inputs at the model's pixel size."""
    images = [controller.network_image(s.depth, s.color, s.camera, bin_geometry) for s in samples]
    return images, controller.plan(samples[-1].camera, bin_geometry).camera


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="exported model folder")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    parser.add_argument(
        "--rounds",
        nargs="*",
        default=[],
        help="per round, in order: <collect metrics json>:<train folder>",
    )
    parser.add_argument("--tuples", type=Path, help="final tuples, to score every round's model")
    parser.add_argument("--labels", type=Path, help="final grasp labels (with --tuples)")
    args = parser.parse_args(argv)
    try:
        config = EvaluateGraspConfig.from_dict(load_section(args.params, "evaluate_grasp"))
        cell_config = CellConfig.from_dict(config.cell or {})
        controller = GraspController.from_folder(
            args.model, backend=config.backend, height_rule=config.height_rule
        )
        hand = gripper_model(cell_config) if config.collision_check else None
        controller.collision_check = hand
        share_cores_with_oracle(config.oracle, controller.backend_name)
    except (ValueError, KeyError, FileNotFoundError) as error:
        parser.error(str(error))

    samples: list[HeatmapSample] = []

    def keep(sample: HeatmapSample) -> None:
        samples.append(sample)

    results = {}
    start = time.perf_counter()
    with oracle_process() as oracle_pool:
        oracles = {
            key: oracle_pool.submit(
                evaluate_oracle,
                cell_config,
                Scenario.parse(key),
                config.trials_for(key),
                config.seed,
                config.oracle,
            )
            for key in ([] if config.oracle == "none" else config.scenarios)
        }
        for key in tqdm(config.scenarios, desc="scenarios"):
            scenario = Scenario.parse(key)
            results[key] = evaluate_scenario(
                controller,
                cell_config,
                scenario,
                config.trials_for(key),
                config.seed,
                keep,
                guard_radius_m=config.repeat_guard_m,
            )
        if config.compare_height_rule:
            controller.height_rule = config.other_height_rule
            compared = {
                key: evaluate_scenario(
                    controller,
                    cell_config,
                    Scenario.parse(key),
                    config.trials_for(key),
                    config.seed,
                    guard_radius_m=config.repeat_guard_m,
                ).metrics()
                for key in tqdm(
                    config.compare_height_rule, desc=f"height rule {controller.height_rule}"
                )
            }
            controller.height_rule = config.height_rule
        controller.collision_check = None
        published = {
            key: evaluate_scenario(
                controller, cell_config, Scenario.parse(key), config.trials_for(key), config.seed
            ).metrics()
            for key in tqdm(config.compare_as_published, desc="as published")
        }
        controller.collision_check = hand
        for key, oracle in oracles.items():
            results[key].oracle, results[key].oracle_mode = oracle.result(), config.oracle
    wall_s = time.perf_counter() - start

    model, manifest = load_torch_model(args.model)
    figures = []
    args.out.mkdir(parents=True, exist_ok=True)
    sweep = {}
    # Prefer views of clutter; a 1-of-1 view only when nothing else was evaluated.
    samples = ([s for s in samples if not s.title.endswith("/1_of_1")] or samples)[:HEATMAP_SAMPLES]
    if samples:
        heatmap_figure(samples, args.out / "heatmaps.png")
        images, network_camera = _network_images(samples, controller, cell_config.bin)
        sweep = max_reward_vs_resolution(
            model, images, network_camera, cell_config.bin, manifest.rotation_limit_rad
        )
        resolution_figure(sweep, args.out / "resolution.png")
        figures += ["heatmaps.png", "resolution.png"]
    rounds = _round_history(args.rounds, args.tuples, args.labels)
    if rounds:
        dataset_size_figure(rounds, args.out / "dataset_size.png")
        figures.append("dataset_size.png")

    controller_ms = [ms for r in results.values() for ms in r.controller_ms]
    steps: dict[str, list[float]] = {}
    for r in results.values():
        for step, values in r.step_ms.items():
            steps.setdefault(step, []).extend(values)
    metrics = {
        "model_id": manifest.model_id,
        "training_rows": int(manifest.metrics.get("num_train", 0))
        + int(manifest.metrics.get("num_val", 0)),
        "backend": controller.backend_name,
        "height_rule": config.height_rule,
        "repeat_guard": {"radius_m": config.repeat_guard_m} if config.repeat_guard_m else None,
        "collision_check": config.collision_check,
        "scenarios": {k: r.metrics() for k, r in results.items()},
        "as_published": published,
        "controller_ms": percentile_summary(controller_ms),
        "controller_steps_ms": {k: float(np.median(v)) for k, v in steps.items()},
        "resolution": sweep,
        "rounds": rounds,
        "figures": figures,
        "evaluation_wall_s": wall_s,
    }
    if config.compare_height_rule:
        metrics["height_rule_comparison"] = {
            "height_rule": config.other_height_rule,
            "scenarios": compared,
        }
    write_report(args.out, metrics)
    for key, r in results.items():
        oracle = r.oracle
        beside = (
            ""
            if oracle is None
            else f", oracle {100 * oracle.grasp_rate:.1f} % ({oracle.attempts} attempts, "
            f"{oracle.wall_blocked_objects} wall-blocked)"
        )
        print(
            f"{key:<26} {100 * r.grasp_rate:5.1f} % ± {100 * r.grasp_rate_se:.1f} "
            f"({r.attempts} attempts, {r.picks_per_hour:.0f} picks/h{beside})"
        )


if __name__ == "__main__":
    main()
