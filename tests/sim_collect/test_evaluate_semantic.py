"""Closed-loop semantic grasping (section 5.5.3): scenario classes, counting, the sweep."""

import numpy as np
import pytest

from pipeline.controller import GraspController
from pipeline.tasks.semantic.controller import SemanticController
from sim_collect.config import CellConfig
from sim_collect.evaluate import Scenario
from sim_collect.objects import SEMANTIC_CLASSES
from sim_collect.tasks.semantic.trials import (
    SemanticScenarioCounts,
    evaluate_semantic_oracle,
    evaluate_semantic_scenario,
    object_weight_sweep,
    scenario_classes,
    scenario_trials,
)
from tests.models import write_model_folder, write_semantic_model_folder


def test_scenario_classes_are_distinct_up_to_the_number_of_classes_then_all_present():
    rng = np.random.default_rng(0)
    names = set(SEMANTIC_CLASSES["semantic"])
    six = scenario_classes("semantic", 6, rng)
    assert len(set(six)) == 6 and set(six) <= names
    fifteen = scenario_classes("semantic", 15, rng)
    assert len(fifteen) == 15 and set(fifteen) == names
    with pytest.raises(ValueError, match="not a semantic object set"):
        scenario_classes("primitives", 3, rng)


def test_counts_become_a_table_row_with_picks_per_hour():
    counts = SemanticScenarioCounts(Scenario("semantic", 1, 6), 0.5, attempts=10, grasps=8)
    counts.correct, counts.motion_s, counts.controller_ms = 6, 100.0, [1000.0] * 10
    row = counts.result()
    assert row.name == "semantic/1_of_6"
    assert (row.grasp_rate, row.selection_attempt_rate, row.selection_grasp_rate) == (
        0.8,
        0.6,
        0.75,
    )
    assert row.random_selection_attempt_rate == pytest.approx(1 / 6)
    assert row.picks_per_hour == pytest.approx(3600 * 8 / 110)
    assert scenario_trials(Scenario("semantic", 15, 15), 20) == 2
    assert scenario_trials(Scenario("semantic", 1, 6), 20) == 20


def test_a_semantic_trial_runs_both_controllers_in_the_cell_and_snapshots(tmp_path):
    write_semantic_model_folder(tmp_path / "semantic")
    write_model_folder(tmp_path / "grasp")
    controller = SemanticController.from_folder(tmp_path / "semantic", backend="torch")
    planar = GraspController.from_folder(tmp_path / "grasp", backend="torch")
    snapshots = []
    counts = evaluate_semantic_scenario(
        controller, CellConfig(), Scenario("semantic", 1, 3), 1, 0, 0.5, planar, snapshots.append
    )
    assert counts.trials == 1
    assert 1 <= counts.attempts <= 23
    assert counts.correct <= counts.grasps <= 1
    assert counts.motion_s > 0
    assert set(counts.timings_ms) == {"planar", "semantic_uncached"} | (
        {"semantic_cached"} if counts.attempts > 1 else set()
    )
    assert len(counts.timings_ms["planar"]) == counts.attempts
    uncached = counts.timings_ms["semantic_uncached"][0]
    assert uncached["embedding"] > 0 and uncached["rendering"] > 0
    assert uncached["total"] >= uncached["rendering"] + uncached["network"]
    assert {row.name for row in counts.timing_rows()} >= {"planar grasping"}
    (snapshot,) = snapshots
    assert len(snapshot.targets) == 2
    assert snapshot.targets[0].title != snapshot.targets[1].title
    assert not np.array_equal(snapshot.targets[0].object_color, snapshot.targets[1].object_color)


def test_the_sweep_reports_every_weight_and_the_best(tmp_path):
    write_semantic_model_folder(tmp_path / "semantic")
    controller = SemanticController.from_folder(tmp_path / "semantic", backend="torch")
    sweep = object_weight_sweep(
        controller, CellConfig(), Scenario("semantic", 1, 2), (0.0, 1.0), 1, 0
    )
    assert [p.object_weight for p in sweep.ordered] == [0.0, 1.0]
    assert sweep.best_object_weight in (0.0, 1.0)
    with pytest.raises(ValueError, match="object weight"):
        evaluate_semantic_scenario(controller, CellConfig(), Scenario("semantic", 1, 2), 1, 0, 2.0)


def test_the_oracle_grasps_only_the_target_class(tmp_path):
    scenario = Scenario("semantic", 1, 6)
    oracle = evaluate_semantic_oracle(CellConfig(), scenario, 3, 0)
    assert oracle.trials == 3 and oracle.grasps >= 1
    assert oracle.correct == oracle.grasps  # it only ever grasps an object of the target class
    counts = SemanticScenarioCounts(scenario, 0.5, trials=3, attempts=9, grasps=3, correct=1)
    counts.oracle = oracle
    metrics = counts.result().metrics()
    assert metrics["oracle_selection_grasp_rate"] == 1.0
    assert metrics["oracle_attempts"] == oracle.attempts
    write_semantic_model_folder(tmp_path / "semantic")
    controller = SemanticController.from_folder(tmp_path / "semantic", backend="torch")
    with pytest.raises(ValueError, match="oracle must be one of"):
        evaluate_semantic_scenario(controller, CellConfig(), scenario, 1, 0, oracle="best")
