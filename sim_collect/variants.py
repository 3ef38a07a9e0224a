"""Closed-loop evaluations of models in cells: variants of (model, cell, scenarios).

6-DoF grasping is evaluated as variants (thesis Tables 5.2, 5.5): each runs one model folder
(a planar model, the planar model trained on adapted grasps, an actor-critic) in one cell (the
stage's CellConfig fields and the variant's own: lateral hinges, short fingers) over its
scenarios of :mod:`sim_collect.evaluate`, with the ground-truth look-ahead oracle on the same
trials in a process of its own beside the model's (tilted grasps too on a cell with lateral
hinges: :func:`sim_collect.evaluate.evaluate_oracle`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from pipeline.config import load_config
from pipeline.controller import GraspController
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.planar_first import LATERAL_COMPLETIONS
from pipeline.tasks.actor_critic.controller import ActorCriticController, is_actor_critic
from sim_collect.config import CellConfig
from sim_collect.evaluate import (
    ORACLE_MODES,
    Scenario,
    evaluate_oracle,
    evaluate_scenario,
    share_cores_with_oracle,
)
from sim_collect.scene import gripper_model


@dataclass(frozen=True)
class Variant:
    """One model in one cell over some scenarios."""

    name: str
    model: str
    """A key of the stage's model folders (e.g. ``6dof``, ``planar``, ``actor_critic``)."""
    scenarios: tuple[str, ...]
    cell: dict = field(default_factory=dict)
    """CellConfig fields over the stage's ``cell`` (``lateral_hinges``, ``finger_length_m``)."""
    bc_weight: float | None = None
    """An actor-critic's w_b of eq. 5.7 at inference (None: the one its actor was trained at;
    Fig. 5.24)."""
    collision_check: bool = False
    """The model-based collision check (5.3.3, Table 5.7) on the variant's grasps (an
    actor-critic's or a planar model's, :attr:`GraspController.collision_check`)."""
    tilt_search: bool = False
    """With the check, on a cell with lateral hinges and a planar model: a colliding grasp is
    first tilted clear (:attr:`GraspController.tilt_search`, not in the thesis)."""
    tilt_margin: float | None = None
    """With the check, on a cell with lateral hinges and a planar model: a tilted grasp waits
    for a planar one whose estimated reward is within this margin of the first choice's
    (:attr:`GraspController.tilt_margin`, not in the thesis)."""
    lateral: str = "adapted"
    """On a cell with lateral hinges, how a planar model's grasps get their lateral angles (a
    key of :data:`pipeline.planar_first.LATERAL_COMPLETIONS`): ``adapted`` (5.2.2) or
    ``planar_first``."""

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValueError(f"variant {self.name!r} has no scenarios")
        if self.lateral not in LATERAL_COMPLETIONS:
            raise ValueError(
                f"variant {self.name!r}: unknown lateral {self.lateral!r}; known: "
                f"{', '.join(LATERAL_COMPLETIONS)}"
            )
        if self.tilt_search and not self.collision_check:
            raise ValueError(f"variant {self.name!r}: tilt_search needs collision_check")
        if self.tilt_margin is not None and not (
            self.collision_check and 0.0 <= self.tilt_margin <= 1.0
        ):
            raise ValueError(
                f"variant {self.name!r}: tilt_margin needs collision_check and must be in [0, 1]"
            )
        if self.bc_weight is not None and not 0.0 <= self.bc_weight <= 1.0:
            raise ValueError(f"variant {self.name!r}: bc_weight must be in [0, 1]")
        for key in self.scenarios:
            Scenario.parse(key)


@dataclass(frozen=True)
class VariantsConfig:
    """A params section of variants (``evaluate_6dof``, ``evaluate_actor_critic``)."""

    variants: tuple[Variant, ...] = ()
    trials: int = 5
    scenario_trials: dict | None = None
    """Trials of particular scenarios instead of ``trials`` (``{key: count}``)."""
    seed: int = 0
    backend: str = AUTO_BACKEND
    cell: dict | None = None
    """CellConfig fields of every variant's cell (object set and count come per scenario)."""
    oracle: str = "lookahead"
    """The ground-truth oracle on the same trials of each variant's cell (6-DoF on a cell with
    lateral hinges)."""
    repeat_guard_m: float = 0.0
    """Radius of the learned trials' repeat guard (:func:`sim_collect.evaluate.learned_attempt`:
    a grasp that left the depth image unchanged is not tried there again); 0: none, the
    Top(1)/Top(10) protocol of section 5.1.3 as published."""

    def __post_init__(self) -> None:
        if not self.variants:
            raise ValueError("the evaluation needs at least one variant")
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError(f"variant names must be unique: {names}")
        if self.trials < 1 or any(int(n) < 1 for n in (self.scenario_trials or {}).values()):
            raise ValueError("trials must be >= 1")
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"unknown backend {self.backend!r}; known: {list(BACKEND_CHOICES)}")
        if self.oracle not in ORACLE_MODES:
            raise ValueError(f"unknown oracle {self.oracle!r}; known: {list(ORACLE_MODES)}")
        if self.repeat_guard_m < 0:
            raise ValueError(f"repeat_guard_m must be >= 0, got {self.repeat_guard_m}")
        for variant in self.variants:
            cell = self.cell_of(variant)
            if variant.lateral != "adapted" and not cell.lateral_hinges:
                raise ValueError(
                    f"variant {variant.name!r}: lateral {variant.lateral!r} needs lateral hinges"
                )

    @classmethod
    def from_dict(cls, values: dict, section: str) -> VariantsConfig:
        return load_config(cls, values, section)

    def check_models(self, models: Iterable[str]) -> None:
        """Raise ValueError for a variant whose model is not one of ``models``."""
        known = sorted(models)
        for variant in self.variants:
            if variant.model not in known:
                raise ValueError(f"variant {variant.name!r}: model must be one of {known}")

    def cell_of(self, variant: Variant) -> CellConfig:
        return CellConfig.from_dict({**(self.cell or {}), **variant.cell})

    def trials_for(self, key: str) -> int:
        return int((self.scenario_trials or {}).get(key, self.trials))


def controller_for(
    folder: Path, cell: CellConfig, backend: str, variant: Variant | None = None
) -> GraspController:
    """The grasp controller of a model folder: an actor-critic's chooses every pose itself
    (section 5.3), with the variant's w_b; a planar model's grasps are completed, on a cell
    with lateral hinges, by the lateral adapter of that cell's hand (section 5.2). Either
    checks its grasps against the depth image with the cell's hand when the variant asks
    (5.3.3), a variant's ``lateral`` choosing the completion. ValueError for a w_b on a
    planar model, a planar model's options on an actor-critic."""
    check = variant is not None and variant.collision_check
    if is_actor_critic(folder):
        if variant is not None and (
            variant.tilt_search or variant.lateral != "adapted" or variant.tilt_margin is not None
        ):
            raise ValueError(
                f"variant {variant.name!r}: tilt_search, tilt_margin and lateral are a planar "
                "model's options"
            )
        controller = ActorCriticController.from_folder(folder, backend=backend)
        if variant is not None and variant.bc_weight is not None:
            controller.bc_weight = variant.bc_weight
        controller.collision_check = gripper_model(cell) if check else None
        return controller
    if variant is not None and variant.bc_weight is not None:
        raise ValueError(
            f"variant {variant.name!r}: bc_weight is an actor-critic's option, {folder} is a "
            "planar model"
        )
    controller = GraspController.from_folder(folder, backend=backend)
    if cell.lateral_hinges:
        completion = variant.lateral if variant is not None else "adapted"
        controller.lateral = LATERAL_COMPLETIONS[completion](gripper_model(cell))
    elif variant is not None and (variant.tilt_search or variant.tilt_margin is not None):
        raise ValueError(
            f"variant {variant.name!r}: tilt_search and tilt_margin need lateral hinges"
        )
    controller.collision_check = gripper_model(cell) if check else None
    controller.tilt_search = variant is not None and variant.tilt_search
    controller.tilt_margin = variant.tilt_margin if variant is not None else None
    return controller


def evaluate_variant(
    variant: Variant,
    folder: Path,
    config: VariantsConfig,
    oracle_pool,
    oracle_runs: dict | None = None,
) -> dict:
    """The model's trials of every scenario of ``variant`` in this process, the
    oracle's on the same seeds in ``oracle_pool`` (a process of its own, started first).
    ``oracle_runs`` shares the oracle's trials between variants of the same cell and
    scenario (its futures by (cell, scenario)): they are the same trials."""
    cell = config.cell_of(variant)
    controller = controller_for(folder, cell, config.backend, variant)
    share_cores_with_oracle(config.oracle, controller.backend_name)
    runs = {} if oracle_runs is None else oracle_runs
    oracles = {}
    for key in [] if config.oracle == "none" else variant.scenarios:
        if (cell, key) not in runs:
            runs[(cell, key)] = oracle_pool.submit(
                evaluate_oracle,
                cell,
                Scenario.parse(key),
                config.trials_for(key),
                config.seed,
                config.oracle,
            )
        oracles[key] = runs[(cell, key)]
    scenarios, steps = {}, {}
    for key in tqdm(variant.scenarios, desc=variant.name, leave=False):
        result = evaluate_scenario(
            controller,
            cell,
            Scenario.parse(key),
            config.trials_for(key),
            config.seed,
            guard_radius_m=config.repeat_guard_m,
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
        **(
            {"bc_weight": controller.bc_weight}
            if isinstance(controller, ActorCriticController)
            else {}
        ),
        **({"collision_check": True} if variant.collision_check else {}),
        **({"tilt_search": True} if variant.tilt_search else {}),
        **({"tilt_margin": variant.tilt_margin} if variant.tilt_margin is not None else {}),
        **({"lateral": variant.lateral} if variant.lateral != "adapted" else {}),
        "scenarios": scenarios,
        "controller_steps_ms": {k: float(np.median(v)) for k, v in steps.items()},
    }
