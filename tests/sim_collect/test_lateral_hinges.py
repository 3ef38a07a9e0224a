"""The 6-DoF hand (``CellConfig.lateral_hinges``, thesis section 5.2) executes what it is told.

Measured on the hand's own geometry (the pads and the hand body), over the whole range of both
lateral hinges and several yaws: a hinge that compiled in degrees, composed in the wrong
order or turned about the wrong point shows up here, as the planar yaw once did.
"""

import math

import mujoco
import numpy as np
import polars as pl
import pytest

from pipeline import messages as msg
from pipeline.adaptive import GripperModel, LateralConfig, fingertip_drop, lateral_angles
from pipeline.collision_check import collides
from pipeline.convert import POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, convert_logs
from pipeline.geometry import Pose, PoseError
from sim_collect.cell import Cell
from sim_collect.collect import CollectJob, collect, validate
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.primitives import grasp, shift
from sim_collect.scene import (
    FINGER_JOINTS,
    HAND_BODY,
    LATERAL_JOINTS,
    LATERAL_RANGE_RAD,
    gripper_model,
)
from tests.sim_collect.conftest import box_spec, place_object

ABOVE_BIN_Z_M = 0.25
"""Bin-frame height of the free-space poses: the tilted fingers clear the walls."""


@pytest.fixture(scope="module")
def tilting_cell():
    cell = Cell(CellConfig(num_objects=0, lateral_hinges=True), [])
    yield cell
    cell.close()


def hand_rotation(cell: Cell) -> np.ndarray:
    """World rotation of the hand body (the TCP frame), measured."""
    return cell.data.xmat[cell.model.body(HAND_BODY).id].reshape(3, 3).copy()


def pad_midpoint_and_line(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint between the pads' centres and the unit line from the left to the right pad."""
    left, right = (cell.data.geom_xpos[cell.model.geom(f"{j}_pad").id] for j in FINGER_JOINTS)
    return (left + right) / 2, (right - left) / np.linalg.norm(right - left)


def test_the_lateral_hinges_compile_to_plus_minus_90_degrees_in_radians(tilting_cell):
    m = tilting_cell.model
    assert tilting_cell.joints[4:] == LATERAL_JOINTS
    for name in LATERAL_JOINTS:
        assert m.jnt_type[m.joint(name).id] == mujoco.mjtJoint.mjJNT_HINGE
        np.testing.assert_allclose(m.joint(name).range, [-LATERAL_RANGE_RAD, LATERAL_RANGE_RAD])
    planar = Cell(CellConfig(num_objects=0), [])
    assert len(planar.joints) == 4
    planar.close()


def test_every_orientation_over_the_whole_range_is_executed_as_commanded(tilting_cell):
    cell = tilting_cell
    limit = LATERAL_RANGE_RAD - 0.1
    tilts = np.linspace(-limit, limit, 5)
    origin = cell.layout.bin_origin("bin_a")
    for a in (-2.5, -0.6, 0.0, 1.1, 3.0):
        for b in tilts:
            for c in tilts:
                commanded = Pose(0.01, -0.02, ABOVE_BIN_Z_M, a, float(b), float(c))
                cell.move(cell.world_target("bin_a", commanded, exact_yaw=True))
                cell.wait(0.2)
                executed = cell.tcp_pose("bin_a")
                error = PoseError.between(commanded, executed)
                where = (a, b, c, error)
                assert error.planar_m < 1e-3 and abs(error.rise_m) < 1e-3, where
                assert error.rotation_rad < math.radians(0.5), where
                # The hand itself turned so: its frame, the pads' line (closing direction x)
                # and the TCP between the fingertips (the hinges turn about it).
                rotation = commanded.rotation_matrix()
                measured = hand_rotation(cell)
                angle = np.arccos(np.clip((np.trace(rotation.T @ measured) - 1) / 2, -1, 1))
                assert angle < math.radians(0.5), where
                middle, line = pad_midpoint_and_line(cell)
                assert np.dot(line, rotation[:, 0]) > math.cos(math.radians(0.5)), where
                fingertips = middle - rotation[:, 2] * cell.config.finger_length_m / 2
                target = origin + np.array([commanded.x, commanded.y, commanded.z])
                assert np.linalg.norm(fingertips - target) < 1e-3, where


def test_a_tilted_grasp_approaches_along_its_finger_axis_and_acts_where_commanded(tilting_cell):
    cell = tilting_cell
    # (-0.35, 0.35) at this yaw puts the palm on the +y wall: a real collision, not a test.
    for b, c in ((0.5, 0.0), (0.0, -0.5), (0.25, -0.25)):
        commanded = Pose(0.0, 0.0, 0.03, 0.4, b, c)
        axis = commanded.rotation_matrix()[:, 2]
        start = np.array([commanded.x, commanded.y, commanded.z])
        path = []
        original_step = cell.step

        def recording_step(original_step=original_step, path=path):
            original_step()
            path.append(cell.tcp_pose("bin_a"))

        cell.step = recording_step
        try:
            result = grasp(cell, "bin_a", commanded, 0.05, "bin_a")
        finally:
            del cell.step
        error = PoseError.between(commanded, result.executed_pose)
        assert not result.collision, (b, c)
        assert error.planar_m < 1e-3 and abs(error.rise_m) < 1e-3, (b, c, error)
        assert error.rotation_rad < math.radians(0.5), (b, c, error)
        assert not error.exceeds(POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, stopped_on_contact=False)
        # From the safe height above the bin down to where the fingers close, the TCP stays
        # on the finger axis: the hand comes in along it.
        offsets = [np.array([p.x, p.y, p.z]) - start for p in path]
        arrival = int(np.argmin([np.linalg.norm(d) for d in offsets]))
        on_axis = []
        for d in reversed(offsets[:arrival]):
            if np.linalg.norm(d - np.dot(d, axis) * axis) > 1e-3:
                break
            on_axis.append(d)
        assert len(on_axis) > 50, (b, c)
        safe_z = cell.home_target("bin_a")[2] - cell.layout.bin_origin("bin_a")[2]
        assert start[2] + max(d[2] for d in on_axis) > safe_z - 2e-3, (b, c)


def test_a_tilted_grasp_lifts_a_block_and_carries_it_level():
    cell = Cell(CellConfig(num_objects=1, lateral_hinges=True), [box_spec()])
    try:
        place_object(cell, 0, "bin_a")
        result = grasp(cell, "bin_a", Pose(0.0, 0.0, 0.02, 0.0, 0.0, 0.45), 0.07, "bin_b")
        assert result.grasp_success, result
        assert abs(result.executed_pose.c - 0.45) < math.radians(0.5)
        assert cell.objects_in("bin_b") == [0]
    finally:
        cell.close()


def test_a_planar_cell_refuses_a_tilted_pose_and_a_shift_is_planar(tilting_cell):
    planar = Cell(CellConfig(num_objects=0), [])
    try:
        with pytest.raises(ValueError, match="lateral hinges"):
            planar.world_target("bin_a", Pose(0.0, 0.0, 0.05, 0.0, 0.2, 0.0))
    finally:
        planar.close()
    with pytest.raises(ValueError, match="planar"):
        shift(tilting_cell, "bin_a", Pose(0.0, 0.0, 0.01, 0.0, 0.3, 0.0), "+x")


def test_pose_error_measures_tilt_under_the_jaw_symmetry():
    commanded = Pose(0.0, 0.0, 0.02, 0.3, 0.4, -0.2)
    assert PoseError.between(commanded, commanded.jaw_flipped()).rotation_rad < 1e-9
    tilted = Pose(0.0, 0.0, 0.02, 0.3, 0.4 + math.radians(4), -0.2)
    assert PoseError.between(commanded, tilted).exceeds(0.005, math.radians(3), False)
    assert not PoseError.between(commanded, tilted).exceeds(0.005, math.radians(5), False)


def test_short_fingers_are_as_long_as_configured():
    cell = Cell(CellConfig(num_objects=0, finger_length_m=0.05), [])
    try:
        pad = cell.model.geom(f"{FINGER_JOINTS[0]}_pad")
        assert pad.size[2] * 2 == pytest.approx(0.05)
        palm = cell.model.geom("palm")
        assert palm.pos[2] - palm.size[2] == pytest.approx(0.05)
    finally:
        cell.close()


def test_the_free_interval_seen_in_the_depth_image_is_free_in_the_cell():
    """The pipeline's lateral geometry (pipeline.adaptive) and the cell's agree: next to a
    wall, a tilt inside the free interval the depth image gives does not touch the wall, one
    beyond it towards the wall does. Short fingers put the palm below the rim."""
    config = CellConfig(num_objects=0, lateral_hinges=True, finger_length_m=0.05)
    gripper = GripperModel(finger_length_m=config.finger_length_m)
    cell = Cell(config, [])
    try:
        depth, _ = cell.render("bin_a", color=False)
        camera = cell.camera_of("bin_a")
        y = config.bin_inner_m[1] / 2 - 0.045  # 4.5 cm from the +y wall
        pose = Pose(0.0, y, 0.02, 0.0)
        angles = lateral_angles(
            camera.depth_to_z(depth), camera, pose.x, pose.y, pose.z, pose.a, 0.05, gripper
        )
        # Leaning the finger axis towards +y (b < 0) is limited by the wall; away is free.
        assert -0.45 < angles.b_free[0] < -0.05, angles
        assert angles.b_free[1] > 0.45, angles
        for b, touches in ((angles.b_free[0] + 0.02, False), (angles.b_free[1], False)):
            result = grasp(cell, "bin_a", Pose(pose.x, pose.y, pose.z, 0.0, b, 0.0), 0.05, "bin_a")
            assert result.collision == touches, (b, angles)
        beyond = Pose(pose.x, pose.y, pose.z, 0.0, angles.b_free[0] - 0.15, 0.0)
        assert grasp(cell, "bin_a", beyond, 0.05, "bin_a").collision, angles
    finally:
        cell.close()


def test_a_tilted_approach_stopped_early_on_contact_is_no_pose_error():
    commanded = Pose(0.01, 0.02, 0.03, 0.5, 0.4, -0.3)
    axis = commanded.rotation_matrix()[:, 2]
    back = 0.02 * axis  # stopped 2 cm before the target, along the finger axis
    stopped = Pose(
        commanded.x + back[0], commanded.y + back[1], commanded.z + back[2], 0.5, 0.4, -0.3
    )
    error = PoseError.between(commanded, stopped)
    assert error.planar_m < 1e-9 and error.rise_m == pytest.approx(0.02)
    assert not error.exceeds(0.005, math.radians(3), stopped_on_contact=True)
    assert error.exceeds(0.005, math.radians(3), stopped_on_contact=False)
    sideways = Pose(commanded.x + 0.006, commanded.y, commanded.z, 0.5, 0.4, -0.3)
    assert PoseError.between(commanded, sideways).exceeds(0.005, 1.0, stopped_on_contact=True)


def test_the_fingertip_drop_the_controller_assumes_is_the_hands(tilting_cell):
    cell = tilting_cell
    gripper = gripper_model(cell.config)
    for width, b, c in ((0.05, 0.0, 0.4), (0.086, -0.3, -0.5), (0.025, 0.45, 0.2)):
        cell.actuate_fingers(width)
        commanded = Pose(0.0, 0.0, ABOVE_BIN_Z_M, 0.7, b, c)
        cell.move(cell.world_target("bin_a", commanded, exact_yaw=True))
        cell.wait(0.2)
        lowest = np.inf
        for joint in FINGER_JOINTS:
            pad = cell.model.geom(f"{joint}_pad")
            centre = cell.data.geom_xpos[pad.id]
            axes = cell.data.geom_xmat[pad.id].reshape(3, 3)
            for signs in np.ndindex(2, 2, 2):
                corner = centre + axes @ ((np.array(signs) * 2 - 1) * pad.size)
                lowest = min(lowest, corner[2])
        tcp_z = cell.layout.bin_origin("bin_a")[2] + cell.tcp_pose("bin_a").z
        measured_width = cell.gripper_width()
        expected = fingertip_drop(gripper, measured_width, b, c)
        assert tcp_z - lowest == pytest.approx(expected, abs=3e-4), (width, b, c)


def test_a_6dof_collection_logs_adapted_grasps_executed_as_commanded(tmp_path):
    """A random collection on the 6-DoF cell: its grasps carry the lateral controller's b, c,
    the log's executed poses match them, and convert passes them into the tuples."""
    config = CellConfig(num_objects=4, lateral_hinges=True)
    collect(CollectJob(config, 20, 2, tmp_path / "raw", shard_attempts=20), progress=False)
    convert_logs([tmp_path / "raw"], tmp_path / "t.parquet", progress=False)
    tuples = pl.read_parquet(tmp_path / "t.parquet")
    assert tuples.height == 20
    tilted = tuples.filter((pl.col("pose_b") != 0) | (pl.col("pose_c") != 0))
    assert tilted.height >= 2, tuples.select("pose_b", "pose_c")
    assert tuples["pose_b"].abs().max() <= LateralConfig().max_tilt_rad + 1e-9
    for row in tilted.iter_rows(named=True):
        commanded = Pose(*(row[f"pose_{k}"] for k in "xyzabc"))
        executed = Pose(*(row[f"executed_pose_{k}"] for k in "xyzabc"))
        if not row["collision"]:
            assert PoseError.between(commanded, executed).rotation_rad < math.radians(0.5)


@pytest.mark.parametrize(("task", "policy"), [("shift", "random"), ("grasp", "oracle")])
def test_tasks_and_policies_without_a_6dof_form_refuse_the_lateral_hinges(tmp_path, task, policy):
    config = CellConfig(num_objects=4, lateral_hinges=True)
    with pytest.raises(ValueError, match="lateral hinges"):
        validate(CollectJob(config, 4, 0, tmp_path / "out", task=task, policy=policy), force=False)


def test_a_planar_first_round_keeps_its_free_grasps_planar_and_says_so_in_its_logs(tmp_path):
    config = CellConfig(num_objects=20, lateral_hinges=True)
    path = tmp_path / "planar_first.mcap"
    shard = ShardSpec(0, 12, 3, path, policy="random", lateral="planar_first")
    assert run_shard(config, shard).attempts == 12
    log = msg.read_log(path)
    poses = [m.data["pose"] for m in log.messages if m.topic == msg.ACTION_TOPIC]
    planar = [p for p in poses if p["b"] == 0 and p["c"] == 0]
    assert len(poses) == 12 and len(planar) >= 6, poses
    assert log.metadata["run"]["lateral"] == "planar_first"
    with pytest.raises(ValueError, match="unknown lateral completion 'tilted'"):
        validate(CollectJob(config, 4, 0, tmp_path / "a", lateral="tilted"), force=False)
    with pytest.raises(ValueError, match="needs a cell with lateral hinges"):
        validate(CollectJob(CellConfig(), 4, 0, tmp_path / "b", lateral="planar_first"), False)


def test_the_model_based_collision_check_agrees_with_the_cell():
    """5.3.3's check (pipeline.collision_check) predicts what the cell's approach meets: next
    to a wall with short fingers, tilts towards the wall collide and away do not; over a box,
    a finger landing on it collides, a grasp around it does not."""
    config = CellConfig(num_objects=1, lateral_hinges=True, finger_length_m=0.05)
    hand = gripper_model(config)
    cell = Cell(config, [box_spec()])
    y_wall = config.bin_inner_m[1] / 2 - 0.045
    place_object(cell, 0, "bin_a", (-0.04, -0.04))
    try:
        start = cell.snapshot()
        depth, _ = cell.render("bin_a", color=False)
        camera = cell.camera_of("bin_a")
        poses = [
            (Pose(0.0, y_wall, 0.02, 0.0, -0.5, 0.0), 0.05),  # the palm towards the +y wall
            (Pose(0.0, y_wall, 0.02, 0.0, 0.3, 0.0), 0.05),  # away from it
            (Pose(-0.04, -0.04, 0.02, 0.0), 0.07),  # around the box (4 cm)
            (Pose(-0.02, -0.04, 0.02, 0.0), 0.05),  # the left finger onto the box
        ]
        for pose, width in poses:
            cell.restore(start)
            predicted = collides(depth, camera, pose, width, hand)
            met = grasp(cell, "bin_a", pose, width, "bin_b").collision
            assert predicted == met, (pose, predicted, met)
        assert [collides(depth, camera, p, w, hand) for p, w in poses] == [True, False, False, True]
    finally:
        cell.close()
