"""DVC stage ``evaluate_shift``: closed-loop evaluation of grasping with shifting (5.4.3).

Runs the scenarios of Tables 5.9 and 5.10 in the simulated shifting cell through the combined
controller of Fig. 5.29, sweeps picks per hour and grasp rate against psi_g (Fig. 5.31),
draws shift-reward heatmaps with the best directions (Fig. 5.28), adds the shift dataset's
and the training's figures, and writes ``report.md``, PNG figures and ``metrics.json`` to
``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from pipeline.config import load_config
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.repeat_guard import RADIUS_M
from pipeline.tasks.grasp.evaluation import percentile_summary
from pipeline.tasks.shift.controller import GRASP_THRESHOLD, SHIFT_THRESHOLD, CombinedController
from pipeline.tasks.shift.evaluation import ShiftHeatmapSample
from pipeline.tasks.shift.labels import read_shift_labels
from pipeline.tasks.shift.report import (
    shift_heatmap_figure,
    threshold_sweep_figure,
    write_report,
)
from sim_collect.config import CellConfig
from sim_collect.evaluate import ORACLE_MODES, Scenario, oracle_process, share_cores_with_oracle
from sim_collect.tasks.shift.trials import (
    evaluate_shift_oracle_of_folder,
    evaluate_shift_scenario,
    threshold_sweep,
)
from stages.params import load_section

HEATMAP_SAMPLES = 2
TRAINING_KEYS = (
    "val_mse",
    "val_mse_constant",
    "val_mae_probability",
    "val_direction_accuracy",
    "val_mean_reward",
    "val_top_decile_reward",
)


@dataclass(frozen=True)
class EvaluateShiftConfig:
    """The ``evaluate_shift`` params section."""

    scenarios: tuple[str, ...] = ("blocks/1_of_1", "blocks/1_of_1/non_graspable")
    """Scenario keys ``<object set>/<n>_of_<m>[/non_graspable]`` (Tables 5.9, 5.10)."""
    trials: int = 5
    seed: int = 0
    backend: str = AUTO_BACKEND
    grasp_threshold: float | str = GRASP_THRESHOLD
    """psi_g of Fig. 5.29, or ``"sweep"``: the threshold with the most picks per hour in the
    sweep (Fig. 5.31), which then runs first (the thesis chose its psi_g = 0.75 so)."""
    shift_threshold: float = SHIFT_THRESHOLD
    sweep_scenario: str = "blocks/10_of_10"
    """Scenario of the psi_g sweep (Fig. 5.31)."""
    sweep_thresholds: tuple[float, ...] = (0.5, 0.6, 0.7, 0.75, 0.8, 0.9)
    sweep_trials: int = 2
    repeat_guard_m: float = RADIUS_M
    """Radius of :class:`pipeline.repeat_guard.RepeatGuard` (an action that left the bin
    unchanged is not repeated there, a deviation from Fig. 5.29); 0 runs Fig. 5.29 as
    published."""
    compare_without_guard: tuple[str, ...] = ()
    """Scenarios run once more without the guard, for the report's comparison."""
    oracle: str = "lookahead"
    """The ground-truth oracle (grasps, and shifts of what it cannot grasp) on the same trials,
    the cell's ceiling beside the model (:data:`sim_collect.evaluate.ORACLE_MODES`)."""
    cell: dict | None = None
    """CellConfig fields of the shifting cell (object set and count come per scenario)."""

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown backend {self.backend!r}; known: {list(BACKEND_CHOICES)}")
        if self.trials < 1 or self.sweep_trials < 0:
            raise ValueError("trials must be >= 1 and sweep_trials >= 0")
        if self.grasp_threshold == "sweep":
            if not (self.sweep_trials and self.sweep_thresholds):
                raise ValueError("grasp_threshold 'sweep' needs sweep_trials and sweep_thresholds")
        elif not isinstance(self.grasp_threshold, int | float):
            raise ValueError(
                f"grasp_threshold must be a number or 'sweep', got {self.grasp_threshold!r}"
            )
        if self.oracle not in ORACLE_MODES:
            raise ValueError(f"unknown oracle {self.oracle!r}; known: {list(ORACLE_MODES)}")
        if self.repeat_guard_m < 0:
            raise ValueError(f"repeat_guard_m must be >= 0, got {self.repeat_guard_m}")
        if self.compare_without_guard and not self.repeat_guard_m:
            raise ValueError("compare_without_guard needs repeat_guard_m > 0")
        for key in (*self.scenarios, self.sweep_scenario, *self.compare_without_guard):
            Scenario.parse(key)

    @classmethod
    def from_dict(cls, values: dict) -> EvaluateShiftConfig:
        return load_config(cls, values, "evaluate_shift")


def _dataset(labels: Path | None) -> dict:
    if labels is None:
        return {}
    rewards = read_shift_labels(labels).column("reward").to_numpy()
    return {
        "shifts": len(rewards),
        "mean_reward": float(rewards.mean()),
        "std_reward": float(rewards.std()),
        "improved_fraction": float((rewards > 0.55).mean()),
        "worsened_fraction": float((rewards < 0.45).mean()),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="exported grasp+shift model")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    parser.add_argument("--labels", type=Path, help="the shift labels the model was trained on")
    args = parser.parse_args(argv)
    try:
        config = EvaluateShiftConfig.from_dict(load_section(args.params, "evaluate_shift"))
        cell_config = CellConfig.from_dict(config.cell or {})
        swept = config.grasp_threshold == "sweep"
        controller = CombinedController.from_folder(
            args.model,
            GRASP_THRESHOLD if swept else config.grasp_threshold,
            config.shift_threshold,
            config.backend,
        )
        share_cores_with_oracle(config.oracle, controller.controller.backend_name)
    except (ValueError, KeyError, FileNotFoundError) as error:
        parser.error(str(error))

    start = time.perf_counter()
    sweep = {}
    if config.sweep_trials and config.sweep_thresholds:
        sweep = threshold_sweep(
            controller,
            cell_config,
            Scenario.parse(config.sweep_scenario),
            config.sweep_thresholds,
            config.sweep_trials,
            config.seed,
            config.repeat_guard_m,
        )
    if swept:
        controller = CombinedController(
            controller.controller, sweep["best_grasp_threshold"], config.shift_threshold
        )
    samples: list[ShiftHeatmapSample] = []
    results = {}
    thresholds = (controller.grasp_threshold, controller.shift_threshold)
    with oracle_process() as oracle_pool:
        oracles = {
            key: oracle_pool.submit(
                evaluate_shift_oracle_of_folder,
                args.model,
                thresholds,
                config.backend,
                cell_config,
                Scenario.parse(key),
                config.trials,
                config.seed,
                config.oracle,
            )
            for key in ([] if config.oracle == "none" else config.scenarios)
        }
        for key in tqdm(config.scenarios, desc="scenarios"):
            results[key] = evaluate_shift_scenario(
                controller,
                cell_config,
                Scenario.parse(key),
                config.trials,
                config.seed,
                samples.append,
                config.repeat_guard_m,
            )
        unguarded = {
            key: evaluate_shift_scenario(
                controller, cell_config, Scenario.parse(key), config.trials, config.seed
            )
            for key in tqdm(config.compare_without_guard, desc="without the repeat guard")
        }
        for key, oracle in oracles.items():
            results[key].oracle = oracle.result()
    wall_s = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    figures = []
    # One view per scenario kind: prefer a non-graspable start and a cluttered bin.
    picked = {s.title: s for s in samples}
    chosen = sorted(picked.values(), key=lambda s: ("non_graspable" not in s.title, s.title))
    if chosen:
        shift_heatmap_figure(chosen[:HEATMAP_SAMPLES], args.out / "heatmaps.png")
        figures.append("heatmaps.png")
    if sweep:
        threshold_sweep_figure(sweep, args.out / "threshold_sweep.png")
        figures.append("threshold_sweep.png")
    manifest = controller.manifest
    controller_ms = [ms for r in results.values() for ms in r.controller_ms]
    metrics = {
        "model_id": manifest.model_id,
        "grasp_model_id": manifest.metrics.get("grasp_model_id"),
        "backend": controller.controller.backend_name,
        "thresholds": {
            "grasp": controller.grasp_threshold,
            "shift": controller.shift_threshold,
            "grasp_chosen_by": "sweep" if swept else "params",
        },
        "repeat_guard": {"radius_m": config.repeat_guard_m} if config.repeat_guard_m else None,
        "scenarios": {k: r.metrics() for k, r in results.items()},
        "without_repeat_guard": {k: r.metrics() for k, r in unguarded.items()},
        "threshold_sweep": sweep,
        "dataset": _dataset(args.labels),
        "training": {k: manifest.metrics[k] for k in TRAINING_KEYS if k in manifest.metrics},
        "controller_ms": percentile_summary(controller_ms),
        "figures": figures,
        "evaluation_wall_s": wall_s,
    }
    write_report(args.out, metrics)
    for label, runs in (("", results), (" (no guard)", unguarded)):
        for key, r in runs.items():
            m = r.metrics()
            oracle = (
                f", oracle {100 * m['oracle_grasp_rate']:.1f} % ({m['oracle_attempts']} grasps)"
                if "oracle_grasp_rate" in m
                else ""
            )
            print(
                f"{key + label:<48} {100 * m['grasp_rate']:5.1f} % ({m['attempts']} grasps, "
                f"{m['shifts_per_grasp']:.2f} shifts/grasp, {m['picks_per_hour']:.0f} picks/h)"
                + oracle
            )
    if sweep:
        print(json.dumps({"best_grasp_threshold": sweep["best_grasp_threshold"]}))


if __name__ == "__main__":
    main()
