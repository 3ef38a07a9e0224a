"""Closed-loop evaluation of grasping with shifting (5.4.3): scenarios, counts, Fig. 5.28/5.31."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from itertools import pairwise

import mujoco
import numpy as np
import pytest

from pipeline.controller import GraspController
from pipeline.geometry import SHIFT_BIN_INNER_M, SHIFT_DISTANCE_M, rot_z, shift_offset_local
from pipeline.repeat_guard import scene_changed
from pipeline.tasks.shift.controller import EMPTY, SHIFT, CombinedController
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.evaluate import EVAL_SCENE, Scenario, evaluate_scenario, trial_rng
from sim_collect.objects import sample_objects
from sim_collect.tasks.shift import trials as evaluate_shift
from sim_collect.tasks.shift.oracle import SHIFT_PRESS_M, plan_shift
from sim_collect.tasks.shift.trials import (
    ACTION_LIMIT,
    ACTIONS_PER_OBJECT,
    DECLARED_EMPTY,
    EXTRA_ACTIONS,
    HEATMAP_ARROWS,
    TAKEN,
    ShapeCounts,
    ShiftScenarioResult,
    evaluate_shift_oracle_of_folder,
    evaluate_shift_scenario,
    heatmap_sample,
    learned_step,
    run_shift_trial,
    threshold_sweep,
)
from stages.evaluate_shift import EvaluateShiftConfig
from tests.models import write_combined_model_folder

CELL = CellConfig(bin_inner_m=SHIFT_BIN_INNER_M)


@pytest.fixture(scope="module")
def grasp_shift(tmp_path_factory) -> GraspController:
    """The untrained combined model, loaded once (its traced shapes are kept across tests)."""
    folder = tmp_path_factory.mktemp("model") / "grasp_shift"
    write_combined_model_folder(folder)
    return GraspController.from_folder(folder, num_threads=1)


def trial(
    controller: GraspController, key: str, grasp_threshold: float, shift_threshold: float
) -> ShiftScenarioResult:
    combined = CombinedController(controller, grasp_threshold, shift_threshold)
    scenario = Scenario.parse(key)
    result = ShiftScenarioResult(scenario)
    step = learned_step(combined, result)
    run_shift_trial(step, combined, CELL, scenario, trial_rng(0, scenario, 0), result)
    return result


def test_a_third_part_names_the_start():
    scenario = Scenario.parse("blocks/1_of_1/non_graspable")
    assert scenario == Scenario("blocks", 1, 1, "non_graspable")
    assert scenario.key == "blocks/1_of_1/non_graspable"
    assert Scenario.parse("blocks/10_of_20").start == "drop"
    assert Scenario.parse("blocks/10_of_20").key == "blocks/10_of_20"
    for bad in ("blocks/1_of_1/sideways", "blocks/1_of_1/", "blocks/1_of_1/non_graspable/x"):
        with pytest.raises(ValueError, match="the start must be one of"):
            Scenario.parse(bad)
    for bad in ("blocks", "blocks/1of1/non_graspable", "blocks/2_of_1/non_graspable"):
        with pytest.raises(ValueError):
            Scenario.parse(bad)
    # A non-drop start draws other trials than the same counts dropped.
    drop, arranged = Scenario("blocks", 1, 1), Scenario("blocks", 1, 1, "non_graspable")
    assert trial_rng(0, drop, 0).random() != trial_rng(0, arranged, 0).random()
    assert trial_rng(0, arranged, 0).random() == trial_rng(0, arranged, 0).random()


def test_the_grasp_evaluation_refuses_a_non_graspable_start():
    scenario = Scenario.parse("blocks/1_of_1/non_graspable")
    with pytest.raises(ValueError, match="combined controller"):
        evaluate_scenario(None, CELL, scenario, 1, 0)


def test_scenario_metrics_from_counts():
    result = ShiftScenarioResult(
        Scenario("blocks", 5, 10),
        trials=2,
        attempts=10,
        successes=8,
        shifts=5,
        motion_s=100.0,
        controller_ms=[500.0] * 20,
        incomplete_trials=1,
        bins_emptied=0,
    )
    metrics = result.metrics()
    assert metrics["grasp_rate"] == 0.8
    assert metrics["grasp_rate_se"] == pytest.approx(np.sqrt(0.8 * 0.2 / 10))
    assert metrics["shifts_per_grasp"] == 0.5
    assert metrics["bin_emptied_rate"] is None  # 5 of 10 never empties the bin
    assert metrics["start_graspable_rate"] is None  # only for non_graspable starts
    assert metrics["picks_per_hour"] == pytest.approx(3600 * 8 / 110)
    assert metrics["motion_s_per_action"] == pytest.approx(100 / 15)
    assert metrics["incomplete_trials"] == 1 and metrics["per_shape"] == {}

    single = ShiftScenarioResult(
        Scenario("blocks", 1, 1, "non_graspable"),
        trials=4,
        attempts=5,
        successes=3,
        shifts=6,
        bins_emptied=3,
        graspable_starts=1,
        per_shape={"cylinder": ShapeCounts(2, 1, 4), "cube": ShapeCounts(3, 2, 2)},
    )
    metrics = single.metrics()
    assert metrics["bin_emptied_rate"] == 0.75
    assert metrics["start_graspable_rate"] == 0.25
    assert metrics["shifts_per_grasp"] == 6 / 5
    assert list(metrics["per_shape"]) == ["cube", "cylinder"]
    assert metrics["per_shape"]["cylinder"] == {
        "grasp_rate": 0.5,
        "shifts_per_grasp": 2.0,
        "attempts": 2,
        "successes": 1,
    }
    assert ShiftScenarioResult(Scenario("blocks", 1, 2)).metrics()["shifts_per_grasp"] == 0.0


def test_a_zero_grasp_threshold_always_grasps(grasp_shift):
    result = trial(grasp_shift, "blocks/1_of_2", 0.0, 0.0)
    assert result.trials == 1
    assert result.shifts == 0
    assert 1 <= result.attempts <= ACTIONS_PER_OBJECT * 1 + EXTRA_ACTIONS
    assert result.successes in (0, 1)
    assert result.incomplete_trials == 1 - result.successes
    assert result.bins_emptied == 0  # one of two taken at most
    assert len(result.controller_ms) == result.attempts
    assert result.motion_s > 0
    assert result.declared_empty_early == 0
    (record,) = result.per_trial
    assert (record.successes, record.grasps, record.shifts) == (
        result.successes,
        result.attempts,
        0,
    )
    assert record.objects_left == 2 - result.successes
    assert record.end == (TAKEN if result.successes else ACTION_LIMIT)
    # Without a success every grasp failed in one run; a success ends the trial at once.
    assert record.longest_failure_streak == result.attempts - result.successes
    assert record.motion_s == pytest.approx(result.motion_s)
    assert result.metrics()["per_trial"][0]["end"] == record.end


def test_a_grasp_threshold_of_one_only_shifts_until_the_action_limit(grasp_shift, monkeypatch):
    assert ACTIONS_PER_OBJECT * 1 + EXTRA_ACTIONS == 24  # the trial's limit for one object
    monkeypatch.setattr(evaluate_shift, "EXTRA_ACTIONS", 2)  # a quarter of the shifts to simulate
    result = trial(grasp_shift, "blocks/1_of_2", 1.0, 0.0)
    assert result.attempts == result.successes == 0
    assert result.shifts == ACTIONS_PER_OBJECT * 1 + 2 == 6
    assert result.incomplete_trials == 1 and result.declared_empty_early == 0
    assert len(result.controller_ms) == 6
    metrics = result.metrics()
    assert metrics["grasp_rate"] == 0.0 and metrics["picks_per_hour"] == 0.0
    assert metrics["motion_s_per_action"] == pytest.approx(result.motion_s / 6)
    assert metrics["per_trial"] == [
        {
            "successes": 0,
            "grasps": 0,
            "shifts": 6,
            "objects_left": 2,
            "longest_failure_streak": 0,
            "end": ACTION_LIMIT,
            "motion_s": pytest.approx(result.motion_s),
        }
    ]


def test_both_thresholds_at_one_declare_the_bin_empty_at_once(grasp_shift):
    result = trial(grasp_shift, "blocks/1_of_2", 1.0, 1.0)
    assert result.declared_empty_early == 1
    assert result.attempts == result.shifts == result.successes == 0
    assert result.motion_s == 0.0
    assert len(result.controller_ms) == 1
    assert result.incomplete_trials == 1
    assert [r.end for r in result.per_trial] == [DECLARED_EMPTY]

    # A non-graspable start is found at once: no grasp exceeds psi_g = 1.
    arranged = trial(grasp_shift, "blocks/1_of_1/non_graspable", 1.0, 1.0)
    assert arranged.graspable_starts == 0 and arranged.declared_empty_early == 1
    metrics = arranged.metrics()
    assert metrics["start_graspable_rate"] == 0.0 and metrics["bin_emptied_rate"] == 0.0
    assert set(arranged.per_shape) <= {"cube", "cylinder"} and len(arranged.per_shape) == 1


def test_the_heatmap_sample_shows_the_best_shifts(grasp_shift):
    controller = CombinedController(grasp_shift, 1.0, 0.0)
    rng = np.random.default_rng(2)
    cell = Cell(CELL, sample_objects("blocks", 3, rng))
    try:
        cell.drop_objects(range(3), EVAL_SCENE, rng)
        depth, color = cell.render(EVAL_SCENE)
        step = controller.step(depth, color, cell.camera, CELL.bin, rng)
        assert step.action == SHIFT
        sample = heatmap_sample(controller, step, "three blocks", depth, color, cell.camera)
    finally:
        cell.close()
    assert sample.title == "three blocks"
    assert sample.heat.shape == sample.x.shape == sample.y.shape
    assert sample.heat.ndim == 2
    assert np.all((sample.heat >= 0.0) & (sample.heat <= 1.0))
    assert sample.heat.max() > 0
    assert sample.heat.max() <= step.max_shift + 1e-5
    assert len(sample.arrows) == HEATMAP_ARROWS == 10
    rewards = [a[4] for a in sample.arrows]
    assert rewards == sorted(rewards, reverse=True)
    assert rewards[0] == pytest.approx(step.max_shift)
    for x, y, dx, dy, reward in sample.arrows:
        assert np.hypot(dx, dy) == pytest.approx(SHIFT_DISTANCE_M)
        assert CELL.bin.contains_xy(x, y)
        assert 0.0 <= reward <= 1.0
    assert sample.depth is depth and sample.color is color


def test_the_threshold_sweep_has_one_point_per_threshold(grasp_shift):
    controller = CombinedController(grasp_shift, 0.5, 1.0)
    scenario = Scenario.parse("blocks/1_of_1")
    sweep = threshold_sweep(controller, CELL, scenario, (1.0, 0.0), trials=1, seed=0)
    assert sweep["scenario"] == "blocks/1_of_1"
    points = sweep["points"]
    assert [p["grasp_threshold"] for p in points] == [1.0, 0.0]
    for p in points:
        assert {"picks_per_hour", "grasp_rate", "shifts_per_grasp", "attempts"} <= set(p)
    # psi_g = 1 with rho_s = 1: "empty" at once; psi_g = 0: grasps.
    assert points[0]["attempts"] == 0 and points[0]["picks_per_hour"] == 0.0
    assert points[1]["attempts"] >= 1 and points[1]["shifts_per_grasp"] == 0.0
    assert sweep["best_grasp_threshold"] in (1.0, 0.0)
    assert sweep["best_grasp_threshold"] == 0.0  # the most picks per hour, else the lowest
    assert controller.grasp_threshold == 0.5  # the sweep leaves the controller as it was


def test_the_combined_controller_reports_empty_without_a_decision(grasp_shift):
    controller = CombinedController(grasp_shift, 1.0, 1.0)
    cell = Cell(CELL, [])
    try:
        depth, color = cell.render(EVAL_SCENE)
        step = controller.step(depth, color, cell.camera, CELL.bin, np.random.default_rng(0))
    finally:
        cell.close()
    assert step.action == EMPTY and step.decision is None
    assert 0.0 <= step.max_grasp <= 1.0 and 0.0 <= step.max_shift <= 1.0
    assert "total" in step.timings_ms


class RecordingController(CombinedController):
    """The combined controller, keeping every image it saw and what it chose."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.seen = []

    def step(self, depth, color, camera, *args, **kwargs):
        step = super().step(depth, color, camera, *args, **kwargs)
        self.seen.append((depth.copy(), camera, step))
        return step


def test_the_guarded_trial_never_repeats_a_grasp_that_changed_nothing(grasp_shift):
    controller = RecordingController(grasp_shift, 0.0, 0.0)  # always grasp
    # A trial (seed 1) in which the untrained network's grasps close on air twice.
    scenario = Scenario.parse("blocks/2_of_2")
    result = ShiftScenarioResult(scenario)
    step = learned_step(controller, result, guard_radius_m=0.02)
    run_shift_trial(step, controller, CELL, scenario, trial_rng(1, scenario, 0), result)
    assert result.attempts == len(controller.seen) >= 2
    # Every grasp keeps 2 cm from the grasps that left the bin as it was since it last changed.
    ruled_out, checked = [], 0
    for (before, camera, previous), (after, _, step) in pairwise(controller.seen):
        if scene_changed(before, after, camera):
            ruled_out = []
        else:
            ruled_out.append(previous.decision.pose)
        for pose in ruled_out:
            checked += 1
            assert np.hypot(step.decision.pose.x - pose.x, step.decision.pose.y - pose.y) > 0.02
    assert checked > 0  # some of the untrained network's grasps do close on air


def test_the_stage_config_checks_the_guard_and_its_comparison():
    config = EvaluateShiftConfig.from_dict({"compare_without_guard": ["blocks/20_of_20"]})
    assert config.repeat_guard_m == 0.02 and config.compare_without_guard == ("blocks/20_of_20",)
    assert EvaluateShiftConfig.from_dict({"repeat_guard_m": 0}).repeat_guard_m == 0
    with pytest.raises(ValueError, match="repeat_guard_m must be >= 0"):
        EvaluateShiftConfig.from_dict({"repeat_guard_m": -0.01})
    with pytest.raises(ValueError, match="compare_without_guard needs repeat_guard_m > 0"):
        EvaluateShiftConfig.from_dict(
            {"repeat_guard_m": 0, "compare_without_guard": ["blocks/1_of_1"]}
        )
    with pytest.raises(ValueError):
        EvaluateShiftConfig.from_dict({"compare_without_guard": ["blocks/2_of_1"]})


def test_the_oracle_shift_points_at_the_bin_centre_from_the_object_top():
    cell = Cell(CELL, sample_objects("blocks", 1, np.random.default_rng(3)))
    cell.arrange_objects([0], EVAL_SCENE, np.random.default_rng(4), {"corner": 1.0})
    candidate = plan_shift(cell, EVAL_SCENE, 0)
    push = rot_z(candidate.pose.a)[:2, :2] @ shift_offset_local(candidate.direction)
    toward = -np.array([candidate.pose.x, candidate.pose.y])
    assert np.hypot(*toward) > 0.05  # in a corner
    assert push @ toward / (np.hypot(*push) * np.hypot(*toward)) > np.cos(np.radians(5))
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, cell.object_quaternions()[0])
    _, hi = cell.object_extents(0, rotation.reshape(3, 3))
    top = cell.object_positions()[0, 2] + hi[2] - cell.layout.bin_origin(EVAL_SCENE)[2]
    assert candidate.pose.z == pytest.approx(top - SHIFT_PRESS_M, abs=1e-6)
    cell.close()


def test_the_oracle_shifts_what_it_cannot_grasp_then_empties_the_bin(grasp_shift):
    combined = CombinedController(grasp_shift, 0.75, 0.6)
    result = evaluate_shift_scenario(
        combined, CELL, Scenario.parse("blocks/1_of_1/non_graspable"), 2, 0, oracle="heuristic"
    )
    oracle = result.oracle
    assert oracle is not None and oracle.trials == 2
    assert oracle.shifts >= 1 and oracle.wall_blocked_objects >= 1
    assert oracle.bins_emptied == 2
    metrics = result.metrics()
    assert metrics["oracle_bin_emptied_rate"] == 1.0 and metrics["wall_blocked_objects"] >= 1
    with pytest.raises(ValueError, match="oracle must be one of"):
        evaluate_shift_scenario(combined, CELL, Scenario.parse("blocks/1_of_1"), 1, 0, oracle="x")


def test_the_oracle_in_a_process_of_its_own_gives_the_same_trials(tmp_path):
    """What ``evaluate_shift`` runs beside the model's trials: the oracle with the controller
    loaded from the folder in a spawned process, the same metrics as in this process."""
    folder = tmp_path / "grasp_shift"
    write_combined_model_folder(folder)
    scenario = Scenario.parse("blocks/1_of_1/non_graspable")
    combined = CombinedController(GraspController.from_folder(folder), 0.75, 0.6)
    here = evaluate_shift_scenario(combined, CELL, scenario, 2, 0, oracle="heuristic").oracle
    args = (folder, (0.75, 0.6), "auto", CELL, scenario, 2, 0, "heuristic")
    with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        there = pool.submit(evaluate_shift_oracle_of_folder, *args).result()
    assert there.metrics() == here.metrics() and there.trials == 2
    with pytest.raises(ValueError, match="'heuristic' or 'lookahead'"):
        evaluate_shift_oracle_of_folder(*args[:-1], "none")
