"""Pick-and-place policies (thesis section 6.6): a grasp in one bin and a place in the other.

A place policy sees the grasp scene, the place scene and an optional goal image of the place
scene, and returns a grasp :class:`~sim_collect.policies.Action` and a place ``Action``:

* ``random``: a random grasp (:class:`~sim_collect.policies.RandomPolicy`) and a random place;
* ``grasp_model``: the grasp model of planar grasping (``model_dir``, with ``strategy``, as
  :class:`~sim_collect.policies.ModelPolicy`) and a random place. This is how the thesis starts
  (section 6.6: "we sample grasps from a given grasping policy and place objects in the
  second bin randomly"), and pick-and-place data needs successful grasps;
* ``model``: a pick-and-place model run by
:class:`pipeline.tasks.place.controller.PickPlaceController`
  towards the goal (Fig. 6.7), with ``strategy`` ``prob`` (sampling ∝ ψ_g·ψ_p, the
  exploration of section 6.6) or ``top`` (greedy), over ``N`` proposals (``prob:200``).

Both model policies take a ``controller_url`` instead of ``model_dir``: the controller service
(:mod:`pipeline.serve`) that runs the model, as a real cell would call it; each decision's
selection then draws from a generator seeded by one draw of the shard's.

A random place is uniform over positions at least :data:`PLACE_MARGIN_M` inside the bin and
over the grasp rotations; its height is :func:`pipeline.grasp_height.place_height`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.geometry import NUM_ROTATIONS, Pose, rotation_index_to_angle
from pipeline.grasp_height import place_height
from pipeline.service.client import ControllerClient
from sim_collect.policies import (
    DEFAULT_MODEL_STRATEGY,
    MODEL_POLICY_THREADS,
    Action,
    ModelPolicy,
    Observation,
    RandomPolicy,
)
from sim_collect.tasks import MODEL_BACKENDS

PLACE_PRIMITIVE = "place"
PLACE_MARGIN_M = 0.04
"""A random place's centre stays this far from the bin's inner walls (about an object)."""
DEFAULT_PLACE_STRATEGY = "prob:200"
"""Exploration of the pick-and-place model (section 6.6: Prob(N))."""
PLACE_MODEL_BACKEND = MODEL_BACKENDS["place"]
"""The backend the pick-and-place model runs on while collecting."""


def random_place(
    observation: Observation,
    rng: np.random.Generator,
    width_m: float,
    num_rotations: int = NUM_ROTATIONS,
) -> Action:
    """A place at a uniform position and rotation of the place scene (section 6.6)."""
    half = np.array([observation.bin.length_m, observation.bin.width_m]) / 2 - PLACE_MARGIN_M
    if np.any(half <= 0):
        raise ValueError(f"the bin {observation.bin} is too small for a {PLACE_MARGIN_M} m margin")
    x, y = (float(v) for v in rng.uniform(-half, half))
    rotation = int(rng.integers(num_rotations))
    angle = rotation_index_to_angle(rotation, num_rotations)
    z = place_height(observation.depth, observation.camera, x, y, observation.bin)
    u, v = observation.camera.xy_to_pixel(x, y)
    return Action(
        primitive=PLACE_PRIMITIVE,
        primitive_index=0,
        pose=Pose(x, y, z, angle),
        pixel=(float(u), float(v)),
        rotation_index=rotation,
        gripper_width_m=width_m,
        policy="random",
    )


class RandomPlacePolicy:
    """A random grasp and a random place."""

    name = "random"

    def __init__(self, widths_m: tuple[float, ...]) -> None:
        self.grasp_policy: RandomPolicy | ModelPolicy = RandomPolicy(widths_m)

    def select(
        self,
        grasp: Observation,
        place: Observation,
        goal: Observation | None,
        rng: np.random.Generator,
    ) -> tuple[Action, Action]:
        action = self.grasp_policy.select(grasp, rng)
        return action, random_place(place, rng, action.gripper_width_m)


class GraspModelPlacePolicy(RandomPlacePolicy):
    """The planar grasp model's grasp (section 5.1) and a random place."""

    name = "grasp_model"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        model_dir: Path | None = None,
        strategy: str = DEFAULT_MODEL_STRATEGY,
        controller_url: str | None = None,
    ) -> None:
        self.grasp_policy = ModelPolicy(
            widths_m, model_dir, strategy, controller_url=controller_url
        )
        self.needs_color = self.grasp_policy.needs_color


def parse_place_strategy(spec: str) -> tuple[str, int]:
    """``"prob:200"`` / ``"top:200"`` -> (selection, number of proposals N); ValueError else."""
    name, _, count = spec.partition(":")
    if name not in ("prob", "top") or not count.isdigit() or int(count) < 1:
        raise ValueError(f"a place strategy is 'prob:N' or 'top:N' with N >= 1, got {spec!r}")
    return name, int(count)


class ModelPickPlacePolicy:
    """A pick-and-place model towards the goal image (Fig. 6.7); random without a goal."""

    name = "model"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        model_dir: Path | None = None,
        strategy: str = DEFAULT_PLACE_STRATEGY,
        backend: str = PLACE_MODEL_BACKEND,
        controller_url: str | None = None,
    ) -> None:
        from pipeline.tasks.place.controller import PickPlaceController

        if (model_dir is None) == (controller_url is None):
            raise ValueError("the model policy needs a model folder or a controller URL (one)")
        self.selection, self.proposals = parse_place_strategy(strategy)
        self.client = None if controller_url is None else ControllerClient(controller_url)
        if self.client is None:
            self.controller = PickPlaceController.from_folder(
                model_dir, backend=backend, num_threads=MODEL_POLICY_THREADS
            )
            primitives = self.controller.manifest.primitives
            self.model_id = self.controller.manifest.model_id
            self.needs_color = self.controller.needs_color
            model_widths = tuple(p.gripper_width_m for p in primitives)
        else:
            health = self.client.health()
            if not health["pick_and_place"]:
                raise ValueError(f"the service at {controller_url} does not serve pick-and-place")
            self.model_id, self.needs_color = health["model_id"], health["needs_color"]
            model_widths = tuple(p["gripper_width_m"] for p in health["primitives"])
        if len(model_widths) != len(widths_m) or not np.allclose(model_widths, widths_m):
            raise ValueError(
                f"the model at {model_dir or controller_url} grasps with widths {model_widths} m "
                f"but the cell is configured for {tuple(widths_m)} m"
            )
        self.policy_name = f"{self.name}:{strategy}"
        self.fallback = RandomPlacePolicy(widths_m)

    def _decide(self, grasp: Observation, place: Observation, goal: Observation, rng):
        scenes = (
            (grasp.depth, grasp.color, grasp.camera, grasp.bin),
            (place.depth, place.color, place.camera, place.bin),
            (goal.depth, goal.color),
        )
        if self.client is not None:
            seed = int(rng.integers(2**63))
            return self.client.decide_place(
                *scenes, n=self.proposals, strategy=self.selection, seed=seed
            )
        return self.controller.decide(*scenes, rng, n=self.proposals, strategy=self.selection)

    def select(
        self,
        grasp: Observation,
        place: Observation,
        goal: Observation | None,
        rng: np.random.Generator,
    ) -> tuple[Action, Action]:
        if goal is None:
            return self.fallback.select(grasp, place, goal, rng)
        d = self._decide(grasp, place, goal, rng)
        model_id = self.model_id
        grasp_action = Action(
            primitive=d.grasp_primitive,
            primitive_index=d.grasp_primitive_index,
            pose=d.grasp_pose,
            pixel=tuple(map(float, grasp.camera.xy_to_pixel(d.grasp_pose.x, d.grasp_pose.y))),
            rotation_index=d.grasp_rotation_index,
            gripper_width_m=d.gripper_width_m,
            policy=self.policy_name,
            estimated_reward=d.psi_g,
            model_id=model_id,
        )
        place_action = Action(
            primitive=PLACE_PRIMITIVE,
            primitive_index=0,
            pose=d.place_pose,
            pixel=tuple(map(float, place.camera.xy_to_pixel(d.place_pose.x, d.place_pose.y))),
            rotation_index=d.place_rotation_index,
            gripper_width_m=d.gripper_width_m,
            policy=self.policy_name,
            estimated_reward=d.reward,
            model_id=model_id,
        )
        return grasp_action, place_action


PLACE_POLICIES = {
    "random": RandomPlacePolicy,
    "grasp_model": GraspModelPlacePolicy,
    "model": ModelPickPlacePolicy,
}
"""Place policy name (``--policy`` of task ``place``) -> constructor (widths, options)."""
