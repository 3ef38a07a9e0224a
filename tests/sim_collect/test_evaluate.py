"""Closed-loop evaluation: scenario parsing, counting and picks per hour in the real cell."""

from itertools import pairwise

import mujoco
import numpy as np
import pytest
import torch

from pipeline.controller import GraspController
from pipeline.repeat_guard import scene_changed
from sim_collect import evaluate as evaluate_module
from sim_collect.config import CellConfig
from sim_collect.evaluate import (
    ARRANGED_GAP_M,
    Scenario,
    ScenarioResult,
    arrange_start,
    evaluate_oracle,
    evaluate_scenario,
    learned_attempt,
    run_trial,
    share_cores_with_oracle,
    trial_rng,
)
from sim_collect.oracle import plan_grasps
from tests.models import write_model_folder


def test_scenario_keys_round_trip_and_bad_keys_fail():
    scenario = Scenario.parse("unknown_hulls/5_of_10")
    assert scenario == Scenario("unknown_hulls", 5, 10)
    assert scenario.key == "unknown_hulls/5_of_10"
    for bad in ("primitives", "primitives/5of20", "primitives/6_of_5", "primitives/0_of_5"):
        with pytest.raises(ValueError):
            Scenario.parse(bad)


def test_rates_and_standard_error():
    result = ScenarioResult(Scenario("primitives", 5, 20), attempts=40, successes=30)
    assert result.grasp_rate == 0.75
    assert result.grasp_rate_se == pytest.approx(np.sqrt(0.75 * 0.25 / 40))
    result.motion_s, result.controller_ms = 100.0, [1000.0] * 10
    assert result.picks_per_hour == pytest.approx(3600 * 30 / 110)


def test_an_evaluation_trial_runs_the_controller_in_the_cell(tmp_path):
    folder = tmp_path / "grasp"
    write_model_folder(folder)
    controller = GraspController.from_folder(folder, backend="torch")
    samples = []
    result = evaluate_scenario(
        controller, CellConfig(), Scenario("primitives", 1, 3), 1, 0, samples.append
    )
    assert result.trials == 1
    assert 1 <= result.attempts <= 12
    assert result.successes in (0, 1)
    assert result.motion_s > 0
    assert len(result.controller_ms) == result.attempts
    assert {"network", "select"} <= set(result.step_ms)
    assert len(samples) == 1 and samples[0].rewards.shape[:2] == (20, 4)
    metrics = result.metrics()
    assert {"grasp_rate", "grasp_rate_se", "attempts", "picks_per_hour"} <= set(metrics)


def recording_controller(folder):
    """An untrained model's controller whose decisions are kept with the image they saw."""
    write_model_folder(folder)
    controller = GraspController.from_folder(folder, backend="torch")
    controller.seen = []
    select = controller.select

    def recorded(inference, strategy, rng, depth, camera, **kwargs):
        decision = select(inference, strategy, rng, depth, camera, **kwargs)
        controller.seen.append((depth.copy(), camera, decision.pose))
        return decision

    controller.select = recorded
    return controller


def test_a_guarded_trial_never_repeats_a_grasp_that_changed_nothing(tmp_path):
    controller = recording_controller(tmp_path / "grasp")
    scenario = Scenario("primitives", 2, 3)
    result = ScenarioResult(scenario)
    attempt = learned_attempt(controller, result, guard_radius_m=0.02)
    run_trial(attempt, CellConfig(), scenario, trial_rng(0, scenario, 0), result, 6)
    assert result.attempts == len(controller.seen) >= 2
    # Every grasp keeps 2 cm from the grasps that left the bin as it was since it last changed.
    ruled_out, checked = [], 0
    for (before, camera, previous), (after, _, pose) in pairwise(controller.seen):
        if scene_changed(before, after, camera):
            ruled_out = []
        else:
            ruled_out.append(previous)
        for old in ruled_out:
            checked += 1
            assert np.hypot(pose.x - old.x, pose.y - old.y) > 0.02
    assert checked > 0  # some of the untrained network's grasps do close on air


def test_a_trial_ends_when_the_guard_rules_out_every_grasp(tmp_path):
    controller = recording_controller(tmp_path / "grasp")
    scenario = Scenario("primitives", 2, 3)
    result = ScenarioResult(scenario)
    attempt = learned_attempt(controller, result, guard_radius_m=1.0)  # the whole bin
    run_trial(attempt, CellConfig(), scenario, trial_rng(0, scenario, 0), result, 6)
    assert result.gave_up_trials == result.incomplete_trials == 1
    assert result.attempts == len(controller.seen) < 6  # it stopped after an unchanged grasp


def test_the_oracle_runs_beside_the_model_on_the_same_trials(tmp_path):
    folder = tmp_path / "grasp"
    write_model_folder(folder)
    controller = GraspController.from_folder(folder, backend="torch")
    scenario = Scenario("primitives", 1, 3)
    result = evaluate_scenario(controller, CellConfig(), scenario, 1, 0, oracle="heuristic")
    metrics = result.metrics()
    assert metrics["oracle"] == "heuristic"
    assert metrics["oracle_attempts"] >= 1 and metrics["oracle_successes"] == 1
    assert metrics["oracle_grasp_rate"] == 1 / metrics["oracle_attempts"]
    assert metrics["oracle_incomplete_trials"] == 0 and metrics["wall_blocked_objects"] >= 0
    assert {"oracle_grasp_rate_se", "oracle_wall_s_per_attempt"} <= set(metrics)
    # The oracle's own trials are those of the model: same seeds, same objects, same drop.
    alone = evaluate_oracle(CellConfig(), scenario, 1, 0, "heuristic")
    assert (alone.attempts, alone.successes) == (result.oracle.attempts, result.oracle.successes)
    assert alone.motion_s == result.oracle.motion_s
    without = evaluate_scenario(controller, CellConfig(), scenario, 1, 0)
    assert "oracle_grasp_rate" not in without.metrics()
    assert without.attempts == result.attempts and without.successes == result.successes
    with pytest.raises(ValueError, match="oracle"):
        evaluate_scenario(controller, CellConfig(), scenario, 1, 0, oracle="psychic")


def test_the_look_ahead_oracle_takes_a_lone_object_first_time():
    result = evaluate_oracle(CellConfig(), Scenario("primitives", 1, 1), 2, 0, "lookahead")
    assert (result.trials, result.attempts, result.successes) == (2, 2, 2)
    assert result.lookahead_tries == 2 and result.incomplete_trials == 0


def test_the_stage_config_runs_the_look_ahead_oracle_unless_told_otherwise():
    from stages.evaluate_grasp import EvaluateGraspConfig

    assert EvaluateGraspConfig.from_dict({}).oracle == "lookahead"
    assert EvaluateGraspConfig.from_dict({"oracle": "none"}).oracle == "none"
    with pytest.raises(ValueError, match="unknown oracle"):
        EvaluateGraspConfig.from_dict({"oracle": "psychic"})


def test_the_stage_config_checks_the_height_rule_and_its_comparison():
    from stages.evaluate_grasp import EvaluateGraspConfig

    config = EvaluateGraspConfig.from_dict({"compare_height_rule": ["primitives/5_of_20"]})
    assert (config.height_rule, config.other_height_rule) == ("centre", "jaw_side")
    assert EvaluateGraspConfig.from_dict({"height_rule": "jaw_side"}).other_height_rule == "centre"
    with pytest.raises(ValueError, match="unknown height_rule"):
        EvaluateGraspConfig.from_dict({"height_rule": "top"})
    with pytest.raises(ValueError, match="bad scenario"):
        EvaluateGraspConfig.from_dict({"compare_height_rule": ["five of twenty"]})


def test_the_stage_config_checks_the_guard_the_check_and_their_comparison():
    from stages.evaluate_grasp import EvaluateGraspConfig

    config = EvaluateGraspConfig.from_dict({"compare_as_published": ["primitives/15_of_20"]})
    assert config.repeat_guard_m == 0.02 and config.collision_check is False
    assert config.compare_as_published == ("primitives/15_of_20",)
    assert EvaluateGraspConfig.from_dict({"repeat_guard_m": 0}).repeat_guard_m == 0
    with pytest.raises(ValueError, match="repeat_guard_m must be >= 0"):
        EvaluateGraspConfig.from_dict({"repeat_guard_m": -0.01})
    published = {"compare_as_published": ["primitives/1_of_1"]}
    with pytest.raises(ValueError, match="compare_as_published needs"):
        EvaluateGraspConfig.from_dict({"repeat_guard_m": 0, **published})
    checked = EvaluateGraspConfig.from_dict(
        {"repeat_guard_m": 0, "collision_check": True, **published}
    )
    assert checked.collision_check and checked.compare_as_published == ("primitives/1_of_1",)
    with pytest.raises(ValueError, match="bad scenario"):
        EvaluateGraspConfig.from_dict({"compare_as_published": ["five of twenty"]})


def test_headline_scenarios_can_run_more_trials():
    from stages.evaluate_grasp import EvaluateGraspConfig

    config = EvaluateGraspConfig.from_dict(
        {
            "scenarios": ["primitives/1_of_1", "primitives/5_of_20"],
            "trials": 3,
            "scenario_trials": {"primitives/5_of_20": 20},
        }
    )
    assert (config.trials_for("primitives/1_of_1"), config.trials_for("primitives/5_of_20")) == (
        3,
        20,
    )
    with pytest.raises(ValueError, match="not in scenarios"):
        EvaluateGraspConfig.from_dict({"scenario_trials": {"primitives/10_of_20": 5}})
    with pytest.raises(ValueError, match="trials must be >= 1"):
        EvaluateGraspConfig.from_dict({"scenario_trials": {"primitives/5_of_20": 0}})


def test_torch_takes_one_thread_while_the_oracle_runs_beside_an_onnx_model():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        share_cores_with_oracle("none", "onnx")
        share_cores_with_oracle("lookahead", "torch")
        assert torch.get_num_threads() == 2
        share_cores_with_oracle("lookahead", "onnx-int8")
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("start", ["corner", "wall"])
def test_a_corner_or_wall_start_arranges_every_object_there(start):
    scenario = Scenario.parse(f"blocks/2_of_2/{start}")
    assert scenario.start == start
    config = CellConfig()
    seen = []

    def look(cell, rng, last_success, index):
        for i in cell.objects_in("bin_a"):
            rotation = np.empty(9)
            mujoco.mju_quat2Mat(rotation, cell.object_quaternions()[i])
            lo, hi = cell.object_extents(i, rotation.reshape(3, 3))
            lo, hi = lo + cell.object_positions()[i], hi + cell.object_positions()[i]
            origin = cell.layout.bin_origin("bin_a")[:2]
            half = np.array(config.bin_inner_m[:2]) / 2
            gaps = np.concatenate([lo[:2] - origin + half, origin + half - hi[:2]])
            # At ARRANGED_GAP_M from the walls, within a mm of it after settling.
            near = (gaps > ARRANGED_GAP_M[0] - 0.001) & (gaps < ARRANGED_GAP_M[1] + 0.001)
            seen.append(int(np.sum(near)))
        depth, _ = cell.render("bin_a", color=False)
        planar_reach.append(len(plan_grasps(cell, "bin_a", depth).candidates))
        return None  # give up: only the start is looked at

    planar_reach = []
    result = ScenarioResult(scenario)
    run_trial(look, config, scenario, trial_rng(0, scenario, 0), result, 5)
    walls = 2 if start == "corner" else 1
    assert len(seen) == 2 and all(n >= walls for n in seen), seen
    if start == "corner":  # the set of Fig. 5.10a: no planar grasp with its pads inside the walls
        assert planar_reach == [0]


def test_a_corner_start_that_leaves_an_object_in_planar_reach_is_refused(monkeypatch):
    # Five objects, four corners: the fifth lands where a planar grasp reaches it every draw.
    monkeypatch.setattr(evaluate_module, "CORNER_DRAWS", 2)
    scenario = Scenario.parse("blocks/5_of_5/corner")
    with pytest.raises(RuntimeError, match="planar"):
        arrange_start(CellConfig(), scenario, trial_rng(0, scenario, 0))
