"""The self-supervised shifting loop (section 5.4.1): real cell, real MCAP logs, both policies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline import messages as msg
from pipeline.artifacts import ModelManifest
from pipeline.geometry import (
    BIN_MARGIN_M,
    GRASP_WIDTHS_M,
    SHIFT_BIN_INNER_M,
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    shift_primitive_name,
)
from pipeline.service.server import create_app
from pipeline.tasks.shift.controller import DECREASE, INCREASE, ShiftExploration
from sim_collect.cell import Cell
from sim_collect.collect import SUMMARY_FILE, CollectJob, collect
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec
from sim_collect.objects import sample_objects
from sim_collect.policies import Observation, make_policy
from sim_collect.tasks import policies, runner
from sim_collect.tasks.shift.loop import SHIFT_SCENE, TASK, run_shift_shard
from sim_collect.tasks.shift.policies import (
    NEAR_OBJECT_M,
    OBJECT_HEIGHT_M,
    ModelShiftPolicy,
    RandomShiftPolicy,
)
from tests.models import write_combined_model_folder, write_model_folder
from tests.serving import Served

TINY = CellConfig(
    object_set="blocks",
    num_objects=3,
    bin_inner_m=SHIFT_BIN_INNER_M,
    shifts_per_episode=3,
    render_color=True,
)
SHIFT_NAMES = {shift_primitive_name(k) for k in range(len(SHIFT_DIRECTIONS))}


def tiny_shift_shard(tmp_path: Path, name: str, shifts: int = 6, seed: int = 3, **spec) -> Path:
    path = tmp_path / f"{name}.mcap"
    run_shift_shard(TINY, ShardSpec(0, shifts, seed, path, task="shift", **spec))
    return path


def comparable(result: msg.LogReadResult) -> list:
    out = []
    for m in result.messages:
        data = m.data.tobytes() if hasattr(m.data, "tobytes") else repr(m.data)
        out.append((m.topic, m.log_time_ns, data))
    return out


def by_topic(log: msg.LogReadResult) -> dict[str, list]:
    topics: dict[str, list] = {}
    for m in log.messages:
        topics.setdefault(m.topic, []).append(m)
    return topics


@pytest.fixture(scope="module")
def shift_log(tmp_path_factory) -> msg.LogReadResult:
    return msg.read_log(tiny_shift_shard(tmp_path_factory.mktemp("shift"), "log"))


@pytest.fixture(scope="module")
def combined_model(tmp_path_factory) -> tuple[Path, ModelManifest]:
    folder = tmp_path_factory.mktemp("model") / "grasp_shift"
    return folder, write_combined_model_folder(folder)


def test_a_shift_shard_logs_one_shift_and_result_per_action(shift_log):
    log = shift_log
    assert not log.truncated
    topics = by_topic(log)
    actions = [m.data for m in topics[msg.ACTION_TOPIC]]
    results = [m.data for m in topics[msg.RESULT_TOPIC]]
    assert [a["action_id"] for a in actions] == list(range(6))
    assert sorted(r["action_id"] for r in results) == list(range(6))
    image_times = {m.log_time_ns for m in topics[msg.depth_topic(SHIFT_SCENE)]}
    for a in actions:
        assert a["primitive"] in SHIFT_NAMES
        assert a["primitive"] == shift_primitive_name(a["primitive_index"])
        assert a["scene"] == SHIFT_SCENE
        assert a["pose"]["z"] == SHIFT_HEIGHT_M
        assert a["gripper_width_m"] == 0.0
        assert a["policy"] == "random" and a["estimated_reward"] is None
        assert a["image_time_ns"] in image_times
        assert abs(a["pose"]["x"]) < TINY.bin.length_m / 2
        assert abs(a["pose"]["y"]) < TINY.bin.width_m / 2
    for r in results:
        assert r["duration_s"] > 0
        assert r["grasp_success"] is False
        # The after-image is the next observation, unless the physics was reset.
        if msg.FLAG_UNSTABLE in r["flags"]:
            assert r["image_time_ns"] is None
        else:
            assert r["image_time_ns"] in image_times
    # 6 shifts of 3 per episode: two episodes, each started and ended once.
    episodes = [m.data for m in topics[msg.EPISODE_TOPIC]]
    assert {e["task"] for e in episodes} == {TASK} == {"pre_grasping"}
    assert [(e["episode_index"], e["event"]) for e in episodes] == [
        (0, "start"),
        (0, "end"),
        (1, "start"),
        (1, "end"),
    ]
    assert episodes[-1]["reason"] == "shard_complete"
    assert [a["episode_index"] for a in actions] == [0, 0, 0, 1, 1, 1]
    run = log.metadata["run"]
    assert run["task"] == "shift" and run["policy"] == "random" and run["object_set"] == "blocks"
    assert json.loads(log.metadata["cell_config"]["json"])["shifts_per_episode"] == 3
    assert "scene.xml" in log.attachments


def test_same_shift_spec_gives_the_same_messages(tmp_path, shift_log):
    again = msg.read_log(tiny_shift_shard(tmp_path, "again"))
    assert comparable(again) == comparable(shift_log)
    other = msg.read_log(tiny_shift_shard(tmp_path, "other", seed=4))
    assert comparable(other) != comparable(shift_log)


def rendered_observation(cell: Cell) -> Observation:
    depth, color = cell.render(SHIFT_SCENE, color=False)
    return Observation(SHIFT_SCENE, depth, color, cell.camera, cell.config.bin, cell.time_ns)


def test_random_shifts_start_near_objects_and_fall_back_to_the_bin_mask():
    rng = np.random.default_rng(0)
    cell = Cell(TINY, sample_objects("blocks", 3, rng))
    try:
        cell.arrange_objects(range(3), SHIFT_SCENE, rng)
        observation = rendered_observation(cell)
        camera = observation.camera
        mask = observation.bin.pixel_mask(camera, BIN_MARGIN_M)
        heights = np.nan_to_num(camera.depth_to_z(observation.depth), nan=0.0)
        object_px = np.argwhere((heights > OBJECT_HEIGHT_M) & mask)  # (N, 2) rows, cols
        assert len(object_px) > 0
        policy = make_policy("random", TINY.grasp_widths_m, task="shift")
        assert isinstance(policy, RandomShiftPolicy)
        directions = set()
        for _ in range(40):
            action = policy.select(observation, rng)
            u, v = action.pixel
            assert mask[int(v), int(u)]
            distance_px = np.hypot(object_px[:, 0] - v, object_px[:, 1] - u).min()
            assert distance_px * camera.pixel_size_m <= NEAR_OBJECT_M + camera.pixel_size_m
            x, y = camera.pixel_to_xy(u, v)
            assert (action.pose.x, action.pose.y) == pytest.approx((x, y))
            assert action.pose.z == SHIFT_HEIGHT_M and action.gripper_width_m == 0.0
            assert action.primitive == shift_primitive_name(action.primitive_index)
            directions.add(action.primitive_index)
        assert directions == set(range(len(SHIFT_DIRECTIONS)))

        # An empty bin: nothing to be near, so anywhere in the bin mask.
        cell.park_objects(range(3))
        cell.settle()
        empty = rendered_observation(cell)
        far = 0
        for _ in range(20):
            u, v = policy.select(empty, rng).pixel
            assert mask[int(v), int(u)]
            far += np.hypot(object_px[:, 0] - v, object_px[:, 1] - u).min() > (
                NEAR_OBJECT_M / camera.pixel_size_m + 1
            )
        assert far > 0
    finally:
        cell.close()


def test_the_model_shift_policy_logs_its_mode_and_estimated_reward(combined_model, tmp_path):
    folder, manifest = combined_model
    path = tiny_shift_shard(
        tmp_path, "model", shifts=3, policy="model", model_dir=folder, strategy="prob:2"
    )
    log = msg.read_log(path)
    actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
    assert len(actions) == 3
    modes = {f"model:{mode}:prob:2" for mode in (INCREASE, DECREASE)}
    for a in actions:
        assert a["policy"] in modes
        assert a["model_id"] == manifest.model_id
        assert 0.0 <= a["estimated_reward"] <= 1.0
        assert 0 <= a["primitive_index"] < len(SHIFT_DIRECTIONS)
        assert a["primitive"] == shift_primitive_name(a["primitive_index"])
        assert a["pose"]["z"] == SHIFT_HEIGHT_M and a["gripper_width_m"] == 0.0
        assert abs(a["pose"]["x"]) < TINY.bin.length_m / 2
        assert abs(a["pose"]["y"]) < TINY.bin.width_m / 2
    assert log.metadata["run"]["task"] == "shift"
    assert log.metadata["run"]["policy"] == "model"
    assert log.metadata["run"]["model_dir"] == str(folder)
    assert log.metadata["run"]["strategy"] == "prob:2"


def test_make_policy_knows_each_task_and_the_shift_model_needs_shift_outputs(
    combined_model, tmp_path
):
    folder, _ = combined_model
    assert policies("shift") == {"random": RandomShiftPolicy, "model": ModelShiftPolicy}
    assert runner("shift") is run_shift_shard
    policy = make_policy("model", GRASP_WIDTHS_M, task="shift", model_dir=folder)
    assert isinstance(policy, ModelShiftPolicy) and policy.controller.has_shift
    with pytest.raises(ValueError, match="unknown task 'push'"):
        make_policy("random", GRASP_WIDTHS_M, task="push")
    with pytest.raises(ValueError, match="unknown shift policy 'clairvoyant'"):
        make_policy("clairvoyant", GRASP_WIDTHS_M, task="shift")
    grasp_only = tmp_path / "grasp"
    write_model_folder(grasp_only)
    with pytest.raises(ValueError, match="no shift outputs"):
        make_policy("model", GRASP_WIDTHS_M, task="shift", model_dir=grasp_only)


def test_a_shift_collection_writes_its_shards_and_counts_shifts(tmp_path):
    out = tmp_path / "raw"
    job = CollectJob(TINY, 4, 5, out, workers=1, shard_attempts=2, task="shift")
    summary = collect(job, progress=False)
    assert sorted(p.name for p in out.glob("*.mcap")) == ["shard-0000.mcap", "shard-0001.mcap"]
    assert summary.attempts == summary.shifts == 4
    assert summary.successes == 0
    written = json.loads((out / SUMMARY_FILE).read_text())
    assert written["shifts"] == written["attempts"] == 4
    assert [s["shifts"] for s in written["shards"]] == [2, 2]
    for shard in out.glob("*.mcap"):
        log = msg.read_log(shard)
        assert log.metadata["run"]["task"] == "shift"
        actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
        assert len(actions) == 2 and {a["primitive"] for a in actions} <= SHIFT_NAMES


@pytest.mark.parametrize(("low", "high", "mode"), [(0.999, 1.0, INCREASE), (0.0, 1e-6, DECREASE)])
def test_the_shift_policy_through_the_service_decides_as_in_process(
    combined_model, low, high, mode
):
    """One request carries the exploration's mode; the service updates it on the same
    inference and selects (inverted in "decrease") as the in-process policy does."""
    folder, _ = combined_model
    served = Served(create_app(folder, backend="torch"))
    rng = np.random.default_rng(1)
    cell = Cell(TINY, sample_objects("blocks", 3, rng))
    try:
        cell.arrange_objects(range(3), SHIFT_SCENE, rng)
        depth, color = cell.render(SHIFT_SCENE, color=True)
        observation = Observation(SHIFT_SCENE, depth, color, cell.camera, cell.config.bin, 0)
        remote = ModelShiftPolicy(GRASP_WIDTHS_M, controller_url=served.url, strategy="prob:2")
        local = ModelShiftPolicy(GRASP_WIDTHS_M, folder, strategy="prob:2", backend="torch")
        for policy in (remote, local):  # thresholds that put an untrained model in `mode`
            policy.exploration = ShiftExploration(
                low, high, DECREASE if mode == INCREASE else INCREASE
            )
        seed = int(np.random.default_rng(5).integers(2**63))
        got = remote.select(observation, np.random.default_rng(5))
        want = local.select(observation, np.random.default_rng(seed))
        assert got.policy == want.policy == f"model:{mode}:prob:2"
        assert remote.exploration.mode == local.exploration.mode == mode
        assert (got.primitive, got.rotation_index, got.pixel) == (
            want.primitive,
            want.rotation_index,
            want.pixel,
        )
        assert got.estimated_reward == pytest.approx(want.estimated_reward, abs=1e-6)
    finally:
        cell.close()
        served.stop()


def test_a_shift_shard_through_the_service_is_reproducible(combined_model, tmp_path):
    folder, manifest = combined_model
    served = Served(create_app(folder, backend="torch"))
    try:
        runs = []
        for name in ("a", "b"):
            path = tiny_shift_shard(
                tmp_path, name, shifts=3, policy="model", controller_url=served.url
            )
            actions = [m.data for m in msg.read_log(path).messages if m.topic == msg.ACTION_TOPIC]
            runs.append(actions)
        assert runs[0] == runs[1] and len(runs[0]) == 3
        assert {a["model_id"] for a in runs[0]} == {manifest.model_id}
    finally:
        served.stop()
