"""Synthetic depth images for the hand-model tests: a floor with boxes, seen from above."""

from __future__ import annotations

import numpy as np

from pipeline.adaptive import GripperModel
from pipeline.geometry import OrthographicCamera

CAMERA = OrthographicCamera(width_px=160, height_px=160, pixel_size_m=0.002, height_m=0.5)
"""32 cm square at 2 mm a pixel, 0.5 m above the floor."""
HAND = GripperModel()


def scene(*boxes: tuple[float, float, float, float, float]) -> np.ndarray:
    """Depth (H, W) float32 metres of :data:`CAMERA` on a floor at z = 0 with boxes
    (x0, x1, y0, y1, height) in metres."""
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    x, y = CAMERA.pixel_to_xy(u, v)
    z = np.zeros_like(x)
    for x0, x1, y0, y1, h in boxes:
        z = np.where((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1), h, z)
    return CAMERA.z_to_depth(z).astype(np.float32)
