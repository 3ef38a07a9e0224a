"""Arranging objects in a bin where many cannot be grasped directly (thesis section 5.4):
the arrangements, their probabilities and the geometry of one object's placement.
:meth:`sim_collect.cell.Cell.arrange_objects` puts the objects there."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.geometry import rot_z

ARRANGEMENTS = ("corner", "wall", "packed", "free")
"""How :meth:`Cell.arrange_objects` may put an object into a bin (thesis section 5.4: objects
against the walls, in the corners or packed together cannot be grasped directly)."""
DEFAULT_ARRANGEMENT_WEIGHTS = {"corner": 0.3, "wall": 0.35, "packed": 0.2, "free": 0.15}
ARRANGE_GAP_M = (0.001, 0.002)
"""An arranged object's box starts this far (uniform, metres) from its wall(s) or its
neighbour by default: too close for a finger (10 mm thick) to pass, so no grasp of any kind
exists there and the object must be shifted out (section 5.4)."""
ARRANGE_LIFT_M = 0.002
"""An arranged object's lowest point starts this far above the bin floor."""
ARRANGE_YAW_JITTER_RAD = 0.1
"""Corner, wall and packed objects are turned by a multiple of pi/2 plus up to this."""
ARRANGE_TRIES = 20
"""Random positions tried per arrangement before falling back to ``free``, then a drop."""


def arrangement_placement(
    extents: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    bin_inner_m: tuple[float, float, float],
    arrangement: str,
    boxes: list[tuple[np.ndarray, np.ndarray]],
    rng: np.random.Generator,
    gap_m: tuple[float, float] = ARRANGE_GAP_M,
) -> tuple[np.ndarray, float, tuple[np.ndarray, np.ndarray]] | None:
    """A bin-frame body position, yaw and xy box of one object's arrangement, or None if none
    fits. ``extents(rotation)`` is the object's box ``(lo, hi)`` about its body origin when
    turned by the (3, 3) ``rotation`` (:meth:`Cell.object_extents`); ``boxes`` the xy boxes
    ``(lo, hi)`` of the objects already in the bin; ``gap_m`` the range (metres, uniform) of
    the box's distance from its wall(s) or neighbour, and the least distance from any wall."""
    length, width, _ = bin_inner_m
    wall_lo = np.array([-length / 2, -width / 2])
    wall_hi = -wall_lo
    margin = gap_m[0]
    inner_lo, inner_hi = wall_lo + margin, wall_hi - margin
    for _ in range(ARRANGE_TRIES):
        if arrangement == "free":
            yaw = float(rng.uniform(-np.pi, np.pi))
        else:
            jitter = rng.uniform(-ARRANGE_YAW_JITTER_RAD, ARRANGE_YAW_JITTER_RAD)
            yaw = float(rng.integers(4) * np.pi / 2 + jitter)
        lo, hi = extents(rot_z(yaw))
        size = hi[:2] - lo[:2]
        room = inner_hi - inner_lo - size
        if np.any(room < 0):
            continue
        box_lo = inner_lo + rng.uniform(0.0, 1.0, 2) * room
        if arrangement in ("corner", "wall"):
            high = rng.integers(2, size=2).astype(bool)
            gap = rng.uniform(*gap_m, size=2)
            against = np.where(high, wall_hi - gap - size, wall_lo + gap)
            if arrangement == "corner":
                box_lo = against
            else:
                axis = int(rng.integers(2))
                box_lo[axis] = against[axis]
        elif arrangement == "packed":
            other_lo, other_hi = boxes[int(rng.integers(len(boxes)))]
            axis = int(rng.integers(2))
            cross = 1 - axis
            gap = rng.uniform(*gap_m)
            if rng.integers(2):
                box_lo[axis] = other_hi[axis] + gap
            else:
                box_lo[axis] = other_lo[axis] - gap - size[axis]
            # Face the neighbour: the centre within its span, kept inside the bin.
            centre = rng.uniform(other_lo[cross], other_hi[cross])
            box_lo[cross] = np.clip(
                centre - size[cross] / 2, inner_lo[cross], inner_hi[cross] - size[cross]
            )
        elif arrangement != "free":
            raise ValueError(f"unknown arrangement {arrangement!r}")
        box_hi = box_lo + size
        inside = np.all(box_lo >= inner_lo - 1e-9) and np.all(box_hi <= inner_hi + 1e-9)
        if not inside or any(
            np.all(box_lo < b_hi) and np.all(b_lo < box_hi) for b_lo, b_hi in boxes
        ):
            continue
        position = np.array([box_lo[0] - lo[0], box_lo[1] - lo[1], ARRANGE_LIFT_M - lo[2]])
        return position, yaw, (box_lo, box_hi)
    return None


def arrangement_probabilities(weights: dict[str, float] | None) -> np.ndarray:
    """Probabilities over :data:`ARRANGEMENTS` from a name -> weight mapping."""
    weights = DEFAULT_ARRANGEMENT_WEIGHTS if weights is None else weights
    unknown = set(weights) - set(ARRANGEMENTS)
    if unknown:
        raise ValueError(f"unknown arrangements {sorted(unknown)}; known: {ARRANGEMENTS}")
    values = np.array([float(weights.get(name, 0.0)) for name in ARRANGEMENTS])
    if np.any(values < 0) or not values.sum() > 0:
        raise ValueError(f"arrangement weights must be >= 0 and not all 0, got {weights}")
    return values / values.sum()
