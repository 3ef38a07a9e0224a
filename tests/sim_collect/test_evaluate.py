"""Closed-loop evaluation: scenario parsing, counting and picks per hour in the real cell."""

import numpy as np
import pytest

from pipeline.controller import GraspController
from sim_collect.config import CellConfig
from sim_collect.evaluate import Scenario, ScenarioResult, evaluate_scenario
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
