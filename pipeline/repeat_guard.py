"""Do not repeat an action that left the bin unchanged: a documented deviation from Fig. 5.29.

The state machine of Fig. 5.29 looks at a new image before every action. When a grasp fails
without moving anything (the fingers meet an object on the way down and close on air, say),
the next image is the one before, the network rates the same grasp as before, and Top(10)
after a failure (section 5.1) still picks among the neighbours of that grasp: in the
simulated 20-of-20 bin the controller so spent 81 to 94 grasps in a row on one spot. The
thesis' cell rarely meets this, since a real failed grasp nudges the objects; the thesis'
own answers to repeating are Top(10) and, for 6 DoF grasping, a model-based collision check
that takes "the next best possible grasp" (section 5.3, Table 5.7).

:class:`RepeatGuard` is that answer for planar actions, from the images alone: if the depth
image before an action equals the one after it (less than ``changed_area_m2`` of the bin
moved by more than ``change_m``), the action's neighbourhood (``radius_m`` about its (x, y),
every rotation and primitive of its kind) is ruled out until the scene changes. Ruled out
grasps leave the next best one, or none above psi_g, and then Fig. 5.29 shifts, which
changes the scene and lifts the ban.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipeline.geometry import OrthographicCamera

RADIUS_M = 0.02
"""Outputs within this distance of an unchanged action's (x, y) are ruled out."""
CHANGE_M = 0.003
"""A pixel has changed when its depth moved by more than this (NaN against a value counts)."""
CHANGED_AREA_M2 = 2e-4
"""The scene has changed when more than this area of the image has (2 cm²: the edges of a
5 cm block nudged by 2 mm)."""


@dataclass(frozen=True)
class RuledOut:
    """An action that left the scene unchanged."""

    kind: str
    """``"grasp"`` or ``"shift"``."""
    x: float
    y: float


def scene_changed(
    before: np.ndarray,
    after: np.ndarray,
    camera: OrthographicCamera,
    change_m: float = CHANGE_M,
    changed_area_m2: float = CHANGED_AREA_M2,
) -> bool:
    """Whether two (H, W) depth images in metres (NaN = missing) of ``camera`` differ by more
    than ``changed_area_m2`` of pixels whose depth moved more than ``change_m``."""
    if before.shape != after.shape:
        return True
    with np.errstate(invalid="ignore"):
        moved = np.abs(after - before) > change_m
    moved |= np.isnan(before) != np.isnan(after)
    return int(moved.sum()) * camera.pixel_size_m**2 > changed_area_m2


class RepeatGuard:
    """Rules out actions that left the scene unchanged, for one bin (one trial) at a time.

    Call :meth:`observe` with each new image before deciding, then :meth:`excluded` for the
    mask of ruled-out outputs, then :meth:`acted` with what was done.
    """

    def __init__(
        self,
        radius_m: float = RADIUS_M,
        change_m: float = CHANGE_M,
        changed_area_m2: float = CHANGED_AREA_M2,
    ) -> None:
        if radius_m <= 0 or change_m <= 0 or changed_area_m2 < 0:
            raise ValueError(
                "radius_m and change_m must be positive and changed_area_m2 not negative, got "
                f"{radius_m}, {change_m}, {changed_area_m2}"
            )
        self.radius_m, self.change_m, self.changed_area_m2 = radius_m, change_m, changed_area_m2
        self.ruled_out: list[RuledOut] = []
        self._depth: np.ndarray | None = None
        self._last: RuledOut | None = None

    def observe(self, depth: np.ndarray, camera: OrthographicCamera) -> None:
        """Take the image before the next action: if the last action left the scene as it
        was, rule it out; if the scene changed, lift every ban."""
        if self._depth is not None:
            if scene_changed(self._depth, depth, camera, self.change_m, self.changed_area_m2):
                self.ruled_out.clear()
            elif self._last is not None:
                self.ruled_out.append(self._last)
        self._depth = depth.copy()
        self._last = None

    def acted(self, kind: str, x: float, y: float) -> None:
        """The action just taken on the last observed image (bin-frame metres)."""
        self._last = RuledOut(kind, float(x), float(y))

    def rule_out(self, inference, depth: np.ndarray, camera: OrthographicCamera, kinds: list[str]):
        """:meth:`observe` the image the controller's ``inference`` (a
        :class:`pipeline.controller.Inference`) was made on, and return it with the ruled-out
        outputs excluded; ``kinds``: each output channel's primitive kind."""
        self.observe(depth, camera)
        return replace(inference, excluded=self.excluded(inference.x, inference.y, kinds))

    def excluded(
        self, x: np.ndarray, y: np.ndarray, primitive_kinds: list[str]
    ) -> np.ndarray | None:
        """(R, P, H', W') bool of ruled-out outputs, or None when nothing is.

        x, y: (R, H', W') bin-frame metres of the outputs; primitive_kinds: each of the P
        output channels' kind."""
        if not self.ruled_out:
            return None
        excluded = np.zeros((x.shape[0], len(primitive_kinds), *x.shape[1:]), bool)
        kinds = np.array(primitive_kinds)
        for kind in {action.kind for action in self.ruled_out}:
            near = np.zeros(x.shape, bool)  # (R, H', W')
            for action in self.ruled_out:
                if action.kind == kind:
                    near |= (x - action.x) ** 2 + (y - action.y) ** 2 <= self.radius_m**2
            excluded[:, kinds == kind] = near[:, None]
        return excluded
