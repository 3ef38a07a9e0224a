"""Closed-loop pick-and-place from a goal image in the simulated cell (thesis section 6.7).

Every trial starts with a *demonstration*: the objects are dropped into the grasp bin (with
the clutter of the scenario), the simulator sets the demonstrated object(s) down at random
poses in the empty place bin, each on the face it rests on in the grasp bin turned by a random
yaw (standing in for the person of the thesis: a planar pick-and-place cannot turn an object
onto another face, so a goal on another face could not be reached), the place camera takes
the goal image, the ground truth keeps the demonstrated poses, and the cell goes back to the
grasp bin as dropped (:meth:`PlaceCell.demonstrate`). Then the pick-and-place controller
(:class:`pipeline.tasks.place.controller.PickPlaceController`, Fig. 6.7) grasps and places towards
the goal image, with the real Ruckig motions and MuJoCo contacts. Grasp and place turn the hand to
their angles exactly (``exact_yaw``), as in data collection.

* **Oracle** (the cell's ceiling, SIMULATION ONLY): before the controller, on the same scene
  (restored afterwards), the ground truth grasps the demonstrated object
  (:func:`sim_collect.oracle.plan_grasps`) and places it so that it lands on its demonstrated
  pose (:meth:`PlaceCell.oracle_pick_and_place`), through the same primitives; its errors are
  reported beside the controller's per scenario and mode (``oracle`` of the config).

* **Placement error** (Fig. 6.8): the translational (mm, in the plane) and rotational (°)
  distance between the demonstrated pose and the pose after the place, for trained
  (``place_blocks``) and unknown (``unknown_shapes``) objects, isolated and in clutter, with
  the default controller (N = 200 proposals and the merge NN) and the separated one (N = 1:
  best grasp and best place chosen independently). The rotation error is the smallest over
  the object's symmetries (:mod:`sim_collect.tasks.place.errors`); spheres have none. Only places of
  the demonstrated object count ("we measure only places of the correct object type"); a grasp
  of another object or a failed grasp is retried, up to ``max_grasp_attempts``. A planar
  pick-and-place cannot turn an object onto another face, so the trials also record whether
  it rests on the demonstrated face and, if so, its yaw error.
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

One module of about 700 lines, on purpose: :class:`PlaceCell` (demonstration, goal image,
oracle) and the experiments of section 6.7 that run on it (placement, selection with its
template-matching baseline, multi-step, insertion, the decision example) with their config
share one trial state; the error measures are apart (:mod:`sim_collect.tasks.place.errors`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from pipeline.config import load_config
from pipeline.geometry import Pose
from pipeline.grasp_height import place_height
from pipeline.tasks.place.controller import PickPlaceController
from pipeline.tasks.place.evaluation import (
    InsertionTrial,
    MultiStepTrial,
    OracleTrial,
    PlaceEvaluation,
    PlaceTrial,
    SelectionTrial,
)
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import OBJECT_SETS, GeomPart, ObjectSpec, sample_objects
from sim_collect.oracle import plan_grasps
from sim_collect.policies import Observation
from sim_collect.primitives import grasp, place
from sim_collect.scene import SCENES
from sim_collect.tasks.place.errors import (
    nearest_turn,
    planar_turn,
    quat_matrix,
    resting_face_error,
    rotation_error_deg,
    translation_error_mm,
)
from sim_collect.tasks.place.policies import PLACE_MARGIN_M

GRASP_SCENE, PLACE_SCENE = SCENES
TRAINED_SET = "place_blocks"
UNKNOWN_SET = "unknown_shapes"
DEMO_SEPARATION_M = 0.06
"""Objects demonstrated together are at least this far apart (multi-step goals)."""
TEMPLATE_ROTATIONS = 36
"""Rotations of the template in the template-matching baseline (every 10°)."""
OBJECT_HEIGHT_M = 0.005
"""A pixel at least this high above the floor shows an object (templates)."""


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
        """Drop every object into the grasp bin; set ``targets`` down at random poses of the
        empty place bin, each on the face it rests on in the grasp bin (its orientation there
        turned by the pose's yaw), take the goal image; then put the cell back as it was
        after the drop (:meth:`Cell.snapshot`).

        A planar pick-and-place turns an object about the vertical only, so a goal on another
        face than the object lies on cannot be reached (the thesis measures the error as the
        2D transformation that aligns goal and result images, which exists only on the same
        face). Goals set down upright were on another face for most cuboids and cylinders
        dropped into the bin: 90 degrees off even for a ground-truth pick-and-place.
        """
        cell = Cell(config, objects)
        cell.park_objects(range(len(objects)))
        cell.drop_objects(range(len(objects)), GRASP_SCENE, rng)
        dropped = cell.snapshot()
        resting = cell.object_quaternions()[targets]
        cell.set_down(targets, PLACE_SCENE, demo_poses(len(targets), cell, rng), resting)
        bench = cls(cell, targets, observe_scene(cell, PLACE_SCENE))
        cell.restore(dropped)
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
            exact_yaw=True,
        )
        if result.grasp_success:
            place(cell, PLACE_SCENE, decision.place_pose)
        held = result.held_object_ids if result.grasp_success else []
        return held, float(decision.timings_ms["total"])

    def oracle_pick_and_place(self, k: int, tried: set[int] | None = None) -> list[int]:
        """The ground truth's pick-and-place of target ``k`` (index into targets): the best
        untried grasp of it from :func:`sim_collect.oracle.plan_grasps` (``tried``: rotation
        indices of earlier attempts, updated), then a place that sets it down at its
        demonstrated pose, through the same primitives as the controller's. Returns the ids
        of the objects the grasp held ([] when it failed or the object has no grasp left).

        The place: the turn about the vertical that brings the held object onto its
        demonstrated orientation (:func:`planar_turn`; where it is held on another face, the
        turn that brings it nearest, :func:`nearest_turn`), and the TCP position that puts
        the object's centre, as it hangs in the hand now, on the demonstrated one; the height
        as the controller's (:func:`pipeline.grasp_height.place_height`). SIMULATION ONLY: it
        reads true poses.
        """
        cell, i = self.cell, self.targets[k]
        tried = set() if tried is None else tried
        depth, _ = cell.render(GRASP_SCENE, color=False)
        plan = plan_grasps(cell, GRASP_SCENE, depth)
        own = [c for c in (*plan.candidates, *plan.outside_walls) if c.object_index == i]
        left = [c for c in own if c.rotation_index not in tried]
        if not left:
            return []
        choice = left[0]
        tried.add(choice.rotation_index)
        result = grasp(
            cell,
            GRASP_SCENE,
            choice.pose,
            choice.width_m,
            PLACE_SCENE,
            release=False,
            exact_yaw=True,
        )
        if not result.grasp_success:
            return []
        if i in result.held_object_ids:
            place(cell, PLACE_SCENE, self.oracle_place_pose(k))
        else:
            place(cell, PLACE_SCENE, Pose(0.0, 0.0, 0.0, float(cell.tcp_pose(PLACE_SCENE).a)))
        return list(result.held_object_ids)

    def oracle_place_pose(self, k: int) -> Pose:
        """Where the oracle sets held target ``k`` down (:meth:`oracle_pick_and_place`)."""
        cell, i = self.cell, self.targets[k]
        tcp = cell.tcp_pose(PLACE_SCENE)
        origin = cell.layout.bin_origin(PLACE_SCENE)
        quat = cell.object_quaternions()[i]
        turn = planar_turn(self.goal_quaternions[k], quat, self.objects[i])
        if turn is None:  # held on another face (e.g. it leaned in the grasp bin)
            turn = nearest_turn(self.goal_quaternions[k], quat, self.objects[i])
        c, s = math.cos(turn), math.sin(turn)
        offset = cell.object_positions()[i][:2] - origin[:2] - np.array([tcp.x, tcp.y])
        turned = np.array([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]])
        x, y = self.goal_positions[k][:2] - origin[:2] - turned
        a = math.remainder(tcp.a + turn, 2 * math.pi)
        depth, _ = cell.render(PLACE_SCENE, color=False)
        z = place_height(depth, cell.camera_of(PLACE_SCENE), float(x), float(y), cell.config.bin)
        return Pose(float(x), float(y), z, a)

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
    oracle: bool = False,
) -> PlaceTrial:
    """Fig. 6.8: one demonstrated object (index 0) among ``clutter`` others. With ``oracle``
    the ground truth's pick-and-place (:func:`oracle_trial`) runs first from the same scene,
    which is then restored for the controller (the oracle draws from its own generator)."""
    objects = sample_objects(object_set, 1 + clutter, rng)
    scenario = f"{object_set}/{'isolated' if clutter == 0 else f'clutter_{clutter}'}"
    trial = PlaceTrial(scenario, "separated" if separated else "default", 0, False)
    bench = PlaceCell.demonstrate(config, objects, [0], rng)
    try:
        if oracle:
            start = bench.cell.snapshot()
            trial.oracle = oracle_trial(bench, rng.spawn(1)[0], max_grasp_attempts)
            bench.cell.restore(start)
        while trial.grasp_attempts < max_grasp_attempts:
            trial.grasp_attempts += 1
            held, ms = bench.pick_and_place(
                controller, rng, 1 if separated else proposals, separated
            )
            trial.controller_ms.append(ms)
            if held and bench.targets[0] not in held:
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


def oracle_trial(
    bench: PlaceCell, rng: np.random.Generator, max_grasp_attempts: int
) -> OracleTrial:
    """The oracle's pick-and-place of target 0 of ``bench`` (as :func:`placement_trial`'s
    loop: up to ``max_grasp_attempts`` grasps, another object's put back into the grasp bin
    with ``rng``; each attempt the best grasp of the target not tried yet)."""
    trial, tried = OracleTrial(), set()
    while trial.grasp_attempts < max_grasp_attempts:
        trial.grasp_attempts += 1
        held = bench.oracle_pick_and_place(0, tried)
        if held and bench.targets[0] not in held:
            trial.wrong_object_grasps += 1
            bench.cell.drop_objects(held, GRASP_SCENE, rng)
        elif held:
            trial.placed = True
            trial.translation_error_mm, trial.rotation_error_deg = bench.errors(0)
            trial.same_face, trial.yaw_error_deg = bench.face(0)
            break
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
    lo, _ = cell.object_extents(0, quat_matrix(cell.object_quaternions()[0]))
    centred = np.hypot(*(positions[0][:2] - positions[1][:2])) < INSERTED_OFF_CENTRE_M
    return bool(centred and positions[0][2] + lo[2] < rim_z - INSERTED_BELOW_TOP_M)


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
            if held and bench.targets[0] not in held:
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
    isolated_trials: int | None = None
    """``trials`` of the isolated scenarios (clutter 0) instead, where the headline error must
    rest on >= 100 trials (issue 15); ``None``: ``trials``."""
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
    oracle: bool = True
    """Run the ground truth's pick-and-place (:func:`oracle_trial`) on every placement
    trial's scene too: the cell's ceiling beside the controller's errors."""

    def __post_init__(self) -> None:
        for name in ("trials", "proposals", "max_grasp_attempts", "multi_step_objects"):
            if getattr(self, name) < 1:
                raise ValueError(f"evaluate_place.{name} must be >= 1, got {getattr(self, name)}")
        if self.isolated_trials is not None and self.isolated_trials < 1:
            raise ValueError(
                f"evaluate_place.isolated_trials must be >= 1, got {self.isolated_trials}"
            )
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
        return load_config(cls, values, "evaluate_place")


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
                trials = config.trials if clutter else config.isolated_trials or config.trials
                for t in range(trials):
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
                    oracle=config.oracle,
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
