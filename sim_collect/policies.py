"""Policies choose the next action from an observation; a plain dict registry by name.

The random policy samples uniformly over rotations x pixels inside the bin mask x primitives
(the exploration of round 0, section 5.1.3). The model policy runs a model folder through
``pipeline``'s deployable controller with a selection strategy of section 3.7, so the cell
collects with exactly the code that is deployed (later rounds, section 5.1.3).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.controller import DEFAULT_BACKEND, GraspController
from pipeline.geometry import (
    BIN_MARGIN_M,
    NUM_ROTATIONS,
    BinGeometry,
    OrthographicCamera,
    Pose,
    grasp_primitive_name,
    rotation_index_to_angle,
)
from pipeline.grasp_height import action_height
from pipeline.selection import parse_strategy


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


MODEL_POLICY_THREADS = 1
"""PyTorch threads of the model policy in each collection process."""


def grasp_primitives(widths_m: tuple[float, ...]) -> list[tuple[str, float]]:
    """Names and pre-shaped widths of the grasp primitives, one per width (section 5.1.1)."""
    return [(grasp_primitive_name(i), w) for i, w in enumerate(widths_m)]


class RandomPolicy:
    """Uniform over rotation indices x pixels inside the bin mask x grasp primitives."""

    name = "random"

    def __init__(self, widths_m: tuple[float, ...], num_rotations: int = NUM_ROTATIONS) -> None:
        self.primitives = grasp_primitives(widths_m)
        self.num_rotations = num_rotations

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        mask = observation.bin.pixel_mask(observation.camera, BIN_MARGIN_M)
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


DEFAULT_MODEL_STRATEGY = "prob:2"
"""Exploration with a model during training (section 5.1.3: mostly Prob(1) and Prob(2))."""


class ModelPolicy:
    """A model folder run by :class:`pipeline.controller.GraspController`, chosen by a strategy.

    ``strategy`` is a spec of :func:`pipeline.selection.parse_strategy`, e.g. ``"prob:2"`` or
    ``"egreedy:0.2:prob:2:top:25"``; the actions are logged with policy ``model:<spec>``, the
    model's id and the estimated reward of the chosen action.
    """

    name = "model"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        model_dir: Path,
        strategy: str = DEFAULT_MODEL_STRATEGY,
        backend: str = DEFAULT_BACKEND,
    ) -> None:
        # One thread per shard, whatever the number of workers: a log must not depend on it.
        self.controller = GraspController.from_folder(
            model_dir, backend=backend, num_threads=MODEL_POLICY_THREADS, mask_margin_m=BIN_MARGIN_M
        )
        self.strategy = parse_strategy(strategy)
        model_widths = tuple(p.gripper_width_m for p in self.controller.manifest.primitives)
        if len(model_widths) != len(widths_m) or not np.allclose(model_widths, widths_m):
            raise ValueError(
                f"the model at {model_dir} grasps with widths {model_widths} m but the cell is "
                f"configured for {tuple(widths_m)} m"
            )
        self.policy_name = f"{self.name}:{self.strategy.spec}"

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        inference = self.controller.infer(
            observation.depth, observation.color, observation.camera, observation.bin
        )
        decision = self.controller.select(
            inference, self.strategy, rng, observation.depth, observation.camera
        )
        return Action(
            primitive=decision.primitive,
            primitive_index=decision.primitive_index,
            pose=decision.pose,
            pixel=decision.pixel,
            rotation_index=decision.rotation_index,
            gripper_width_m=decision.gripper_width_m,
            policy=self.policy_name,
            estimated_reward=decision.estimated_reward,
            model_id=self.controller.manifest.model_id,
        )


POLICIES: dict[str, Callable[..., RandomPolicy | ModelPolicy]] = {
    "random": RandomPolicy,
    "model": ModelPolicy,
}
"""Policy name (``--policy``) -> constructor taking the grasp widths and its own options."""


def make_policy(name: str, widths_m: tuple[float, ...], **options):
    """The policy ``name`` for the cell's grasp widths; ``options`` are its own keyword
    arguments (``model_dir`` and ``strategy`` for ``"model"``)."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(sorted(POLICIES))}")
    return POLICIES[name](widths_m, **options)
