"""Policies choose the next action from an observation; a registry per task by name.

Grasping (section 5.1.3): the random policy samples uniformly over rotations x pixels inside
the bin mask x primitives (round 0); the model policy runs a model folder through
``pipeline``'s deployable controller with a selection strategy of section 3.7, so the cell
collects with exactly the code that is deployed (later rounds).

Shifting (section 5.4.1): the random shift policy samples rotations x directions x pixels
near objects (round 0, before any shift model exists); the model shift policy runs a combined
grasp/shift model with the exploration of section 5.4.1 (raise the bin's best grasp
probability while it is below 0.2 until it reaches 0.8, then lower it again).

The oracle policies (``"oracle"``, ``"oracle_lookahead"``) are SIMULATION ONLY: they choose
from the simulator's ground truth (:mod:`sim_collect.oracle`) through the observation's
``cell``, to measure what the cell allows; what they log must never be an input of learning.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.adaptive import GripperModel, LateralAdapter
from pipeline.controller import GraspController
from pipeline.geometry import (
    BIN_MARGIN_M,
    NUM_ROTATIONS,
    BinGeometry,
    OrthographicCamera,
    Pose,
    grasp_primitive_name,
    rotation_index_to_angle,
)
from pipeline.grasp_height import action_height, jaws_inside_bin
from pipeline.inference.backends import DEFAULT_BACKEND
from pipeline.planar_first import LATERAL_COMPLETIONS
from pipeline.selection import parse_strategy
from pipeline.service.client import ControllerClient
from pipeline.tasks.actor_critic.controller import ActorCriticController, is_actor_critic
from sim_collect.config import CellConfig
from sim_collect.oracle import LOOKAHEAD_TRIES, GraspCandidate, Oracle, OracleChoice
from sim_collect.primitives import PrimitiveResult, grasp
from sim_collect.scene import SCENES, gripper_model

if TYPE_CHECKING:
    from sim_collect.cell import Cell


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
    cell: Cell | None = field(default=None, repr=False, compare=False)
    """SIMULATION ONLY: the cell the image was taken in, for the ground-truth oracle
    policies; None on a real cell (and no other policy may read it)."""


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
    """Uniform over rotation indices x grasp primitives, then over the pixels inside the bin
    mask where both finger pads clear the walls (:func:`pipeline.grasp_height.jaws_inside_bin`,
    as the controller masks its actions). A grasp with a pad over a wall cannot succeed: its
    pad lands on the wall's rim and the hand is pushed aside, so the executed pose is not the
    commanded one (flagged ``pose_error`` by convert: 11 of 200 random grasps before this
    rule). Where no pixel lets the pads clear the walls the whole bin mask is used. On a 6-DoF
    cell the ``lateral`` adapter completes the grasp with its ``b, c`` (section 5.2.4 explores
    with random planar grasps, adapted)."""

    name = "random"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        num_rotations: int = NUM_ROTATIONS,
        lateral: LateralAdapter | None = None,
    ) -> None:
        self.primitives = grasp_primitives(widths_m)
        self.num_rotations = num_rotations
        self.lateral = lateral

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        mask = observation.bin.pixel_mask(observation.camera, BIN_MARGIN_M)
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            raise ValueError("the bin mask is empty: is the camera looking at the bin?")
        rotation = int(rng.integers(self.num_rotations))
        primitive_index = int(rng.integers(len(self.primitives)))
        angle = rotation_index_to_angle(rotation, self.num_rotations)
        xs, ys = observation.camera.pixel_to_xy(cols.astype(float), rows.astype(float))
        width = self.primitives[primitive_index][1]
        inside = np.flatnonzero(
            jaws_inside_bin(xs, ys, np.full(len(xs), angle), width, observation.bin)
        )
        candidates = inside if len(inside) else np.arange(len(rows))
        k = int(candidates[rng.integers(len(candidates))])
        name = self.primitives[primitive_index][0]
        u, v = float(cols[k]), float(rows[k])
        x, y = float(xs[k]), float(ys[k])
        z = action_height(observation.depth, observation.camera, float(x), float(y), angle, width)
        pose = Pose(float(x), float(y), z, angle)
        if self.lateral is not None:
            pose, _ = self.lateral.adapt(observation.depth, observation.camera, pose, width)
        return Action(
            primitive=name,
            primitive_index=primitive_index,
            pose=pose,
            pixel=(u, v),
            rotation_index=rotation,
            gripper_width_m=width,
            policy=self.name,
        )


DEFAULT_MODEL_STRATEGY = "prob:2"
"""Exploration with a model during training (section 5.1.3: mostly Prob(1) and Prob(2))."""


@dataclass(frozen=True)
class PlanarModel:
    """The planar model a policy decides with: a :class:`GraspController` in this process, or
    the controller service (:mod:`pipeline.serve`) that runs one."""

    controller: GraspController | None
    client: ControllerClient | None
    model_id: str
    needs_color: bool
    primitives: tuple[dict, ...]
    """Each output channel's primitive: ``kind``, ``gripper_width_m``, ``shift_direction``."""
    source: str
    """The model folder or the service's URL, for messages."""


def load_planar_model(
    model_dir: Path | None, controller_url: str | None, backend: str = DEFAULT_BACKEND
) -> PlanarModel:
    """The model folder ``model_dir`` loaded here (a planar or, section 5.3, an actor-critic
    model), or the service at ``controller_url`` (one)."""
    if (model_dir is None) == (controller_url is None):
        raise ValueError("the model policy needs a model folder or a controller URL (one)")
    if controller_url is not None:
        client = ControllerClient(controller_url)
        health = client.health()
        primitives = tuple(health["primitives"])
        return PlanarModel(
            None, client, health["model_id"], health["needs_color"], primitives, controller_url
        )
    # One thread per shard, whatever the number of workers: a log must not depend on it.
    kind = ActorCriticController if is_actor_critic(model_dir) else GraspController
    controller = kind.from_folder(
        model_dir, backend=backend, num_threads=MODEL_POLICY_THREADS, mask_margin_m=BIN_MARGIN_M
    )
    manifest = controller.manifest
    primitives = tuple(asdict(p) for p in manifest.primitives)
    return PlanarModel(
        controller, None, manifest.model_id, controller.needs_color, primitives, str(model_dir)
    )


class ModelPolicy:
    """A model folder run by :class:`pipeline.controller.GraspController`, chosen by a strategy;
    or, with ``controller_url``, the controller service of :mod:`pipeline.serve` that runs one
    (the path a real cell takes).

    ``strategy`` is a spec of :func:`pipeline.selection.parse_strategy`, e.g. ``"prob:2"`` or
    ``"egreedy:0.2:prob:2:top:25"``; the actions are logged with policy ``model:<spec>``, the
    model's id and the estimated reward of the chosen action. Through the service each
    decision's selection draws from a generator seeded by one draw of the shard's, so a shard
    is reproducible, but not the same as with the model folder in this process.

    ``collision_check`` (the simulated hand, :func:`collision_check_options`) rules out a grasp
    whose hand the model-based check of section 5.3.3 predicts to reach into the depth image
    and chooses the next (:attr:`pipeline.controller.GraspController.collision_check`). The
    thesis runs its self-supervised rounds without it; here it is a collection option (a
    deviation, docs/deviations.md).
    """

    name = "model"

    def __init__(
        self,
        widths_m: tuple[float, ...],
        model_dir: Path | None = None,
        strategy: str = DEFAULT_MODEL_STRATEGY,
        backend: str = DEFAULT_BACKEND,
        controller_url: str | None = None,
        lateral: LateralAdapter | None = None,
        action_noise: float = 0.0,
        collision_check: GripperModel | None = None,
    ) -> None:
        self.strategy = parse_strategy(strategy)
        if lateral is not None and controller_url is not None:
            raise ValueError("6-DoF grasping (lateral hinges) runs the model in this process")
        if collision_check is not None and controller_url is not None:
            raise ValueError("the collision check in collection runs the model in this process")
        model = load_planar_model(model_dir, controller_url, backend)
        self.controller, self.client = model.controller, model.client
        if isinstance(self.controller, ActorCriticController):
            # The actor chooses b and c (section 5.3): no model-based adaptation.
            if lateral is None:
                raise ValueError(
                    f"{model.source} is a 6-DoF actor-critic: it needs a cell with lateral "
                    "hinges (lateral_hinges: true)"
                )
            self.controller.action_noise = action_noise
        elif action_noise:
            raise ValueError(
                f"action_noise (eq. 5.8) is the actor-critic's exploration; {model.source} is a "
                "planar model"
            )
        elif self.controller is not None:
            self.controller.lateral = lateral
        if self.controller is not None:
            self.controller.collision_check = collision_check
        self.model_id, self.needs_color = model.model_id, model.needs_color
        widths = [p["gripper_width_m"] for p in model.primitives if p["kind"] == "grasp"]
        model_widths = tuple(widths)
        if len(model_widths) != len(widths_m) or not np.allclose(model_widths, widths_m):
            raise ValueError(
                f"the model at {model.source} grasps with widths {model_widths} m "
                f"but the cell is configured for {tuple(widths_m)} m"
            )
        self.policy_name = f"{self.name}:{self.strategy.spec}"

    def _decide(self, observation: Observation, rng: np.random.Generator):
        depth, color, camera = observation.depth, observation.color, observation.camera
        if self.client is not None:
            seed = int(rng.integers(2**63))
            spec = self.strategy.spec
            return self.client.decide(depth, color, camera, observation.bin, spec, seed=seed)
        inference = self.controller.infer(depth, color, camera, observation.bin)
        return self.controller.select(inference, self.strategy, rng, depth, camera)

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        decision = self._decide(observation, rng)
        return Action(
            primitive=decision.primitive,
            primitive_index=decision.primitive_index,
            pose=decision.pose,
            pixel=decision.pixel,
            rotation_index=decision.rotation_index,
            gripper_width_m=decision.gripper_width_m,
            policy=self.policy_name,
            estimated_reward=decision.estimated_reward,
            model_id=self.model_id,
        )


class OraclePolicy:
    """SIMULATION ONLY: grasps chosen from ground truth by :class:`sim_collect.oracle.Oracle`.

    Needs ``observation.cell`` (set by :meth:`sim_collect.loop.ShardRecorder.observe`). The
    heuristic takes the best-ranked candidate; a grasp that failed without moving its object is
    not chosen again while it stays put. With nothing left to choose (every object
    wall-blocked or ruled out) it grasps the best candidate anyway, with a pad on a wall if need
    be, or the bin's centre: the loop's bin switch after consecutive failures ends that. Logged
    with policy ``"oracle"``.
    """

    name = "oracle"
    max_tries = 1

    def __init__(self, widths_m: tuple[float, ...], num_rotations: int = NUM_ROTATIONS) -> None:
        self.widths_m = tuple(widths_m)
        self.num_rotations = num_rotations
        self.oracle = Oracle(self.max_tries)
        self.last_choice: OracleChoice | None = None
        """What the last :meth:`select` decided (with the look-ahead's tries), for inspection."""

    def _cell(self, observation: Observation) -> Cell:
        cell = observation.cell
        if cell is None:
            raise ValueError(
                f"policy {self.name!r} reads the simulator's ground truth: the observation "
                "carries no cell (a real cell has no oracle)"
            )
        if not np.allclose(cell.config.grasp_widths_m, self.widths_m):
            raise ValueError(
                f"policy {self.name!r} was made for widths {self.widths_m} m but the cell "
                f"grasps with {cell.config.grasp_widths_m} m"
            )
        return cell

    def _choose(self, cell: Cell, observation: Observation) -> OracleChoice:
        return self.oracle.choose(cell, observation.scene, observation.depth)

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        cell = self._cell(observation)
        choice = self.last_choice = self._choose(cell, observation)
        fallback = (*choice.plan.candidates, *choice.plan.outside_walls)
        candidate = choice.candidate or (fallback[0] if fallback else None)
        if candidate is None:
            return self._centre(observation)
        return self._action(candidate, observation)

    def _action(self, candidate: GraspCandidate, observation: Observation) -> Action:
        """The grasp of ``candidate``, logged with this policy's name."""
        u, v = observation.camera.xy_to_pixel(candidate.pose.x, candidate.pose.y)
        return Action(
            primitive=grasp_primitive_name(candidate.primitive_index),
            primitive_index=candidate.primitive_index,
            pose=candidate.pose,
            pixel=(float(u), float(v)),
            rotation_index=candidate.rotation_index,
            gripper_width_m=candidate.width_m,
            policy=self.name,
        )

    def _centre(self, observation: Observation) -> Action:
        """No object fits any width: close at the bin's centre, widest, height from depth."""
        index = int(np.argmax(self.widths_m))
        width = self.widths_m[index]
        rotation = self.num_rotations // 2
        angle = rotation_index_to_angle(rotation, self.num_rotations)
        z = action_height(observation.depth, observation.camera, 0.0, 0.0, angle, width)
        u, v = observation.camera.xy_to_pixel(0.0, 0.0)
        return Action(
            primitive=grasp_primitive_name(index),
            primitive_index=index,
            pose=Pose(0.0, 0.0, z, angle),
            pixel=(float(u), float(v)),
            rotation_index=rotation,
            gripper_width_m=width,
            policy=self.name,
        )


class OracleLookaheadPolicy(OraclePolicy):
    """SIMULATION ONLY: the oracle that tries its top candidates before it chooses.

    Each try runs :func:`sim_collect.primitives.grasp` into the other bin from a snapshot of
    the cell (:meth:`Cell.snapshot`), which is restored afterwards; the first candidate that
    succeeded is returned, and the loop's execution of it repeats that success (MuJoCo is
    deterministic). Logged with policy ``"oracle_lookahead"``.
    """

    name = "oracle_lookahead"
    max_tries = LOOKAHEAD_TRIES

    def _choose(self, cell: Cell, observation: Observation) -> OracleChoice:
        scene = observation.scene
        drop = next(s for s in SCENES if s != scene)

        def execute(candidate: GraspCandidate) -> PrimitiveResult:
            return grasp(cell, scene, candidate.pose, candidate.width_m, drop)

        return self.oracle.choose(cell, scene, observation.depth, execute, restore=True)


def _demonstrator(widths_m: tuple[float, ...], **options):
    """The scripted demonstrator of section 5.3 (:mod:`sim_collect.demonstrator`; imported
    when made, since it builds on this module's policies)."""
    from sim_collect.demonstrator import DemonstratorPolicy

    return DemonstratorPolicy(widths_m, **options)


GRASP_POLICIES: dict[str, Callable] = {
    "random": RandomPolicy,
    "model": ModelPolicy,
    "oracle": OraclePolicy,
    "oracle_lookahead": OracleLookaheadPolicy,
    "demonstrator": _demonstrator,
}
"""Policy name (``--policy``) of the grasp task -> constructor (grasp widths, options)."""
SEMANTIC_POLICIES: dict[str, Callable] = {
    "random": RandomPolicy,
    "model": ModelPolicy,
    "oracle": OraclePolicy,
}
"""Policy name of the semantic grasping task -> constructor (its target is chosen by the
loop; section 5.5.3)."""


LATERAL_POLICIES = ("random", "model", "demonstrator")
"""Grasp policies that adapt their grasps' lateral angles on a 6-DoF cell (section 5.2; the
demonstrator of 5.3 tilts its ground-truth grasps with the same adapter)."""


def lateral_options(
    config: CellConfig, task: str, policy: str, completion: str = "adapted"
) -> dict:
    """The ``lateral`` option of a grasp policy on a cell with lateral hinges: the simulated
    hand's adapter of the ``completion`` named in :data:`LATERAL_COMPLETIONS` (5.2.2's
    :mod:`pipeline.adaptive`, or :mod:`pipeline.planar_first`); nothing on a planar cell.
    ValueError for an unknown completion, one other than ``adapted`` on a planar cell, or a
    task or policy that has no 6-DoF form yet."""
    if completion not in LATERAL_COMPLETIONS:
        raise ValueError(
            f"unknown lateral completion {completion!r}; known: {', '.join(LATERAL_COMPLETIONS)}"
        )
    if not config.lateral_hinges:
        if completion != "adapted":
            raise ValueError(f"lateral {completion!r} needs a cell with lateral hinges")
        return {}
    if task != "grasp" or policy not in LATERAL_POLICIES:
        raise ValueError(
            f"lateral hinges (6-DoF grasping) work with the grasp task's "
            f"{' and '.join(LATERAL_POLICIES)} policies, not {task} {policy!r}"
        )
    return {"lateral": LATERAL_COMPLETIONS[completion](gripper_model(config))}


CHECKED_POLICIES = ("model",)
"""Grasp policies that can run the model-based collision check while collecting."""


def collision_check_options(config: CellConfig, task: str, policy: str, check: bool) -> dict:
    """The ``collision_check`` option of the grasp task's model policy (the simulated hand,
    :func:`sim_collect.scene.gripper_model`) when ``check``; nothing otherwise. ValueError for
    a task or policy that cannot run the check."""
    if not check:
        return {}
    if task != "grasp" or policy not in CHECKED_POLICIES:
        raise ValueError(
            f"the collision check in collection works with the grasp task's "
            f"{' and '.join(CHECKED_POLICIES)} policy, not {task} {policy!r}"
        )
    return {"collision_check": gripper_model(config)}


def make_policy(name: str, widths_m: tuple[float, ...], task: str = "grasp", **options):
    """The policy ``name`` of ``task`` (:func:`sim_collect.tasks.policies`) for the cell's grasp
    widths; ``options`` are its own keyword arguments (``model_dir`` and ``strategy`` for
    ``"model"``)."""
    from sim_collect.tasks import policies  # the task's policies, imported by name

    task_policies = policies(task)
    if name not in task_policies:
        known = ", ".join(sorted(task_policies))
        raise ValueError(f"unknown {task} policy {name!r}; known: {known}")
    return task_policies[name](widths_m, **options)
