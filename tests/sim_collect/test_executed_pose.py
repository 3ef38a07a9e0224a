"""The cell executes what it is told: every rotation, across the whole bin, every primitive.

The fingers' own geometry (the line through both pads) is measured, not only the joint
reading, so a joint that saturates or a frame that is off shows up here. A gripper whose yaw
hinge compiled to +-0.11 rad (MjSpec reads degrees by default) once passed every other test.
"""

import math

import mujoco
import numpy as np
import pytest

from pipeline.convert import POSE_TOLERANCE_M, POSE_TOLERANCE_RAD
from pipeline.geometry import (
    NUM_ROTATIONS,
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    Pose,
    PoseError,
    rotation_index_to_angle,
    wrap_gripper_angle,
)
from pipeline.grasp_height import jaws_inside_bin
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.primitives import grasp, place, shift
from sim_collect.scene import FINGER_JOINTS, GRIPPER_JOINTS


@pytest.fixture(scope="module")
def empty_cell():
    cell = Cell(CellConfig(num_objects=0), [])
    yield cell
    cell.close()


def pad_line_angle(cell: Cell) -> float:
    """World yaw of the closing direction: the line from the left to the right finger pad."""
    left, right = (cell.data.geom_xpos[cell.model.geom(f"{j}_pad").id] for j in FINGER_JOINTS)
    d = right - left
    return math.atan2(d[1], d[0])


def test_every_joint_compiles_to_the_range_it_was_given_in_radians(empty_cell):
    m = empty_cell.model
    np.testing.assert_allclose(m.joint("gripper_yaw").range, [-2 * math.pi, 2 * math.pi])
    for name in GRIPPER_JOINTS[:3] + FINGER_JOINTS:
        assert m.jnt_type[m.joint(name).id] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(m.joint(FINGER_JOINTS[0]).range, [0.0, 0.0435])


def reachable_positions(cell: Cell, a: float, width_m: float) -> list[tuple[float, float]]:
    """Positions of a 6 x 5 grid over the bin's inner floor where the open jaws at yaw ``a``
    fit inside the walls (else the fingertips land on a wall, as they should)."""
    length, width, _ = cell.config.bin_inner_m
    margin = 0.015
    xs, ys = np.meshgrid(
        np.linspace(-length / 2 + margin, length / 2 - margin, 6),
        np.linspace(-width / 2 + margin, width / 2 - margin, 5),
    )
    fits = jaws_inside_bin(xs, ys, a, width_m, cell.config.bin)
    return list(zip(xs[fits].tolist(), ys[fits].tolist(), strict=True))


@pytest.mark.parametrize("scene", ["bin_a", "bin_b"])
def test_a_grasp_at_every_rotation_across_the_bin_is_executed_as_commanded(empty_cell, scene):
    cell = empty_cell
    widths = cell.config.grasp_widths_m
    spread = []
    for index in range(NUM_ROTATIONS):
        a = rotation_index_to_angle(index)
        width = widths[index % len(widths)]
        positions = reachable_positions(cell, a, width)
        x, y = positions[(7 * index) % len(positions)]
        spread.append((x, y))
        commanded = Pose(x, y, 0.02, a)
        result = grasp(cell, scene, commanded, width, "bin_a")
        error = PoseError.between(commanded, result.executed_pose)
        assert not result.collision, (index, commanded)
        assert error.planar_m < 1e-3, (index, error)
        assert abs(error.rise_m) < 1e-3, (index, error)
        assert error.rotation_rad < math.radians(0.5), (index, error)
        assert not error.exceeds(POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, stopped_on_contact=False)
        # The fingers themselves (not just the joint) turned with the command.
        assert abs(wrap_gripper_angle(pad_line_angle(cell) - a)) < math.radians(0.5), index
    xs, ys = np.array(spread).T
    assert np.ptp(xs) > 0.15 and np.ptp(ys) > 0.06, "the poses cover the bin"


@pytest.mark.parametrize("direction", SHIFT_DIRECTIONS)
def test_a_shift_starts_where_and_at_the_yaw_it_was_commanded(empty_cell, direction):
    cell = empty_cell
    for index in (0, 7, 13, 19):
        a = rotation_index_to_angle(index)
        commanded = Pose(0.03 * (index % 3 - 1), -0.02, SHIFT_HEIGHT_M, a)
        result = shift(cell, "bin_a", commanded, direction)
        error = PoseError.between(commanded, result.executed_pose)
        assert error.planar_m < 1e-3 and abs(error.rise_m) < 1e-3, (index, error)
        assert error.rotation_rad < math.radians(0.5), (index, error)
        assert abs(wrap_gripper_angle(pad_line_angle(cell) - a)) < math.radians(0.5)


def test_a_place_opens_where_it_was_commanded(empty_cell):
    cell = empty_cell
    for index in (2, 11, 17):
        a = rotation_index_to_angle(index)
        commanded = Pose(-0.04 + 0.01 * (index % 3), 0.0, 0.03, a)
        result = place(cell, "bin_b", commanded)
        error = PoseError.between(commanded, result.executed_pose)
        assert not result.collision
        assert error.planar_m < 1e-3 and abs(error.rise_m) < 1e-3, (index, error)
        assert error.rotation_rad < math.radians(0.5), (index, error)


def test_pose_error_flags_a_yaw_off_by_more_than_3_degrees_under_the_jaw_symmetry():
    commanded = Pose(0.0, 0.0, 0.02, 1.4)
    turned = Pose(0.0, 0.0, 0.02, 1.4 - math.pi + math.radians(2))
    assert not PoseError.between(commanded, turned).exceeds(0.005, math.radians(3), False)
    clipped = Pose(0.0, 0.0, 0.02, 0.143)
    assert PoseError.between(commanded, clipped).exceeds(0.005, math.radians(3), False)
    stopped_high = Pose(0.0, 0.0, 0.05, 1.4)
    assert not PoseError.between(commanded, stopped_high).exceeds(0.005, 1.0, True)
    assert PoseError.between(commanded, stopped_high).exceeds(0.005, 1.0, False)
    off = Pose(0.006, 0.0, 0.02, 1.4)
    assert PoseError.between(commanded, off).exceeds(0.005, 1.0, True)
