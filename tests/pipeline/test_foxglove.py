"""What Foxglove's 3D panel reads from a fresh log of the real collector, checked with the
independent MCAP TypeScript reader (``tests/foxglove_reader``: @mcap/core and protobufjs,
decoding with the schemas stored in the file): the point clouds decode to the bin's surface
points of the depth images, the scene updates to the jaws at the executed pose; and the
documented layout shows topics the log has.

The reader needs Node.js and ``npm ci`` in ``tests/foxglove_reader`` (``make test`` runs it).
Without them the reader tests are skipped, except with ``REQUIRE_TOOLS=1`` (CI): they fail.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from pipeline import messages as msg
from pipeline.foxglove import (
    JAW_SIZE_M,
    POINT_CLOUD_STRIDE_PX,
    action_scene,
    point_cloud,
    point_cloud_xyz,
)
from pipeline.geometry import OrthographicCamera, Pose
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard

READER = Path(__file__).parents[1] / "foxglove_reader"
LAYOUT = Path(__file__).parents[2] / "docs" / "foxglove_layout.json"
NODE = shutil.which("node")
READER_READY = NODE is not None and (READER / "node_modules" / "@mcap" / "core").is_dir()
ATTEMPTS = 3

needs_reader = pytest.mark.skipif(
    not READER_READY and os.environ.get("REQUIRE_TOOLS") != "1",
    reason="no Node.js or no `npm ci` in tests/foxglove_reader",
)


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("foxglove") / "shard-0000.mcap"
    run_shard(CellConfig(num_objects=3), ShardSpec(index=0, attempts=ATTEMPTS, seed=3, path=path))
    return path


@pytest.fixture(scope="module")
def read_by_typescript(log) -> dict:
    if not READER_READY:
        raise RuntimeError("REQUIRE_TOOLS=1 but the TypeScript reader is not installed")
    done = subprocess.run(
        [NODE, str(READER / "read.mjs"), str(log)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _expected_points(depth: np.ndarray, camera: OrthographicCamera) -> np.ndarray:
    """Every 4th pixel of every 4th row with a depth, at its surface point in the bin frame."""
    points = []
    for v in range(0, camera.height_px, POINT_CLOUD_STRIDE_PX):
        for u in range(0, camera.width_px, POINT_CLOUD_STRIDE_PX):
            if np.isfinite(depth[v, u]):
                x = (u - (camera.width_px - 1) / 2) * camera.pixel_size_m
                y = ((camera.height_px - 1) / 2 - v) * camera.pixel_size_m
                points.append((x, y, camera.height_m - depth[v, u]))
    return np.array(points)


@needs_reader
def test_point_clouds_decode_to_the_bins_surface_points(log, read_by_typescript) -> None:
    read = msg.read_log(log)
    camera = next(m.data for m in read.messages if m.topic == msg.projection_topic("bin_a"))
    depths = {m.log_time_ns: m.data for m in read.messages if m.topic == msg.depth_topic("bin_a")}
    colors = {m.log_time_ns: m.data for m in read.messages if m.topic == msg.color_topic("bin_a")}
    clouds = read_by_typescript["point_clouds"][msg.points_topic("bin_a")]
    assert [c["log_time"] for c in clouds] == sorted(depths)  # one per depth image
    for cloud in clouds:
        assert cloud["frame_id"] == "bin_a" and cloud["point_stride"] == 16
        assert cloud["fields"] == ["x", "y", "z", "red", "green", "blue", "alpha"]
        depth = depths[cloud["log_time"]]
        expected = _expected_points(depth, camera)
        assert cloud["count"] == len(expected) > 100
        np.testing.assert_allclose(np.array(cloud["xyz"]), expected, atol=1e-6)
        sampled = colors[cloud["log_time"]][::POINT_CLOUD_STRIDE_PX, ::POINT_CLOUD_STRIDE_PX]
        keep = np.isfinite(depth[::POINT_CLOUD_STRIDE_PX, ::POINT_CLOUD_STRIDE_PX])
        np.testing.assert_array_equal(np.array(cloud["rgba"])[:, :3], sampled[keep])
    floor = np.array(clouds[0]["xyz"])
    inside = (np.abs(floor[:, 0]) < 0.1) & (np.abs(floor[:, 1]) < 0.05)
    assert np.median(floor[inside, 2]) == pytest.approx(0.0, abs=0.005)  # the bin's floor


@needs_reader
def test_scene_updates_decode_to_the_jaws_at_the_executed_pose(log, read_by_typescript) -> None:
    read = msg.read_log(log, topics=[msg.ACTION_TOPIC, msg.RESULT_TOPIC])
    actions = {m.data["action_id"]: m.data for m in read.messages if m.topic == msg.ACTION_TOPIC}
    results = [m for m in read.messages if m.topic == msg.RESULT_TOPIC]
    updates = read_by_typescript["scene_updates"]
    assert len(updates) == len(results) == ATTEMPTS
    for update, result in zip(updates, results, strict=True):
        action = actions[result.data["action_id"]]
        pose = result.data["executed_pose"] or action["pose"]
        assert update["log_time"] == result.log_time_ns and update["frame_id"] == action["scene"]
        assert update["metadata"]["action_id"] == str(action["action_id"])
        offset = action["gripper_width_m"] / 2 + JAW_SIZE_M[0] / 2
        centres = [
            (c["pose"]["position"]["x"], c["pose"]["position"]["y"]) for c in update["cubes"]
        ]
        expected = [
            (
                pose["x"] + s * offset * math.cos(pose["a"]),
                pose["y"] + s * offset * math.sin(pose["a"]),
            )
            for s in (-1, 1)
        ]
        np.testing.assert_allclose(centres, expected, atol=1e-9)
        for cube in update["cubes"]:
            assert cube["pose"]["position"]["z"] == pytest.approx(pose["z"] + JAW_SIZE_M[2] / 2)
            q = cube["pose"]["orientation"]
            assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(pose["a"])
            green = cube["color"]["g"] > cube["color"]["r"]
            assert green == result.data["grasp_success"]


def test_point_cloud_without_colour_and_bad_inputs() -> None:
    camera = OrthographicCamera(width_px=8, height_px=6, pixel_size_m=0.01, height_m=0.5)
    depth = np.full((6, 8), 0.4, np.float32)
    depth[0, 0] = np.nan
    cloud = point_cloud(0, depth, None, camera, "bin_a", stride_px=2)
    xyz = point_cloud_xyz(cloud)
    assert cloud.point_stride == 12 and xyz.shape == (3 * 4 - 1, 3)
    np.testing.assert_allclose(xyz[:, 2], 0.1, atol=1e-6)
    with pytest.raises(ValueError, match="stride"):
        point_cloud(0, depth, None, camera, "bin_a", stride_px=0)
    with pytest.raises(ValueError, match="camera"):
        point_cloud(0, depth[:5], None, camera, "bin_a")


def test_the_layout_shows_topics_a_log_has(log) -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    topics = {t for p in panels.values() for t in p.get("topics", {})}
    topics |= {p["imageMode"]["imageTopic"] for p in panels.values() if "imageMode" in p}
    topics |= {p["topicPath"] for p in panels.values() if "topicPath" in p}
    written = {m.topic for m in msg.read_log(log).messages}
    bins = {t for t in topics if t.startswith("/camera/bin_b")}  # the second bin: pick-and-place
    assert topics - bins <= written, f"not in a grasping log: {sorted(topics - bins - written)}"
    placed = {"/camera/bin_b/points"}
    assert bins == placed

    def leaves(node):
        return (
            [node] if isinstance(node, str) else [*leaves(node["first"]), *leaves(node["second"])]
        )

    assert sorted(leaves(layout["layout"])) == sorted(panels)


def test_a_tilted_grasp_draws_its_jaws_turned_with_the_hand() -> None:
    pose = Pose(0.01, -0.02, 0.03, 0.7, 0.3, -0.4)
    update = action_scene(5, "bin_a", 1, "grasp_1", pose, 0.05, True, 1.0)
    cubes = update.entities[0].cubes
    rotation = pose.rotation_matrix()
    offset = 0.05 / 2 + JAW_SIZE_M[0] / 2
    for cube, sign in zip(cubes, (-1.0, 1.0), strict=True):
        expected = np.array([pose.x, pose.y, pose.z]) + rotation @ [
            sign * offset,
            0.0,
            JAW_SIZE_M[2] / 2,
        ]
        position = cube.pose.position
        np.testing.assert_allclose([position.x, position.y, position.z], expected, atol=1e-12)
        q = cube.pose.orientation
        np.testing.assert_allclose([q.w, q.x, q.y, q.z], pose.quaternion(), atol=1e-12)
    # The inner faces are the opening apart along the turned closing direction.
    a, b = (np.array([c.pose.position.x, c.pose.position.y, c.pose.position.z]) for c in cubes)
    assert np.linalg.norm(b - a) == pytest.approx(2 * offset)
    assert (b - a) @ rotation[:, 0] == pytest.approx(2 * offset)
