"""Closed-loop grasp evaluation in the simulated cell (thesis section 5.1.3, Table 5.1).

A scenario "n out of m" fills a bin with m objects of a set and grasps without replacement
until n objects have been taken (or an attempt limit is hit); the grasp rate is successes
over attempts. The exported model runs through the deployable controller, with Top(1) after
a success and Top(10) after a failure. Picks per hour use the simulated (Ruckig) motion time
of every attempt plus the controller's measured calculation time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.controller import GraspController
from pipeline.reports.grasp import HeatmapSample
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import sample_objects
from sim_collect.primitives import grasp

EVAL_SCENE, FILING_SCENE = "bin_a", "bin_b"
STRATEGY_AFTER_SUCCESS = "top:1"
STRATEGY_AFTER_FAILURE = "top:10"
ATTEMPTS_PER_OBJECT, EXTRA_ATTEMPTS = 3, 20
"""A trial stops after 3 n + 20 attempts; such trials count as incomplete in the report."""


STARTS = ("drop", "non_graspable")
"""How a trial fills the bin: objects dropped at random, or arranged against walls and in
corners until the model sees no grasp above its threshold (the thesis' "non-graspable
positions", section 5.4.3)."""


@dataclass(frozen=True)
class Scenario:
    """Grasp ``n`` out of ``m`` objects of ``object_set`` without replacement."""

    object_set: str
    n: int
    m: int
    start: str = "drop"

    @property
    def key(self) -> str:
        suffix = "" if self.start == "drop" else f"/{self.start}"
        return f"{self.object_set}/{self.n}_of_{self.m}{suffix}"

    @classmethod
    def parse(cls, key: str) -> Scenario:
        """``"primitives/5_of_20"`` -> Scenario("primitives", 5, 20); a third part names the
        start, e.g. ``"blocks/1_of_1/non_graspable"``."""
        parts = key.split("/")
        try:
            object_set, counts, *start = parts
            n, m = (int(v) for v in counts.split("_of_"))
        except ValueError as error:
            raise ValueError(
                f"bad scenario {key!r}; expected '<object set>/<n>_of_<m>[/<start>]'"
            ) from error
        if len(start) > 1 or (start and start[0] not in STARTS[1:]):
            raise ValueError(f"scenario {key!r}: the start must be one of {STARTS[1:]}")
        if not 0 < n <= m:
            raise ValueError(f"scenario {key!r}: need 0 < n <= m")
        return cls(object_set, n, m, start[0] if start else "drop")


@dataclass
class ScenarioResult:
    """Counts and times of all trials of one scenario."""

    scenario: Scenario
    trials: int = 0
    attempts: int = 0
    successes: int = 0
    motion_s: float = 0.0
    controller_ms: list[float] = field(default_factory=list)
    step_ms: dict[str, list[float]] = field(default_factory=dict)
    incomplete_trials: int = 0

    @property
    def grasp_rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0

    @property
    def grasp_rate_se(self) -> float:
        """Standard error of the grasp rate, sqrt(p (1 - p) / attempts)."""
        if not self.attempts:
            return 0.0
        p = self.grasp_rate
        return math.sqrt(p * (1 - p) / self.attempts)

    @property
    def picks_per_hour(self) -> float:
        seconds = self.motion_s + sum(self.controller_ms) / 1e3
        return 3600 * self.successes / seconds if seconds else 0.0

    def metrics(self) -> dict:
        return {
            "grasp_rate": self.grasp_rate,
            "grasp_rate_se": self.grasp_rate_se,
            "attempts": self.attempts,
            "successes": self.successes,
            "trials": self.trials,
            "incomplete_trials": self.incomplete_trials,
            "picks_per_hour": self.picks_per_hour,
            "motion_s_per_attempt": self.motion_s / self.attempts if self.attempts else 0.0,
        }


def run_trial(
    controller: GraspController,
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
    result: ScenarioResult,
    max_attempts: int,
    snapshot: Callable[[HeatmapSample], None] | None = None,
) -> None:
    """One trial: m objects into the bin, grasp until n are out or ``max_attempts``."""
    cell_config = replace(config, object_set=scenario.object_set, num_objects=scenario.m)
    objects = sample_objects(scenario.object_set, scenario.m, rng)
    cell = Cell(cell_config, objects)
    cell.drop_objects(range(len(objects)), EVAL_SCENE, rng)
    taken, attempts, last_success = 0, 0, True
    while taken < scenario.n and attempts < max_attempts and cell.objects_in(EVAL_SCENE):
        depth, color = cell.render(EVAL_SCENE, color=cell_config.render_color)
        start = time.perf_counter()
        inference = controller.infer(depth, color, cell.camera, cell_config.bin)
        strategy = STRATEGY_AFTER_SUCCESS if last_success else STRATEGY_AFTER_FAILURE
        decision = controller.select(inference, strategy, rng, depth, cell.camera)
        result.controller_ms.append((time.perf_counter() - start) * 1e3)
        for step, ms in decision.timings_ms.items():
            result.step_ms.setdefault(step, []).append(ms)
        if snapshot is not None and attempts == 0:
            snapshot(
                HeatmapSample(
                    scenario.key,
                    depth,
                    cell.camera,
                    inference.rewards,
                    inference.x,
                    inference.y,
                    (decision.pose.x, decision.pose.y),
                    inference.mask,
                    controller.manifest.stride * controller.manifest.pixel_size_m,
                    color,
                )
            )
        width = controller.manifest.primitives[decision.primitive_index].gripper_width_m
        outcome = grasp(cell, EVAL_SCENE, decision.pose, width, FILING_SCENE)
        attempts += 1
        last_success = outcome.grasp_success
        taken += int(outcome.grasp_success)
        result.motion_s += outcome.duration_s
        if outcome.grasp_success:
            cell.settle()
    result.trials += 1
    result.attempts += attempts
    result.successes += taken
    result.incomplete_trials += int(taken < scenario.n)
    cell.close()


def trial_rng(seed: int, scenario: Scenario, trial: int) -> np.random.Generator:
    """The generator of one trial, seeded by ``[seed, set, n, m, trial]`` (and a non-drop
    start), so every trial of every scenario is reproducible on its own."""
    key = [seed, sum(map(ord, scenario.object_set)), scenario.n, scenario.m, trial]
    if scenario.start != "drop":
        key.append(sum(map(ord, scenario.start)))
    return np.random.default_rng(key)


def evaluate_scenario(
    controller: GraspController,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    snapshot: Callable[[HeatmapSample], None] | None = None,
) -> ScenarioResult:
    """All trials of a scenario, each seeded by :func:`trial_rng`."""
    if scenario.start != "drop":
        raise ValueError(
            f"scenario {scenario.key}: the grasp evaluation drops its objects; a "
            f"{scenario.start!r} start needs the combined controller (evaluate_shift)"
        )
    result = ScenarioResult(scenario)
    for t in range(trials):
        rng = trial_rng(seed, scenario, t)
        max_attempts = ATTEMPTS_PER_OBJECT * scenario.n + EXTRA_ATTEMPTS
        run_trial(controller, config, scenario, rng, result, max_attempts, snapshot)
    return result
