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

from pipeline.adaptive import FINGER_CHECK_FROM_M, GripperModel, fingertip_drop
from pipeline.geometry import OrthographicCamera, Pose

SAMPLE_STEP_M = 0.004
"""Largest spacing of the points sampled in each box."""
CLEARANCE_M = 0.002
"""A box point counts as inside the scene when it is this far below the surface."""
SEARCH_TILTS_RAD = (0.0, -0.1, 0.1, -0.2, 0.2, -0.3, 0.3, -0.4, 0.4, -0.5, 0.5)
"""The lateral angles b and c (radians) :func:`clear_tilt` tries, within the adapter's 0.5."""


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
    return _reaches_in(camera.depth_to_z(depth), camera, pose, width_m, gripper, clearance_m)


def clear_tilt(
    depth: np.ndarray,
    camera: OrthographicCamera,
    pose: Pose,
    width_m: float,
    gripper: GripperModel,
) -> Pose | None:
    """The least tilted version of ``pose`` whose hand does not reach into the scene of
    ``depth`` (as :func:`collides`), or None.

    Not in the thesis: 5.2.3's collision interval models the hand above the fingers only, so
    it never tilts a grasp whose finger meets a wall (an object closer to two walls than a
    finger is thick: Fig. 5.10a's corner). This tries every (b, c) of
    :data:`SEARCH_TILTS_RAD` at the pose's x, y and a, the least ``|b| + |c|`` first, each
    with the TCP raised by its :func:`~pipeline.adaptive.fingertip_drop` over the planar
    height (the lowest fingertip where the planar rule put the fingertips, as the adapter
    does); ``pose`` may be planar or adapted already.
    """
    heights = camera.depth_to_z(depth)
    planar_z = pose.z - fingertip_drop(gripper, width_m, pose.b, pose.c)
    tilts = sorted(
        ((b, c) for b in SEARCH_TILTS_RAD for c in SEARCH_TILTS_RAD),
        key=lambda bc: abs(bc[0]) + abs(bc[1]),
    )
    for b, c in tilts:
        z = planar_z + fingertip_drop(gripper, width_m, b, c)
        tilted = Pose(pose.x, pose.y, z, pose.a, b, c)
        if not _reaches_in(heights, camera, tilted, width_m, gripper, CLEARANCE_M):
            return tilted
    return None


def _reaches_in(
    heights: np.ndarray,
    camera: OrthographicCamera,
    pose: Pose,
    width_m: float,
    gripper: GripperModel,
    clearance_m: float,
) -> bool:
    """:func:`collides` on the image's bin-frame surface heights (H, W) metres."""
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
