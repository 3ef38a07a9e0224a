"""Policies choose the next action from an observation; a plain dict registry by name.

The random policy samples uniformly over rotations x pixels inside the bin mask x primitives
(the exploration of round 0, section 5.1.3). Policies that run an exported model through
``pipeline``'s controller register here under their own name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.geometry import (
    NUM_ROTATIONS,
    BinGeometry,
    OrthographicCamera,
    Pose,
    rotation_index_to_angle,
)
from pipeline.grasp_height import action_height


@dataclass(frozen=True)
class Observation:
    """What a policy sees of one bin: a top-down orthographic RGBD image and its geometry."""

    scene: str
    depth: np.ndarray
    """(H, W) float32, metres along the viewing axis; NaN where there is no depth."""
    color: np.ndarray | None
    """(H, W, 3) uint8 RGB, or None when colour is not rendered."""
    camera: OrthographicCamera
    bin: BinGeometry
    time_ns: int


@dataclass(frozen=True)
class Action:
    """A primitive at a pose in the bin frame, with how it was chosen."""

    primitive: str
    primitive_index: int
    pose: Pose
    pixel: tuple[float, float]
    rotation_index: int
    gripper_width_m: float
    policy: str
    estimated_reward: float | None = None
    model_id: str | None = None


def grasp_primitives(widths_m: tuple[float, ...]) -> list[tuple[str, float]]:
    """Names and pre-shaped widths of the grasp primitives, one per width (section 5.1.1)."""
    return [(f"grasp_{i}", w) for i, w in enumerate(widths_m)]


BIN_MASK_MARGIN_M = 0.01
"""The TCP of a sampled action stays this far inside the bin's inner walls."""


class RandomPolicy:
    """Uniform over rotation indices x pixels inside the bin mask x grasp primitives."""

    name = "random"

    def __init__(self, widths_m: tuple[float, ...], num_rotations: int = NUM_ROTATIONS) -> None:
        self.primitives = grasp_primitives(widths_m)
        self.num_rotations = num_rotations

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        mask = observation.bin.pixel_mask(observation.camera, BIN_MASK_MARGIN_M)
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            raise ValueError("the bin mask is empty: is the camera looking at the bin?")
        k = int(rng.integers(len(rows)))
        rotation = int(rng.integers(self.num_rotations))
        primitive_index = int(rng.integers(len(self.primitives)))
        name, width = self.primitives[primitive_index]
        u, v = float(cols[k]), float(rows[k])
        x, y = observation.camera.pixel_to_xy(u, v)
        angle = rotation_index_to_angle(rotation, self.num_rotations)
        z = action_height(observation.depth, observation.camera, float(x), float(y), angle, width)
        return Action(
            primitive=name,
            primitive_index=primitive_index,
            pose=Pose(float(x), float(y), z, angle),
            pixel=(u, v),
            rotation_index=rotation,
            gripper_width_m=width,
            policy=self.name,
        )


POLICIES: dict[str, Callable[..., RandomPolicy]] = {"random": RandomPolicy}
"""Policy name (``--policy``) -> constructor taking the grasp widths."""


def make_policy(name: str, widths_m: tuple[float, ...]):
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(sorted(POLICIES))}")
    return POLICIES[name](widths_m)
