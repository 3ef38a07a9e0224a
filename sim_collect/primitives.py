"""Manipulation primitives of the cell: grasp (section 5.1.1), shift (5.4) and place (6.2).

Each primitive is a short sequence of Ruckig motions and gripper actions run on a
:class:`~sim_collect.cell.Cell`, returning what happened with the simulated duration of every
phase. Poses are in the bin frame of the scene the primitive acts in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.geometry import SHIFT_DIRECTIONS, Pose, shift_offset_local
from sim_collect.cell import Cell


@dataclass
class PrimitiveResult:
    """Outcome of one primitive; ``reward`` follows the primitive's own definition.

    ``final_gripper_width_m`` is the opening after the gripper closed (grasp) or at the end.
    ``executed_pose`` is the measured TCP pose in the action's bin frame where the primitive
    acted: when the fingers start to close (grasp), when the sideways push starts (shift), when
    the fingers open (place); compared with the commanded pose by ``pipeline.convert``.
    """

    reward: float
    grasp_success: bool
    collision: bool
    final_gripper_width_m: float
    held_object_ids: list[int]
    durations_s: dict[str, float] = field(default_factory=dict)
    flags: list[str] = field(default_factory=list)
    executed_pose: Pose | None = None
    held_slip_m: float | None = None
    """Sim-only: how far the held object moved relative to the hand during the transfer."""
    object_image_time_ns: int | None = None
    """Semantic grasping: log time of the object image taken of the grasped object."""

    @property
    def duration_s(self) -> float:
        return float(sum(self.durations_s.values()))


def _approach(
    cell: Cell,
    scene: str,
    pose: Pose,
    durations: dict[str, float],
    retract_m: float | None = None,
    exact_yaw: bool = False,
) -> bool:
    """Move above the pose, then approach it along its finger axis (-z of the gripper frame:
    straight down for a planar pose), guarded. Returns True on a force stop.

    A tilted pose (b or c not 0; a cell with lateral hinges) turns the hand to its orientation
    over the bin's centre at the safe height, moves at that height onto its finger axis, and
    comes down that axis in a straight line, fast to the start of the approach and guarded
    from there (section 5.2). Coming in along the axis keeps the tilted fingers off the walls
    and objects the lateral controller turned them away from: a diagonal move to the start of
    the approach hit something on 15 of 289 adapted random grasps (flagged ``pose_error``),
    along the axis on none of 283 (measured, 20 objects).
    ``retract_m``: where to stay above the contact after a force stop (default: the config's);
    ``exact_yaw``: turn to ``pose.a`` itself, not its nearest equivalent under pi
    (:meth:`Cell.world_target`).
    """
    above = pose.translated_local(dz=cell.config.approach_distance_m)
    home = cell.home_target(scene)
    position = cell.trajectory.position
    if np.linalg.norm(position[:2] - home[:2]) > 1e-3:
        # Come in over the bin, not through its walls.
        lifted = position.copy()
        lifted[2] = max(position[2], home[2])
        over_bin = lifted.copy()
        over_bin[:3] = home[:3]
        durations["return"] = cell.move(lifted).duration_s + cell.move(over_bin).duration_s
    above_target = cell.world_target(scene, above, exact_yaw)
    target = cell.world_target(scene, pose, exact_yaw)
    if not np.allclose(cell.trajectory.position[4:], above_target[4:]):
        turned = cell.trajectory.position
        turned[3:] = above_target[3:]
        durations["turn"] = cell.move(turned).duration_s
    if pose.is_planar:
        durations["approach"] = cell.move(above_target).duration_s
    else:
        axis = (above_target[:3] - target[:3]) / cell.config.approach_distance_m
        on_axis = above_target.copy()
        on_axis[:3] += max(0.0, (home[2] - above_target[2]) / axis[2]) * axis
        durations["approach"] = (
            cell.move(on_axis).duration_s + cell.move(above_target, straight=True).duration_s
        )
    outcome = cell.move(
        target,
        guard_force_n=cell.config.force_stop_n,
        retract_m=retract_m,
        straight=not pose.is_planar,
    )
    durations["descend"] = outcome.duration_s
    return outcome.force_stop


def _lift_out(cell: Cell, scene: str, durations: dict[str, float], key: str = "lift") -> None:
    lifted = cell.trajectory.position
    lifted[2] = cell.home_target(scene)[2]
    durations[key] = cell.move(lifted).duration_s


def grasp(
    cell: Cell,
    scene: str,
    pose: Pose,
    width_m: float,
    drop_scene: str,
    release: bool = True,
    exact_yaw: bool = False,
) -> PrimitiveResult:
    """Grasp at ``pose`` with pre-shaped ``width_m``; on success drop into ``drop_scene``.

    Reward (eq. 5.1) is 1 if an object is detected by the finger width after closing, lifted,
    moved above ``drop_scene`` and still held there; then it is dropped there, or with
    ``release=False`` kept in the hand (to be set down by :func:`place`).

    ``exact_yaw``: the hand turns to ``pose.a`` itself rather than its nearest equivalent
    under pi (:meth:`Cell.world_target`). The grasp of a pick-and-place needs it: the place
    turns to its own angle exactly, and the object then turns by the place angle minus the
    grasp angle, as the two image windows imply. With the nearest equivalent, one of the two
    could end pi off: the object turned by pi from what was commanded (a chiral shape then
    lies the wrong way round, an off-centre grasp's object on the other side of the TCP).
    """
    durations: dict[str, float] = {}
    durations["preshape"] = cell.actuate_fingers(width_m)
    collision = _approach(cell, scene, pose, durations, exact_yaw=exact_yaw)
    executed = cell.tcp_pose(scene)
    durations["close"] = cell.actuate_fingers(0.0)
    final_width = cell.gripper_width()
    detected = final_width > cell.config.detect_width_m
    _lift_out(cell, scene, durations)
    success = False
    held: list[int] = []
    slip = None
    if detected:
        # Carried over the drop bin at the grasp's yaw, the hand level again.
        target = cell.home_target(drop_scene)
        target[3] = cell.trajectory.position[3]
        lifted = cell.held_objects()
        before = cell.object_positions()[lifted] - cell.gripper_position()[:3]
        durations["transfer"] = cell.move(target).duration_s
        held = cell.held_objects()
        success = cell.gripper_width() > cell.config.detect_width_m and bool(held)
        if success and held == lifted:
            after = cell.object_positions()[held] - cell.gripper_position()[:3]
            slip = float(np.max(np.linalg.norm(after - before, axis=1)))
        if release or not success:
            durations["release"] = cell.actuate_fingers(max(cell.config.grasp_widths_m))
    return PrimitiveResult(
        reward=1.0 if success else 0.0,
        grasp_success=success,
        collision=collision,
        final_gripper_width_m=final_width,
        held_object_ids=held,
        durations_s=durations,
        executed_pose=executed,
        held_slip_m=slip,
    )


def shift(cell: Cell, scene: str, pose: Pose, direction: str) -> PrimitiveResult:
    """Close the fingers, approach ``pose`` guarded, then push 30 mm along ``direction``.

    The thesis (section 5.4) has two shift primitives, 30 mm along +x or +y of the gripper
    frame, over a full turn of gripper rotations. The closed gripper is symmetric under pi
    (+x at alpha + pi is -x at alpha), so here they are folded into the four directions of
    :data:`~pipeline.geometry.SHIFT_DIRECTIONS` (``"+x"``, ``"+y"``, ``"-x"``, ``"-y"``,
    offsets by :func:`~pipeline.geometry.shift_offset_local`) at the grasp rotations. The
    approach along -z stops on a collision and keeps the contact
    (``cell.config.shift_retract_m``), so a shift that lands on an object drags it; the
    sideways motion runs at the height reached and stops on a wrist force above
    ``cell.config.shift_force_stop_n``; then the gripper lifts out of the bin.

    The shift reward (eq. 5.10) needs the grasp model and is derived offline; here the reward
    is 0 and the images before and after carry the outcome. Raises ValueError for an unknown
    direction.
    """
    if direction not in SHIFT_DIRECTIONS:
        raise ValueError(f"shift direction must be one of {SHIFT_DIRECTIONS}, got {direction!r}")
    if not pose.is_planar:
        raise ValueError(f"a shift is planar (b = c = 0), got {pose}")
    dx, dy = shift_offset_local(direction)
    durations: dict[str, float] = {"preshape": cell.actuate_fingers(0.0)}
    collision = _approach(cell, scene, pose, durations, cell.config.shift_retract_m)
    start = cell.trajectory.position
    executed = cell.tcp_pose(scene)
    local = pose.translated_local(dx=dx, dy=dy)
    target = cell.world_target(scene, local)
    target[2] = start[2]
    outcome = cell.move(target, guard_force_n=cell.config.shift_force_stop_n)
    durations["shift"] = outcome.duration_s
    _lift_out(cell, scene, durations)
    return PrimitiveResult(
        reward=0.0,
        grasp_success=False,
        collision=collision or outcome.force_stop,
        final_gripper_width_m=cell.gripper_width(),
        held_object_ids=[],
        durations_s=durations,
        executed_pose=executed,
    )


def place(cell: Cell, scene: str, pose: Pose) -> PrimitiveResult:
    """Approach ``pose`` guarded with the object held, open the fingers and retreat (6.2).

    The hand turns to ``pose.a`` exactly (an object in the hand is not symmetric under pi):
    after a grasp with ``exact_yaw`` the object turns by ``pose.a`` minus the grasp's angle.
    """
    durations: dict[str, float] = {}
    held = cell.held_objects()
    collision = _approach(cell, scene, pose, durations, exact_yaw=True)
    executed = cell.tcp_pose(scene)
    durations["open"] = cell.actuate_fingers(max(cell.config.grasp_widths_m))
    _lift_out(cell, scene, durations)
    return PrimitiveResult(
        reward=0.0,
        grasp_success=False,
        collision=collision,
        final_gripper_width_m=cell.gripper_width(),
        held_object_ids=held,
        durations_s=durations,
        executed_pose=executed,
    )
