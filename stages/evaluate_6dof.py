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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl
from tqdm import tqdm

from pipeline.adaptive import LateralAdapter
from pipeline.artifacts import load_manifest
from pipeline.config import load_config
from pipeline.controller import GraspController
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.reports.six_dof import tilt_figure, write_report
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
from stages.timed import cpu_model

MODELS = ("6dof", "planar")


@dataclass(frozen=True)
class Variant:
    """One model in one cell over some scenarios."""

    name: str
    model: str
    """One of :data:`MODELS`."""
    scenarios: tuple[str, ...]
    cell: dict = field(default_factory=dict)
    """CellConfig fields over the stage's ``cell`` (``lateral_hinges``, ``finger_length_m``)."""

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"variant {self.name!r}: model must be one of {MODELS}")
        if not self.scenarios:
            raise ValueError(f"variant {self.name!r} has no scenarios")
        for key in self.scenarios:
            Scenario.parse(key)


@dataclass(frozen=True)
class EvaluateSixDofConfig:
    """The ``evaluate_6dof`` section of ``params.yaml``."""

    variants: tuple[Variant, ...] = ()
    trials: int = 5
    scenario_trials: dict | None = None
    """Trials of particular scenarios instead of ``trials`` (``{key: count}``)."""
    seed: int = 0
    backend: str = AUTO_BACKEND
    cell: dict | None = None
    """CellConfig fields of every variant's cell (object set and count come per scenario)."""
    oracle: str = "lookahead"
    """The planar ground-truth oracle on the same trials of each variant's cell."""

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("evaluate_6dof needs at least one variant")
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError(f"variant names must be unique: {names}")
        if self.trials < 1 or any(int(n) < 1 for n in (self.scenario_trials or {}).values()):
            raise ValueError("trials must be >= 1")
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown backend {self.backend!r}; known: {list(BACKEND_CHOICES)}")
        if self.oracle not in ORACLE_MODES:
            raise ValueError(f"unknown oracle {self.oracle!r}; known: {list(ORACLE_MODES)}")
        for variant in self.variants:
            self.cell_of(variant)

    @classmethod
    def from_dict(cls, values: dict) -> EvaluateSixDofConfig:
        return load_config(cls, values, "evaluate_6dof")

    def cell_of(self, variant: Variant) -> CellConfig:
        return CellConfig.from_dict({**(self.cell or {}), **variant.cell})

    def trials_for(self, key: str) -> int:
        return int((self.scenario_trials or {}).get(key, self.trials))


def controller_for(folder: Path, cell: CellConfig, backend: str) -> GraspController:
    """The grasp controller of a model folder; on a cell with lateral hinges its grasps are
    completed by the lateral adapter of that cell's hand (section 5.2)."""
    controller = GraspController.from_folder(folder, backend=backend)
    if cell.lateral_hinges:
        controller.lateral = LateralAdapter(gripper_model(cell))
    return controller


def evaluate_variant(
    variant: Variant, folder: Path, config: EvaluateSixDofConfig, oracle_pool
) -> dict:
    """The model's trials of every scenario of ``variant`` in this process, the planar
    oracle's on the same seeds in ``oracle_pool`` (a process of its own, started first)."""
    cell = config.cell_of(variant)
    controller = controller_for(folder, cell, config.backend)
    share_cores_with_oracle(config.oracle, controller.backend_name)
    oracles = {
        key: oracle_pool.submit(
            evaluate_oracle,
            cell,
            Scenario.parse(key),
            config.trials_for(key),
            config.seed,
            config.oracle,
        )
        for key in ([] if config.oracle == "none" else variant.scenarios)
    }
    scenarios, steps = {}, {}
    for key in tqdm(variant.scenarios, desc=variant.name, leave=False):
        result = evaluate_scenario(
            controller, cell, Scenario.parse(key), config.trials_for(key), config.seed
        )
        if key in oracles:
            result.oracle, result.oracle_mode = oracles[key].result(), config.oracle
        scenarios[key] = result.metrics()
        for step, values in result.step_ms.items():
            steps.setdefault(step, []).extend(values)
    fingers = "short fingers" if cell.finger_length_m < cell.bin_inner_m[2] else "normal fingers"
    return {
        "model": variant.model,
        "cell": f"{'6-DoF' if cell.lateral_hinges else 'planar'}, {fingers}",
        "backend": controller.backend_name,
        "scenarios": scenarios,
        "controller_steps_ms": {k: float(np.median(v)) for k, v in steps.items()},
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--model", type=Path, required=True, help="the 6-DoF model folder")
    parser.add_argument("--planar-model", type=Path, required=True, help="the planar model folder")
    parser.add_argument("--tuples", type=Path, help="the 6-DoF model's training tuples (Fig. 5.14)")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    args = parser.parse_args(argv)
    try:
        config = EvaluateSixDofConfig.from_dict(load_section(args.params, "evaluate_6dof"))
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
