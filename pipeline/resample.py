"""Resampling images between pixel sizes by area averaging: depth (NaN-aware) and colour.

Used by convert (camera pixels to the network's) and by the controllers (the network's to
an inference plan's).
"""

from __future__ import annotations

import cv2
import numpy as np


def resample_depth(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) float32 metres, NaN = missing -> (h, w) float32, ``size`` = (w, h).

    Area averaging (``cv2.INTER_AREA``) over the valid source pixels only: an output pixel is
    the weighted mean of the finite depths it covers, and NaN where it covers none.
    """
    valid = np.isfinite(depth)
    weight = cv2.resize(valid.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    total = cv2.resize(
        np.where(valid, depth, 0).astype(np.float32), size, interpolation=cv2.INTER_AREA
    )
    out = np.full(weight.shape, np.nan, np.float32)
    np.divide(total, weight, out=out, where=weight > 0)
    return out


def resample_color(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 -> (h, w, 3) uint8 by area averaging; ``size`` = (w, h)."""
    return cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
