"""Closed-loop grasp evaluation in the simulated cell (thesis section 5.1.3, Table 5.1).

A scenario "n out of m" fills a bin with m objects of a set and grasps without replacement
until n objects have been taken (or an attempt limit is hit); the grasp rate is successes
over attempts. The exported model runs through the deployable controller, with Top(1) after
a success and Top(10) after a failure. Picks per hour use the simulated (Ruckig) motion time
of every attempt plus the controller's measured calculation time.

Every scenario also runs with the ground-truth oracle of :mod:`sim_collect.oracle` on the
same trial seeds (the same objects dropped the same way), so each learned grasp rate has the
cell's own ceiling beside it: ``"heuristic"`` grasps the oracle's best-ranked candidate,
``"lookahead"`` tries its top candidates from a snapshot and keeps the first that succeeds
(on a cell with lateral hinges, then tilted grasps of the objects the walls block: the 6-DoF
ceiling).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from collections.abc import Callable, Collection, Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from pipeline.controller import GraspController
from pipeline.repeat_guard import RepeatGuard
from pipeline.selection import SelectionError
from pipeline.tasks.grasp.evaluation import HeatmapSample
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import sample_objects
from sim_collect.oracle import (
    LOOKAHEAD_TRIES,
    TILTED_TRIES,
    GraspCandidate,
    Oracle,
    plan_grasps,
)
from sim_collect.primitives import PrimitiveResult, grasp
from sim_collect.scene import FINGER_HALF_THICKNESS_M

EVAL_SCENE, FILING_SCENE = "bin_a", "bin_b"
STRATEGY_AFTER_SUCCESS = "top:1"
STRATEGY_AFTER_FAILURE = "top:10"
ATTEMPTS_PER_OBJECT, EXTRA_ATTEMPTS = 3, 20
"""A trial stops after 3 n + 20 attempts; such trials count as incomplete in the report."""
ORACLE_REST_SPEED_MPS, ORACLE_WAIT_S = 0.002, 10.0
"""The oracle plans once every object is slower than this (m/s), or after this wait (s)."""
ORACLE_MODES = ("heuristic", "lookahead", "none")
"""How the oracle runs beside the learned model: its best-ranked grasp, the first success of
its top candidates tried from a snapshot, or not at all."""


@contextmanager
def oracle_process() -> Iterator[ProcessPoolExecutor]:
    """A spawned process of its own for the oracle's trials beside the model's: the same seeds
    and results as one after the other, in less wall time on 2 cores (with
    :func:`share_cores_with_oracle`)."""
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        yield pool


def share_cores_with_oracle(oracle: str, backend_name: str) -> None:
    """One torch thread while the oracle's trials run in a process of their own beside the
    model's (``oracle`` not ``"none"``) and the network runs on ONNX Runtime: torch then only
    rotates the image and draws the heatmap, small steps whose two threads wait for the core
    the oracle holds. Measured on 2 AVX2 cores, fp32 ONNX: a decision took 210.8 ms with two
    torch threads and 163.7 ms with one beside a busy process (heatmap 12.9 against 0.8 ms),
    and 83.9 against 77.0 ms alone."""
    if oracle != "none" and backend_name.startswith("onnx"):
        torch.set_num_threads(1)


STARTS = ("drop", "non_graspable", "corner", "wall")
"""How a trial fills the bin: objects dropped at random; arranged against walls and in
corners until the model sees no grasp above its threshold (the thesis' "non-graspable
positions", section 5.4.3; the shift evaluation); or each arranged in a corner or against a
wall (:meth:`Cell.arrange_objects`) at :data:`ARRANGED_GAP_M`, where a planar grasp
puts a finger or the palm on a wall (Fig. 5.10a: what 6-DoF grasping is for). A corner trial
keeps only objects no planar grasp reaches (:func:`arrange_start`)."""
ARRANGED_STARTS = ("corner", "wall")
"""Starts of the grasp evaluation that arrange the objects instead of dropping them."""
ARRANGED_GAP_M = (2 * FINGER_HALF_THICKNESS_M - 0.001, 2 * FINGER_HALF_THICKNESS_M)
"""How far (metres, uniform) a corner or wall start's object lies from its walls: 9-10 mm,
just less than a finger is thick, so no finger comes straight down beside it while a tilted
one can reach in (Fig. 5.10a). Measured on 10 corner draws of one primitive per gap (every
planar candidate of the oracle's plan, pads on the walls or not, at its width and one
narrower, then every tilted one, each from a snapshot): at 12-13 mm a planar grasp filed 7
(3 more only tilted), at 9-10 mm 3 (6 of the other 7 tilted), at 6-7 mm none (5 tilted); at
shifting's 1-2 mm (:data:`~sim_collect.arrangement.ARRANGE_GAP_M`) no grasp of any kind
(1600 tried per object, tilted up to 0.5 rad)."""
CORNER_DRAWS = 50
"""Object draws a corner trial makes at most to find objects no planar grasp reaches."""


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
    collisions: int = 0
    """Attempts whose approach the force sensor stopped (section 5.3.3's collision rate)."""
    motion_s: float = 0.0
    controller_ms: list[float] = field(default_factory=list)
    step_ms: dict[str, list[float]] = field(default_factory=dict)
    incomplete_trials: int = 0
    wall_s: float = 0.0
    """Real seconds spent choosing and executing the attempts."""
    wall_blocked_objects: int = 0
    """Oracle trials: per trial, the objects the oracle saw wall-blocked (fitting a width, but
    only with a finger pad on a wall) at some attempt, summed over trials."""
    lookahead_tries: int = 0
    """Oracle look-ahead trials: grasps tried from snapshots, over all attempts."""
    gave_up_trials: int = 0
    """Trials that ended because the chooser had nothing left to try (the oracle)."""
    tilts_rad: list[tuple[float, float]] = field(default_factory=list)
    """The lateral angles (b, c) of every learned attempt (6-DoF grasping, section 5.2)."""
    oracle: ScenarioResult | None = None
    """The oracle's trials of the same scenario and seeds (None: not run)."""
    oracle_mode: str = "none"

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
        """Plain numbers for ``metrics.json``; with an oracle run, its figures as
        ``oracle_*`` and ``wall_blocked_objects`` beside the learned ones."""
        metrics = {
            "grasp_rate": self.grasp_rate,
            "grasp_rate_se": self.grasp_rate_se,
            "attempts": self.attempts,
            "successes": self.successes,
            "collision_rate": self.collisions / self.attempts if self.attempts else 0.0,
            "trials": self.trials,
            "incomplete_trials": self.incomplete_trials,
            "picks_per_hour": self.picks_per_hour,
            "motion_s_per_attempt": self.motion_s / self.attempts if self.attempts else 0.0,
        }
        if any(b or c for b, c in self.tilts_rad):
            tilts = np.abs(np.array(self.tilts_rad))
            metrics |= {"mean_abs_b_rad": float(tilts[:, 0].mean())}
            metrics |= {"mean_abs_c_rad": float(tilts[:, 1].mean())}
        oracle = self.oracle
        if oracle is not None:
            per_attempt = oracle.wall_s / oracle.attempts if oracle.attempts else 0.0
            metrics |= {
                "oracle": self.oracle_mode,
                "oracle_grasp_rate": oracle.grasp_rate,
                "oracle_grasp_rate_se": oracle.grasp_rate_se,
                "oracle_attempts": oracle.attempts,
                "oracle_successes": oracle.successes,
                "oracle_incomplete_trials": oracle.incomplete_trials,
                "oracle_gave_up_trials": oracle.gave_up_trials,
                "oracle_wall_s_per_attempt": per_attempt,
                "wall_blocked_objects": oracle.wall_blocked_objects,
            }
        return metrics


Attempt = Callable[[Cell, np.random.Generator, bool, int], PrimitiveResult | None]
"""Chooses and executes one grasp of a trial in ``EVAL_SCENE``, filing into ``FILING_SCENE``:
(cell, the trial's generator, whether the last attempt succeeded, attempt index) -> result,
or None when it has nothing to try (the trial ends there)."""


def learned_attempt(
    controller: GraspController,
    result: ScenarioResult,
    snapshot: Callable[[HeatmapSample], None] | None = None,
    guard_radius_m: float = 0.0,
) -> Attempt:
    """The learned model's attempt: the deployable controller chooses (Top(1) after a success,
    Top(10) after a failure; its timings go to ``result``), the grasp primitive executes.

    ``guard_radius_m`` > 0 gives every trial a :class:`~pipeline.repeat_guard.RepeatGuard`
    of that radius: a grasp after which the depth image did not change is not tried again
    within that radius until the scene changes (a deviation from section 5.1.3's protocol, as
    in the shift evaluation; the oracle does not repeat such a grasp either). With every grasp
    ruled out the attempt returns None and the trial ends.
    """
    kinds = [p.kind for p in controller.manifest.primitives]
    guard: RepeatGuard | None = None

    def attempt(cell: Cell, rng: np.random.Generator, last_success: bool, index: int):
        nonlocal guard
        depth, color = cell.render(EVAL_SCENE, color=cell.config.render_color)
        start = time.perf_counter()
        inference = controller.infer(depth, color, cell.camera, cell.config.bin)
        if guard_radius_m > 0:
            if index == 0:  # a new trial, a new bin
                guard = RepeatGuard(guard_radius_m)
            inference = guard.rule_out(inference, depth, cell.camera, kinds)
        strategy = STRATEGY_AFTER_SUCCESS if last_success else STRATEGY_AFTER_FAILURE
        try:
            decision = controller.select(inference, strategy, rng, depth, cell.camera)
        except SelectionError:
            if inference.excluded is None:
                raise
            return None  # the guard ruled out every grasp
        if guard is not None:
            guard.acted("grasp", decision.pose.x, decision.pose.y)
        result.controller_ms.append((time.perf_counter() - start) * 1e3)
        for step, ms in decision.timings_ms.items():
            result.step_ms.setdefault(step, []).append(ms)
        result.tilts_rad.append((decision.pose.b, decision.pose.c))
        if snapshot is not None and index == 0:
            snapshot(
                HeatmapSample(
                    result.scenario.key,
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
        return grasp(cell, EVAL_SCENE, decision.pose, width, FILING_SCENE)

    return attempt


class OracleAttempt:
    """The ground-truth oracle's attempt (:class:`sim_collect.oracle.Oracle`), one per trial.

    ``mode`` ``"heuristic"`` grasps the best-ranked candidate; ``"lookahead"`` tries up to
    ``max_tries`` candidates from a snapshot and keeps the first success (else the first
    try's outcome), and then up to ``tilted_tries`` tilted ones (a cell with lateral hinges;
    :func:`sim_collect.oracle.tilted_candidates`). Before it plans it waits (up to
    ``ORACLE_WAIT_S`` of simulated time, counted as motion time) for every object to slow
    below ``ORACLE_REST_SPEED_MPS``: a sphere or cylinder nudged by a failed grasp may still
    roll when the next grasp is planned.
    A grasp that failed without moving its object is not repeated; with no candidate left
    (every object wall-blocked or ruled out) the oracle gives up and returns None, which ends
    the trial. The objects seen wall-blocked collect in ``wall_blocked``; the look-ahead's
    tries are added to ``result.lookahead_tries``. ``targets`` (object indices, None: all)
    restricts the grasps to those objects; semantic grasping sets it to the target class.
    """

    def __init__(
        self,
        mode: str,
        result: ScenarioResult,
        max_tries: int = LOOKAHEAD_TRIES,
        tilted_tries: int = 0,
    ):
        if mode not in ORACLE_MODES[:2]:
            raise ValueError(f"oracle mode must be one of {ORACLE_MODES[:2]}, got {mode!r}")
        self.mode = mode
        self.result = result
        lookahead = mode == "lookahead"
        self.oracle = Oracle(max_tries if lookahead else 1, tilted_tries if lookahead else 0)
        self.wall_blocked: set[int] = set()
        self.targets: Collection[int] | None = None

    def __call__(
        self, cell: Cell, rng: np.random.Generator, last_success: bool, index: int
    ) -> PrimitiveResult | None:
        # Ground truth says whether something still rolls (a sphere nudged by a failed grasp
        # rolls at mm/s for seconds): the oracle waits for it rather than grasp where it was.
        start = cell.time_s
        while (
            cell.max_object_speed() > ORACLE_REST_SPEED_MPS and cell.time_s - start < ORACLE_WAIT_S
        ):
            cell.wait(0.05)
        self.result.motion_s += cell.time_s - start
        depth, _ = cell.render(EVAL_SCENE, color=False)

        def execute(candidate: GraspCandidate) -> PrimitiveResult:
            return grasp(cell, EVAL_SCENE, candidate.pose, candidate.width_m, FILING_SCENE)

        choice = self.oracle.choose(cell, EVAL_SCENE, depth, execute, objects=self.targets)
        self.wall_blocked.update(choice.plan.wall_blocked)
        if choice.candidate is None:
            return None
        if choice.look_ahead is not None:
            self.result.lookahead_tries += choice.look_ahead.tries
            return choice.look_ahead.result
        return execute(choice.candidate)


def arrange_start(config: CellConfig, scenario: Scenario, rng: np.random.Generator) -> Cell:
    """A new cell with the trial's m objects in the bin as ``scenario.start`` says: dropped,
    or arranged against a wall or in a corner at :data:`ARRANGED_GAP_M`.

    A corner start is the set of Fig. 5.10a, objects "not possible to grasp in a planar way":
    objects and their arrangement are drawn again (up to :data:`CORNER_DRAWS` times) until
    the oracle's planar plan (:func:`sim_collect.oracle.plan_grasps`, on the planar image)
    has no grasp with both pads inside the walls. A sphere in a corner, say, is grasped
    across the diagonal and drawn again. Raises RuntimeError if no draw qualifies.
    """
    cell_config = replace(config, object_set=scenario.object_set, num_objects=scenario.m)
    for _ in range(CORNER_DRAWS if scenario.start == "corner" else 1):
        objects = sample_objects(scenario.object_set, scenario.m, rng)
        cell = Cell(cell_config, objects)
        if scenario.start not in ARRANGED_STARTS:
            cell.drop_objects(range(len(objects)), EVAL_SCENE, rng)
            return cell
        cell.arrange_objects(
            range(len(objects)), EVAL_SCENE, rng, {scenario.start: 1.0}, ARRANGED_GAP_M
        )
        if scenario.start != "corner":
            return cell
        depth, _ = cell.render(EVAL_SCENE, color=False)
        if not plan_grasps(cell, EVAL_SCENE, depth).candidates:
            return cell
        cell.close()
    raise RuntimeError(
        f"scenario {scenario.key}: no draw of {CORNER_DRAWS} left every object out of planar reach"
    )


def run_trial(
    attempt: Attempt,
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
    result: ScenarioResult,
    max_attempts: int,
) -> None:
    """One trial: m objects into the bin (:func:`arrange_start`), grasp with ``attempt``
    until n are out, ``max_attempts`` were made or ``attempt`` gives up."""
    cell = arrange_start(config, scenario, rng)
    taken, attempts, last_success = 0, 0, True
    while taken < scenario.n and attempts < max_attempts and cell.objects_in(EVAL_SCENE):
        start = time.perf_counter()
        outcome = attempt(cell, rng, last_success, attempts)
        result.wall_s += time.perf_counter() - start
        if outcome is None:
            result.gave_up_trials += 1
            break
        attempts += 1
        last_success = outcome.grasp_success
        taken += int(outcome.grasp_success)
        result.collisions += int(outcome.collision)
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


def _max_attempts(scenario: Scenario) -> int:
    return ATTEMPTS_PER_OBJECT * scenario.n + EXTRA_ATTEMPTS


def _check_drop_start(scenario: Scenario) -> None:
    if scenario.start == "non_graspable":
        raise ValueError(
            f"scenario {scenario.key}: a 'non_graspable' start needs the combined controller "
            "(evaluate_shift)"
        )


def evaluate_oracle(
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    mode: str = "lookahead",
    max_tries: int = LOOKAHEAD_TRIES,
) -> ScenarioResult:
    """The oracle's trials of a scenario (``mode`` of :data:`ORACLE_MODES` but ``"none"``),
    each seeded by :func:`trial_rng` like the learned model's. On a cell with lateral hinges
    the look-ahead also tries up to :data:`~sim_collect.oracle.TILTED_TRIES` tilted grasps
    per attempt after the planar ones: the ceiling of 6-DoF grasping there."""
    _check_drop_start(scenario)
    result = ScenarioResult(scenario)
    tilted_tries = TILTED_TRIES if config.lateral_hinges else 0
    for t in range(trials):
        attempt = OracleAttempt(mode, result, max_tries, tilted_tries)
        rng = trial_rng(seed, scenario, t)
        run_trial(attempt, config, scenario, rng, result, _max_attempts(scenario))
        result.wall_blocked_objects += len(attempt.wall_blocked)
    return result


def evaluate_scenario(
    controller: GraspController,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    snapshot: Callable[[HeatmapSample], None] | None = None,
    oracle: str = "none",
    guard_radius_m: float = 0.0,
) -> ScenarioResult:
    """All trials of a scenario, each seeded by :func:`trial_rng`; with ``oracle`` (one of
    :data:`ORACLE_MODES`) the oracle's trials on the same seeds in ``result.oracle``;
    ``guard_radius_m`` > 0: the learned attempts' repeat guard (:func:`learned_attempt`)."""
    _check_drop_start(scenario)
    if oracle not in ORACLE_MODES:
        raise ValueError(f"oracle must be one of {ORACLE_MODES}, got {oracle!r}")
    result = ScenarioResult(scenario)
    attempt = learned_attempt(controller, result, snapshot, guard_radius_m)
    for t in range(trials):
        rng = trial_rng(seed, scenario, t)
        run_trial(attempt, config, scenario, rng, result, _max_attempts(scenario))
    if oracle != "none":
        result.oracle = evaluate_oracle(config, scenario, trials, seed, oracle)
        result.oracle_mode = oracle
    return result
