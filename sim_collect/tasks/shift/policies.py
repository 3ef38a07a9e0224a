"""Policies of the shifting task (thesis section 5.4.1): random shifts near objects, and the
combined grasp/shift model's shifts with the exploration of 5.4.1."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from pipeline.geometry import (
    BIN_MARGIN_M,
    NUM_ROTATIONS,
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    OrthographicCamera,
    Pose,
    rotation_index_to_angle,
    shift_offset_local,
    shift_primitive_name,
)
from pipeline.inference.backends import DEFAULT_BACKEND
from pipeline.selection import parse_strategy
from pipeline.tasks.shift.controller import EXPLORE_HIGH, EXPLORE_LOW, ShiftExploration
from sim_collect.policies import (
    DEFAULT_MODEL_STRATEGY,
    Action,
    Observation,
    load_planar_model,
)

NEAR_OBJECT_M = 0.04
"""Random shifts start at most this far from a pixel that rises above the floor."""
TOWARD_OBJECT_PROBABILITY = 0.75
"""A random shift from the floor pushes towards the nearest object pixel this often (else any
direction)."""
ON_OBJECT_PROBABILITY = 0.5
"""A random shift starts on top of an object this often (it lands there and drags it)."""
FINGER_CLEARANCE_M = 0.012
"""... and at least this far from it, so that the closed fingers reach the floor beside the
object and push it rather than land on top of it (half the closed fingers' footprint + 2 mm)."""
OBJECT_HEIGHT_M = 0.01
"""A pixel this high above the bin floor shows an object."""


def _towards_nearest(
    objects: np.ndarray, camera: OrthographicCamera, pixel: tuple[float, float], angle: float
) -> int:
    """Index of the shift direction at ``angle`` pointing closest to the nearest object pixel."""
    rows, cols = np.nonzero(objects)
    k = int(np.argmin((cols - pixel[0]) ** 2 + (rows - pixel[1]) ** 2))
    ox, oy = camera.pixel_to_xy(float(cols[k]), float(rows[k]))
    x, y = camera.pixel_to_xy(*pixel)
    toward = np.array([ox - x, oy - y])
    c, s = np.cos(angle), np.sin(angle)
    pushes = [
        (c * dx - s * dy, s * dx + c * dy) for dx, dy in map(shift_offset_local, SHIFT_DIRECTIONS)
    ]
    return int(np.argmax([np.dot(push, toward) for push in pushes]))


def _dilated(image: np.ndarray, radius_px: float) -> np.ndarray:
    """(H, W) bool: pixels within ``radius_px`` of a non-zero pixel of the uint8 ``image``."""
    r = round(radius_px)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    return cv2.dilate(image, kernel) > 0


class RandomShiftPolicy:
    """Random shifts from free floor next to an object, mostly towards it (5.4.1).

    Before a shift model exists nothing says where a shift matters. With probability
    ``ON_OBJECT_PROBABILITY`` a shift starts on an object (a pixel above the floor, read from
    the depth image, not from the simulator) in a uniform direction: it lands there and drags
    the object, the only way out of a corner. Otherwise it starts on free floor between
    ``FINGER_CLEARANCE_M`` and ``NEAR_OBJECT_M`` from an object and pushes, with probability
    ``TOWARD_OBJECT_PROBABILITY`` in the direction of the four that points closest to the
    nearest object pixel. The rotation is uniform. Without objects the policy falls back to
    the whole mask.
    """

    name = "random"

    def __init__(self, widths_m: tuple[float, ...], num_rotations: int = NUM_ROTATIONS) -> None:
        self.num_rotations = num_rotations

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        camera = observation.camera
        mask = observation.bin.pixel_mask(camera, BIN_MARGIN_M)
        heights = np.nan_to_num(camera.depth_to_z(observation.depth), nan=0.0)
        objects = ((heights > OBJECT_HEIGHT_M) & mask).astype(np.uint8)
        near = mask & _dilated(objects, NEAR_OBJECT_M / camera.pixel_size_m)
        beside = near & ~_dilated(objects, FINGER_CLEARANCE_M / camera.pixel_size_m)
        on_object = bool(objects.any()) and rng.random() < ON_OBJECT_PROBABILITY
        first = objects.astype(bool) if on_object else beside
        candidates = next((c for c in (first, near) if c.any()), mask)
        rows, cols = np.nonzero(candidates)
        if len(rows) == 0:
            raise ValueError("the bin mask is empty: is the camera looking at the bin?")
        k = int(rng.integers(len(rows)))
        rotation = int(rng.integers(self.num_rotations))
        u, v = float(cols[k]), float(rows[k])
        x, y = camera.pixel_to_xy(u, v)
        angle = rotation_index_to_angle(rotation, self.num_rotations)
        direction = int(rng.integers(len(SHIFT_DIRECTIONS)))
        if not on_object and objects.any() and rng.random() < TOWARD_OBJECT_PROBABILITY:
            direction = _towards_nearest(objects, camera, (u, v), angle)
        return Action(
            primitive=shift_primitive_name(direction),
            primitive_index=direction,
            pose=Pose(float(x), float(y), SHIFT_HEIGHT_M, angle),
            pixel=(u, v),
            rotation_index=rotation,
            gripper_width_m=0.0,
            policy=self.name,
        )


class ModelShiftPolicy:
    """A combined grasp/shift model with the exploration of section 5.4.1; or, with
    ``controller_url``, the controller service that runs one (:mod:`pipeline.serve`).

    Each observation updates :class:`pipeline.tasks.shift.controller.ShiftExploration` with the
    bin's best grasp probability; the shift is selected by ``strategy`` on rho ("increase") or
    on 1 - rho ("decrease"). Logged with policy ``model:<mode>:<strategy>`` and the estimated
    rho. Through the service the request carries the exploration's thresholds and mode and the
    answer its new mode (one inference per decision); the selection draws from a generator
    seeded by one draw of the shard's, as :class:`ModelPolicy` does.
    """

    name = "model"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        model_dir: Path | None = None,
        strategy: str = DEFAULT_MODEL_STRATEGY,
        backend: str = DEFAULT_BACKEND,
        low: float = EXPLORE_LOW,
        high: float = EXPLORE_HIGH,
        controller_url: str | None = None,
    ) -> None:
        model = load_planar_model(model_dir, controller_url, backend)
        self.controller, self.client = model.controller, model.client
        self.model_id, self.needs_color = model.model_id, model.needs_color
        directions = [p["shift_direction"] for p in model.primitives]
        if not any(directions):
            raise ValueError(f"the model at {model.source} has no shift outputs (train_shift)")
        self.directions = directions
        """Shift direction of each output channel of the model (None for a grasp)."""
        self.strategy = parse_strategy(strategy)
        self.exploration = ShiftExploration(low, high)

    def _decide(self, observation: Observation, rng: np.random.Generator):
        depth, color, camera = observation.depth, observation.color, observation.camera
        explore = self.exploration
        if self.client is not None:
            decision = self.client.decide(
                depth,
                color,
                camera,
                observation.bin,
                self.strategy.spec,
                kind="shift",
                seed=int(rng.integers(2**63)),
                exploration={"low": explore.low, "high": explore.high, "mode": explore.mode},
            )
            explore.mode = decision.exploration_mode
            return decision
        inference = self.controller.infer(depth, color, camera, observation.bin)
        explore.update(self.controller.max_reward(inference, "grasp"))
        return self.controller.select(
            inference, self.strategy, rng, depth, camera, kind="shift", invert=explore.invert
        )

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        decision = self._decide(observation, rng)
        direction = self.directions[decision.primitive_index]
        return Action(
            primitive=decision.primitive,
            primitive_index=SHIFT_DIRECTIONS.index(direction),
            pose=decision.pose,
            pixel=decision.pixel,
            rotation_index=decision.rotation_index,
            gripper_width_m=0.0,
            policy=f"{self.name}:{self.exploration.mode}:{self.strategy.spec}",
            estimated_reward=decision.estimated_reward,
            model_id=self.model_id,
        )


SHIFT_POLICIES: dict[str, Callable] = {"random": RandomShiftPolicy, "model": ModelShiftPolicy}
"""Policy name (``--policy``) of the shift task -> constructor (grasp widths, options)."""
