"""Closed-loop pick-and-place from a goal image in the simulated cell (thesis section 6.7).

Every trial starts with a *demonstration*: the simulator sets the object(s) down upright at
random poses in the empty place bin (standing in for the person of the thesis), the place
camera takes the goal image, and the ground truth keeps the demonstrated poses. Then the
objects are dropped into the grasp bin (with the clutter of the scenario) and the
pick-and-place controller (:class:`pipeline.place.PickPlaceController`, Fig. 6.7) grasps and
places towards the goal image, with the real Ruckig motions and MuJoCo contacts.

* **Placement error** (Fig. 6.8): the translational (mm, in the plane) and rotational (°)
  distance between the demonstrated pose and the pose after the place, for trained
  (``place_blocks``) and unknown (``unknown_shapes``) objects, isolated and in clutter, with
  the default controller (N = 200 proposals and the merge NN) and the separated one (N = 1:
  best grasp and best place chosen independently). The rotation error is the smallest over
  the object's symmetries (:func:`rotation_error_deg`); spheres have none. Only places of the
  demonstrated object count ("we measure only places of the correct object type"); a grasp
  of another object or a failed grasp is retried, up to ``max_grasp_attempts``. A planar
  pick-and-place cannot turn an object onto another face, so the trials also record whether
  it rests on the demonstrated face and, if so, its yaw error (:func:`resting_face_error`).
* **Selection** (Fig. 6.10): the demonstrated object lies among 5 different objects in the
  grasp bin; a trial succeeds if it is the object picked and placed. Baselines: random
  selection (1 in 5, analytic) and template matching (:func:`template_match_selection`: the
  demonstrated object's height template from the goal image is matched over rotations
  against the grasp scene with OpenCV, and the object under the best match is selected).
* **Multi-step** (Fig. 6.11): one goal image with several demonstrated objects; the
  controller repeats pick-and-place with the same goal until every object is placed or the
  attempts run out; every object's placement error is measured at the end.
* **Insertion** (Table 6.1): the demonstration sets an object into a pocket fixture (a heavy
  frame with :data:`INSERTION_CLEARANCE_M` of clearance on each side) in the place bin; the
  robot picks it from the grasp bin (isolated or in clutter) and has to place it back in.
  Success: it ends in the pocket, below the rim (:func:`is_inserted`). As in the thesis the
  robot never learned to insert; the fixture is not in the training data.
* **Inference time**: the controller's end-to-end time per decision.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from pipeline.config import check_fields
from pipeline.place import PickPlaceController
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import OBJECT_SETS, GeomPart, ObjectSpec, sample_objects
from sim_collect.place_policies import PLACE_MARGIN_M
from sim_collect.policies import Observation
from sim_collect.primitives import grasp, place
from sim_collect.scene import SCENES

GRASP_SCENE, PLACE_SCENE = SCENES
TRAINED_SET = "place_blocks"
UNKNOWN_SET = "unknown_shapes"
DEMO_SEPARATION_M = 0.06
"""Objects demonstrated together are at least this far apart (multi-step goals)."""
TEMPLATE_ROTATIONS = 36
"""Rotations of the template in the template-matching baseline (every 10°)."""
OBJECT_HEIGHT_M = 0.005
"""A pixel at least this high above the floor shows an object (templates)."""


# --- geometry of the ground truth ---------------------------------------------------------


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _box_symmetries(half_sizes: np.ndarray) -> list[np.ndarray]:
    """The proper rotations (signed permutations, det +1) that map a box onto itself."""
    found = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in np.ndindex(2, 2, 2):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = 1.0 if s == 0 else -1.0
            if np.linalg.det(m) > 0 and np.allclose(np.abs(m) @ half_sizes, half_sizes, rtol=1e-6):
                found.append(m)
    return found


def _angle_deg(rotation: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))


def rotation_error_deg(goal_quat, final_quat, spec: ObjectSpec) -> float:
    """Rotation between two orientations (w, x, y, z) of one object, up to its symmetries.

    A box: the smallest angle over the rotations that map it onto itself (a cube has 24, a
    cuboid 4); a cylinder: the angle between the axes (its own turn and a flip do not
    count); a sphere: NaN (no orientation); anything else: the plain angle.
    """
    goal, final = _quat_matrix(goal_quat), _quat_matrix(final_quat)
    part = spec.parts[0] if len(spec.parts) == 1 else None
    if part is not None and part.kind == "sphere":
        return math.nan
    if part is not None and part.kind == "cylinder":
        cos = abs(float(goal[:, 2] @ final[:, 2]))
        return math.degrees(math.acos(min(cos, 1.0)))
    symmetries = [np.eye(3)]
    if part is not None and part.kind == "box":
        symmetries = _box_symmetries(np.asarray(part.size))
    return min(_angle_deg(goal.T @ final @ s) for s in symmetries)


SAME_FACE_TILT_DEG = 20.0
"""An object rests on the demonstrated face when, up to its symmetries, the rotation from the
demonstrated to the final pose tilts the vertical by less than this."""


def resting_face_error(goal_quat, final_quat, spec: ObjectSpec) -> tuple[bool | None, float]:
    """(rests on the demonstrated face, yaw error in degrees) of one object, up to its
    symmetries: a planar pick-and-place can turn an object about the vertical but not onto
    another face. The yaw error is NaN when the face differs or the object has no yaw (a
    sphere: (None, NaN); a cylinder: only the face counts)."""
    goal, final = _quat_matrix(goal_quat), _quat_matrix(final_quat)
    part = spec.parts[0] if len(spec.parts) == 1 else None
    if part is not None and part.kind == "sphere":
        return None, math.nan
    if part is not None and part.kind == "cylinder":
        same = rotation_error_deg(goal_quat, final_quat, spec) < SAME_FACE_TILT_DEG
        return same, math.nan
    symmetries = [np.eye(3)]
    if part is not None and part.kind == "box":
        symmetries = _box_symmetries(np.asarray(part.size))
    yaws = []
    for sym in symmetries:
        world = final @ sym @ goal.T  # the rotation that takes the demonstrated pose to the final
        if math.degrees(math.acos(float(np.clip(world[2, 2], -1.0, 1.0)))) < SAME_FACE_TILT_DEG:
            yaws.append(abs(math.degrees(math.atan2(world[1, 0], world[0, 0]))))
    return (True, min(yaws)) if yaws else (False, math.nan)


def translation_error_mm(goal_position, final_position) -> float:
    """Planar distance (x, y) between two positions, millimetres."""
    return 1e3 * float(np.hypot(*(np.asarray(final_position)[:2] - np.asarray(goal_position)[:2])))


# --- results ------------------------------------------------------------------------------


@dataclass
class PlaceTrial:
    """One pick-and-place towards one demonstrated object."""

    scenario: str
    mode: str
    """``"default"`` (N proposals, merge NN) or ``"separated"`` (N = 1)."""
    grasp_attempts: int
    placed: bool
    """The demonstrated object was grasped and placed."""
    translation_error_mm: float | None = None
    rotation_error_deg: float | None = None
    same_face: bool | None = None
    """The object rests on the demonstrated face (:func:`resting_face_error`)."""
    yaw_error_deg: float | None = None
    """The yaw error of an object on the demonstrated face, else NaN."""
    wrong_object_grasps: int = 0
    controller_ms: list[float] = field(default_factory=list)


@dataclass
class SelectionTrial:
    mode: str
    """``"default"``, or ``"template_matching"`` (baseline)."""
    correct: bool
    grasp_attempts: int = 0


@dataclass
class MultiStepTrial:
    objects: int
    attempts: int
    placed: int
    translation_errors_mm: list[float]
    rotation_errors_deg: list[float]


# --- the evaluation cell ------------------------------------------------------------------


def observe_scene(cell: Cell, scene: str) -> Observation:
    """The scene's images now, as a policy or the controller sees them (nothing logged)."""
    depth, color = cell.render(scene, color=cell.config.render_color)
    return Observation(scene, depth, color, cell.camera_of(scene), cell.config.bin, cell.time_ns)


def _images(observation: Observation) -> tuple:
    """(depth, colour, camera, bin) of an observation, as the controller takes them."""
    return observation.depth, observation.color, observation.camera, observation.bin


def demo_poses(
    count: int, cell: Cell, rng: np.random.Generator, tries: int = 1000
) -> list[tuple[float, float, float]]:
    """``count`` planar poses (x, y, yaw) in the place bin, :data:`DEMO_SEPARATION_M` apart:
    the first of ``tries`` random sets whose positions are all that far apart."""
    half = np.array(cell.config.bin_inner_m[:2]) / 2 - PLACE_MARGIN_M
    for _ in range(tries):
        xy = rng.uniform(-half, half, size=(count, 2))
        gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        if count == 1 or gaps[np.triu_indices(count, 1)].min() >= DEMO_SEPARATION_M:
            yaws = rng.uniform(-np.pi, np.pi, size=count)
            return [(float(x), float(y), float(a)) for (x, y), a in zip(xy, yaws, strict=True)]
    raise ValueError(f"cannot demonstrate {count} objects {DEMO_SEPARATION_M} m apart in the bin")


class PlaceCell:
    """A cell after a demonstration: its goal image and the demonstrated poses of ``targets``."""

    def __init__(self, cell: Cell, targets: list[int], goal: Observation) -> None:
        self.cell = cell
        self.objects = cell.objects
        self.targets = targets
        self.goal = goal
        self.goal_positions = cell.object_positions()[targets]
        self.goal_quaternions = cell.object_quaternions()[targets]

    @classmethod
    def demonstrate(
        cls,
        config: CellConfig,
        objects: list[ObjectSpec],
        targets: list[int],
        rng: np.random.Generator,
    ) -> PlaceCell:
        """Set ``targets`` down at random poses of the empty place bin, take the goal image,
        then drop every object into the grasp bin."""
        cell = Cell(config, objects)
        cell.park_objects(range(len(objects)))
        cell.set_down(targets, PLACE_SCENE, demo_poses(len(targets), cell, rng))
        bench = cls(cell, targets, observe_scene(cell, PLACE_SCENE))
        cell.drop_objects(range(len(objects)), GRASP_SCENE, rng)
        return bench

    def face(self, k: int) -> tuple[bool | None, float]:
        """Whether target ``k`` rests on its demonstrated face, and its yaw error (°)."""
        i = self.targets[k]
        final = self.cell.object_quaternions()[i]
        return resting_face_error(self.goal_quaternions[k], final, self.objects[i])

    def errors(self, k: int) -> tuple[float, float]:
        """Translation (mm) and rotation (°) error of target ``k`` (index into targets)."""
        i = self.targets[k]
        position = self.cell.object_positions()[i]
        quat = self.cell.object_quaternions()[i]
        return (
            translation_error_mm(self.goal_positions[k], position),
            rotation_error_deg(self.goal_quaternions[k], quat, self.objects[i]),
        )

    def pick_and_place(
        self,
        controller: PickPlaceController,
        rng: np.random.Generator,
        proposals: int,
        separated: bool,
    ) -> tuple[list[int], float]:
        """One decision on the current scenes and the goal, executed: (ids of the objects
        the grasp held, controller ms). The held object is placed; a failed grasp drops it."""
        cell = self.cell
        decision = controller.decide(
            _images(observe_scene(cell, GRASP_SCENE)),
            _images(observe_scene(cell, PLACE_SCENE)),
            (self.goal.depth, self.goal.color),
            rng,
            n=proposals,
            separated=separated,
        )
        result = grasp(
            cell,
            GRASP_SCENE,
            decision.grasp_pose,
            decision.gripper_width_m,
            PLACE_SCENE,
            release=False,
        )
        if result.grasp_success:
            place(cell, PLACE_SCENE, decision.place_pose)
        held = result.held_object_ids if result.grasp_success else []
        return held, float(decision.timings_ms["total"])

    def close(self) -> None:
        self.cell.close()


# --- the experiments ----------------------------------------------------------------------


def placement_trial(
    controller: PickPlaceController,
    config: CellConfig,
    object_set: str,
    clutter: int,
    separated: bool,
    rng: np.random.Generator,
    proposals: int,
    max_grasp_attempts: int,
) -> PlaceTrial:
    """Fig. 6.8: one demonstrated object (index 0) among ``clutter`` others."""
    objects = sample_objects(object_set, 1 + clutter, rng)
    scenario = f"{object_set}/{'isolated' if clutter == 0 else f'clutter_{clutter}'}"
    trial = PlaceTrial(scenario, "separated" if separated else "default", 0, False)
    bench = PlaceCell.demonstrate(config, objects, [0], rng)
    try:
        while trial.grasp_attempts < max_grasp_attempts:
            trial.grasp_attempts += 1
            held, ms = bench.pick_and_place(
                controller, rng, 1 if separated else proposals, separated
            )
            trial.controller_ms.append(ms)
            if held and 0 not in held:
                trial.wrong_object_grasps += 1
                # The wrong object went into the place bin: put it back among the clutter.
                bench.cell.drop_objects(held, GRASP_SCENE, rng)
            elif held:
                trial.placed = True
                trial.translation_error_mm, trial.rotation_error_deg = bench.errors(0)
                trial.same_face, trial.yaw_error_deg = bench.face(0)
                break
    finally:
        bench.close()
    return trial


def _heights(observation: Observation) -> np.ndarray:
    z = observation.camera.depth_to_z(observation.depth)
    return np.nan_to_num(z, nan=0.0).astype(np.float32)


def template_match_selection(
    goal: Observation, grasp_obs: Observation, goal_xy: tuple[float, float]
) -> tuple[float, float]:
    """The template-matching baseline (Fig. 6.10): bin-frame (x, y) of the best match.

    The template is the square of the goal's height image around the demonstrated object
    (its object pixels' bounding box, centred at ``goal_xy``); it is rotated in
    :data:`TEMPLATE_ROTATIONS` steps and matched against the grasp scene's height image by
    the sum of squared height differences (``cv2.TM_SQDIFF``: the floor around the object
    is part of the template, so a smaller or lower object matches worse).
    """
    heights = _heights(goal)
    u, v = goal.camera.xy_to_pixel(*goal_xy)
    ys, xs = np.nonzero(heights > OBJECT_HEIGHT_M)
    near = np.hypot(xs - u, ys - v) < DEMO_SEPARATION_M / 2 / goal.camera.pixel_size_m
    if not near.any():
        raise ValueError("the goal image shows no object at the demonstrated pose")
    half = int(max(np.abs(xs[near] - u).max(), np.abs(ys[near] - v).max())) + 2
    u0, v0 = round(u), round(v)
    patch = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    src = heights[max(v0 - half, 0) : v0 + half + 1, max(u0 - half, 0) : u0 + half + 1]
    patch[: src.shape[0], : src.shape[1]] = src
    scene = _heights(grasp_obs)
    best, best_uv = np.inf, (0.0, 0.0)
    centre = (half, half)
    for k in range(TEMPLATE_ROTATIONS):
        m = cv2.getRotationMatrix2D(centre, 360.0 * k / TEMPLATE_ROTATIONS, 1.0)
        template = cv2.warpAffine(patch, m, patch.shape[::-1])
        if template.shape[0] > scene.shape[0] or template.shape[1] > scene.shape[1]:
            raise ValueError("the template is larger than the grasp scene image")
        scores = cv2.matchTemplate(scene, template, cv2.TM_SQDIFF)
        value, _, (bu, bv), _ = cv2.minMaxLoc(scores)
        if value < best:
            best, best_uv = value, (bu + half, bv + half)
    x, y = grasp_obs.camera.pixel_to_xy(*best_uv)
    return float(x), float(y)


def selection_trials(
    controller: PickPlaceController,
    config: CellConfig,
    rng: np.random.Generator,
    proposals: int,
    max_grasp_attempts: int,
) -> list[SelectionTrial]:
    """Fig. 6.10, one trial: 5 objects, the demonstrated one is object 0; the controller's
    outcome and the template-matching baseline's choice on the same scene."""
    objects = sample_objects(TRAINED_SET, 5, rng)
    bench = PlaceCell.demonstrate(config, objects, [0], rng)
    try:
        cell = bench.cell
        grasp_obs = observe_scene(cell, GRASP_SCENE)
        goal_xy = bench.goal_positions[0][:2] - cell.layout.bin_origin(PLACE_SCENE)[:2]
        x, y = template_match_selection(bench.goal, grasp_obs, tuple(goal_xy))
        origin = cell.layout.bin_origin(GRASP_SCENE)[:2]
        in_bin = cell.object_positions()[:, :2] - origin
        nearest = int(np.argmin(np.hypot(in_bin[:, 0] - x, in_bin[:, 1] - y)))
        baseline = SelectionTrial("template_matching", nearest == 0)
        trial = SelectionTrial("default", False)
        while trial.grasp_attempts < max_grasp_attempts:
            trial.grasp_attempts += 1
            held, _ = bench.pick_and_place(controller, rng, proposals, separated=False)
            if held:
                trial.correct = 0 in held
                break
    finally:
        bench.close()
    return [trial, baseline]


def multi_step_trial(
    controller: PickPlaceController,
    config: CellConfig,
    rng: np.random.Generator,
    objects_count: int,
    proposals: int,
    attempts_per_object: int,
) -> MultiStepTrial:
    """Fig. 6.11: ``objects_count`` objects demonstrated in one goal image, placed one by one
    with the same goal; errors of every object at the end (NaN for one not placed)."""
    objects = sample_objects(TRAINED_SET, objects_count, rng)
    bench = PlaceCell.demonstrate(config, objects, list(range(objects_count)), rng)
    attempts, placed = 0, set()
    try:
        while len(placed) < objects_count and attempts < attempts_per_object * objects_count:
            attempts += 1
            held, _ = bench.pick_and_place(controller, rng, proposals, separated=False)
            placed.update(held)
        errors = [
            bench.errors(k) if k in placed else (math.nan, math.nan) for k in range(objects_count)
        ]
    finally:
        bench.close()
    return MultiStepTrial(
        objects_count,
        attempts,
        len(placed),
        [e[0] for e in errors],
        [e[1] for e in errors],
    )


def decision_example(
    controller: PickPlaceController, config: CellConfig, rng: np.random.Generator, proposals: int
) -> dict:
    """One decision of a clutter scene for the heatmaps of Fig. 6.6: the images, the
    decision's heatmaps and the chosen grasp and place."""
    objects = sample_objects(TRAINED_SET, 6, rng)
    bench = PlaceCell.demonstrate(config, objects, [0], rng)
    try:
        cell = bench.cell
        grasp_obs, place_obs = observe_scene(cell, GRASP_SCENE), observe_scene(cell, PLACE_SCENE)
        goal = (bench.goal.depth, bench.goal.color)
        decision = controller.decide(_images(grasp_obs), _images(place_obs), goal, rng, proposals)
    finally:
        bench.close()
    return {
        "grasp": grasp_obs,
        "place": place_obs,
        "goal": bench.goal,
        "decision": decision,
    }


# --- insertion (Table 6.1) ------------------------------------------------------------------

INSERTION_CLEARANCE_M = 0.001
"""Gap between an object and its pocket's walls on each side (thesis: "around 1 mm")."""
POCKET_WALL_M = (0.012, 0.015)
"""Thickness and height of the pocket's walls."""
POCKET_DENSITY_KG_M3 = 8000.0
"""A heavy (steel) fixture, so that a touching object does not push it away."""
INSERTION_SHAPES = {
    "square": GeomPart("box", (0.02, 0.02, 0.02)),
    "circle": GeomPart("cylinder", (0.02, 0.02)),
    "rectangle": GeomPart("box", (0.03, 0.015, 0.02)),
}
"""Table 6.1's objects here: a cube, a cylinder and a cuboid, each with a pocket that fits
its footprint (a square pocket for the cylinder) with :data:`INSERTION_CLEARANCE_M`."""
INSERTED_BELOW_TOP_M = 0.005
"""An object is inserted when its lowest point is this far below the pocket's rim."""


def insertion_objects(shape: str) -> list[ObjectSpec]:
    """[the object, its pocket]: a frame of four walls around a hole of the object's
    footprint plus the clearance, as one rigid fixture body."""
    part = INSERTION_SHAPES[shape]
    hx, hy = (part.size[0], part.size[0]) if part.kind == "cylinder" else part.size[:2]
    ix, iy = hx + INSERTION_CLEARANCE_M, hy + INSERTION_CLEARANCE_M
    t, h = POCKET_WALL_M[0] / 2, POCKET_WALL_M[1] / 2
    walls = (
        GeomPart("box", (ix + 2 * t, t, h), pos=(0.0, iy + t, 0.0)),
        GeomPart("box", (ix + 2 * t, t, h), pos=(0.0, -iy - t, 0.0)),
        GeomPart("box", (t, iy, h), pos=(ix + t, 0.0, 0.0)),
        GeomPart("box", (t, iy, h), pos=(-ix - t, 0.0, 0.0)),
    )
    radius = math.hypot(ix + 2 * t, iy + 2 * t) + h
    obj = ObjectSpec("insertion", shape, (part,), 600.0, 0.8, (0.8, 0.6, 0.3, 1.0), 0.04)
    pocket = ObjectSpec(
        "insertion", "pocket", walls, POCKET_DENSITY_KG_M3, 0.8, (0.5, 0.5, 0.55, 1.0), radius
    )
    return [obj, pocket]


INSERTED_OFF_CENTRE_M = 0.005
"""... and its centre this close (in the plane) to the pocket's: inside it, not beside it."""


def is_inserted(cell: Cell, rim_z: float) -> bool:
    """Whether object 0 sits in its pocket (object 1): its centre within
    :data:`INSERTED_OFF_CENTRE_M` of the pocket's and its lowest point
    :data:`INSERTED_BELOW_TOP_M` below the rim at world height ``rim_z`` (not on the walls)."""
    positions = cell.object_positions()
    lo, _ = cell.object_extents(0, _quat_matrix(cell.object_quaternions()[0]))
    centred = np.hypot(*(positions[0][:2] - positions[1][:2])) < INSERTED_OFF_CENTRE_M
    return bool(centred and positions[0][2] + lo[2] < rim_z - INSERTED_BELOW_TOP_M)


@dataclass
class InsertionTrial:
    shape: str
    mode: str
    clutter: int
    inserted: bool
    grasp_attempts: int
    translation_error_mm: float | None = None


def insertion_trial(
    controller: PickPlaceController,
    config: CellConfig,
    shape: str,
    clutter: int,
    separated: bool,
    rng: np.random.Generator,
    proposals: int,
    max_grasp_attempts: int,
) -> InsertionTrial:
    """Table 6.1: the demonstration sets the object into its pocket in the place bin; the
    robot has to pick it (isolated or among ``clutter`` objects) and place it back in."""
    objects = insertion_objects(shape) + sample_objects(TRAINED_SET, clutter, rng)
    cell = Cell(config, objects)
    mode = "separated" if separated else "default"
    trial = InsertionTrial(shape, mode, clutter, False, 0)
    try:
        cell.park_objects(range(len(objects)))
        pose = demo_poses(1, cell, rng)
        cell.set_down([1], PLACE_SCENE, pose)
        cell.set_down([0], PLACE_SCENE, pose)
        bench = PlaceCell(cell, [0], observe_scene(cell, PLACE_SCENE))
        goal_position = bench.goal_positions[0]
        rim_z = cell.layout.bin_origin(PLACE_SCENE)[2] + POCKET_WALL_M[1]
        cell.drop_objects([0, *range(2, len(objects))], GRASP_SCENE, rng)
        while trial.grasp_attempts < max_grasp_attempts:
            trial.grasp_attempts += 1
            n = 1 if separated else proposals
            held, _ = bench.pick_and_place(controller, rng, n, separated)
            if held and 0 not in held:
                cell.drop_objects(held, GRASP_SCENE, rng)
            elif held:
                trial.inserted = is_inserted(cell, rim_z)
                trial.translation_error_mm = translation_error_mm(
                    goal_position, cell.object_positions()[0]
                )
                break
    finally:
        cell.close()
    return trial


# --- the whole evaluation -----------------------------------------------------------------


@dataclass(frozen=True)
class EvaluatePlaceConfig:
    """Params section ``evaluate_place``."""

    seed: int = 0
    trials: int = 10
    """Trials per placement scenario and mode (Fig. 6.8)."""
    clutter: int = 5
    """Other objects in the grasp bin of the clutter scenarios."""
    object_sets: tuple[str, ...] = (TRAINED_SET, UNKNOWN_SET)
    selection_trials: int = 10
    multi_step_trials: int = 3
    multi_step_objects: int = 3
    insertion_trials: int = 5
    """Trials per shape, mode and setting (Table 6.1)."""
    insertion_shapes: tuple[str, ...] = tuple(INSERTION_SHAPES)
    """Keys of :data:`INSERTION_SHAPES`."""
    proposals: int = 200
    """N of Fig. 6.7 (grasp and place proposals each)."""
    max_grasp_attempts: int = 3
    backend: str = "torch"

    def __post_init__(self) -> None:
        for name in ("trials", "proposals", "max_grasp_attempts", "multi_step_objects"):
            if getattr(self, name) < 1:
                raise ValueError(f"evaluate_place.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("clutter", "selection_trials", "multi_step_trials", "insertion_trials"):
            if getattr(self, name) < 0:
                raise ValueError(f"evaluate_place.{name} must be >= 0, got {getattr(self, name)}")
        unknown = [s for s in self.insertion_shapes if s not in INSERTION_SHAPES]
        if unknown:
            known = ", ".join(INSERTION_SHAPES)
            raise ValueError(f"unknown insertion shapes {unknown}; known: {known}")
        unknown = [s for s in self.object_sets if s not in OBJECT_SETS]
        if unknown:
            raise ValueError(f"unknown object sets {unknown} in evaluate_place.object_sets")

    @classmethod
    def from_dict(cls, values: dict) -> EvaluatePlaceConfig:
        check_fields(cls, values, "evaluate_place")
        values = dict(values)
        for key in ("object_sets", "insertion_shapes"):
            if key in values:
                values[key] = tuple(values[key])
        return cls(**values)


@dataclass
class PlaceEvaluation:
    placements: list[PlaceTrial]
    selections: list[SelectionTrial]
    multi_step: list[MultiStepTrial]
    insertions: list[InsertionTrial]
    example: dict


def evaluate_place(
    model_dir: Path,
    config: EvaluatePlaceConfig,
    cell_config: CellConfig,
    progress: bool = True,
) -> PlaceEvaluation:
    """Every experiment of the module docstring with the model at ``model_dir``; each trial
    has its own generator (``[seed, experiment, trial]``), so results do not depend on order."""
    controller = PickPlaceController.from_folder(model_dir, backend=config.backend)
    jobs: list[tuple[str, int, object]] = []
    settings = sorted({0, config.clutter})
    for s, object_set in enumerate(config.object_sets):
        for clutter in settings:
            for separated in (False, True):
                for t in range(config.trials):
                    jobs.append(("placement", t, (s, object_set, clutter, separated)))
    jobs += [("selection", t, None) for t in range(config.selection_trials)]
    jobs += [("multi_step", t, None) for t in range(config.multi_step_trials)]
    for s, shape in enumerate(config.insertion_shapes):
        for clutter in settings:
            for separated in (False, True):
                for t in range(config.insertion_trials):
                    jobs.append(("insertion", t, (s, shape, clutter, separated)))
    result = PlaceEvaluation([], [], [], [], {})
    for kind, t, args in tqdm(jobs, desc="evaluate_place", disable=not progress):
        if kind == "placement":
            s, object_set, clutter, separated = args
            rng = np.random.default_rng([config.seed, 1 + s, clutter, int(separated), t])
            result.placements.append(
                placement_trial(
                    controller,
                    cell_config,
                    object_set,
                    clutter,
                    separated,
                    rng,
                    config.proposals,
                    config.max_grasp_attempts,
                )
            )
        elif kind == "selection":
            rng = np.random.default_rng([config.seed, 100, t])
            result.selections += selection_trials(
                controller, cell_config, rng, config.proposals, config.max_grasp_attempts
            )
        elif kind == "insertion":
            s, shape, clutter, separated = args
            rng = np.random.default_rng([config.seed, 400 + s, clutter, int(separated), t])
            result.insertions.append(
                insertion_trial(
                    controller,
                    cell_config,
                    shape,
                    clutter,
                    separated,
                    rng,
                    config.proposals,
                    config.max_grasp_attempts,
                )
            )
        else:
            rng = np.random.default_rng([config.seed, 200, t])
            result.multi_step.append(
                multi_step_trial(
                    controller,
                    cell_config,
                    rng,
                    config.multi_step_objects,
                    config.proposals,
                    config.max_grasp_attempts,
                )
            )
    rng = np.random.default_rng([config.seed, 300])
    result.example = decision_example(controller, cell_config, rng, config.proposals)
    return result
