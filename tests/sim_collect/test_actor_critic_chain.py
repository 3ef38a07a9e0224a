"""Section 5.3 end to end at a tiny size: the scripted demonstrator's grasps on a 6-DoF cell,
their behaviour-cloning labels with the noise of eq. 5.6, the critic and the actor trained on
them, exported, and a self-supervised collection with the actor-critic's 6-DoF grasps."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import messages as msg
from pipeline.convert import convert_logs
from pipeline.export import export_model
from pipeline.geometry import GRASP_WIDTHS_M
from pipeline.grasp_height import action_height
from pipeline.schema import camera_of, decode_depth_png
from pipeline.tasks.actor_critic.controller import ActorCriticController
from pipeline.tasks.actor_critic.labels import ActorCriticLabelConfig, label_actor_critic
from pipeline.tasks.actor_critic.training import TrainActorCriticConfig, train_actor_critic
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.demonstrator import DemonstratorPolicy
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.oracle import plan_grasps
from sim_collect.policies import Observation, lateral_options, make_policy
from sim_collect.primitives import grasp
from tests.sim_collect.conftest import box_spec

SCENE, FILING = "bin_a", "bin_b"
CELL = CellConfig(num_objects=4, lateral_hinges=True, render_color=True, switch_after_failures=2)


@pytest.fixture(scope="module")
def demonstrations(tmp_path_factory) -> Path:
    """Tuples of a tiny demonstrator collection on the 6-DoF cell."""
    root = tmp_path_factory.mktemp("demonstrations")
    (root / "raw").mkdir()
    for index, seed in enumerate((5, 6)):
        spec = ShardSpec(index, 6, seed, root / "raw" / f"shard-{index:04d}.mcap", "demonstrator")
        run_shard(CELL, spec)
    convert_logs([root / "raw"], root / "tuples.parquet", progress=False)
    return root / "tuples.parquet"


def test_a_demonstration_is_a_clean_grasp_that_works_and_leaves_the_cell_as_it_was():
    cell = Cell(dataclasses.replace(CELL, num_objects=3), [box_spec() for _ in range(3)])
    # Two boxes against the +x wall, one free: the hand tilts away from the wall.
    length = CELL.bin_inner_m[0]
    cell.set_down(
        range(3), SCENE, [(length / 2 - 0.022, 0.0, 0.0), (0.0, 0.03, 0.4), (-0.05, -0.03, 1.0)]
    )
    policy = make_policy(
        "demonstrator", CELL.grasp_widths_m, **lateral_options(CELL, "grasp", "demonstrator")
    )
    depth, color = cell.render(SCENE, color=True)
    qpos, time_s = cell.data.qpos.copy(), cell.time_s
    observation = Observation(SCENE, depth, color, cell.camera, cell.config.bin, 0, cell)
    action = policy.select(observation, np.random.default_rng(0))
    assert np.array_equal(cell.data.qpos, qpos) and cell.time_s == time_s
    assert action.policy == "demonstrator" and policy.last_success_try is not None
    result = grasp(cell, SCENE, action.pose, action.gripper_width_m, FILING)
    assert result.grasp_success and not result.collision  # a demonstration never collides
    cell.close()


def test_the_demonstrator_tries_each_grasp_adapted_then_planar():
    cell = Cell(dataclasses.replace(CELL, num_objects=2), [box_spec() for _ in range(2)])
    length = CELL.bin_inner_m[0]
    cell.set_down(range(2), SCENE, [(length / 2 - 0.022, 0.0, 0.0), (-0.04, 0.0, 0.3)])
    policy = DemonstratorPolicy(
        CELL.grasp_widths_m, **lateral_options(CELL, "grasp", "demonstrator")
    )
    depth, _ = cell.render(SCENE, color=False)
    observation = Observation(SCENE, depth, None, cell.camera, cell.config.bin, 0, cell)
    plan = plan_grasps(cell, SCENE, depth)
    candidates = (*plan.candidates, *plan.outside_walls)
    variants = list(policy._variants(observation, candidates))
    planar = [v for v in variants if v.pose.is_planar]
    assert [v.pose for v in planar] == [c.pose for c in candidates]
    tilted = [v for v in variants if not v.pose.is_planar]
    assert tilted, "next to a wall the lateral controller tilts the hand"
    for v in tilted:  # each adapted form comes right before its planar one
        k = variants.index(v)
        assert variants[k + 1].pose.is_planar and (
            variants[k + 1].pose.x,
            variants[k + 1].pose.y,
        ) == (
            v.pose.x,
            v.pose.y,
        )
    cell.close()


def test_demonstrations_are_labelled_with_their_noise_distribution(demonstrations, tmp_path):
    config = ActorCriticLabelConfig(uniform_noise=2, pose_noise=3, seed=1)
    summary = label_actor_critic(
        demonstrations, tmp_path / "l.parquet", config, len(GRASP_WIDTHS_M)
    )
    tuples = pl.read_parquet(demonstrations)
    demos = tuples.filter(
        (pl.col("policy") == "demonstrator") & pl.col("grasp_success") & ~pl.col("collision")
    )
    assert summary["demonstrations"] == demos.height > 0
    labels = pl.read_parquet(tmp_path / "l.parquet")
    by = {s: labels.filter(pl.col("sample") == s) for s in labels["sample"].unique()}
    assert by["pose_noise"].height == 3 * demos.height
    assert by["uniform_noise"].height == 2 * demos.height
    assert by["executed"].height == tuples.height
    executed = by["executed"]
    # r_b = 1 exactly on the demonstrations; the noise is r_b = 0 without r_g.
    assert executed["cloning_reward"].drop_nulls().len() == demos.height
    for noise in ("pose_noise", "uniform_noise"):
        assert by[noise]["cloning_reward"].to_list() == [0.0] * by[noise].height
        assert by[noise]["grasp_reward"].null_count() == by[noise].height
    # The pose noise keeps its demonstration's planar pose and primitive.
    demo_rows = executed.filter(pl.col("cloning_reward") == 1.0)
    joined = by["pose_noise"].join(demo_rows, on="index", suffix="_demo")
    assert joined.height == by["pose_noise"].height
    for column in ("pose_x", "pose_y", "pose_a", "primitive_index"):
        assert (joined[column] == joined[f"{column}_demo"]).all()
    # The uniform noise lies over the bin's floor ("constrained by the size of the bin").
    length, width, _ = config.bin_size_m
    uniform = by["uniform_noise"]
    assert (uniform["pose_x"].abs() <= length / 2).all()
    assert (uniform["pose_y"].abs() <= width / 2).all()
    # dz is the executed z above the planar height rule on the tuple's own image.
    row = tuples.row(0, named=True)
    rule = action_height(
        decode_depth_png(row["depth_before"]),
        camera_of(row),
        row["pose_x"],
        row["pose_y"],
        row["pose_a"],
        row["gripper_width_m"],
    )
    first = executed.filter(pl.col("index") == row["index"]).row(0, named=True)
    assert first["dz_m"] == pytest.approx(np.clip(row["pose_z"] - rule, -0.03, 0.03), abs=1e-9)
    assert (first["b"], first["c"]) == (row["pose_b"], row["pose_c"])


def test_component_noise_redraws_one_action_component_of_a_demonstration(demonstrations, tmp_path):
    config = ActorCriticLabelConfig(uniform_noise=0, pose_noise=0, component_noise=4, seed=2)
    label_actor_critic(demonstrations, tmp_path / "l.parquet", config, len(GRASP_WIDTHS_M))
    labels = pl.read_parquet(tmp_path / "l.parquet")
    demos = labels.filter(pl.col("cloning_reward") == 1.0)
    noise = labels.filter(pl.col("sample") == "component_noise")
    assert noise.height == 4 * demos.height > 0
    assert noise["cloning_reward"].to_list() == [0.0] * noise.height
    assert noise["grasp_reward"].null_count() == noise.height
    joined = noise.join(demos, on="index", suffix="_demo")
    assert joined.height == noise.height  # one demonstration per image in this collection
    for column in ("pose_x", "pose_y", "pose_a", "primitive_index"):
        assert (joined[column] == joined[f"{column}_demo"]).all()
    changed = np.stack(
        [(joined[c] != joined[f"{c}_demo"]).to_numpy() for c in ("dz_m", "b", "c")], axis=1
    )
    assert (changed.sum(axis=1) == 1).all()  # exactly one component redrawn per row
    # dz, b, c, dz in turn: every component is redrawn, dz twice per demonstration.
    assert changed.sum(axis=0).tolist() == [2 * demos.height, demos.height, demos.height]
    for column, limit in zip(("dz_m", "b", "c"), (0.03, 0.5, 0.5), strict=True):
        assert (noise[column].abs() <= limit).all()


def test_the_actor_critic_trains_exports_and_collects_6dof_grasps(demonstrations, tmp_path):
    labels = tmp_path / "labels.parquet"
    label_actor_critic(demonstrations, labels, ActorCriticLabelConfig(), len(GRASP_WIDTHS_M))
    config = TrainActorCriticConfig(
        epochs=4, actor_epochs=3, patience=4, validation_fraction=0.4, seed=1, bc_weight=1.0
    )
    summary = train_actor_critic(demonstrations, labels, tmp_path / "train", config)
    assert summary["num_train"] > 0 and summary["num_val"] > 0
    assert 0.0 <= summary["val_actor_loss"] <= 1.0 and "val_cloning_bce" in summary
    assert (tmp_path / "train" / "actor_curves.csv").is_file()
    export_model(tmp_path / "train", tmp_path / "model")
    controller = ActorCriticController.from_folder(tmp_path / "model", backend="onnx")
    assert controller.bc_weight == 1.0
    with pytest.raises(ValueError, match="lateral hinges"):  # a planar cell cannot run it
        make_policy("model", CELL.grasp_widths_m, model_dir=tmp_path / "model")

    raw = tmp_path / "shard-0000.mcap"
    spec = ShardSpec(
        0, 3, 9, raw, "model", model_dir=tmp_path / "model", strategy="prob:2", action_noise=1.0
    )
    assert run_shard(CELL, spec).attempts == 3
    log = msg.read_log(raw, [msg.ACTION_TOPIC])
    poses = [m.data["pose"] for m in log.messages]
    assert len(poses) == 3 and any(p["b"] or p["c"] for p in poses)
