"""DVC stage ``evaluate_semantic``: closed-loop evaluation of semantic grasping (5.5.3).

Runs the scenarios of Table 5.11 in the simulated cell through the semantic controller
(eq. 5.11), sweeps the object weight (Fig. 5.35), times planar against semantic grasping with
and without a cached embedding (Table 5.12), draws the heatmaps of Fig. 5.33, and writes
``report.md``, PNG figures and ``metrics.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from pipeline.artifacts import ArtifactError
from pipeline.config import load_config
from pipeline.controller import GraspController
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.tasks.semantic.controller import DEFAULT_OBJECT_WEIGHT, SemanticController
from pipeline.tasks.semantic.evaluation import TimingRow
from pipeline.tasks.semantic.report import write_report
from sim_collect.config import CellConfig
from sim_collect.evaluate import ORACLE_MODES, Scenario, oracle_process, share_cores_with_oracle
from sim_collect.objects import SEMANTIC_CLASSES
from sim_collect.oracle import LOOKAHEAD_TRIES
from sim_collect.tasks.semantic.trials import (
    TIMING_VARIANTS,
    evaluate_semantic_oracle,
    evaluate_semantic_scenario,
    object_weight_sweep,
    warm_up,
)
from stages.params import load_section

TRAINING_KEYS = (
    "val_grasp_accuracy",
    "val_object_accuracy",
    "val_retrieval_accuracy",
    "val_retrieval_chance",
    "pretrain_val_pair_accuracy",
    "num_train_pairs",
    "num_val_pairs",
)


@dataclass(frozen=True)
class EvaluateSemanticConfig:
    """The ``evaluate_semantic`` params section."""

    scenarios: tuple[str, ...] = ("semantic/1_of_6",)
    """Scenario keys ``<semantic object set>/<n>_of_<m>`` (Table 5.11)."""
    trials: int = 20
    """Trials of a 1-of-m scenario; an n-of-m scenario runs trials / n of them."""
    scenario_trials: dict[str, int] | None = None
    """``trials`` of named scenarios instead of the default (a headline scenario that must
    rest on >= 100 attempts: issue 15), e.g. ``{semantic/1_of_6: 50}``."""
    seed: int = 0
    backend: str = AUTO_BACKEND
    object_weight: float = DEFAULT_OBJECT_WEIGHT
    """omega_o of Fig. 5.35: r = r_g^(1 - omega_o) r_o^omega_o (eq. 5.11)."""
    sweep_scenario: str = "semantic/1_of_3"
    sweep_weights: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
    sweep_trials: int = 10
    num_threads: int | None = None
    oracle: str = "lookahead"
    """The ground-truth oracle (grasps of the target class) on the same trials, the cell's
    ceiling beside the model (:data:`sim_collect.evaluate.ORACLE_MODES`)."""
    cell: dict | None = None
    """CellConfig fields (object set and count come per scenario)."""

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown backend {self.backend!r}; known: {list(BACKEND_CHOICES)}")
        if self.trials < 1 or self.sweep_trials < 0:
            raise ValueError("trials must be >= 1 and sweep_trials >= 0")
        for key, n in (self.scenario_trials or {}).items():
            if key not in self.scenarios:
                raise ValueError(f"scenario_trials names {key!r}, not one of the scenarios")
            if not isinstance(n, int) or n < 1:
                raise ValueError(f"scenario_trials[{key!r}] must be an integer >= 1, got {n!r}")
        if self.oracle not in ORACLE_MODES:
            raise ValueError(f"unknown oracle {self.oracle!r}; known: {list(ORACLE_MODES)}")
        weights = (self.object_weight, *self.sweep_weights)
        if not all(0.0 <= w <= 1.0 for w in weights):
            raise ValueError(f"object weights must be in [0, 1], got {weights}")
        for key in (*self.scenarios, self.sweep_scenario):
            scenario = Scenario.parse(key)
            if scenario.object_set not in SEMANTIC_CLASSES:
                raise ValueError(
                    f"scenario {key!r}: {scenario.object_set!r} is not a semantic object set "
                    f"({', '.join(sorted(SEMANTIC_CLASSES))})"
                )

    def trials_of(self, scenario: str) -> int:
        """The ``trials`` of ``scenario``: its ``scenario_trials`` entry or the default."""
        return (self.scenario_trials or {}).get(scenario, self.trials)

    @classmethod
    def from_dict(cls, values: dict) -> EvaluateSemanticConfig:
        return load_config(cls, values, "evaluate_semantic")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="exported semantic model")
    parser.add_argument(
        "--grasp-model", type=Path, required=True, help="exported planar grasp model (timing)"
    )
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    args = parser.parse_args(argv)
    try:
        config = EvaluateSemanticConfig.from_dict(load_section(args.params, "evaluate_semantic"))
        cell_config = CellConfig.from_dict(config.cell or {})
        controller = SemanticController.from_folder(args.model, config.backend, config.num_threads)
        planar = GraspController.from_folder(args.grasp_model, config.backend, config.num_threads)
        share_cores_with_oracle(config.oracle, controller.backend_name)
    except (ValueError, KeyError, ArtifactError) as error:
        parser.error(str(error))

    start = time.perf_counter()
    warm_up(controller, cell_config, planar)
    heatmaps = []
    results = {}
    tries = LOOKAHEAD_TRIES if config.oracle == "lookahead" else 1
    with oracle_process() as oracle_pool:
        oracles = {
            key: oracle_pool.submit(
                evaluate_semantic_oracle,
                cell_config,
                Scenario.parse(key),
                config.trials_of(key),
                config.seed,
                tries,
            )
            for key in ([] if config.oracle == "none" else config.scenarios)
        }
        for key in tqdm(config.scenarios, desc="scenarios"):
            results[key] = evaluate_semantic_scenario(
                controller,
                cell_config,
                Scenario.parse(key),
                config.trials_of(key),
                config.seed,
                config.object_weight,
                planar,
                heatmaps.append if not heatmaps else None,
            )
        sweeps = []
        if config.sweep_trials and config.sweep_weights:
            sweeps.append(
                object_weight_sweep(
                    controller,
                    cell_config,
                    Scenario.parse(config.sweep_scenario),
                    config.sweep_weights,
                    config.sweep_trials,
                    config.seed,
                )
            )
        for key, oracle in oracles.items():
            results[key].oracle = oracle.result()
    samples = {
        k: [t for r in results.values() for t in r.timings_ms.get(k, [])] for k in TIMING_VARIANTS
    }
    timings = [TimingRow.from_samples(TIMING_VARIANTS[k], v) for k, v in samples.items() if v]
    manifest = controller.manifest
    metrics = write_report(
        args.out,
        [r.result() for r in results.values()],
        sweeps,
        timings,
        heatmaps,
        meta={
            "model_id": manifest.model_id,
            "object_model_id": controller.embedder.manifest.model_id,
            "grasp_model_id": planar.manifest.model_id,
            "backend": controller.backend_name,
            "object_weight": config.object_weight,
            "training": {k: manifest.metrics[k] for k in TRAINING_KEYS if k in manifest.metrics},
            "evaluation_wall_s": time.perf_counter() - start,
        },
    )
    for key, m in metrics["scenarios"].items():
        rates = (m["selection_attempt_rate"], m["selection_grasp_rate"], m["grasp_rate"])
        attempt, grasped, grasp = (f"{100 * r:.1f} %" if r is not None else "-" for r in rates)
        oracle = m.get("oracle_grasp_rate")
        print(
            f"{key:<28} selection {attempt} of attempts, {grasped} of grasps, grasp rate "
            f"{grasp} ({m['attempts']} attempts)"
            + ("" if oracle is None else f", oracle grasp rate {100 * oracle:.1f} %")
        )
    for sweep in sweeps:
        print(f"best object weight (Fig. 5.35): {sweep.best_object_weight}")


if __name__ == "__main__":
    main()
