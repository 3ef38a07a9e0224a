"""The height z of a planar action from the depth image (thesis 5.1.1), and where jaws fit.

"We calculate the height z directly from the depth image using classical computer vision":
the TCP goes ``GRASP_DEPTH_OFFSET_M`` below the lowest surface in a small patch at the grasp
point, never into the floor. Two rules (:data:`HEIGHT_RULES`) differ in what the fingertips may
land on:

* ``"centre"`` (default): the thesis' rule as written, the centre patch alone; the guarded
  approach stops on whatever the fingertips touch first (section 5.1.1);
* ``"jaw_side"``: never below the highest surface under either finger pad, so the fingertips
  end on top of a neighbour rather than push into it.

``centre`` is the default: it is the thesis' rule, and no measurement found it clearly
worse. With a model collected under ``jaw_side`` it grasped far more (89.3 % against
68.5 % on 5 of 20, 84.0 % against 77.5 % on 10 of 20: lifted onto a neighbour, the
fingertips close above the target); with a model collected under ``centre`` the two differ
within their standard errors (80.6 % against 77.5 %, 84.0 % against 88.5 %; docs/results.md).
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry import GRASP_DEPTH_OFFSET_M, BinGeometry, OrthographicCamera

CENTRE_PATCH_M = 0.003
"""Side of the square patch read at the grasp point."""
JAW_PATCH_M = (0.010, 0.020)
"""Size of a finger pad's footprint: along the closing direction, across it."""
FLOOR_CLEARANCE_M = 0.003
"""The fingertips stay at least this far above the bin floor."""
HEIGHT_RULES = ("jaw_side", "centre")
"""How :func:`action_height` limits the depth: by the finger pads' footprints too, or not."""
DEFAULT_HEIGHT_RULE = "centre"


def _patch_heights(
    heights: np.ndarray, camera: OrthographicCamera, x: float, y: float, angle: float, size
) -> np.ndarray:
    """Heights of the pixels inside a rectangle (size along, across) rotated by ``angle``."""
    half = np.hypot(*size) / 2
    u0, v0 = camera.xy_to_pixel(x, y)
    r = int(np.ceil(half / camera.pixel_size_m)) + 1
    us = np.arange(int(np.floor(u0)) - r, int(np.ceil(u0)) + r + 1)
    vs = np.arange(int(np.floor(v0)) - r, int(np.ceil(v0)) + r + 1)
    us = us[(us >= 0) & (us < camera.width_px)]
    vs = vs[(vs >= 0) & (vs < camera.height_px)]
    if len(us) == 0 or len(vs) == 0:
        return np.empty(0)
    uu, vv = np.meshgrid(us, vs)
    px, py = camera.pixel_to_xy(uu, vv)
    dx, dy = px - x, py - y
    c, s = np.cos(angle), np.sin(angle)
    along = c * dx + s * dy
    across = -s * dx + c * dy
    inside = (np.abs(along) <= max(size[0] / 2, camera.pixel_size_m / 2)) & (
        np.abs(across) <= max(size[1] / 2, camera.pixel_size_m / 2)
    )
    values = heights[vv[inside], uu[inside]]
    return values[np.isfinite(values)]


def action_height(
    depth: np.ndarray,
    camera: OrthographicCamera,
    x: float,
    y: float,
    angle: float,
    width_m: float,
    offset_m: float = GRASP_DEPTH_OFFSET_M,
    rule: str = DEFAULT_HEIGHT_RULE,
) -> float:
    """TCP height z (bin frame, metres) for a planar action at (x, y, angle) of opening width.

    depth: (H, W) float32 metres of an orthographic top-down camera (NaN = no depth). ``rule``
    is one of :data:`HEIGHT_RULES`. Returns at least ``FLOOR_CLEARANCE_M``; without any valid
    depth at the point, that value.
    """
    if depth.shape != (camera.height_px, camera.width_px):
        raise ValueError(f"depth shape {depth.shape} does not match the camera {camera}")
    if rule not in HEIGHT_RULES:
        raise ValueError(f"unknown height rule {rule!r}; known: {', '.join(HEIGHT_RULES)}")
    heights = camera.depth_to_z(depth)
    centre = _patch_heights(heights, camera, x, y, angle, (CENTRE_PATCH_M, CENTRE_PATCH_M))
    z = float(np.min(centre)) - offset_m if centre.size else FLOOR_CLEARANCE_M
    jaw_offset = width_m / 2 + JAW_PATCH_M[0] / 2
    for sign in (-1.0, 1.0) if rule == "jaw_side" else ():
        jx = x + sign * jaw_offset * np.cos(angle)
        jy = y + sign * jaw_offset * np.sin(angle)
        jaw = _patch_heights(heights, camera, jx, jy, angle, JAW_PATCH_M)
        if jaw.size:
            z = max(z, float(np.max(jaw)))
    return max(z, FLOOR_CLEARANCE_M)


def jaws_inside_bin(
    x: np.ndarray, y: np.ndarray, angle: np.ndarray, width_m: float, bin_geometry: BinGeometry
) -> np.ndarray:
    """Whether both finger pads of a grasp opened to ``width_m`` lie inside the bin's walls.

    x, y: bin-frame metres and angle: radians, broadcastable arrays. A pad spans from the
    opening's half width ``JAW_PATCH_M[0]`` outwards along the closing direction and
    ``JAW_PATCH_M[1]`` across it; all corners of both pads must be inside the inner walls.
    A grasp whose pad is over a wall is lifted to the wall's top by :func:`action_height`
    and cannot succeed.
    """
    cos, sin = np.cos(angle), np.sin(angle)
    inside = np.ones(np.broadcast(x, y, angle).shape, bool)
    for along in (width_m / 2, width_m / 2 + JAW_PATCH_M[0]):
        for across in (-JAW_PATCH_M[1] / 2, JAW_PATCH_M[1] / 2):
            for sign in (-1.0, 1.0):
                px = x + sign * along * cos - across * sin
                py = y + sign * along * sin + across * cos
                inside &= bin_geometry.contains_xy(px, py)
    return inside


PLACE_RADIUS_M = 0.02
"""Radius of the disc under a place point whose top the held object is set down on."""


def place_height(
    depth: np.ndarray,
    camera: OrthographicCamera,
    x: float,
    y: float,
    bin_geometry: BinGeometry,
    radius_m: float = PLACE_RADIUS_M,
) -> float:
    """Place TCP height z (bin frame, metres, thesis 6.2): the top of the scene about (x, y).

    The highest surface (``camera.depth_to_z``) among the pixels whose centre lies within
    ``radius_m`` of (x, y) and inside the bin's inner walls (a wall next to the place point is
    not what the object is set down on); NaN depth is ignored; 0 (the floor) without any valid
    pixel. The held object hangs below the TCP and the cell descends to this height guarded,
    so it stops when the object touches whatever is higher, and opens there.
    """
    if depth.shape != (camera.height_px, camera.width_px):
        raise ValueError(f"depth shape {depth.shape} does not match the camera {camera}")
    u0, v0 = camera.xy_to_pixel(x, y)
    r = int(np.ceil(radius_m / camera.pixel_size_m)) + 1
    us = np.arange(max(int(np.floor(u0)) - r, 0), min(int(np.ceil(u0)) + r + 1, camera.width_px))
    vs = np.arange(max(int(np.floor(v0)) - r, 0), min(int(np.ceil(v0)) + r + 1, camera.height_px))
    if us.size == 0 or vs.size == 0:
        return 0.0
    uu, vv = np.meshgrid(us, vs)
    px, py = camera.pixel_to_xy(uu, vv)
    inside = (np.hypot(px - x, py - y) <= radius_m) & bin_geometry.contains_xy(px, py)
    heights = camera.depth_to_z(depth[vv[inside], uu[inside]])
    heights = heights[np.isfinite(heights)]
    return max(float(heights.max()), 0.0) if heights.size else 0.0
