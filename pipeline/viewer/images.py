"""Pictures of one action for the viewer: the stored images, the executed pose and jaw width
drawn on them, and a model's reward heatmap (Fig. 5.2) laid over the image before.

Every function takes and returns (H, W, 3) uint8 RGB images; :func:`png` encodes one. Images
are enlarged by an integer ``scale`` (nearest neighbour) so that the 2-3 mm pixels of the
tuples stay visible, and the drawing is done at that size.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from pipeline.geometry import OrthographicCamera, shift_offset_local
from pipeline.inference.plan import heatmap_grid_xy
from pipeline.schema import decode_color_png, decode_depth_png

ACTION_RGB = (255, 0, 255)
"""Colour of the drawn action (magenta: it never occurs in a height map or a heatmap)."""
SCALE = 3
"""Default enlargement of the stored images."""


def height_image(depth_png: bytes, camera: OrthographicCamera, scale: int = SCALE) -> np.ndarray:
    """A depth PNG as heights above the bin floor (viridis, 0 to the highest point; black
    where the depth is missing), enlarged ``scale`` times."""
    depth = decode_depth_png(depth_png)
    heights = camera.depth_to_z(depth)
    top = max(float(np.nanmax(heights)) if np.isfinite(heights).any() else 0.0, 1e-3)
    level = np.clip(np.nan_to_num(heights, nan=0.0) / top, 0, 1)
    rgb = cv2.applyColorMap((level * 255).astype(np.uint8), cv2.COLORMAP_VIRIDIS)[..., ::-1]
    rgb = np.where(np.isnan(heights)[..., None], 0, rgb).astype(np.uint8)
    return _enlarge(rgb, scale)


def color_image(color_png: bytes, scale: int = SCALE) -> np.ndarray:
    return _enlarge(decode_color_png(color_png), scale)


def _enlarge(rgb: np.ndarray, scale: int) -> np.ndarray:
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    return np.ascontiguousarray(np.repeat(np.repeat(rgb, scale, axis=0), scale, axis=1))


def _check_size(image: np.ndarray, camera: OrthographicCamera, scale: int) -> None:
    expected = (camera.height_px * scale, camera.width_px * scale)
    if image.shape[:2] != expected:
        raise ValueError(f"image is {image.shape[:2]}, its camera {scale}x is {expected}")


def _pixel(camera: OrthographicCamera, x: float, y: float, scale: int) -> tuple[int, int]:
    u, v = camera.xy_to_pixel(x, y)
    return round((float(u) + 0.5) * scale - 0.5), round((float(v) + 0.5) * scale - 0.5)


def draw_action(image: np.ndarray, camera: OrthographicCamera, row: dict, scale: int = SCALE):
    """``image`` (of ``camera`` enlarged ``scale`` times) with ``row``'s action drawn in
    :data:`ACTION_RGB`: a grasp as its open jaws (a line of ``gripper_width_m`` along the yaw
    ``a`` with a finger bar at each end) and a cross at its centre; a shift as an arrow of
    :data:`SHIFT_DISTANCE_M` in its direction. At the executed pose where the tuple has one
    (log format 1.3), else at the commanded pose."""
    _check_size(image, camera, scale)
    out = image.copy()
    executed = row.get("executed_pose_x") is not None
    prefix = "executed_pose_" if executed else "pose_"
    x, y, a = (float(row[prefix + k]) for k in "xya")
    cos, sin = math.cos(a), math.sin(a)
    centre = _pixel(camera, x, y, scale)
    thick = max(1, scale // 2 + 1)
    primitive = str(row.get("primitive", ""))
    if primitive.startswith("shift"):
        gx, gy = shift_offset_local(primitive.removeprefix("shift_"))
        dx, dy = gx * cos - gy * sin, gx * sin + gy * cos
        tip = _pixel(camera, x + dx, y + dy, scale)
        cv2.arrowedLine(out, centre, tip, ACTION_RGB, thick, cv2.LINE_AA, tipLength=0.3)
        return out
    half = float(row["gripper_width_m"]) / 2
    ends = [_pixel(camera, x + s * half * cos, y + s * half * sin, scale) for s in (-1, 1)]
    cv2.line(out, ends[0], ends[1], ACTION_RGB, thick, cv2.LINE_AA)
    bar = 0.012  # m: half the length of a drawn finger, across the jaws
    for s in (-1, 1):
        fx, fy = x + s * half * cos, y + s * half * sin
        p = _pixel(camera, fx - bar * sin, fy + bar * cos, scale)
        q = _pixel(camera, fx + bar * sin, fy - bar * cos, scale)
        cv2.line(out, p, q, ACTION_RGB, thick + 1, cv2.LINE_AA)
    cv2.drawMarker(out, centre, ACTION_RGB, cv2.MARKER_CROSS, 4 * scale, thick)
    return out


def draw_heatmap(
    image: np.ndarray,
    heat: np.ndarray,
    camera: OrthographicCamera,
    pixel_size_m: float,
    scale: int = SCALE,
    alpha: float = 0.55,
) -> np.ndarray:
    """``image`` with ``heat`` (n, n) rewards on a model's unrotated output grid
    (:meth:`pipeline.controller.GraspController.heatmap`, model pixel ``pixel_size_m``)
    blended in (jet, blue 0 to red 1) where a reward exists (``heat > 0``)."""
    _check_size(image, camera, scale)
    gx, gy = heatmap_grid_xy(np.shape(heat), pixel_size_m)
    h, w = image.shape[:2]
    # Bin-frame (x, y) of each enlarged pixel's centre, then the nearest heatmap cell.
    u = (np.arange(w) + 0.5) / scale - 0.5
    v = (np.arange(h) + 0.5) / scale - 0.5
    x, _ = camera.pixel_to_xy(u, np.zeros_like(u))
    _, y = camera.pixel_to_xy(np.zeros_like(v), v)
    j = np.rint((x - gx[0, 0]) / (gx[0, 1] - gx[0, 0])).astype(int)  # (w,)
    i = np.rint((y - gy[0, 0]) / (gy[1, 0] - gy[0, 0])).astype(int)  # (h,)
    inside = ((i >= 0) & (i < heat.shape[0]))[:, None] & ((j >= 0) & (j < heat.shape[1]))[None]
    values = np.asarray(heat, np.float32)[
        np.clip(i, 0, heat.shape[0] - 1)[:, None], np.clip(j, 0, heat.shape[1] - 1)[None, :]
    ]
    values = np.where(inside, values, 0.0)
    covered = values > 0
    colour = cv2.applyColorMap((np.clip(values, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_JET)
    blended = image.astype(np.float32)
    blended[covered] = (1 - alpha) * blended[covered] + alpha * colour[..., ::-1][covered]
    return blended.astype(np.uint8)


def png(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> PNG bytes."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding failed")
    return data.tobytes()
