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

import cv2
import numpy as np

from pipeline.adaptive import LateralAdapter
from pipeline.controller import GraspController
from pipeline.geometry import (
    BIN_MARGIN_M,
    NUM_ROTATIONS,
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    BinGeometry,
    OrthographicCamera,
    Pose,
    grasp_primitive_name,
    rotation_index_to_angle,
    shift_offset_local,
    shift_primitive_name,
)
from pipeline.grasp_height import action_height, jaws_inside_bin
from pipeline.inference.backends import DEFAULT_BACKEND
from pipeline.selection import parse_strategy
from pipeline.service.client import ControllerClient
from pipeline.shifting import EXPLORE_HIGH, EXPLORE_LOW, ShiftExploration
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
    """The model folder ``model_dir`` loaded here, or the service at ``controller_url`` (one)."""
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
    controller = GraspController.from_folder(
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
    ) -> None:
        self.strategy = parse_strategy(strategy)
        if lateral is not None and controller_url is not None:
            raise ValueError("6-DoF grasping (lateral hinges) runs the model in this process")
        model = load_planar_model(model_dir, controller_url, backend)
        self.controller, self.client = model.controller, model.client
        if self.controller is not None:
            self.controller.lateral = lateral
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

    Each observation updates :class:`pipeline.shifting.ShiftExploration` with the bin's best
    grasp probability; the shift is selected by ``strategy`` on rho ("increase") or on 1 - rho
    ("decrease"). Logged with policy ``model:<mode>:<strategy>`` and the estimated rho. Through
    the service the request carries the exploration's thresholds and mode and the answer its
    new mode (one inference per decision); the selection draws from a generator seeded by one
    draw of the shard's, as :class:`ModelPolicy` does.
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


POLICIES: dict[str, dict[str, Callable]] = {
    "grasp": {
        "random": RandomPolicy,
        "model": ModelPolicy,
        "oracle": OraclePolicy,
        "oracle_lookahead": OracleLookaheadPolicy,
    },
    "shift": {"random": RandomShiftPolicy, "model": ModelShiftPolicy},
    "semantic": {"random": RandomPolicy, "model": ModelPolicy, "oracle": OraclePolicy},
}
"""Task -> policy name (``--policy``) -> constructor taking the grasp widths and its options."""


LATERAL_POLICIES = ("random", "model")
"""Grasp policies that adapt their grasps' lateral angles on a 6-DoF cell (section 5.2)."""


def lateral_options(config: CellConfig, task: str, policy: str) -> dict:
    """The ``lateral`` option of a grasp policy on a cell with lateral hinges (the adapter of
    :mod:`pipeline.adaptive` for the simulated hand); nothing on a planar cell. ValueError for a
    task or policy that has no 6-DoF form yet."""
    if not config.lateral_hinges:
        return {}
    if task != "grasp" or policy not in LATERAL_POLICIES:
        raise ValueError(
            f"lateral hinges (6-DoF grasping) work with the grasp task's "
            f"{' and '.join(LATERAL_POLICIES)} policies, not {task} {policy!r}"
        )
    return {"lateral": LateralAdapter(gripper_model(config))}


def make_policy(name: str, widths_m: tuple[float, ...], task: str = "grasp", **options):
    """The policy ``name`` of ``task`` for the cell's grasp widths; ``options`` are its own
    keyword arguments (``model_dir`` and ``strategy`` for ``"model"``)."""
    if task not in POLICIES:
        raise ValueError(f"unknown task {task!r}; known: {', '.join(sorted(POLICIES))}")
    if name not in POLICIES[task]:
        known = ", ".join(sorted(POLICIES[task]))
        raise ValueError(f"unknown {task} policy {name!r}; known: {known}")
    return POLICIES[task][name](widths_m, **options)
