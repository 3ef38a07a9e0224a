"""The grasp, shift and approach primitives on a single box in the real MuJoCo cell."""

import numpy as np
import pytest

from pipeline.geometry import SHIFT_DIRECTIONS, SHIFT_HEIGHT_M, Pose, rot_z, shift_offset_local
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.primitives import grasp, place, shift
from tests.sim_collect.conftest import BOX_HALF_M, box_spec, place_object


def test_box_under_gripper_is_grasped_lifted_and_dropped(box_cell):
    result = grasp(box_cell, "bin_a", Pose(0.0, 0.0, 0.015, 0.3), 0.07, "bin_b")
    assert result.grasp_success
    assert result.reward == 1.0
    assert result.held_object_ids == [0]
    assert 2 * BOX_HALF_M - 0.004 < result.final_gripper_width_m < 2 * BOX_HALF_M + 0.004
    assert set(result.durations_s) >= {"approach", "descend", "close", "lift", "transfer"}
    assert all(d > 0 for d in result.durations_s.values())
    box_cell.settle()
    assert box_cell.scene_of_objects() == ["bin_b"]


@pytest.mark.parametrize("width_m", [0.05, 0.07])
def test_a_released_object_leaves_the_hand_before_the_next_grasp(box_cell, width_m):
    # Regression: the finger command ran on towards 0 while the box held the fingers apart,
    # so the release ramped back from there, stalled and ended with the box still clamped;
    # the next narrow grasp then "succeeded" on the box already in the hand.
    first = grasp(box_cell, "bin_a", Pose(0.0, 0.0, 0.015, 0.3), width_m, "bin_b")
    assert first.grasp_success
    assert box_cell.held_objects() == []
    assert box_cell.gripper_width() > 0.08
    again = grasp(box_cell, "bin_a", Pose(0.05, 0.03, 0.01, 0.0), 0.025, "bin_b")
    assert not again.grasp_success


def test_grasp_in_empty_space_fails(box_cell):
    result = grasp(box_cell, "bin_a", Pose(0.08, 0.04, 0.01, 0.0), 0.05, "bin_b")
    assert not result.grasp_success
    assert result.reward == 0.0
    assert result.final_gripper_width_m < 0.003
    assert box_cell.scene_of_objects() == ["bin_a"]


def test_grasp_too_narrow_for_the_box_hits_it_and_fails(box_cell):
    result = grasp(box_cell, "bin_a", Pose(0.0, 0.0, 0.015, 0.0), 0.025, "bin_b")
    assert result.collision
    assert not result.grasp_success


def test_guarded_approach_stops_on_contact_and_ends_above_the_object(box_cell):
    cell = box_cell
    cell.actuate_fingers(0.0)
    origin = cell.layout.bin_origin("bin_a")
    top = origin[2] + 2 * BOX_HALF_M
    above = cell.world_target("bin_a", Pose(0.0, 0.0, 2 * BOX_HALF_M + 0.05))
    cell.move(above)
    outcome = cell.move(
        cell.world_target("bin_a", Pose(0.0, 0.0, 0.005)),
        guard_force_n=cell.config.force_stop_n,
    )
    assert outcome.force_stop
    assert outcome.peak_force_n > cell.config.force_stop_n
    z = cell.gripper_position()[2]
    assert top < z < top + 0.006
    cell.wait(0.1)
    assert cell.wrist_force_magnitude() < cell.config.force_stop_n
    assert abs(cell.object_positions()[0][2] - (origin[2] + BOX_HALF_M)) < 0.002


def test_unguarded_free_motion_is_not_stopped(box_cell):
    outcome = box_cell.move(box_cell.world_target("bin_a", Pose(0.05, 0.03, 0.15)))
    assert not outcome.force_stop
    np.testing.assert_allclose(box_cell.gripper_position()[:2], [0.05, -0.15 + 0.03], atol=2e-3)


def test_shift_moves_the_box_about_30mm_along_gripper_x():
    cell = Cell(CellConfig(num_objects=1), [box_spec()])
    place_object(cell, 0, "bin_a", xy=(-0.04, 0.0))
    before = cell.object_positions()[0].copy()
    # Fingers closed, set down left of the box, pushed 30 mm along +x of the gripper.
    result = shift(cell, "bin_a", Pose(-0.04 - BOX_HALF_M - 0.012, 0.0, 0.01, 0.0), "+x")
    cell.settle()
    moved = cell.object_positions()[0] - before
    assert not result.grasp_success
    assert 0.01 < moved[0] < 0.035
    assert abs(moved[1]) < 0.008
    cell.close()


SHIFT_ROTATION_RAD = 0.5
SHIFT_GAP_M = 0.005
SHIFT_CUBE_HALF_M = 0.025
"""A 5 cm cube of 62 g: pushed by either face of the closed fingers it slides on the bin floor
(a bin friction above ~0.8 against the pads' 1.2 wedges it and trips the 14 N stop)."""
CLOSED_FINGERS_HALF_M = 0.01
"""Half side of the closed fingers' square footprint in the gripper frame."""


@pytest.mark.parametrize("direction", SHIFT_DIRECTIONS)
def test_shift_pushes_the_box_along_its_direction_in_the_rotated_gripper_frame(direction):
    a = SHIFT_ROTATION_RAD
    dx, dy = shift_offset_local(direction)
    push = (rot_z(a) @ [dx, dy, 0.0])[:2]
    unit = push / np.linalg.norm(push)
    cell = Cell(CellConfig(num_objects=1), [box_spec(SHIFT_CUBE_HALF_M)])
    # The box is turned with the gripper, so the push meets one face square on.
    place_object(cell, 0, "bin_a", yaw=a)
    before = cell.object_positions()[0].copy()
    # The closed fingers go down SHIFT_GAP_M beside the face the shift pushes.
    start = -unit * (SHIFT_CUBE_HALF_M + CLOSED_FINGERS_HALF_M + SHIFT_GAP_M)
    pose = Pose(start[0], start[1], SHIFT_HEIGHT_M, a)

    opposite = SHIFT_DIRECTIONS[(SHIFT_DIRECTIONS.index(direction) + 2) % 4]
    away = shift(cell, "bin_a", pose, opposite)
    cell.settle()
    assert not away.collision
    assert np.linalg.norm(cell.object_positions()[0] - before) < 0.001

    result = shift(cell, "bin_a", pose, direction)
    cell.settle()
    moved = (cell.object_positions()[0] - before)[:2]
    along = float(moved @ unit)
    angle = np.degrees(np.arccos(np.clip(along / np.linalg.norm(moved), -1.0, 1.0)))
    assert not result.grasp_success
    assert set(result.durations_s) >= {"preshape", "approach", "descend", "shift", "lift"}
    assert 0.01 < along < 0.035
    assert angle < 5.0
    assert cell.scene_of_objects() == ["bin_a"]
    cell.close()


def test_shift_rejects_an_unknown_direction(box_cell):
    for direction in ("x", "y", "+z", "x+"):
        with pytest.raises(ValueError, match="shift direction"):
            shift(box_cell, "bin_a", Pose(0.05, 0.0, SHIFT_HEIGHT_M), direction)


def test_a_shift_landing_on_a_block_in_a_corner_drags_it_out():
    """The closed fingers land on the block's top and keep the contact (shift_retract_m = 0),
    so the sideways motion drags the block 2-3.5 cm away from both walls."""
    config = CellConfig(object_set="blocks", num_objects=1, bin_inner_m=(0.28, 0.18, 0.09))
    rng = np.random.default_rng(1)
    cell = Cell(config, [box_spec(0.02)])
    assert cell.arrange_objects([0], "bin_a", rng, {"corner": 1}) == ["corner"]
    origin = cell.layout.bin_origin("bin_a")
    before = cell.object_positions()[0] - origin
    away = -np.sign(before[:2]) / np.sqrt(2)  # towards the bin's centre
    a = float(np.arctan2(away[1], away[0]))
    land = before[:2] - away * 0.01  # on the top, 1 cm towards the corner
    # +x at a in [-pi/2, pi/2], or -x at a - pi: the same push
    direction, a = ("+x", a) if abs(a) <= np.pi / 2 else ("-x", a - np.sign(a) * np.pi)
    result = shift(cell, "bin_a", Pose(land[0], land[1], SHIFT_HEIGHT_M, a), direction)
    cell.settle()
    moved = float((cell.object_positions()[0] - origin - before)[:2] @ away)
    assert result.collision  # it landed on the block
    assert 0.02 < moved < 0.035
    cell.close()


def _hand_offset_m(cell: Cell, index: int = 0) -> np.ndarray:
    """(along the closing direction, across it) of an object's centre from the TCP, metres."""
    x, y, _, yaw = cell.gripper_position()
    d = cell.object_positions()[index][:2] - (x, y)
    return rot_z(-yaw)[:2, :2] @ d


def _yaw(cell: Cell, index: int = 0) -> float:
    w, _, _, z = cell.object_quaternions()[index]
    return float(2 * np.arctan2(z, w))


def test_a_carried_object_stays_centred_between_the_coupled_fingers(box_cell):
    """Regression: each finger was its own force-limited servo, so closed on an object both
    sat at their limit, nothing held the pair centred, and the carried box slid with both
    fingers along the closing direction (5-9 mm during the transfer, back by up to 11 mm when
    it touched down): a pick-and-place missed by that much."""
    result = grasp(box_cell, "bin_a", Pose(0.0, 0.0, 0.015, 0.3), 0.07, "bin_b", release=False)
    assert result.grasp_success and box_cell.held_objects() == [0]
    left, right = box_cell.data.qpos[box_cell._finger_qpos]
    assert abs(left - right) < 5e-4
    assert np.all(np.abs(_hand_offset_m(box_cell)) < 5e-4)
    place(box_cell, "bin_b", Pose(0.03, -0.02, 0.0, 0.3))
    box_cell.settle()
    origin = box_cell.layout.bin_origin("bin_b")
    np.testing.assert_allclose(
        box_cell.object_positions()[0][:2] - origin[:2], [0.03, -0.02], atol=1e-3
    )


def test_a_pick_and_place_turns_the_object_by_the_place_angle_minus_the_grasp_angle(box_cell):
    """With ``exact_yaw`` the grasp and the place turn the hand to their own angles, not to
    the nearest equivalent under pi: the object turns by the difference (here 2.2 rad; the
    nearest equivalent turned it by 2.2 - pi)."""
    place_object(box_cell, 0, "bin_a", yaw=-1.0)  # square to the jaws: closing does not turn it
    before = _yaw(box_cell)
    result = grasp(
        box_cell, "bin_a", Pose(0.0, 0.0, 0.015, -1.0), 0.07, "bin_b", release=False, exact_yaw=True
    )
    assert result.grasp_success
    assert result.executed_pose.a == pytest.approx(-1.0, abs=0.01)
    placed = place(box_cell, "bin_b", Pose(0.0, 0.0, 0.0, 1.2))
    assert placed.executed_pose.a == pytest.approx(1.2, abs=0.01)
    box_cell.settle()
    turn = np.angle(np.exp(1j * (_yaw(box_cell) - before)))
    assert turn == pytest.approx(2.2, abs=0.03)


def _free_guarded_peaks(config: CellConfig) -> list[float]:
    """Peak wrist force of guarded descents through free space (no contact), tilted on a cell
    with lateral hinges: straight along the finger axis, as a tilted grasp approaches."""
    cell = Cell(config, [])
    tilts = [(0.3, -0.2), (-0.25, 0.3)] if config.lateral_hinges else [(0.0, 0.0), (0.0, 0.0)]
    peaks = []
    for (b, c), (x, a) in zip(tilts, [(0.03, 0.4), (-0.03, -1.1)], strict=True):
        cell.move(cell.world_target("bin_a", Pose(x, 0.0, 0.15, a, b, c)))
        outcome = cell.move(
            cell.world_target("bin_a", Pose(x, 0.0, 0.10, a, b, c)),
            guard_force_n=1e6,
            straight=config.lateral_hinges,
        )
        assert cell.data.ncon == 0
        peaks.append(outcome.peak_force_n)
    return peaks


@pytest.mark.parametrize("lateral_hinges", [False, True])
def test_the_measured_acceleration_takes_the_inertia_out_of_the_wrist_force(lateral_hinges):
    """The hand's servos lag the commanded acceleration: the commanded compensation reads
    several newtons (half the guard's threshold) in free space, the measured one a fraction."""
    commanded = _free_guarded_peaks(CellConfig(num_objects=0, lateral_hinges=lateral_hinges))
    measured = _free_guarded_peaks(
        CellConfig(num_objects=0, lateral_hinges=lateral_hinges, force_compensation="measured")
    )
    assert min(commanded) > 2.5
    assert max(measured) < 1.5


def test_the_measured_compensation_still_stops_on_contact_above_the_object():
    config = CellConfig(num_objects=1, force_compensation="measured")
    cell = Cell(config, [box_spec()])
    place_object(cell, 0, "bin_a")
    top = cell.layout.bin_origin("bin_a")[2] + 2 * BOX_HALF_M
    cell.actuate_fingers(0.0)
    cell.move(cell.world_target("bin_a", Pose(0.0, 0.0, 2 * BOX_HALF_M + 0.05)))
    outcome = cell.move(
        cell.world_target("bin_a", Pose(0.0, 0.0, 0.005)), guard_force_n=config.force_stop_n
    )
    assert outcome.force_stop
    assert top < cell.gripper_position()[2] < top + 0.006
    cell.wait(0.1)
    assert cell.wrist_force_magnitude() < 1.0


def test_an_unknown_force_compensation_is_refused():
    with pytest.raises(ValueError, match="force_compensation"):
        CellConfig(force_compensation="estimated")
