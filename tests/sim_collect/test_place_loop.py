"""The pick-and-place loop (section 6.6) in the real cell, its log and its tuples."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline import messages as msg
from pipeline.convert import convert_logs
from pipeline.geometry import BinGeometry, OrthographicCamera
from sim_collect.collect import CollectJob, validate
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec
from sim_collect.objects import OBJECT_SETS
from sim_collect.policies import Observation
from sim_collect.tasks import runner
from sim_collect.tasks.place.loop import TASK, GoalDatabase, run_place_shard
from sim_collect.tasks.place.policies import PLACE_MARGIN_M, parse_place_strategy, random_place

CONFIG = CellConfig(object_set="place_blocks", num_objects=6)


@pytest.fixture(scope="module")
def shard_log(tmp_path_factory):
    """A random pick-and-place shard (seed and length chosen so that it has places in both bins,
    turns over 90 degrees and places with goals: 9 places in 70 attempts)."""
    path = tmp_path_factory.mktemp("place") / "shard-0000.mcap"
    summary = run_place_shard(CONFIG, ShardSpec(0, 70, 0, path, policy="random", task="place"))
    return summary, path


def test_the_loop_runs_as_the_place_task(shard_log):
    summary, path = shard_log
    assert runner("place") is run_place_shard
    assert summary.attempts == 70
    assert 2 <= summary.places == summary.successes
    log = msg.read_log(path)
    episodes = [m.data for m in log.messages if m.topic == msg.EPISODE_TOPIC]
    assert {e["task"] for e in episodes} == {TASK}


def test_every_place_follows_its_successful_grasp_in_the_other_bin(shard_log):
    _, path = shard_log
    log = msg.read_log(path)
    actions = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.ACTION_TOPIC}
    results = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.RESULT_TOPIC}
    places = [a for a in actions.values() if a["primitive"] == "place"]
    assert places
    for p in places:
        g = actions[p["grasp_action_id"]]
        assert g["primitive"].startswith("grasp") and results[g["action_id"]]["grasp_success"]
        assert p["action_id"] == g["action_id"] + 1
        assert p["scene"] != g["scene"] and p["episode_index"] == g["episode_index"]
        assert p["gripper_width_m"] == g["gripper_width_m"]
    grasps = [a for a in actions.values() if a["primitive"] != "place"]
    assert all("grasp_action_id" not in a for a in grasps)


def test_a_place_turns_the_hand_by_its_angle_minus_its_grasp_s(shard_log):
    """Grasp and place turn the hand to their logged angles exactly, so the held object turns
    by place angle minus grasp angle, the rotation between their windows. (The nearest yaw
    equivalent under pi put a third of the places here pi off that.)"""
    _, path = shard_log
    log = msg.read_log(path)
    actions = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.ACTION_TOPIC}
    results = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.RESULT_TOPIC}
    places = [a for a in actions.values() if a["primitive"] == "place"]
    wide = 0
    for p in places:
        g = actions[p["grasp_action_id"]]
        commanded = p["pose"]["a"] - g["pose"]["a"]
        executed = (
            results[p["action_id"]]["executed_pose"]["a"]
            - results[g["action_id"]]["executed_pose"]["a"]
        )
        assert executed == pytest.approx(commanded, abs=np.radians(3.0))
        wide += abs(commanded) > np.pi / 2
    assert wide >= 1, "no place turned the object by more than 90 degrees: nothing tested"


def test_goals_are_earlier_place_results_of_the_same_scene_from_earlier_episodes(shard_log):
    _, path = shard_log
    log = msg.read_log(path)
    actions = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.ACTION_TOPIC}
    results = {m.data["action_id"]: m.data for m in log.messages if m.topic == msg.RESULT_TOPIC}
    places = [a for a in actions.values() if a["primitive"] == "place"]
    result_of = {results[p["action_id"]]["image_time_ns"]: p for p in places}
    with_goal = [p for p in places if p["goal_image_time_ns"] is not None]
    assert with_goal, "the shard is too short to draw a goal"
    for p in with_goal:
        source = result_of[p["goal_image_time_ns"]]
        assert source["scene"] == p["scene"]
        assert source["episode_index"] < p["episode_index"]


def test_convert_links_places_to_grasps_and_stores_goal_images(shard_log, tmp_path):
    _, path = shard_log
    convert_logs([path.parent], tmp_path / "t.parquet", progress=False)
    rows = pl.read_parquet(tmp_path / "t.parquet")
    places = rows.filter(pl.col("primitive") == "place")
    grasps = rows.filter(pl.col("primitive") != "place")
    assert grasps["grasp_index"].null_count() == len(grasps)
    assert grasps["goal_depth"].null_count() == len(grasps)
    by_index = {r["index"]: r for r in rows.iter_rows(named=True)}
    for p in places.iter_rows(named=True):
        g = by_index[p["grasp_index"]]
        assert g["grasp_success"] and g["scene"] != p["scene"]
        assert g["index"] == p["index"] - 1
        if p["goal_depth"] is not None:
            earlier = [
                r
                for r in places.iter_rows(named=True)
                if r["depth_after"] == p["goal_depth"] and r["scene"] == p["scene"]
            ]
            assert earlier and earlier[0]["index"] < p["index"]
    assert places["goal_depth"].null_count() < len(places)


def _observation(depth: np.ndarray) -> Observation:
    camera = OrthographicCamera(96, 64, 0.003125, 0.4)
    return Observation("bin_b", depth, None, camera, BinGeometry(0.25, 0.15, 0.09), 0)


def test_a_random_place_lies_inside_the_bin_margin_on_top_of_what_is_there():
    depth = np.full((64, 96), 0.4, np.float32)
    depth[:, :48] = 0.35  # the left half of the bin holds a 5 cm layer
    rng = np.random.default_rng(0)
    heights = []
    for _ in range(200):
        a = random_place(_observation(depth), rng, 0.05)
        assert abs(a.pose.x) <= 0.125 - PLACE_MARGIN_M + 1e-9
        assert abs(a.pose.y) <= 0.075 - PLACE_MARGIN_M + 1e-9
        assert a.primitive == "place" and a.gripper_width_m == 0.05
        heights.append(a.pose.z)
    assert set(np.round(heights, 3)) == {0.0, 0.05}


def test_the_goal_database_offers_a_scene_s_results_from_the_next_episode_on():
    goals = GoalDatabase(size=2)
    observations = [_observation(np.full((64, 96), 0.4, np.float32)) for _ in range(3)]
    rng = np.random.default_rng(0)
    goals.add(observations[0])
    assert goals.draw("bin_b", rng) is None
    goals.end_episode()
    assert goals.draw("bin_b", rng) is observations[0]
    assert goals.draw("bin_a", rng) is None
    goals.add(observations[1])
    goals.add(observations[2])
    goals.end_episode()
    assert {id(goals.draw("bin_b", rng)) for _ in range(50)} == {id(o) for o in observations[1:]}


def test_place_strategies_parse_and_bad_ones_raise():
    assert parse_place_strategy("prob:200") == ("prob", 200)
    assert parse_place_strategy("top:1") == ("top", 1)
    for bad in ("prob", "top:0", "max:5", "prob:x"):
        with pytest.raises(ValueError, match="place strategy"):
            parse_place_strategy(bad)


def test_the_place_task_validates_its_policies(tmp_path):
    job = CollectJob(CONFIG, 10, 0, tmp_path / "out", task="place", policy="teleport")
    with pytest.raises(ValueError, match="unknown policy 'teleport'"):
        validate(job, force=False)
    job = CollectJob(CONFIG, 10, 0, tmp_path / "out", task="place", policy="grasp_model")
    with pytest.raises(ValueError, match="needs a model folder"):
        validate(job, force=False)


def test_place_blocks_are_cubes_cuboids_and_cylinders_of_2_5_to_5_cm():
    rng = np.random.default_rng(0)
    objects = [OBJECT_SETS["place_blocks"](rng) for _ in range(100)]
    assert {o.shape for o in objects} == {"cube", "cuboid", "cylinder"}
    for o in objects:
        part = o.parts[0]
        if part.kind == "box":
            assert all(0.0125 - 1e-9 <= h <= 0.025 + 1e-9 for h in part.size)
