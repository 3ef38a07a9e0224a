"""Closed-loop evaluation of grasping with shifting (thesis section 5.4.3, Tables 5.9-5.10).

A scenario "n out of m" puts m objects into the bin and runs the combined controller of
Fig. 5.29 (:class:`pipeline.tasks.shift.controller.CombinedController`) until n objects have been
taken, the controller declares the bin empty, or ``4 n + 20`` actions have been spent. Grasps use
Top(1) after a success or a shift and Top(10) after a failed grasp (as the grasp evaluation);
shifts use Top(1). A ``non_graspable`` start arranges the objects against walls and in
corners until the model sees no grasp above psi_g (the thesis' "non-graspable positions":
at least one shift is needed before grasping); how often no such arrangement was found in
``NON_GRASPABLE_TRIES`` tries is reported as ``start_graspable_rate``.

Picks per hour use the simulated (Ruckig) motion time of every grasp and shift plus the
controller's measured calculation time. Shifts per grasp are shifts over grasp attempts. Each
trial is also kept on its own (:class:`TrialRecord`), so a scenario's rate can be traced to
the trials that made it (a bin cleared quickly, or one stuck on the same failing grasp).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.geometry import rot_z, shift_offset_local
from pipeline.repeat_guard import RepeatGuard
from pipeline.tasks.shift.controller import (
    EMPTY,
    GRASP,
    SHIFT,
    CombinedController,
    CombinedDecision,
)
from pipeline.tasks.shift.evaluation import ShiftHeatmapSample, best_grasp_threshold
from pipeline.windows import output_poses
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.evaluate import (
    EVAL_SCENE,
    FILING_SCENE,
    ORACLE_MODES,
    STRATEGY_AFTER_FAILURE,
    STRATEGY_AFTER_SUCCESS,
    OracleAttempt,
    Scenario,
    trial_rng,
)
from sim_collect.objects import sample_objects
from sim_collect.oracle import LOOKAHEAD_TRIES, MOVED_M
from sim_collect.primitives import PrimitiveResult, grasp, shift
from sim_collect.tasks.shift.oracle import plan_shift

SHIFT_STRATEGY = "top:1"
ACTIONS_PER_OBJECT, EXTRA_ACTIONS = 4, 20
"""A trial stops after 4 n + 20 actions (grasps and shifts)."""
NON_GRASPABLE_TRIES = 10
NON_GRASPABLE_WEIGHTS = {"corner": 0.5, "wall": 0.5}
"""Arrangements of a ``non_graspable`` start (:meth:`Cell.arrange_objects`)."""
HEATMAP_ARROWS = 10
TAKEN, DECLARED_EMPTY, ACTION_LIMIT = "taken", "empty", "action_limit"
"""How a trial ended: n objects taken, the controller's "empty", or the action limit."""


@dataclass
class ShapeCounts:
    """Grasps and shifts of the trials of one object shape (single-object scenarios)."""

    attempts: int = 0
    successes: int = 0
    shifts: int = 0

    def metrics(self) -> dict:
        return {
            "grasp_rate": self.successes / self.attempts if self.attempts else 0.0,
            "shifts_per_grasp": self.shifts / self.attempts if self.attempts else 0.0,
            "attempts": self.attempts,
            "successes": self.successes,
        }


@dataclass(frozen=True)
class TrialRecord:
    """One trial of a scenario: its counts and how it ended."""

    successes: int
    grasps: int
    shifts: int
    objects_left: int
    longest_failure_streak: int
    """Most grasp failures in a row (shifts in between do not break a streak)."""
    end: str
    """:data:`TAKEN`, :data:`DECLARED_EMPTY` or :data:`ACTION_LIMIT`."""
    motion_s: float


@dataclass
class ShiftScenarioResult:
    """Counts and times of all trials of one scenario with the combined controller."""

    scenario: Scenario
    trials: int = 0
    attempts: int = 0
    """Grasp attempts."""
    successes: int = 0
    shifts: int = 0
    motion_s: float = 0.0
    controller_ms: list[float] = field(default_factory=list)
    incomplete_trials: int = 0
    bins_emptied: int = 0
    """Trials that took all m objects out by grasping."""
    declared_empty_early: int = 0
    """Trials the controller ended as "empty" with objects still in the bin."""
    graspable_starts: int = 0
    """``non_graspable`` trials whose start still showed a grasp above psi_g."""
    per_shape: dict[str, ShapeCounts] = field(default_factory=dict)
    per_trial: list[TrialRecord] = field(default_factory=list)
    wall_blocked_objects: int = 0
    """Oracle runs: objects seen with no grasp whose pads clear the walls."""
    lookahead_tries: int = 0
    """Oracle runs: grasps tried from snapshots by the look-ahead."""
    oracle: ShiftScenarioResult | None = None
    """The ground-truth oracle's trials on the same seeds and starts
    (:func:`evaluate_shift_oracle`)."""

    @property
    def grasp_rate(self) -> float:
        return self.successes / self.attempts if self.attempts else 0.0

    @property
    def picks_per_hour(self) -> float:
        """Picks per hour of simulated motion plus the measured controller time."""
        seconds = self.motion_s + sum(self.controller_ms) / 1e3
        return 3600 * self.successes / seconds if seconds else 0.0

    @property
    def motion_picks_per_hour(self) -> float:
        """Picks per hour of simulated motion alone: the same for the same seed, where
        :attr:`picks_per_hour` moves with the measured controller time."""
        return 3600 * self.successes / self.motion_s if self.motion_s else 0.0

    def metrics(self) -> dict:
        p, n = self.grasp_rate, self.attempts
        emptying = self.scenario.n == self.scenario.m
        actions = self.attempts + self.shifts
        return {
            "grasp_rate": p,
            "grasp_rate_se": math.sqrt(p * (1 - p) / n) if n else 0.0,
            "attempts": n,
            "successes": self.successes,
            "shifts": self.shifts,
            "shifts_per_grasp": self.shifts / n if n else 0.0,
            "trials": self.trials,
            "incomplete_trials": self.incomplete_trials,
            "bins_emptied": self.bins_emptied,
            "bin_emptied_rate": (
                self.bins_emptied / self.trials if emptying and self.trials else None
            ),
            "declared_empty_early": self.declared_empty_early,
            "picks_per_hour": self.picks_per_hour,
            "motion_picks_per_hour": self.motion_picks_per_hour,
            "motion_s_per_action": self.motion_s / actions if actions else 0.0,
            "start_graspable_rate": (
                self.graspable_starts / self.trials
                if self.scenario.start == "non_graspable" and self.trials
                else None
            ),
            "per_shape": {k: v.metrics() for k, v in sorted(self.per_shape.items())},
            "per_trial": [asdict(trial) for trial in self.per_trial],
        } | self._oracle_metrics()

    def _oracle_metrics(self) -> dict:
        """The oracle's figures as ``oracle_*`` and ``wall_blocked_objects`` (none without)."""
        if self.oracle is None:
            return {}
        oracle = self.oracle.metrics()
        keys = ("grasp_rate", "grasp_rate_se", "attempts", "successes", "shifts")
        keys += ("shifts_per_grasp", "trials", "bins_emptied", "bin_emptied_rate")
        keys += ("incomplete_trials",)
        return {f"oracle_{k}": oracle[k] for k in keys} | {
            "wall_blocked_objects": self.oracle.wall_blocked_objects
        }


def heatmap_sample(
    controller: CombinedController,
    step: CombinedDecision,
    title: str,
    depth: np.ndarray,
    color: np.ndarray | None,
    camera,
) -> ShiftHeatmapSample:
    """Fig. 5.28 for one image: the best shift reward per output cell and the ten best shifts."""
    inner = controller.controller
    inference = step.inference
    heat = inner.heatmap(inference, "shift", reduce="max")
    plan = inference.plan
    x0, y0 = output_poses(plan.camera, np.zeros(1), plan.side_px)
    channels = inner.primitive_indices("shift")
    rewards = np.where(inference.valid[:, channels], inference.rewards[:, channels], -np.inf)
    best = np.argsort(rewards, axis=None)[::-1][:HEATMAP_ARROWS]
    arrows = []
    for flat in best[np.isfinite(rewards.ravel()[best])]:
        r, k, i, j = np.unravel_index(flat, rewards.shape)
        primitive = inner.manifest.primitives[channels[k]]
        dx, dy = (
            rot_z(float(inference.angles[r])) @ [*shift_offset_local(primitive.shift_direction), 0]
        )[:2]
        arrows.append(
            (
                float(inference.x[r, i, j]),
                float(inference.y[r, i, j]),
                float(dx),
                float(dy),
                float(rewards[r, k, i, j]),
            )
        )
    return ShiftHeatmapSample(title, depth, camera, heat, x0[0], y0[0], tuple(arrows), color)


def _start(
    controller: CombinedController,
    cell: Cell,
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
) -> bool:
    """Fill the bin; returns True when a ``non_graspable`` start still shows a grasp."""
    objects = range(len(cell.objects))
    if scenario.start == "drop":
        cell.drop_objects(objects, EVAL_SCENE, rng)
        return False
    for _ in range(NON_GRASPABLE_TRIES):
        cell.arrange_objects(objects, EVAL_SCENE, rng, NON_GRASPABLE_WEIGHTS)
        depth, color = cell.render(EVAL_SCENE, color=config.render_color)
        inference = controller.controller.infer(depth, color, cell.camera, config.bin)
        if controller.controller.max_reward(inference, GRASP) <= controller.grasp_threshold:
            return False
    return True


ShiftStep = Callable[[Cell, np.random.Generator, bool, int], tuple[str, PrimitiveResult | None]]
"""Chooses and executes one action of a shift trial in ``EVAL_SCENE``: (cell, the trial's
generator, whether the last grasp failed, action index) -> (:data:`GRASP`, :data:`SHIFT` or
:data:`EMPTY`, the primitive's result; None with EMPTY)."""


def learned_step(
    controller: CombinedController,
    result: ShiftScenarioResult,
    snapshot: Callable[[ShiftHeatmapSample], None] | None = None,
    guard_radius_m: float = 0.0,
) -> ShiftStep:
    """Fig. 5.29 of one trial: the combined controller chooses (its timings go to ``result``),
    the grasp or shift primitive executes. ``guard_radius_m`` > 0 gives the trial a
    :class:`~pipeline.repeat_guard.RepeatGuard` of that radius (an action that left the bin
    unchanged is not repeated); 0 runs Fig. 5.29 as published."""
    guard = RepeatGuard(guard_radius_m) if guard_radius_m > 0 else None

    def step(cell: Cell, rng: np.random.Generator, last_failed: bool, index: int):
        depth, color = cell.render(EVAL_SCENE, color=cell.config.render_color)
        start = time.perf_counter()
        decided = controller.step(
            depth,
            color,
            cell.camera,
            cell.config.bin,
            rng,
            STRATEGY_AFTER_FAILURE if last_failed else STRATEGY_AFTER_SUCCESS,
            SHIFT_STRATEGY,
            guard,
        )
        result.controller_ms.append((time.perf_counter() - start) * 1e3)
        if snapshot is not None and index == 0:
            snapshot(
                heatmap_sample(controller, decided, result.scenario.key, depth, color, cell.camera)
            )
        decision = decided.decision
        if decided.action == GRASP:
            width = decision.gripper_width_m
            return GRASP, grasp(cell, EVAL_SCENE, decision.pose, width, FILING_SCENE)
        if decided.action == SHIFT:
            direction = controller.manifest.primitives[decision.primitive_index].shift_direction
            return SHIFT, shift(cell, EVAL_SCENE, decision.pose, direction)
        return EMPTY, None

    return step


class OracleShiftStep:
    """The ground-truth oracle's step of a shift trial, one per trial (SIMULATION ONLY).

    It grasps as :class:`sim_collect.evaluate.OracleAttempt` does (the look-ahead over
    ``max_tries`` candidates); when no candidate is left, it shifts the first object that only
    a shift can free (wall-blocked, or whose grasps all failed without moving it) towards the
    bin's centre (:func:`sim_collect.oracle.plan_shift`). An object whose last shift did not
    move it is not shifted again until it moves; with nothing left to grasp or shift the
    oracle declares the bin empty.
    """

    def __init__(self, result: ShiftScenarioResult, max_tries: int = LOOKAHEAD_TRIES):
        mode = "lookahead" if max_tries > 1 else "heuristic"
        self.grasping = OracleAttempt(mode, result, max_tries)
        self._shifted: dict[int, np.ndarray] = {}
        """object -> its position when it was last shifted."""

    @property
    def wall_blocked(self) -> set[int]:
        return self.grasping.wall_blocked

    def __call__(self, cell: Cell, rng: np.random.Generator, last_failed: bool, index: int):
        outcome = self.grasping(cell, rng, not last_failed, index)
        if outcome is not None:
            return GRASP, outcome
        positions = cell.object_positions()
        for i in cell.objects_in(EVAL_SCENE):
            before = self._shifted.get(i)
            if before is not None and np.linalg.norm(positions[i] - before) <= MOVED_M:
                continue
            self._shifted[i] = positions[i].copy()
            candidate = plan_shift(cell, EVAL_SCENE, i)
            return SHIFT, shift(cell, EVAL_SCENE, candidate.pose, candidate.direction)
        return EMPTY, None


def run_shift_trial(
    step: ShiftStep,
    start_controller: CombinedController,
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
    result: ShiftScenarioResult,
) -> None:
    """One trial: m objects into the bin, ``step`` until n are out, "empty" or the limit.

    ``start_controller`` judges a ``non_graspable`` start (:func:`_start`), so the learned
    model and the oracle start their trials of one seed from the same arrangement."""
    cell_config = replace(config, object_set=scenario.object_set, num_objects=scenario.m)
    objects = sample_objects(scenario.object_set, scenario.m, rng)
    cell = Cell(cell_config, objects)
    result.graspable_starts += int(_start(start_controller, cell, cell_config, scenario, rng))
    shape = objects[0].shape if scenario.m == 1 else None
    taken = grasps = shifts = actions = streak = longest_streak = 0
    motion_start_s = result.motion_s
    declared_empty, last_failed = False, False
    max_actions = ACTIONS_PER_OBJECT * scenario.n + EXTRA_ACTIONS
    while taken < scenario.n and actions < max_actions:
        action, outcome = step(cell, rng, last_failed, actions)
        if action == EMPTY:
            declared_empty = True
            break
        if action == GRASP:
            grasps += 1
            taken += int(outcome.grasp_success)
            last_failed = not outcome.grasp_success
            streak = streak + 1 if last_failed else 0
            longest_streak = max(longest_streak, streak)
            if outcome.grasp_success:
                cell.settle()
        else:
            shifts += 1
            last_failed = False
        result.motion_s += outcome.duration_s
        actions += 1
    left = len(cell.objects_in(EVAL_SCENE))
    result.trials += 1
    result.attempts += grasps
    result.successes += taken
    result.shifts += shifts
    result.incomplete_trials += int(taken < scenario.n)
    # Emptied by picking: every object grasped out, not pushed or dropped over a wall.
    result.bins_emptied += int(left == 0 and taken == scenario.m)
    result.declared_empty_early += int(declared_empty and left > 0)
    end = TAKEN if taken >= scenario.n else DECLARED_EMPTY if declared_empty else ACTION_LIMIT
    result.per_trial.append(
        TrialRecord(
            taken, grasps, shifts, left, longest_streak, end, result.motion_s - motion_start_s
        )
    )
    if shape is not None:
        counts = result.per_shape.setdefault(shape, ShapeCounts())
        counts.attempts += grasps
        counts.successes += taken
        counts.shifts += shifts
    cell.close()


def evaluate_shift_scenario(
    controller: CombinedController,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    snapshot: Callable[[ShiftHeatmapSample], None] | None = None,
    guard_radius_m: float = 0.0,
    oracle: str = "none",
) -> ShiftScenarioResult:
    """All trials of a scenario, each seeded by :func:`sim_collect.evaluate.trial_rng`; with
    ``oracle`` (one of :data:`~sim_collect.evaluate.ORACLE_MODES`) the oracle's trials on the
    same seeds in ``result.oracle``."""
    if oracle not in ORACLE_MODES:
        raise ValueError(f"oracle must be one of {ORACLE_MODES}, got {oracle!r}")
    result = ShiftScenarioResult(scenario)
    for t in range(trials):
        rng = trial_rng(seed, scenario, t)
        step = learned_step(controller, result, snapshot, guard_radius_m)
        run_shift_trial(step, controller, config, scenario, rng, result)
    if oracle != "none":
        tries = LOOKAHEAD_TRIES if oracle == "lookahead" else 1
        result.oracle = evaluate_shift_oracle(controller, config, scenario, trials, seed, tries)
    return result


def evaluate_shift_oracle(
    controller: CombinedController,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    max_tries: int = LOOKAHEAD_TRIES,
) -> ShiftScenarioResult:
    """The oracle's trials of a scenario on the learned model's seeds and starts
    (``controller`` only judges a ``non_graspable`` start); the wall-blocked objects it saw
    are counted in ``wall_blocked_objects``."""
    result = ShiftScenarioResult(scenario)
    for t in range(trials):
        rng = trial_rng(seed, scenario, t)
        step = OracleShiftStep(result, max_tries)
        run_shift_trial(step, controller, config, scenario, rng, result)
        result.wall_blocked_objects += len(step.wall_blocked)
    return result


def evaluate_shift_oracle_of_folder(
    model_dir: Path,
    thresholds: tuple[float, float],
    backend: str,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    oracle: str,
) -> ShiftScenarioResult:
    """:func:`evaluate_shift_oracle` with the combined controller loaded from ``model_dir``
    (``thresholds``: psi_g and the shift threshold): what a process of its own runs beside the
    model's trials, with the same seeds and so the same results."""
    if oracle not in ORACLE_MODES or oracle == "none":
        raise ValueError(f"oracle must be 'heuristic' or 'lookahead', got {oracle!r}")
    controller = CombinedController.from_folder(model_dir, *thresholds, backend)
    tries = LOOKAHEAD_TRIES if oracle == "lookahead" else 1
    return evaluate_shift_oracle(controller, config, scenario, trials, seed, tries)


def threshold_sweep(
    controller: CombinedController,
    config: CellConfig,
    scenario: Scenario,
    thresholds: tuple[float, ...],
    trials: int,
    seed: int,
    guard_radius_m: float = 0.0,
) -> dict:
    """Fig. 5.31: picks per hour and grasp rate of ``scenario`` for each psi_g."""
    points = []
    for threshold in thresholds:
        swept = CombinedController(controller.controller, threshold, controller.shift_threshold)
        metrics = evaluate_shift_scenario(
            swept, config, scenario, trials, seed, guard_radius_m=guard_radius_m
        ).metrics()
        points.append(
            {
                "grasp_threshold": float(threshold),
                **{
                    k: metrics[k]
                    for k in (
                        "picks_per_hour",
                        "motion_picks_per_hour",
                        "grasp_rate",
                        "shifts_per_grasp",
                        "attempts",
                    )
                },
            }
        )
    return {
        "scenario": scenario.key,
        "points": points,
        "best_grasp_threshold": best_grasp_threshold(points),
    }
