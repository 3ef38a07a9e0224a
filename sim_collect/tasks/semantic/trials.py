"""Closed-loop semantic grasping in the simulated cell (thesis section 5.5.3, Table 5.11).

A scenario ``<set>/<n>_of_<m>`` fills the bin with m objects of a semantic object set (m
different classes when the set has that many, else every class at least once) and grasps
without replacement until n objects are out. Before each grasp a target class is drawn among
the objects left in the bin, and the object camera takes the target image of *another*
instance of that class set down on the object table (the thesis shows the robot an image of
the target object class); the semantic controller embeds it once and selects on
r = r_g^(1 - w) r_o^w (eq. 5.11, w = omega_o of Fig. 5.35). After a failed grasp the target
stays. A grasp is *correct* if the grasped object is of the target class:

* selection attempt rate = correct / attempts,
* selection grasp rate = correct / successful grasps,
* grasp rate = successful grasps / attempts.

Every attempt also times the planar grasp controller on the same image and the semantic one
with and without its cached embedding (Table 5.12). Picks per hour use the simulated (Ruckig)
motion times plus the measured controller time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from pipeline.controller import GraspController, Inference
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_SCENE
from pipeline.tasks.semantic.controller import (
    DEFAULT_OBJECT_WEIGHT,
    SemanticController,
    table_5_12_timings,
)
from pipeline.tasks.semantic.evaluation import (
    ObjectHeatmap,
    SemanticHeatmapSample,
    SemanticScenarioResult,
    SemanticSweep,
    TimingRow,
)
from pipeline.windows import output_poses
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.evaluate import (
    ATTEMPTS_PER_OBJECT,
    EVAL_SCENE,
    EXTRA_ATTEMPTS,
    FILING_SCENE,
    ORACLE_MODES,
    STRATEGY_AFTER_FAILURE,
    STRATEGY_AFTER_SUCCESS,
    OracleAttempt,
    Scenario,
    trial_rng,
)
from sim_collect.objects import SEMANTIC_CLASSES, sample_of_class
from sim_collect.oracle import LOOKAHEAD_TRIES
from sim_collect.primitives import PrimitiveResult, grasp

TIMING_VARIANTS = {
    "planar": "planar grasping",
    "semantic_uncached": "semantic grasping, new target",
    "semantic_cached": "semantic grasping, cached embedding",
}
"""Rows of Table 5.12: key -> name in the report."""


@dataclass
class SemanticScenarioCounts:
    """Counts and times of all trials of one scenario at one object weight."""

    scenario: Scenario
    object_weight: float
    trials: int = 0
    attempts: int = 0
    grasps: int = 0
    correct: int = 0
    incomplete_trials: int = 0
    motion_s: float = 0.0
    controller_ms: list[float] = field(default_factory=list)
    timings_ms: dict[str, list[dict[str, float]]] = field(default_factory=dict)
    """Table 5.12: a :data:`TIMING_VARIANTS` key -> per-decision phase timings in ms."""
    lookahead_tries: int = 0
    """Oracle runs: grasps tried from snapshots by the look-ahead."""
    oracle: SemanticScenarioCounts | None = None
    """The ground-truth oracle's trials of the same seeds (:func:`evaluate_semantic_oracle`)."""

    def add_timings(self, variant: str, timings: dict[str, float], rendering_ms: float) -> None:
        row = {"rendering": rendering_ms, **table_5_12_timings(timings)}
        row["total"] += rendering_ms
        self.timings_ms.setdefault(variant, []).append(row)

    def result(self) -> SemanticScenarioResult:
        """The counts as a row of Table 5.11; picks per hour from motion plus controller time."""
        seconds = self.motion_s + sum(self.controller_ms) / 1e3
        s = self.scenario
        return SemanticScenarioResult(
            s.object_set,
            s.n,
            s.m,
            self.attempts,
            self.grasps,
            self.correct,
            self.object_weight,
            3600 * self.grasps / seconds if seconds else None,
            self.oracle.result() if self.oracle is not None else None,
        )

    def timing_rows(self) -> list[TimingRow]:
        return [
            TimingRow.from_samples(name, self.timings_ms[key])
            for key, name in TIMING_VARIANTS.items()
            if self.timings_ms.get(key)
        ]


def scenario_classes(object_set: str, m: int, rng: np.random.Generator) -> list[str]:
    """Classes of the m objects: all different if the set has m classes, else each class
    at least once and the rest drawn at random."""
    if object_set not in SEMANTIC_CLASSES:
        known = ", ".join(sorted(SEMANTIC_CLASSES))
        raise ValueError(f"{object_set!r} is not a semantic object set; known: {known}")
    names = sorted(SEMANTIC_CLASSES[object_set])
    if m <= len(names):
        return [str(c) for c in rng.choice(names, size=m, replace=False)]
    return names + [str(c) for c in rng.choice(names, size=m - len(names))]


class _SemanticBin:
    """A cell with the scenario's m objects in the bin and one more instance of each class
    (parked) to show to the object camera as a target."""

    def __init__(self, config: CellConfig, scenario: Scenario, rng: np.random.Generator):
        classes = scenario_classes(scenario.object_set, scenario.m, rng)
        shown = sorted(set(classes))
        objects = [sample_of_class(scenario.object_set, c, rng) for c in classes + shown]
        cell_config = replace(config, object_set=scenario.object_set, num_objects=len(objects))
        self.config = cell_config
        self.cell = Cell(cell_config, objects)
        self.m, self.n = scenario.m, scenario.n
        self._shown = {c: scenario.m + k for k, c in enumerate(shown)}
        self.cell.drop_objects(range(scenario.m), EVAL_SCENE, rng)
        for scene in (EVAL_SCENE, OBJECT_SCENE):  # create the renderers before timing them
            self.cell.render(scene)

    def remaining(self) -> list[int]:
        return [i for i in self.cell.objects_in(EVAL_SCENE) if i < self.m]

    def target_image(self, target: str, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """(64, 64, 3) uint8 image of another instance of class ``target`` on the table, and
        the time its rendering took (ms)."""
        index = self._shown[target]
        self.cell.set_down_on_table(index, rng)
        (_, color), render_ms = _timed(lambda: self.cell.render(OBJECT_SCENE))
        self.cell.park_objects([index])
        return color, render_ms

    def draw_target(self, rng: np.random.Generator) -> str:
        remaining = self.remaining()
        return self.cell.objects[remaining[rng.integers(len(remaining))]].object_class

    def took(self, outcome: PrimitiveResult, target: str) -> bool:
        """After a successful grasp: whether it held an object of class ``target``. The bin
        settles before the next image."""
        grasped = {self.cell.objects[i].object_class for i in outcome.held_object_ids}
        self.cell.settle()
        return target in grasped

    def close(self, counts: SemanticScenarioCounts, attempts: int, taken: int) -> None:
        """Count the trial (n targets wanted, ``taken`` grasped in ``attempts``) and close."""
        counts.trials += 1
        counts.attempts += attempts
        counts.grasps += taken
        counts.incomplete_trials += int(taken < self.n)
        self.cell.close()


def _timed(call: Callable[[], object]) -> tuple[object, float]:
    start = time.perf_counter()
    value = call()
    return value, (time.perf_counter() - start) * 1e3


def _nan_outside(heat: np.ndarray) -> np.ndarray:
    """0 marks output cells without any evaluated output: draw them as nothing."""
    return np.where(heat > 0, heat, np.nan)


def _snapshot(
    controller: SemanticController,
    scenario: Scenario,
    bin_: _SemanticBin,
    inference: Inference,
    color: np.ndarray,
    depth: np.ndarray,
    target: str,
    image: np.ndarray,
    rng: np.random.Generator,
) -> SemanticHeatmapSample:
    """Fig. 5.33 for the current target and one other class in the bin."""
    heat = controller.heatmap(inference, "object", reduce="max")
    views = [ObjectHeatmap(target, image, _nan_outside(heat))]
    others = sorted({bin_.cell.objects[i].object_class for i in bin_.remaining()} - {target})
    if others:
        other_image, _ = bin_.target_image(others[0], rng)
        controller.set_target(other_image)
        other = controller.infer(depth, color, bin_.cell.camera, bin_.config.bin)
        heat = controller.heatmap(other, "object", reduce="max")
        views.append(ObjectHeatmap(others[0], other_image, _nan_outside(heat)))
        controller.set_target(image)
    plan = inference.plan
    x, y = output_poses(plan.camera, np.zeros(1), plan.side_px)
    grasp_heat = _nan_outside(controller.heatmap(inference, "grasp", reduce="max"))
    return SemanticHeatmapSample(
        scenario.key, color, bin_.cell.camera, grasp_heat, x[0], y[0], tuple(views)
    )


def run_semantic_trial(
    controller: SemanticController,
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
    counts: SemanticScenarioCounts,
    planar: GraspController | None = None,
    snapshot: Callable[[SemanticHeatmapSample], None] | None = None,
) -> None:
    """One trial of a scenario (see the module docstring); ``planar`` (the grasp model's
    controller) is timed on every image for Table 5.12; ``snapshot`` gets Fig. 5.33 once."""
    bin_ = _SemanticBin(config, scenario, rng)
    cell, camera, geometry = bin_.cell, bin_.cell.camera, bin_.config.bin
    max_attempts = ATTEMPTS_PER_OBJECT * scenario.n + EXTRA_ATTEMPTS
    taken, attempts, last_success = 0, 0, True
    target = bin_.draw_target(rng)
    image, target_ms = bin_.target_image(target, rng)
    new_target = True
    while taken < scenario.n and attempts < max_attempts and bin_.remaining():
        (depth, color), render_ms = _timed(lambda: cell.render(EVAL_SCENE, color=True))
        strategy = STRATEGY_AFTER_SUCCESS if last_success else STRATEGY_AFTER_FAILURE
        decision = controller.step(
            depth, color, camera, geometry, image, strategy, rng, counts.object_weight
        )
        timings = decision.timings_ms
        counts.controller_ms.append(timings["total"])
        if new_target:  # the object image was rendered for this decision
            counts.add_timings("semantic_uncached", timings, render_ms + target_ms)
        else:
            counts.add_timings("semantic_cached", timings, render_ms)
        if planar is not None:
            planar_inference = planar.infer(depth, color, camera, geometry)
            planar_decision = planar.select(planar_inference, strategy, rng, depth, camera)
            counts.add_timings("planar", planar_decision.timings_ms, render_ms)
        if snapshot is not None and attempts == 0:
            inference = controller.infer(depth, color, camera, geometry)  # the target is set
            snapshot(
                _snapshot(controller, scenario, bin_, inference, color, depth, target, image, rng)
            )
        width = controller.manifest.primitives[decision.primitive_index].gripper_width_m
        outcome = grasp(cell, EVAL_SCENE, decision.pose, width, FILING_SCENE)
        attempts += 1
        counts.motion_s += outcome.duration_s
        last_success, new_target = outcome.grasp_success, False
        if outcome.grasp_success:
            taken += 1
            counts.correct += int(bin_.took(outcome, target))
            if taken < scenario.n and bin_.remaining():
                target = bin_.draw_target(rng)
                image, target_ms = bin_.target_image(target, rng)
                new_target = True
    bin_.close(counts, attempts, taken)


def run_semantic_oracle_trial(
    config: CellConfig,
    scenario: Scenario,
    rng: np.random.Generator,
    counts: SemanticScenarioCounts,
    max_tries: int = LOOKAHEAD_TRIES,
) -> None:
    """One trial of the ground-truth oracle (SIMULATION ONLY): the same bin and first target
    as the learned trial of this seed (targets drawn as there; later ones differ where the
    controller's sampling drew from ``rng``), and the oracle's grasps
    (:class:`sim_collect.evaluate.OracleAttempt`, look-ahead over ``max_tries``) restricted to
    the objects of the target class: the cell's ceiling for taking the right object."""
    bin_ = _SemanticBin(config, scenario, rng)
    cell = bin_.cell
    attempt = OracleAttempt("lookahead" if max_tries > 1 else "heuristic", counts, max_tries)
    max_attempts = ATTEMPTS_PER_OBJECT * scenario.n + EXTRA_ATTEMPTS
    taken, attempts, last_success = 0, 0, True
    target = bin_.draw_target(rng)
    bin_.target_image(target, rng)
    while taken < scenario.n and attempts < max_attempts and bin_.remaining():
        attempt.targets = {i for i in bin_.remaining() if cell.objects[i].object_class == target}
        outcome = attempt(cell, rng, last_success, attempts)
        if outcome is None:
            break
        attempts += 1
        counts.motion_s += outcome.duration_s
        last_success = outcome.grasp_success
        if outcome.grasp_success:
            taken += 1
            counts.correct += int(bin_.took(outcome, target))
            if taken < scenario.n and bin_.remaining():
                target = bin_.draw_target(rng)
                bin_.target_image(target, rng)
    bin_.close(counts, attempts, taken)


def warm_up(
    controller: SemanticController, config: CellConfig, planar: GraspController | None = None
) -> None:
    """Build the plans and traces of both controllers for the cell's camera before anything
    is timed (the bf16 backend traces once per input shape), with a blank target image."""
    cell = Cell(config, [])
    controller.set_target(np.zeros((OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3), np.uint8))
    controller.warm_up(cell.camera, config.bin)
    if planar is not None:
        planar.warm_up(cell.camera, config.bin)
    cell.close()


def scenario_trials(scenario: Scenario, trials: int) -> int:
    """Trials of an n-of-m scenario: ``trials`` / n rounded up, so every scenario has about
    as many attempts (the thesis: 52-66 attempts per row of Table 5.11)."""
    return max(1, math.ceil(trials / scenario.n))


def evaluate_semantic_scenario(
    controller: SemanticController,
    config: CellConfig,
    scenario: Scenario,
    trials: int,
    seed: int,
    object_weight: float = DEFAULT_OBJECT_WEIGHT,
    planar: GraspController | None = None,
    snapshot: Callable[[SemanticHeatmapSample], None] | None = None,
    oracle: str = "none",
) -> SemanticScenarioCounts:
    """All trials of a scenario (:func:`scenario_trials`), each seeded by :func:`trial_rng`;
    with ``oracle`` (one of :data:`~sim_collect.evaluate.ORACLE_MODES`) the oracle's trials
    of the same seeds in ``counts.oracle``."""
    if scenario.start != "drop":
        raise ValueError(f"scenario {scenario.key}: semantic grasping drops its objects")
    if not 0.0 <= object_weight <= 1.0:
        raise ValueError(f"the object weight must be in [0, 1], got {object_weight}")
    if oracle not in ORACLE_MODES:
        raise ValueError(f"oracle must be one of {ORACLE_MODES}, got {oracle!r}")
    counts = SemanticScenarioCounts(scenario, object_weight)
    for t in range(scenario_trials(scenario, trials)):
        rng = trial_rng(seed, scenario, t)
        run_semantic_trial(controller, config, scenario, rng, counts, planar, snapshot)
    if oracle != "none":
        tries = LOOKAHEAD_TRIES if oracle == "lookahead" else 1
        counts.oracle = evaluate_semantic_oracle(config, scenario, trials, seed, tries)
    return counts


def evaluate_semantic_oracle(
    config: CellConfig, scenario: Scenario, trials: int, seed: int, max_tries: int = LOOKAHEAD_TRIES
) -> SemanticScenarioCounts:
    """The oracle's trials of a scenario (:func:`run_semantic_oracle_trial`), on the seeds of
    :func:`evaluate_semantic_scenario`."""
    counts = SemanticScenarioCounts(scenario, 0.0)
    for t in range(scenario_trials(scenario, trials)):
        run_semantic_oracle_trial(config, scenario, trial_rng(seed, scenario, t), counts, max_tries)
    return counts


def object_weight_sweep(
    controller: SemanticController,
    config: CellConfig,
    scenario: Scenario,
    weights: tuple[float, ...],
    trials: int,
    seed: int,
) -> SemanticSweep:
    """Fig. 5.35: the rates of ``scenario`` at every object weight, the same trials (seeds)
    at each."""
    return SemanticSweep(
        tuple(
            evaluate_semantic_scenario(controller, config, scenario, trials, seed, w).result()
            for w in weights
        )
    )
