"""The oracle: planar grasps chosen from the simulator's ground truth, the cell's ceiling.

SIMULATION ONLY. The oracle reads the true poses and shapes of the objects (never available
on a real cell), so what it does must never be an input of learning: its actions are logged
with policy ``"oracle"`` / ``"oracle_lookahead"``. It exists to measure what the cell itself
allows: evaluated on the same trials as a learned model, its grasp rate separates "the model
chose badly" from "the gripper, bin or physics cannot do it here".

A candidate is a planar grasp of the thesis' primitive (section 5.1.1): a pose
``(x, y, z, a)`` in the bin frame (metres, radians; :mod:`pipeline.geometry`) and one of the
cell's pre-shaped widths ``d_m``, executed by :func:`sim_collect.primitives.grasp`. For every
object in the bin and every one of the ``NUM_ROTATIONS`` angles ``a`` (the jaws are symmetric
under pi, so ``a`` spans +-1.484 rad):

* the object's true extent along the closing direction (the gripper's local x, rotated by
  ``a``) and across it come from its geoms (:meth:`Cell.object_extents`); the grasp centre
  is the centre of that box, so compound objects are grasped about their middle;
* the width is the smallest of ``cell.config.grasp_widths_m`` that holds the extent plus
  ``WIDTH_MARGIN_M``; no width holds it: no candidate at this angle;
* both finger pads (``JAW_PATCH_M``) must lie inside the bin walls, ``WALL_MARGIN_M`` clear
  (:func:`pipeline.grasp_height.jaws_inside_bin`); where the centred grasp puts a pad on a
  wall, the grasp moves off the centre (along the closing direction, keeping ``GAP_M``
  between the object and the near pad, and across it by up to ``ACROSS_OFFSET_M``) by the
  least that clears the walls: the near finger then pushes the object towards the far one
  as the jaws close;
* the TCP height (fingertips) is ``HEIGHT_FRACTION`` of the object's true height above its
  lowest point, never deeper than ``GRASP_DEPTH_OFFSET_M`` below its top and never below the
  floor clearance, so the pads close over the widest part of round objects;
* the pad footprints (grown by ``PAD_MARGIN_M``) are read in the rendered depth image: a pad
  is free when everything under it is at least ``PAD_CLEARANCE_M`` below the TCP. Where a
  neighbour under a pad is higher, the TCP rises to clear it if the pads still hold the
  object there (:func:`grip_ceiling`: vertical sides up to ``MIN_GRIP_M`` below the top,
  round or tilted objects below their mid-height); else the pad would land on it.

Ranking (:func:`plan_grasps`) is by :attr:`GraspCandidate.tier`: free pads on faces met
squarely (:func:`face_alignment`: not a tilted box caught on its edges) first, then square
grasps whose pad lands on a neighbour just above the TCP, then free but not square or landing a
little higher, then the rest; objects by the tier of their best candidate, then the highest
object (nothing lies on it) or the most room under the pads; per object by tier, then the
tightest closing extent, then the most room under the pads. (In the 10-of-20 primitives bin,
trying every object's best candidate from snapshots gave 73 of 73 successes in tier 0, 13 of
13 within 5 mm of landing, free but not square 26 of 28 up to 70 mm wide and 9 of 21 at 86 mm,
18 % landing over 30 mm higher.) An object that fits a width but has no candidate with both
pads inside the walls is *wall-blocked*.

:class:`Oracle` adds what a closed loop needs: a grasp that failed and moved nothing is not
tried again until something moves (MuJoCo is deterministic: it would fail again), and with
no candidate left it gives up (:attr:`OracleChoice.candidate` is None).

The look-ahead (:func:`look_ahead`) tries the top candidates from a snapshot of the cell
(:meth:`Cell.snapshot`) and keeps the first that succeeds: the figure it gives is whether a
grasp exists at all, not whether the ranking found it.

The 6-DoF look-ahead (``tilted_tries`` > 0, a cell with lateral hinges) tries, after the
planar candidates, tilted versions of the wall-blocked objects' candidates (those no planar
grasp with both pads inside the walls reaches; 5.2 names bin collisions as what 6-DoF
grasping avoids):
:func:`tilted_candidates`, the same TCP, angle and width with b and c from
:data:`TILTS_RAD`, leaning the hand towards the bin's centre (Fig. 5.10a: grasps out of a
corner), the farthest lean first. It is the ceiling of the 6-DoF evaluations.

One module of about 640 lines, on purpose: the ground-truth grasp planner (candidates per
object, heights, wall clearance, ranking) and the look-ahead that tries its candidates are
one ceiling; the shift and place oracles live with their tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from pipeline.geometry import (
    GRASP_DEPTH_OFFSET_M,
    NUM_ROTATIONS,
    BinGeometry,
    OrthographicCamera,
    Pose,
    rot_z,
    rotation_index_to_angle,
)
from pipeline.grasp_height import FLOOR_CLEARANCE_M, JAW_PATCH_M, jaws_inside_bin
from sim_collect.cell import Cell, CellState
from sim_collect.objects import ObjectSpec
from sim_collect.primitives import PrimitiveResult

WIDTH_MARGIN_M = 0.006
"""A width holds an object if it is this much wider than the object's closing extent (3 mm on
each side for the servo's lag and the depth of the pads' contact)."""
WALL_MARGIN_M = 0.002
"""The finger pads stay this far inside the bin's inner walls."""
HEIGHT_FRACTION = 0.25
"""The TCP goes to this fraction of the object's height above its lowest point: the pads,
which reach well above the fingertips, close over the widest part of a sphere or a lying
cylinder, and the fingertips get under the wide rim of a flat hull. (Measured with the
look-ahead on 10 trials: lone hulls 90 % against 73 % at 0.4, 5 of 10 hulls 100 % against
78 %, primitives 10 of 20 97.1 % against 98.0 %.)"""
PAD_CLEARANCE_M = 0.002
"""A pad footprint is free when its highest depth pixel is this far below the TCP."""
ASKEW_MAX_WIDTH_M = 0.075
"""A grasp that does not meet faces squarely and needs a wider opening than this closes on
a tilted object's long diagonal (a leaning cylinder's rims): it rarely holds."""
LANDING_M = 0.005
"""How far above the TCP a pad may land on a neighbour and the grasp still hold (tiers of
:attr:`GraspCandidate.tier`)."""
PAD_MARGIN_M = 0.003
"""The footprint read for a pad is this much larger than the pad, outwards and on both sides
(whole pixels inside it count: a slanted edge of a neighbour at the pad's rim would not)."""
GAP_M = 0.0015
"""An off-centre grasp keeps at least this between the object and the nearer pad."""
ACROSS_OFFSET_M = 0.006
"""An off-centre grasp moves at most this far across the closing direction: the pads (20 mm
wide) still cover the object's middle, where a flat pad touches a sphere or a cylinder."""
OFFSET_STEPS = 9
"""Off-centre positions tried per direction (an odd count, the centre among them)."""
ALIGNED_COS = float(np.cos(np.radians(15.0)))
"""A grasp is *square* when the pads meet faces whose normals are within 15 degrees of the
closing direction (:func:`face_alignment`); tilted boxes caught on their edges twist out."""
MIN_GRIP_M = 0.012
"""Vertical sides are held if the pads overlap at least this much of them."""
ROUND_MARGIN_M = 0.002
"""Round or tilted objects are held with the fingertips this far below their mid-height."""
MOVED_M = 0.001
"""Memory: an object has moved when its centre moved more than this."""
LOOKAHEAD_TRIES = 5
"""Candidates the look-ahead tries at most per attempt."""
TILTS_RAD = (-0.5, -0.3, 0.0, 0.3, 0.5)
"""The lateral angles b and c (radians) of the 6-DoF look-ahead's tilted grasps."""
TILTED_TRIES = 500
"""Tilted grasps the 6-DoF look-ahead tries at most per attempt, after the planar ones: about
all of one object's at both widths. On the 20 corner trials of ``evaluate_6dof`` (one object
9-10 mm from two walls, out of planar reach) at most 250 tries filed 18 objects in 27
attempts, 3 of them at the second attempt after 250 fruitless tries. About 40 ms per try."""
MIN_LEAN = 0.05
"""A tilted grasp is tried only if its hand leans at least this much (the horizontal part of
its unit finger axis, towards the palm) towards the bin's centre. Tilted versions of every
planar candidate of 4 corner objects 12-13 mm from the walls (b, c in 0, +-0.3, +-0.5 rad)
filed their object in 75 of 792 tries leaning so, 2 of 96 within 0.05 of level and none of
792 leaning towards a wall."""


@dataclass(frozen=True)
class GraspCandidate:
    """One oracle grasp: pose in the bin frame, primitive and why it was ranked where it is."""

    object_index: int
    pose: Pose
    """Bin frame: TCP (x, y, z) in metres, a in radians."""
    rotation_index: int
    primitive_index: int
    """Index into the cell's ``grasp_widths_m``."""
    width_m: float
    closing_extent_m: float
    """The object's extent along the closing direction, metres."""
    top_z_m: float
    """The object's highest point, bin-frame z in metres."""
    pad_clearance_m: float
    """TCP height minus the highest depth pixel under either pad footprint (metres); positive
    means the pads descend to the TCP height without touching anything."""
    inside_walls: bool
    alignment: float = 1.0
    """:func:`face_alignment` of the closing direction with the object's faces, in [0, 1]."""

    @property
    def pads_free(self) -> bool:
        return self.pad_clearance_m >= PAD_CLEARANCE_M

    @property
    def square(self) -> bool:
        return self.alignment >= ALIGNED_COS

    @property
    def tier(self) -> int:
        """0 (best) to 3: free pads on square faces; square, a pad landing at most
        ``LANDING_M`` above the TCP (on a neighbour's top: it still holds); free pads (not
        square only up to ``ASKEW_MAX_WIDTH_M``) or a landing within three times that;
        anything else."""
        if self.pads_free and self.square:
            return 0
        if self.square and self.pad_clearance_m >= -LANDING_M:
            return 1
        askew = not self.square and self.width_m > ASKEW_MAX_WIDTH_M
        if (self.pads_free and not askew) or self.pad_clearance_m >= -3 * LANDING_M:
            return 2
        return 3


@dataclass(frozen=True)
class OraclePlan:
    """Ranked grasps of one bin from the ground truth.

    ``candidates`` (pads inside the walls) start with the best candidate of every object, in
    object rank, then the other candidates in rank; ``outside_walls`` are the ranked candidates
    whose pads would land on a wall. ``wall_blocked`` lists the objects that fit a width but
    only with a pad on a wall; ``too_wide`` those that fit no width at any rotation.
    """

    candidates: tuple[GraspCandidate, ...]
    outside_walls: tuple[GraspCandidate, ...]
    wall_blocked: tuple[int, ...]
    too_wide: tuple[int, ...]

    @property
    def best(self) -> GraspCandidate | None:
        """What the heuristic oracle grasps: the best candidate inside the walls; without one,
        the best with a pad on a wall (it will likely fail, but may move the object); None
        when no object fits any width."""
        if self.candidates:
            return self.candidates[0]
        return self.outside_walls[0] if self.outside_walls else None


def footprint_max_height(
    heights: np.ndarray,
    camera: OrthographicCamera,
    x: float,
    y: float,
    angle: float,
    size: tuple[float, float],
) -> float:
    """Highest surface (bin-frame z, metres) under a rectangle of the top-down image.

    heights: (H, W) bin-frame z of every pixel (NaN ignored); the rectangle is centred at
    bin-frame (x, y), ``size`` = (along, across) metres with "along" at ``angle`` (radians).
    Pixels whose centre lies inside count; -inf where none does.
    """
    along_half, across_half = size[0] / 2, size[1] / 2
    reach = np.hypot(along_half, across_half)
    u0, v0 = camera.xy_to_pixel(x, y)
    r = int(np.ceil(reach / camera.pixel_size_m)) + 1
    us = np.arange(max(int(u0) - r, 0), min(int(u0) + r + 2, camera.width_px))
    vs = np.arange(max(int(v0) - r, 0), min(int(v0) + r + 2, camera.height_px))
    if us.size == 0 or vs.size == 0:
        return -np.inf
    uu, vv = np.meshgrid(us, vs)
    px, py = camera.pixel_to_xy(uu, vv)
    c, s = np.cos(angle), np.sin(angle)
    along = c * (px - x) + s * (py - y)
    across = -s * (px - x) + c * (py - y)
    half_px = camera.pixel_size_m / 2
    inside = (np.abs(along) <= max(along_half, half_px)) & (
        np.abs(across) <= max(across_half, half_px)
    )
    values = heights[vv[inside], uu[inside]]
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else -np.inf


def pads_highest(
    heights: np.ndarray, camera: OrthographicCamera, pose: Pose, width_m: float
) -> float:
    """The highest surface (bin-frame z, metres) under either finger pad of a grasp at
    ``pose`` opened to ``width_m``, each footprint grown by ``PAD_MARGIN_M``."""
    # The footprint grows by the margin outwards and on both sides, not towards the object.
    size = (JAW_PATCH_M[0] + PAD_MARGIN_M, JAW_PATCH_M[1] + 2 * PAD_MARGIN_M)
    offset = width_m / 2 + size[0] / 2
    return max(
        footprint_max_height(
            heights,
            camera,
            pose.x + sign * offset * np.cos(pose.a),
            pose.y + sign * offset * np.sin(pose.a),
            pose.a,
            size,
        )
        for sign in (-1.0, 1.0)
    )


def grasp_height(bottom_z: float, top_z: float) -> float:
    """TCP height (bin-frame metres) for an object spanning ``bottom_z`` to ``top_z``."""
    z = bottom_z + HEIGHT_FRACTION * (top_z - bottom_z)
    return max(z, top_z - GRASP_DEPTH_OFFSET_M, FLOOR_CLEARANCE_M)


def _largest_part(spec: ObjectSpec, rotation: np.ndarray) -> tuple[str, np.ndarray]:
    """Kind and (3, 3) world axes (columns) of an object's largest part."""
    part = max(spec.parts, key=lambda p: float(np.prod(p.size)) if p.size else 0.0)
    part_rotation = np.empty(9)
    mujoco.mju_quat2Mat(part_rotation, np.asarray(part.quat, dtype=float))
    return part.kind, rotation @ part_rotation.reshape(3, 3)


def face_alignment(spec: ObjectSpec, rotation: np.ndarray, angle: float) -> float:
    """How squarely parallel pads closing along ``angle`` meet an object, in [0, 1].

    rotation: (3, 3) the body's world orientation. Taken for the object's largest part: a box
    gives the largest |cos| between the closing direction and a face normal; a cylinder the
    larger of |cos| to its axis (the flat ends) and |sin| (its side); a sphere, a mesh or
    anything else 1.
    """
    kind, axes = _largest_part(spec, rotation)
    closing = np.array([np.cos(angle), np.sin(angle), 0.0])
    if kind == "box":
        return float(np.max(np.abs(closing @ axes)))
    if kind == "cylinder":
        along = abs(float(closing @ axes[:, 2]))
        return max(along, float(np.sqrt(max(1.0 - along**2, 0.0))))
    return 1.0


def grip_ceiling(
    spec: ObjectSpec, rotation: np.ndarray, square: bool, bottom_z: float, top_z: float
) -> float:
    """The highest TCP height (bin-frame metres) that still holds an object.

    Vertical sides (a box resting on a face and met squarely, or a standing cylinder) hold
    wherever the pads overlap ``MIN_GRIP_M`` of them: up to that below the top. Anything else
    (a sphere, a lying cylinder, a tilted box) is held where it is widest, so the fingertips
    stay ``ROUND_MARGIN_M`` below its mid-height.
    """
    kind, axes = _largest_part(spec, rotation)
    if kind == "box":
        vertical_sides = square and float(np.max(np.abs(axes[2]))) >= ALIGNED_COS
    else:
        vertical_sides = kind == "cylinder" and abs(float(axes[2, 2])) >= ALIGNED_COS
    if vertical_sides:
        return top_z - MIN_GRIP_M
    return (bottom_z + top_z) / 2 - ROUND_MARGIN_M


def smallest_width(extent_m: float, widths_m: Sequence[float]) -> int | None:
    """Index of the narrowest width holding ``extent_m`` plus the margin, or None."""
    fitting = [i for i, w in enumerate(widths_m) if w >= extent_m + WIDTH_MARGIN_M]
    return min(fitting, key=lambda i: widths_m[i]) if fitting else None


def _object_rank(best: GraspCandidate) -> tuple:
    """Objects by their best candidate: inside the walls, then by tier; the highest object
    (nothing lies on it) among clean grasps, else the most room under the pads."""
    height = best.top_z_m if best.tier == 0 else best.pad_clearance_m
    return (not best.inside_walls, best.tier, -height)


def _within_object(c: GraspCandidate) -> tuple:
    return (c.tier, round(c.closing_extent_m, 3), -c.pad_clearance_m)


def plan_grasps(
    cell: Cell,
    scene: str,
    depth: np.ndarray,
    num_rotations: int = NUM_ROTATIONS,
    objects: Collection[int] | None = None,
) -> OraclePlan:
    """Rank the oracle's grasps of the objects in ``scene`` (a bin) from the ground truth.

    depth: (H, W) float32 metres, the bin's top-down image from :meth:`Cell.render` taken in
    the current state (it shows which pad footprints are free). ``objects`` (object indices)
    restricts the plan to those objects, e.g. the target class of semantic grasping; the
    others still count as neighbours under the pads.
    """
    camera = cell.camera_of(scene)
    if depth.shape != (camera.height_px, camera.width_px):
        raise ValueError(f"depth shape {depth.shape} does not match the camera {camera}")
    heights = camera.depth_to_z(depth)
    widths = cell.config.grasp_widths_m
    b = cell.config.bin
    walls = BinGeometry(b.length_m - 2 * WALL_MARGIN_M, b.width_m - 2 * WALL_MARGIN_M, b.depth_m)
    origin = cell.layout.bin_origin(scene)
    positions = cell.object_positions() - origin
    quaternions = cell.object_quaternions()
    angles = [rotation_index_to_angle(k, num_rotations) for k in range(num_rotations)]
    per_object: list[list[GraspCandidate]] = []
    wall_blocked, too_wide = [], []
    for index in cell.objects_in(scene):
        if objects is not None and index not in objects:
            continue
        spec = cell.objects[index]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, quaternions[index])
        rotation = rotation.reshape(3, 3)
        inside, outside = [], []
        for k, angle in enumerate(angles):
            # The object's box in the gripper's planar frame: x closing, y across.
            lo, hi = cell.object_extents(index, rot_z(-angle) @ rotation)
            extent = float(hi[0] - lo[0])
            primitive = smallest_width(extent, widths)
            if primitive is None:
                continue
            width = widths[primitive]
            local, within = _clear_of_walls(
                positions[index, :2], angle, lo[:2], hi[:2], width, walls
            )
            centre = positions[index, :2] + rot_z(angle)[:2, :2] @ local
            bottom = float(positions[index, 2] + lo[2])
            top = float(positions[index, 2] + hi[2])
            z = grasp_height(bottom, top)
            pose = Pose(float(centre[0]), float(centre[1]), z, angle)
            alignment = face_alignment(spec, rotation, angle)
            highest = pads_highest(heights, camera, pose, width)
            ceiling = grip_ceiling(spec, rotation, alignment >= ALIGNED_COS, bottom, top)
            if highest + PAD_CLEARANCE_M > z and highest + PAD_CLEARANCE_M <= ceiling:
                # Fingertips above what lies under the pads, still on the object's sides.
                pose = Pose(pose.x, pose.y, float(highest + PAD_CLEARANCE_M), angle)
            candidate = GraspCandidate(
                object_index=index,
                pose=pose,
                rotation_index=k,
                primitive_index=primitive,
                width_m=width,
                closing_extent_m=extent,
                top_z_m=top,
                pad_clearance_m=pose.z - highest,
                inside_walls=within,
                alignment=alignment,
            )
            (inside if within else outside).append(candidate)
        if inside:
            per_object.append(sorted(inside, key=_within_object))
        elif outside:
            wall_blocked.append(index)
            per_object.append(sorted(outside, key=_within_object))
        else:
            too_wide.append(index)
    per_object.sort(key=lambda cs: _object_rank(cs[0]))
    ranked = [cs[0] for cs in per_object] + [c for cs in per_object for c in cs[1:]]
    return OraclePlan(
        candidates=tuple(c for c in ranked if c.inside_walls),
        outside_walls=tuple(c for c in ranked if not c.inside_walls),
        wall_blocked=tuple(sorted(wall_blocked)),
        too_wide=tuple(sorted(too_wide)),
    )


def hand_lean(pose: Pose) -> float:
    """How far a pose's hand leans towards the bin's centre: the bin-frame (x, y) part of its
    unit finger axis (gripper z, towards the palm) along ``-sign(x), -sign(y)`` of its TCP;
    0 for a planar pose."""
    away = -np.sign([pose.x, pose.y])
    return float(pose.rotation_matrix()[:2, 2] @ away)


def tilted_candidates(
    candidates: Sequence[GraspCandidate], widths_m: Sequence[float]
) -> list[GraspCandidate]:
    """Tilted versions of ``candidates`` for the 6-DoF look-ahead: each with every (b, c) of
    :data:`TILTS_RAD` but (0, 0) whose :func:`hand_lean` is at least :data:`MIN_LEAN`, at
    its width and at the next narrower of ``widths_m`` (the cell's pre-shapes; a finger in a
    narrow gap beside the object needs the jaws no wider than it), ordered by that lean (in
    steps of 0.1, largest first), then by the candidates' order, its own width first."""
    tilted = []
    for rank, candidate in enumerate(candidates):
        p = candidate.pose
        shapes = [(candidate.primitive_index, candidate.width_m)]
        if candidate.primitive_index > 0:
            narrower = candidate.primitive_index - 1
            shapes.append((narrower, widths_m[narrower]))
        for b in TILTS_RAD:
            for c in TILTS_RAD:
                if b == 0.0 and c == 0.0:
                    continue
                pose = Pose(p.x, p.y, p.z, p.a, b, c)
                lean = hand_lean(pose)
                if lean < MIN_LEAN:
                    continue
                for order, (primitive, width) in enumerate(shapes):
                    tilted.append(
                        (
                            (-round(lean, 1), rank, order),
                            replace(candidate, pose=pose, primitive_index=primitive, width_m=width),
                        )
                    )
    tilted.sort(key=lambda entry: entry[0])
    return [candidate for _, candidate in tilted]


def _clear_of_walls(
    position: np.ndarray,
    angle: float,
    lo: np.ndarray,
    hi: np.ndarray,
    width_m: float,
    walls: BinGeometry,
) -> tuple[np.ndarray, bool]:
    """Where to grasp an object's planar box so both pads clear the walls, if anywhere.

    position: bin-frame (x, y) of the body; lo, hi: (2,) its box in the gripper's planar
    frame at ``angle`` (x closing, y across), relative to the body. Returns the grasp centre
    in that frame and whether its pads lie inside ``walls``: the box centre when it does,
    else the nearest off-centre position that does (``GAP_M``, ``ACROSS_OFFSET_M``), else the
    box centre and False.
    """
    centre = (lo + hi) / 2
    along_room = max((width_m - (hi[0] - lo[0])) / 2 - GAP_M, 0.0)
    across_room = min(ACROSS_OFFSET_M, (hi[1] - lo[1]) / 2)
    grid = np.linspace(-1.0, 1.0, OFFSET_STEPS)
    da, dc = np.meshgrid(grid * along_room, grid * across_room)
    offsets = np.stack([da.ravel(), dc.ravel()], axis=1)
    offsets = offsets[np.argsort(np.hypot(offsets[:, 0], offsets[:, 1]), kind="stable")]
    local = centre + offsets
    xy = position[:, None] + rot_z(angle)[:2, :2] @ local.T
    inside = jaws_inside_bin(xy[0], xy[1], np.full(len(local), angle), width_m, walls)
    if not inside.any():
        return centre, False
    return local[int(np.argmax(inside))], True


@dataclass(frozen=True)
class LookAhead:
    """What :func:`look_ahead` found: the chosen candidate and the outcome of its try.

    ``success_try`` is the 0-based try that succeeded (None: none of ``tries`` did; then
    ``candidate`` is the first, the heuristic's choice, and ``result`` its outcome).
    """

    candidate: GraspCandidate
    result: PrimitiveResult
    tries: int
    success_try: int | None


def look_ahead(
    cell: Cell,
    candidates: Sequence[GraspCandidate],
    attempt: Callable[[GraspCandidate], PrimitiveResult],
    max_tries: int = LOOKAHEAD_TRIES,
    restore: bool = False,
    succeeded: Callable[[PrimitiveResult], bool] = lambda result: result.grasp_success,
) -> LookAhead:
    """Try up to ``max_tries`` candidates in order from the current state; stop at a success
    (``succeeded``: by default the object was filed).

    ``attempt`` executes one candidate on ``cell`` (e.g. :func:`sim_collect.primitives.grasp`
    into the filing bin). Between tries the cell goes back to the state before the first
    (:meth:`Cell.snapshot`). At the end the cell is as the chosen candidate's try left it
    (the first success, else the first try), which is what executing it gives: MuJoCo is
    deterministic. ``restore=True`` instead leaves the cell as it was before any try (the
    policy of :mod:`sim_collect.policies` returns the choice and the loop executes it).
    Raises ValueError without candidates.
    """
    if not candidates:
        raise ValueError("look_ahead needs at least one candidate")
    tries = list(candidates[: max(1, max_tries)])
    start = cell.snapshot()
    first: tuple[PrimitiveResult, CellState | None] | None = None
    for i, candidate in enumerate(tries):
        if i:
            cell.restore(start)
        result = attempt(candidate)
        if succeeded(result):
            if restore:
                cell.restore(start)
            return LookAhead(candidate, result, i + 1, i)
        if i == 0:
            after = cell.snapshot() if len(tries) > 1 and not restore else None
            first = (result, after)
    assert first is not None
    result, after = first
    if restore:
        cell.restore(start)
    elif after is not None:
        cell.restore(after)
    return LookAhead(tries[0], result, len(tries), None)


@dataclass(frozen=True)
class OracleChoice:
    """What :meth:`Oracle.choose` decided: the candidate (None: nothing left to try), the plan
    it came from and, with the look-ahead, what the tries found."""

    candidate: GraspCandidate | None
    plan: OraclePlan
    look_ahead: LookAhead | None = None


def _memory_key(candidate: GraspCandidate) -> tuple[int, int, float, float, int]:
    c = candidate
    return (c.object_index, c.rotation_index, c.pose.b, c.pose.c, c.primitive_index)


class Oracle:
    """The ground-truth grasp chooser of a closed loop, with memory of fruitless grasps.

    ``max_tries`` 1 is the heuristic (the best-ranked candidate); more is the look-ahead
    (:func:`look_ahead` over that many), and ``tilted_tries`` > 0 the 6-DoF look-ahead (up to
    that many :func:`tilted_candidates` of the wall-blocked objects after the planar ones; a
    cell with lateral hinges).
    A candidate (object, rotation, tilt, width) whose grasp failed without moving its object
    more than ``MOVED_M`` is ruled out (MuJoCo is deterministic: from the same state it fails
    again) until that object moves or an object leaves the bin; every tried candidate of a
    fruitless look-ahead is.
    """

    def __init__(self, max_tries: int = 1, tilted_tries: int = 0) -> None:
        if max_tries < 1:
            raise ValueError(f"max_tries must be >= 1, got {max_tries}")
        if tilted_tries < 0 or (tilted_tries and max_tries == 1):
            raise ValueError(
                f"tilted_tries must be >= 0 and needs the look-ahead (max_tries > 1), got "
                f"{tilted_tries} with max_tries {max_tries}"
            )
        self.max_tries = max_tries
        self.tilted_tries = tilted_tries
        self._ruled_out: dict[tuple[int, int, float, float, int], np.ndarray] = {}
        """(object, rotation index, b, c, primitive) -> the object's position when its grasp
        failed."""
        self._last: tuple[dict[int, np.ndarray], list[GraspCandidate]] | None = None

    @staticmethod
    def _bin_state(cell: Cell, scene: str) -> dict[int, np.ndarray]:
        positions = cell.object_positions()
        return {i: positions[i] for i in cell.objects_in(scene)}

    def _update_memory(self, state: dict[int, np.ndarray]) -> None:
        if self._last is not None:
            before, tried = self._last
            self._last = None
            if before.keys() != state.keys():
                # An object left (or came into) the bin: its neighbours may be free now.
                self._ruled_out.clear()
                return
            for c in tried:
                i = c.object_index
                if np.linalg.norm(state[i] - before[i]) <= MOVED_M:
                    self._ruled_out[_memory_key(c)] = before[i]
        self._ruled_out = {
            key: at
            for key, at in self._ruled_out.items()
            if key[0] in state and np.linalg.norm(state[key[0]] - at) <= MOVED_M
        }

    def choose(
        self,
        cell: Cell,
        scene: str,
        depth: np.ndarray,
        execute: Callable[[GraspCandidate], PrimitiveResult] | None = None,
        restore: bool = False,
        objects: Collection[int] | None = None,
    ) -> OracleChoice:
        """Plan the bin (``depth`` its current image), drop ruled-out candidates, choose.

        With the look-ahead (``max_tries`` > 1) ``execute`` runs one candidate on ``cell``;
        then the cell ends as the chosen candidate's try left it, or with ``restore`` as it
        was (see :func:`look_ahead`). Without ``execute`` the heuristic's choice is returned.
        ``objects`` restricts the choice to those objects (:func:`plan_grasps`).
        """
        state = self._bin_state(cell, scene)
        self._update_memory(state)
        plan = plan_grasps(cell, scene, depth, objects=objects)
        left = [c for c in plan.candidates if _memory_key(c) not in self._ruled_out]
        if self.max_tries == 1 or execute is None:
            if not left:
                return OracleChoice(None, plan)
            self._last = (state, left[:1])
            return OracleChoice(left[0], plan)
        tries = left[: self.max_tries]
        if self.tilted_tries:
            # Tilting is for what the walls block (5.2: "collision avoidance between the
            # gripper and the bin"): only the wall-blocked objects' candidates.
            tilted = tilted_candidates(plan.outside_walls, cell.config.grasp_widths_m)
            tries += [c for c in tilted if _memory_key(c) not in self._ruled_out][
                : self.tilted_tries
            ]
        if not tries:
            return OracleChoice(None, plan)
        found = look_ahead(cell, tries, execute, len(tries), restore)
        tried = tries[: found.tries]
        self._last = (state, tried if found.success_try is None else [])
        return OracleChoice(found.candidate, plan, found)
