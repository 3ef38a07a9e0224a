"""Grasping with shifting, evaluated: the records the closed-loop trials write (thesis section
5.4.3); :mod:`pipeline.tasks.shift.report` draws and writes them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import OrthographicCamera


@dataclass(frozen=True)
class ShiftHeatmapSample:
    """One observation and the controller's shift rewards for the Fig. 5.28-style figure."""

    title: str
    depth: np.ndarray
    """(H, W) float32 metres."""
    camera: OrthographicCamera
    heat: np.ndarray
    """(n, n) maximum shift reward (over rotations and shift primitives) per output cell of
    the unrotated output grid, in [0, 1]; 0 or NaN where there is
    none (drawn transparent, like every value below 0.5)."""
    x: np.ndarray
    """(n, n) bin-frame metres of each cell."""
    y: np.ndarray
    """(n, n) bin-frame metres of each cell."""
    arrows: tuple[tuple[float, float, float, float, float], ...] = ()
    """The ten best shifts as (x, y, dx, dy, reward): start in bin-frame metres, world push
    direction (dx, dy) in metres, predicted shift reward."""
    color: np.ndarray | None = None
    """(H, W, 3) uint8 RGB of the same view, if rendered; shown instead of the depth."""


def best_grasp_threshold(points: Sequence[dict]) -> float:
    """The swept psi_g with the most picks per hour (ties: the lowest psi_g).

    Points are compared on ``motion_picks_per_hour`` (simulated motion only) where they
    have it, so that the choice does not move with the measured controller time of a run;
    else on ``picks_per_hour``.
    """
    if not points:
        raise ValueError("no sweep points")
    ordered = sorted(points, key=lambda p: p["grasp_threshold"])
    best = max(ordered, key=lambda p: p.get("motion_picks_per_hour", p["picks_per_hour"]))
    return float(best["grasp_threshold"])
