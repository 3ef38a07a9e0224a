"""The model-based collision check of 6-DoF grasping (thesis section 5.3.3, Table 5.7).

"A model-based check finds collisions as intersections between a bounding box of the gripper
and the point cloud. In case of a predicted collision, the next best possible grasp is
selected in an iterative manner." The gripper is boxes in its own frame (TCP at the origin,
x the closing direction, y along the pads' width, z up the fingers;
:class:`pipeline.adaptive.GripperModel`): the two fingers at the pre-shaped width from
:data:`pipeline.adaptive.FINGER_CHECK_FROM_M` above their tips (the tips themselves are meant
to reach the object) up to the palm, and the palm above them. The depth image seen from above
is a height field: everything under a surface point is solid, so a box collides when a point
of it lies below the surface at its (x, y) by more than the clearance. Each box is sampled on
a grid of at most :data:`SAMPLE_STEP_M` spacing.
"""

from __future__ import annotations

import numpy as np

from pipeline.adaptive import FINGER_CHECK_FROM_M, GripperModel
from pipeline.geometry import OrthographicCamera, Pose

SAMPLE_STEP_M = 0.004
"""Largest spacing of the points sampled in each box."""
CLEARANCE_M = 0.002
"""A box point counts as inside the scene when it is this far below the surface."""


def gripper_boxes(gripper: GripperModel, width_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(centre (3,), half extents (3,)) of the fingers and the palm in the gripper frame,
    metres, with the jaws pre-shaped to ``width_m``."""
    lower = FINGER_CHECK_FROM_M
    finger_half = np.array(
        [
            gripper.finger_thickness_m / 2,
            gripper.finger_width_m / 2,
            (gripper.finger_length_m - lower) / 2,
        ]
    )
    finger_z = (lower + gripper.finger_length_m) / 2
    offset = width_m / 2 + gripper.finger_thickness_m / 2
    palm_half = np.array([gripper.palm_length_m, gripper.palm_width_m, gripper.palm_height_m]) / 2
    palm = np.array([0.0, 0.0, gripper.finger_length_m + gripper.palm_height_m / 2])
    return [
        (np.array([-offset, 0.0, finger_z]), finger_half),
        (np.array([offset, 0.0, finger_z]), finger_half),
        (palm, palm_half),
    ]


def _box_points(centre: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(K, 3) grid points filling a box, corners and faces included."""
    axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / SAMPLE_STEP_M)) + 1)) for h in half]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return centre + grid


def collides(
    depth: np.ndarray,
    camera: OrthographicCamera,
    pose: Pose,
    width_m: float,
    gripper: GripperModel,
    clearance_m: float = CLEARANCE_M,
) -> bool:
    """Whether the gripper at ``pose`` (bin frame; jaws at ``width_m``) reaches into the scene
    of ``depth`` ((H, W) float32 metres of ``camera``, NaN: no depth, taken as free). Points
    outside the image are free (the camera covers the bin and its walls)."""
    heights = camera.depth_to_z(depth)
    rotation = pose.rotation_matrix()
    origin = np.array([pose.x, pose.y, pose.z])
    points = np.concatenate([_box_points(c, h) for c, h in gripper_boxes(gripper, width_m)])
    world = points @ rotation.T + origin  # (K, 3) bin frame
    u, v = camera.xy_to_pixel(world[:, 0], world[:, 1])
    col, row = np.rint(u).astype(int), np.rint(v).astype(int)
    inside = (col >= 0) & (col < camera.width_px) & (row >= 0) & (row < camera.height_px)
    surface = np.full(len(world), -np.inf)
    surface[inside] = heights[row[inside], col[inside]]
    with np.errstate(invalid="ignore"):
        return bool(np.any(world[:, 2] < np.nan_to_num(surface, nan=-np.inf) - clearance_m))
