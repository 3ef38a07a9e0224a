"""The oracle's shift: where the simulator's ground truth would push an object (SIMULATION ONLY).

Like :mod:`sim_collect.oracle`, it reads true object poses (never available on a real cell),
so what it does is never an input of learning; the shift evaluation
(:class:`sim_collect.tasks.shift.trials.OracleShiftStep`) uses it for the cell's ceiling: grasp
with the grasp oracle, and shift what no grasp can take.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.geometry import (
    NUM_ROTATIONS,
    SHIFT_DIRECTIONS,
    Pose,
    rot_z,
    rotation_index_to_angle,
    shift_offset_local,
)
from pipeline.grasp_height import FLOOR_CLEARANCE_M
from sim_collect.cell import Cell

SHIFT_PRESS_M = 0.01
"""The oracle's shift aims the closed fingers this far below the object's top: the guarded
approach stops where they touch it, and the push drags it from there."""


@dataclass(frozen=True)
class ShiftCandidate:
    """One oracle shift (:func:`sim_collect.primitives.shift`): pose in the bin frame (metres,
    radians) and direction (:data:`~pipeline.geometry.SHIFT_DIRECTIONS`)."""

    object_index: int
    pose: Pose
    direction: str


def plan_shift(
    cell: Cell, scene: str, index: int, num_rotations: int = NUM_ROTATIONS
) -> ShiftCandidate:
    """Shift object ``index`` of ``scene`` towards the bin's centre, away from its walls.

    The thesis' shift (section 5.4) moves an object that cannot be grasped where it lies, in a
    corner or against a wall, to where it can. The closed fingers land on the object's top
    (``SHIFT_PRESS_M`` below it, over the centre of its box) and push 30 mm; of the
    ``num_rotations`` gripper angles and the four directions, the pair whose push points
    most nearly at the bin's centre is chosen.
    """
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, cell.object_quaternions()[index])
    lo, hi = cell.object_extents(index, rotation.reshape(3, 3))
    centre = cell.object_positions()[index] - cell.layout.bin_origin(scene) + (lo + hi) / 2
    toward = -centre[:2]
    norm = float(np.hypot(*toward))
    toward = toward / norm if norm > 1e-6 else np.array([1.0, 0.0])
    best, best_cos = None, -np.inf
    for k in range(num_rotations):
        angle = rotation_index_to_angle(k, num_rotations)
        for direction in SHIFT_DIRECTIONS:
            push = rot_z(angle)[:2, :2] @ np.asarray(shift_offset_local(direction))
            cos = float(push @ toward / np.hypot(*push))
            if cos > best_cos:
                best, best_cos = (angle, direction), cos
    top = float(centre[2] + (hi[2] - lo[2]) / 2)
    z = max(top - SHIFT_PRESS_M, FLOOR_CLEARANCE_M)
    angle, direction = best
    return ShiftCandidate(index, Pose(float(centre[0]), float(centre[1]), z, angle), direction)
