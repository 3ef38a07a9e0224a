"""The whole chain at a tiny size, stage by stage as ``dvc.yaml`` runs it.

Grasping: collect (random) -> convert -> label_grasp -> train_grasp -> export -> collect
(with the model) -> evaluate_grasp. Shifting (section 5.4), with the exported grasp model:
collect (task shift, random) -> convert -> label_shift -> train_shift -> export -> collect
(task shift, with the combined model) -> evaluate_shift. Semantic grasping (section 5.5):
collect (task semantic) -> convert -> label_grasp -> label_contrastive -> train_semantic ->
export -> evaluate_semantic. Pick-and-place (chapter 6): collect (task place) -> convert ->
label_grasp -> label_hindsight -> train_place -> export_place -> collect (with the model) ->
evaluate_place. Real cell, real logs, real training; only the sizes are tiny.
"""

import json

import numpy as np
import polars as pl
import pytest
import yaml

from pipeline.artifacts import (
    GRASP_ONNX_FILE,
    MERGE_ONNX_FILE,
    ONNX_FILE,
    PLACE_ONNX_FILE,
    load_manifest,
)
from pipeline.geometry import SHIFT_BIN_INNER_M, SHIFT_DIRECTIONS
from pipeline.inference.backends import resolve_backend
from pipeline.messages import ACTION_TOPIC, read_log
from pipeline.schema import read_tuples
from pipeline.tasks.shift.labels import EXCLUDED_FLAGS, read_shift_labels
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.evaluate import Scenario, evaluate_oracle
from sim_collect.objects import sample_objects
from sim_collect.tasks.place.policies import ModelPickPlacePolicy
from sim_collect.tasks.place.trials import observe_scene
from sim_collect.tasks.semantic.trials import evaluate_semantic_oracle
from stages import (
    collect,
    convert,
    evaluate_grasp,
    evaluate_place,
    evaluate_semantic,
    evaluate_shift,
    export,
    export_place,
    label_contrastive,
    label_grasp,
    label_hindsight,
    label_shift,
    train_grasp,
    train_place,
    train_semantic,
    train_shift,
)
from tests.models import write_model_folder

CELL = {
    "object_set": "primitives",
    "num_objects": 10,
    "bin_inner_m": [0.15, 0.10, 0.09],
    "max_fill_fraction": 0.65,
}
SHIFT_BIN = list(SHIFT_BIN_INNER_M)
SHIFT_CELL = {
    "object_set": "blocks",
    "num_objects": 3,
    "bin_inner_m": SHIFT_BIN,
    "shifts_per_episode": 4,
}
SHIFT_SCENARIOS = ["blocks/1_of_1", "blocks/1_of_1/non_graspable"]


@pytest.mark.slow
def test_the_chain_at_a_tiny_size(tmp_path):
    d = tmp_path
    params = {
        "collect_r0": {"round": 0, "attempts": 60, "seed": 1, "workers": 1, "cell": CELL},
        "collect_r1": {
            "round": 1,
            "attempts": 10,
            "seed": 4,
            "policy": "model",
            "model": str(d / "models/grasp_r0"),
            "strategy": "prob:2",
            "cell": CELL,
        },
        "convert": {"pixel_size_m": 0.003125},
        "label_grasp": {"collision_as_failure": False},
        "train_grasp": {
            "epochs": 2,
            "patience": 2,
            "seed": 0,
            "num_threads": 2,
            "validation_fraction": 0.3,  # of the 4 episodes of 60 attempts, 1 and 2 validate
            "bin_size_m": CELL["bin_inner_m"],
        },
        "evaluate_grasp": {"trials": 1, "scenarios": ["primitives/1_of_3"], "cell": CELL},
        **shift_params(d),
    }
    p = d / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    run = ["--params", str(p)]
    collect.main(
        [
            *run,
            "--section",
            "collect_r0",
            "--out",
            str(d / "raw/r0"),
            "--metrics",
            str(d / "m/c0.json"),
        ]
    )
    assert json.loads((d / "m/c0.json").read_text())["successes"] >= 2
    # --report: the stage's default would write into this checkout's data/metrics.
    convert.main(
        [
            *run,
            "--raw",
            str(d / "raw/r0"),
            "--out",
            str(d / "t.parquet"),
            "--report",
            str(d / "m/v0.json"),
            "-q",
        ]
    )
    label_grasp.main([*run, "--tuples", str(d / "t.parquet"), "--out", str(d / "g.parquet")])
    train_grasp.main(
        [
            *run,
            "--tuples",
            str(d / "t.parquet"),
            "--labels",
            str(d / "g.parquet"),
            "--out",
            str(d / "train/grasp_r0"),
        ]
    )
    export.main(["--model", str(d / "train/grasp_r0"), "--out", str(d / "models/grasp_r0")])
    assert (d / "models/grasp_r0" / ONNX_FILE).is_file()
    collect.main(
        [
            *run,
            "--section",
            "collect_r1",
            "--out",
            str(d / "raw/r1"),
            "--metrics",
            str(d / "m/c1.json"),
        ]
    )
    # the round's metrics name the backend its model decided with, for the stage times
    assert json.loads((d / "m/c1.json").read_text())["backend"] == resolve_backend(
        "auto", d / "models/grasp_r0"
    )
    assert "backend" not in json.loads((d / "m/c0.json").read_text())  # random grasps
    evaluate_grasp.main(
        [
            *run,
            "--model",
            str(d / "models/grasp_r0"),
            "--out",
            str(d / "rep"),
            "--rounds",
            f"{d / 'm/c0.json'}:{d / 'train/grasp_r0'}",
            str(d / "m/c1.json"),
            "--tuples",
            str(d / "t.parquet"),
            "--labels",
            str(d / "g.parquet"),
        ]
    )
    metrics = json.loads((d / "rep/metrics.json").read_text())
    scenario = metrics["scenarios"]["primitives/1_of_3"]
    assert scenario["attempts"] >= 1
    assert metrics["model_id"] == load_manifest(d / "models/grasp_r0").model_id
    assert metrics["controller_ms"]["count"] == scenario["attempts"]
    assert (d / "rep/report.md").read_text().startswith("# Planar grasping")
    assert {"heatmaps.png", "resolution.png", "dataset_size.png"} <= set(metrics["figures"])
    assert 0.0 <= metrics["rounds"][0]["final_val_positive_rate"] <= 1.0
    assert "final_val_positive_rate" not in metrics["rounds"][1]  # round 1 has no model here
    # the oracle ran in a process of its own beside the model's trials: the same trials
    oracle = evaluate_oracle(
        CellConfig.from_dict(CELL), Scenario.parse("primitives/1_of_3"), 1, 0, "lookahead"
    )
    assert (scenario["oracle_attempts"], scenario["oracle_successes"]) == (
        oracle.attempts,
        oracle.successes,
    )

    shifting_chain(d, run, d / "models/grasp_r0")


def shift_params(d) -> dict:
    """The params sections of the shifting chain (section 5.4) at a tiny size."""
    return {
        "collect_shift_r0": {
            "task": "shift",
            "round": 0,
            "attempts": 24,
            "seed": 10,
            "workers": 1,
            "shard_attempts": 12,
            "policy": "random",
            "cell": SHIFT_CELL,
        },
        "collect_shift_r1": {
            "task": "shift",
            "round": 1,
            "attempts": 6,
            "seed": 11,
            "policy": "model",
            "model": str(d / "models/shift_r0"),
            "strategy": "prob:2",
            "cell": SHIFT_CELL,
        },
        # ONNX on one thread: the bf16 backend's first traces cost more than 48 inferences.
        "label_shift": {"bin_inner_m": SHIFT_BIN, "backend": "onnx", "num_threads": 1},
        "train_shift": {
            "epochs": 2,
            "patience": 2,
            "batch_size": 8,
            "seed": 0,
            "num_threads": 2,
            # Episodes 1, 2 and 4 of the six hash below 0.3 at seed 0: both sides get some.
            "validation_fraction": 0.3,
            "bin_size_m": SHIFT_BIN,
        },
        "evaluate_shift": {
            "trials": 1,
            "scenarios": SHIFT_SCENARIOS,
            "sweep_scenario": "blocks/1_of_1",
            "sweep_thresholds": [0.5, 0.9],
            "sweep_trials": 1,
            "grasp_threshold": "sweep",
            "compare_without_guard": SHIFT_SCENARIOS[:1],
            "cell": {"bin_inner_m": SHIFT_BIN},
        },
    }


def shifting_chain(d, run: list[str], grasp_model) -> None:
    """Section 5.4's stages after the grasp model is exported, as ``dvc.yaml`` runs them."""
    collect.main(
        [
            *run,
            "--section",
            "collect_shift_r0",
            "--out",
            str(d / "raw/shift_r0"),
            "--metrics",
            str(d / "m/cs0.json"),
        ]
    )
    collected = json.loads((d / "m/cs0.json").read_text())
    assert collected["shifts"] == collected["attempts"] == 24
    assert collected["successes"] == 0
    tuples = d / "shift_t.parquet"
    convert.main(
        [
            *run,
            "--raw",
            str(d / "raw/shift_r0"),
            "--out",
            str(tuples),
            "--report",
            str(d / "m/vs0.json"),
            "-q",
        ]
    )
    labels = d / "shift_l.parquet"
    label_shift.main(
        [*run, "--tuples", str(tuples), "--grasp-model", str(grasp_model), "--out", str(labels)]
    )
    rows = pl.from_arrow(read_tuples(tuples, columns=["index", "primitive", "flags"]))
    shifts = rows.filter(pl.col("primitive").str.starts_with("shift"))
    assert shifts.height == 24
    excluded = pl.lit(False)
    for flag in EXCLUDED_FLAGS:
        excluded = excluded | pl.col("flags").list.contains(flag)
    labelled = pl.from_arrow(read_shift_labels(labels))
    assert labelled["index"].to_list() == shifts.filter(~excluded)["index"].sort().to_list()
    assert labelled["reward"].is_between(0.0, 1.0).all()
    assert labelled["primitive_index"].is_between(0, len(SHIFT_DIRECTIONS) - 1).all()
    assert labelled["episode_index"].n_unique() >= 2

    train_shift.main(
        [
            *run,
            "--tuples",
            str(tuples),
            "--labels",
            str(labels),
            "--grasp-model",
            str(grasp_model),
            "--out",
            str(d / "train/shift_r0"),
        ]
    )
    export.main(["--model", str(d / "train/shift_r0"), "--out", str(d / "models/shift_r0")])
    model = d / "models/shift_r0"
    assert (model / ONNX_FILE).is_file()
    manifest = load_manifest(model)
    assert [p.kind for p in manifest.primitives] == ["grasp"] * 4 + ["shift"] * 4
    assert manifest.network == "grasp_shift"
    assert tuple(manifest.bin_size_m) == SHIFT_BIN_INNER_M
    assert manifest.metrics["grasp_model_id"] == load_manifest(grasp_model).model_id

    collect.main(
        [
            *run,
            "--section",
            "collect_shift_r1",
            "--out",
            str(d / "raw/shift_r1"),
            "--metrics",
            str(d / "m/cs1.json"),
        ]
    )
    assert json.loads((d / "m/cs1.json").read_text())["shifts"] == 6
    actions = [
        m.data for m in read_log(d / "raw/shift_r1/shard-0000.mcap", topics=[ACTION_TOPIC]).messages
    ]
    assert len(actions) == 6
    assert all(a["model_id"] == manifest.model_id for a in actions)
    assert all(a["policy"].startswith("model:") for a in actions)

    report = d / "rep_shift"
    evaluate_shift.main(
        [*run, "--model", str(model), "--out", str(report), "--labels", str(labels)]
    )
    assert {"report.md", "heatmaps.png", "threshold_sweep.png", "metrics.json"} <= {
        p.name for p in report.iterdir()
    }
    assert (report / "report.md").read_text().startswith("# Grasping and shifting")
    metrics = json.loads((report / "metrics.json").read_text())
    assert list(metrics["scenarios"]) == SHIFT_SCENARIOS
    for scenario in metrics["scenarios"].values():
        assert scenario["trials"] == 1
        assert scenario["shifts_per_grasp"] >= 0.0
        assert 0.0 <= scenario["bin_emptied_rate"] <= 1.0  # 1 of 1 empties the bin
    assert metrics["scenarios"]["blocks/1_of_1"]["start_graspable_rate"] is None
    assert metrics["scenarios"]["blocks/1_of_1/non_graspable"]["start_graspable_rate"] in (0, 1)
    sweep = metrics["threshold_sweep"]
    assert [p["grasp_threshold"] for p in sweep["points"]] == [0.5, 0.9]
    assert sweep["best_grasp_threshold"] in (0.5, 0.9)
    assert metrics["thresholds"]["grasp"] == sweep["best_grasp_threshold"]
    assert metrics["thresholds"]["grasp_chosen_by"] == "sweep"
    assert {"heatmaps.png", "threshold_sweep.png"} <= set(metrics["figures"])
    assert metrics["model_id"] == manifest.model_id
    assert metrics["dataset"]["shifts"] == labelled.height
    assert metrics["repeat_guard"] == {"radius_m": 0.02}
    assert list(metrics["without_repeat_guard"]) == SHIFT_SCENARIOS[:1]
    assert "Without the repeat guard" in (report / "report.md").read_text()


SEMANTIC_CELL = {
    "object_set": "colored_cubes",
    "num_objects": 10,
    "bin_inner_m": [0.15, 0.10, 0.09],
    "max_fill_fraction": 0.65,
}


@pytest.mark.slow
def test_the_semantic_chain_at_a_tiny_size(tmp_path):
    """The ground-truth oracle's grasps give a handful of object images in a few attempts
    (random ones succeed in 2 %, so they took 300); the grasp model the semantic network
    starts from is an untrained one of the real format."""
    d = tmp_path
    grasp_model = d / "models/grasp"
    write_model_folder(grasp_model)
    params = {
        "collect_semantic": {
            "task": "semantic",
            "attempts": 24,
            "seed": 22,
            "workers": 1,
            "policy": "oracle",
            "cell": {**SEMANTIC_CELL, "num_objects": 4},  # bins emptied: several episodes
        },
        "convert": {"pixel_size_m": 0.003125},
        "label_grasp": {"collision_as_failure": False},
        "label_contrastive": {"negatives_per_positive": 2, "seed": 0},
        "train_semantic": {
            "epochs": 2,
            "patience": 2,
            "pretrain_epochs": 2,
            "batch_size": 8,
            "seed": 4,  # of the three episodes, one validates and two train
            "num_threads": 2,
            "validation_fraction": 0.5,
        },
        "evaluate_semantic": {
            "trials": 1,
            "backend": "torch",
            "scenarios": ["colored_cubes/1_of_2"],
            "sweep_scenario": "colored_cubes/1_of_2",
            "sweep_weights": [0.0, 1.0],
            "sweep_trials": 1,
        },
    }
    p = d / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    run = ["--params", str(p)]
    collect.main(
        [
            *run,
            "--section",
            "collect_semantic",
            "--out",
            str(d / "raw"),
            "--metrics",
            str(d / "c.json"),
        ]
    )
    successes = json.loads((d / "c.json").read_text())["successes"]
    tuples, grasps, pairs = d / "t.parquet", d / "g.parquet", d / "p.parquet"
    convert.main(
        [*run, "--raw", str(d / "raw"), "--out", str(tuples), "--report", str(d / "v.json"), "-q"]
    )
    rows = pl.from_arrow(read_tuples(tuples, columns=["grasp_success", "object_pixel_size_m"]))
    with_image = rows.filter(pl.col("object_pixel_size_m").is_not_null())
    assert with_image.height == successes >= 4
    assert with_image["grasp_success"].all()
    label_grasp.main([*run, "--tuples", str(tuples), "--out", str(grasps)])
    label_contrastive.main([*run, "--tuples", str(tuples), "--out", str(pairs)])
    labelled = pl.read_parquet(pairs)
    assert labelled.height == 3 * successes
    train_semantic.main(
        [
            *run,
            "--tuples",
            str(tuples),
            "--grasp-labels",
            str(grasps),
            "--contrastive-labels",
            str(pairs),
            "--grasp-model",
            str(grasp_model),
            "--out",
            str(d / "train/semantic"),
        ]
    )
    model = d / "models/semantic"
    export.main(["--model", str(d / "train/semantic"), "--out", str(model)])
    manifest = load_manifest(model)
    assert manifest.network == "semantic_grasp"
    assert [p.kind for p in manifest.primitives] == ["grasp"] * 4 + ["object"] * 4
    assert (model / ONNX_FILE).is_file() and (model / "object" / ONNX_FILE).is_file()
    assert manifest.training["grasp_model_id"] == load_manifest(grasp_model).model_id

    report = d / "rep"
    evaluate_semantic.main(
        [*run, "--model", str(model), "--grasp-model", str(grasp_model), "--out", str(report)]
    )
    metrics = json.loads((report / "metrics.json").read_text())
    assert list(metrics["scenarios"]) == ["colored_cubes/1_of_2"]
    scenario = metrics["scenarios"]["colored_cubes/1_of_2"]
    assert scenario["attempts"] >= 1
    assert scenario["random_selection_attempt_rate"] == 0.5
    # the oracle ran in a process of its own beside the model's trials: the same trials
    oracle = evaluate_semantic_oracle(CellConfig(), Scenario.parse("colored_cubes/1_of_2"), 1, 0)
    assert (scenario["oracle_attempts"], scenario["oracle_correct"]) == (
        oracle.attempts,
        oracle.correct,
    )
    (sweep,) = metrics["sweep"].values()
    assert [p["object_weight"] for p in sweep["points"]] == [0.0, 1.0]
    assert {"heatmaps.png", "object_weight.png"} <= set(metrics["figures"])
    assert set(metrics["timings"]) >= {"planar grasping", "semantic grasping, new target"}
    assert (report / "report.md").read_text().startswith("# Semantic grasping")
    assert metrics["model_id"] == manifest.model_id


PLACE_CELL = {"object_set": "place_blocks", "num_objects": 6}


@pytest.mark.slow
def test_the_pick_and_place_chain_at_a_tiny_size(tmp_path):
    """Random grasps and places (a few succeed), the hindsight labels, the three networks,
    a round with the exported pick-and-place model, and the evaluation."""
    d = tmp_path
    params = {
        "collect_place_r0": {
            "task": "place",
            "attempts": 70,  # 4 episodes, each with places (9 in all)
            "seed": 0,
            "workers": 1,
            "policy": "random",
            "cell": PLACE_CELL,
        },
        "collect_place_r1": {
            "task": "place",
            "round": 1,
            "attempts": 12,
            "seed": 1,
            "workers": 1,
            "policy": "model",
            "model": str(d / "models/place"),
            "strategy": "prob:20",
            "cell": PLACE_CELL,
        },
        "convert": {"pixel_size_m": 0.003125},
        "label_grasp": {"collision_as_failure": False},
        "label_hindsight": {"seed": 0},
        "train_place": {
            "epochs": 2,
            "confident_learning_epoch": 1,
            "num_threads": 2,
            "validation_fraction": 0.5,
            "seed": 6,  # of the 4 episodes, 0 and 3 validate, 1 and 2 train
        },
        "evaluate_place": {
            "trials": 1,
            "clutter": 1,
            "object_sets": ["place_blocks"],
            "selection_trials": 1,
            "multi_step_trials": 1,
            "multi_step_objects": 2,
            "insertion_trials": 1,
            "insertion_shapes": ["square"],
            "proposals": 20,
            "max_grasp_attempts": 1,
            "cell": {"object_set": "place_blocks"},
        },
    }
    p = d / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    run = ["--params", str(p)]
    collect.main(
        [
            *run,
            "--section",
            "collect_place_r0",
            "--out",
            str(d / "raw0"),
            "--metrics",
            str(d / "c.json"),
        ]
    )
    places = json.loads((d / "c.json").read_text())["successes"]
    tuples, grasps, samples = d / "t.parquet", d / "g.parquet", d / "h.parquet"
    convert.main(
        [*run, "--raw", str(d / "raw0"), "--out", str(tuples), "--report", str(d / "v.json"), "-q"]
    )
    rows = pl.from_arrow(read_tuples(tuples, columns=["primitive", "grasp_index"]))
    assert rows.filter(pl.col("primitive") == "place").height == places >= 3
    label_grasp.main([*run, "--tuples", str(tuples), "--out", str(grasps)])
    label_hindsight.main([*run, "--tuples", str(tuples), "--out", str(samples)])
    kinds = pl.read_parquet(samples)["kind"].value_counts()
    assert dict(kinds.iter_rows())["hindsight"] == places
    train_place.main(
        [
            *run,
            "--tuples",
            str(tuples),
            "--grasp-labels",
            str(grasps),
            "--labels",
            str(samples),
            "--out",
            str(d / "train/place"),
        ]
    )
    model = d / "models/place"
    export_place.main(["--model", str(d / "train/place"), "--out", str(model)])
    manifest = load_manifest(model)
    assert manifest.network == "pick_and_place"
    assert {GRASP_ONNX_FILE, PLACE_ONNX_FILE, MERGE_ONNX_FILE} <= {f.name for f in model.iterdir()}

    collect.main(
        [
            *run,
            "--section",
            "collect_place_r1",
            "--out",
            str(d / "raw1"),
            "--metrics",
            str(d / "c1.json"),
        ]
    )
    # Its first episodes have no goal yet (the goal database fills as episodes end): random.
    assert json.loads((d / "c1.json").read_text())["attempts"] == 12
    # With a goal, the model policy chooses both actions through the controller.
    policy = ModelPickPlacePolicy(CellConfig().grasp_widths_m, model, "prob:20")
    objects = sample_objects("place_blocks", 6, np.random.default_rng(0))
    cell = Cell(CellConfig(**PLACE_CELL), objects)
    try:
        cell.drop_objects(range(6), "bin_a", np.random.default_rng(1))
        grasp_obs, place_obs = observe_scene(cell, "bin_a"), observe_scene(cell, "bin_b")
        grasp_action, place_action = policy.select(
            grasp_obs, place_obs, grasp_obs, np.random.default_rng(2)
        )
    finally:
        cell.close()
    assert grasp_action.policy == place_action.policy == "model:prob:20"
    assert place_action.primitive == "place" and grasp_action.primitive.startswith("grasp")
    assert place_action.estimated_reward <= grasp_action.estimated_reward

    report = d / "rep"
    evaluate_place.main([*run, "--model", str(model), "--out", str(report)])
    metrics = json.loads((report / "metrics.json").read_text())
    assert set(metrics["placement"]) == {"place_blocks/isolated", "place_blocks/clutter_1"}
    assert metrics["selection"]["random_success_rate"] == pytest.approx(0.2)
    assert (report / "report.md").is_file()
    assert metrics["model_id"] == manifest.model_id
