"""How far a placed object ended from its demonstrated pose (thesis section 6.7, Fig. 6.8),
from the simulator's ground truth: the planar translation error, and the rotation error as
the smallest over the object's symmetries (:func:`shape_symmetries`: a box's, a ring's turns
by a segment, no turn about the axis of a cylinder or a bottle; spheres have none), whether
it rests on the demonstrated face and its yaw error then (:func:`resting_face_error`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from sim_collect.objects import GeomPart, ObjectSpec


def quat_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _box_symmetries(half_sizes) -> list[np.ndarray]:
    """The proper rotations (signed permutations, det +1) that map a box onto itself."""
    return list(_box_symmetries_of(tuple(float(h) for h in half_sizes)))


@functools.lru_cache(maxsize=256)
def _box_symmetries_of(half_sizes: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    half_sizes = np.asarray(half_sizes)
    found = []
    for perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
        for signs in np.ndindex(2, 2, 2):
            m = np.zeros((3, 3))
            for row, (col, s) in enumerate(zip(perm, signs, strict=True)):
                m[row, col] = 1.0 if s == 0 else -1.0
            if np.linalg.det(m) > 0 and np.allclose(np.abs(m) @ half_sizes, half_sizes, rtol=1e-6):
                found.append(m)
    return tuple(found)


def _angle_deg(rotation: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


SYMMETRY_TOLERANCE_M = 1e-6
"""Parts map onto each other when their centres and sizes agree to this (metres)."""
_FLIP_X = np.diag([1.0, -1.0, -1.0])
_CANDIDATES = (
    _box_symmetries(np.ones(3))  # the 24 rotations of a cube (all signed permutations)
    + [_rot_z(2 * math.pi * k / n) for n in range(3, 9) for k in range(1, n)]
    + [_rot_z(2 * math.pi * k / n) @ _FLIP_X for n in range(3, 9) for k in range(1, n)]
)
"""Rotations tried as an object's symmetries: the cube's, and turns by 2 pi k / n (n <= 8)
about the body z axis, alone and after a flip (a ring of 8 segments has those)."""


def _part_frame(part: GeomPart) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(part.pos, float), quat_matrix(part.quat)


def _part_maps_onto(part: GeomPart, rotation: np.ndarray, other: GeomPart) -> bool:
    """Whether ``part`` turned by ``rotation`` (about the body origin) is ``other``."""
    if part.kind != other.kind or not np.allclose(part.size, other.size, atol=1e-9):
        return False
    pos, frame = _part_frame(part)
    other_pos, other_frame = _part_frame(other)
    if np.linalg.norm(rotation @ pos - other_pos) > SYMMETRY_TOLERANCE_M:
        return False
    relative = other_frame.T @ rotation @ frame  # part's axes seen in other's frame
    if part.kind == "sphere":
        return True
    if part.kind == "cylinder":
        return abs(abs(relative[2, 2]) - 1.0) < 1e-6
    if part.kind == "box":
        return any(np.allclose(relative, m, atol=1e-6) for m in _box_symmetries_of(part.size))
    return np.allclose(relative, np.eye(3), atol=1e-9)  # a mesh: only itself


def _is_axisymmetric(spec: ObjectSpec) -> bool:
    """Every part a sphere or a cylinder on the body z axis (a cylinder, a bottle): turning
    the object about that axis changes nothing."""
    for part in spec.parts:
        pos, frame = _part_frame(part)
        if np.hypot(pos[0], pos[1]) > SYMMETRY_TOLERANCE_M:
            return False
        if part.kind == "cylinder" and abs(abs(frame[2, 2]) - 1.0) > 1e-6:
            return False
        if part.kind not in ("cylinder", "sphere"):
            return False
    return True


@functools.lru_cache(maxsize=256)
def shape_symmetries(spec: ObjectSpec) -> tuple[tuple[np.ndarray, ...], bool]:
    """(the proper rotations of the body frame that map the object onto itself, the identity
    first; whether it is also symmetric under every turn about its body z axis).

    Found from the parts (kind, size, position, orientation): a box has its 4, 8 or 24, a
    cylinder its flip, a ring of 8 segments its 16, an L none; a single sphere all (its list
    is just the identity and it has no orientation, see :func:`rotation_error_deg`)."""
    found = [np.eye(3)]
    for rotation in _CANDIDATES:
        if any(np.allclose(rotation, f, atol=1e-9) for f in found):
            continue
        if all(any(_part_maps_onto(p, rotation, q) for q in spec.parts) for p in spec.parts):
            found.append(rotation)
    return tuple(found), _is_axisymmetric(spec)


def _is_sphere(spec: ObjectSpec) -> bool:
    return len(spec.parts) == 1 and spec.parts[0].kind == "sphere"


def rotation_error_deg(goal_quat, final_quat, spec: ObjectSpec) -> float:
    """Rotation between two orientations (w, x, y, z) of one object, up to its symmetries.

    The smallest angle over the rotations that map the object onto itself
    (:func:`shape_symmetries`: a cube has 24, a cuboid 4, a ring of 8 segments 16); an
    axisymmetric object (a cylinder, a bottle): the angle between the axes, its own turn not
    counting (a flip only where it maps the object onto itself: a cylinder's does, a
    bottle's not); a sphere: NaN (no orientation); anything else: the plain angle.
    """
    goal, final = quat_matrix(goal_quat), quat_matrix(final_quat)
    if _is_sphere(spec):
        return math.nan
    symmetries, axisymmetric = shape_symmetries(spec)
    if axisymmetric:
        cos = max(float(goal[:, 2] @ (final @ s)[:, 2]) for s in symmetries)
        return math.degrees(math.acos(min(max(cos, -1.0), 1.0)))
    return min(_angle_deg(goal.T @ final @ s) for s in symmetries)


SAME_FACE_TILT_DEG = 20.0
"""An object rests on the demonstrated face when, up to its symmetries, the rotation from the
demonstrated to the final pose tilts the vertical by less than this. An axisymmetric object
whose axis is tilted less than this from the vertical stands upright (it has no yaw)."""


def _axis_turns(goal: np.ndarray, final: np.ndarray, flips: bool) -> list[float | None]:
    """An axisymmetric object's turns about the vertical (radians) that bring its axis from
    ``final`` (3, 3) onto ``goal``'s, one per orientation of the axis that counts (both where
    the object ``flips`` onto itself) whose tilt from the vertical is within
    :data:`SAME_FACE_TILT_DEG` of the goal's (the same face); None for an upright axis."""
    target = goal[:, 2]
    turns: list[float | None] = []
    for sign in (1.0, -1.0) if flips else (1.0,):
        axis = sign * final[:, 2]
        tilt = [math.degrees(math.acos(float(np.clip(v[2], -1.0, 1.0)))) for v in (target, axis)]
        if abs(tilt[0] - tilt[1]) >= SAME_FACE_TILT_DEG:
            continue
        if min(tilt[0], 180.0 - tilt[0]) < SAME_FACE_TILT_DEG:
            turns.append(None)  # upright (or upside down): no yaw to speak of
            continue
        cross = axis[0] * target[1] - axis[1] * target[0]
        turns.append(math.atan2(cross, axis[0] * target[0] + axis[1] * target[1]))
    return turns


def _flips(symmetries) -> bool:
    return any(s[2, 2] < 0 for s in symmetries)


def resting_face_error(goal_quat, final_quat, spec: ObjectSpec) -> tuple[bool | None, float]:
    """(rests on the demonstrated face, yaw error in degrees) of one object, up to its
    symmetries: a planar pick-and-place can turn an object about the vertical but not onto
    another face. The yaw error is NaN when the face differs or the object has no yaw (a
    sphere: (None, NaN); an axisymmetric object, a cylinder or a bottle, standing upright:
    only the face counts; lying, its yaw is that of its axis)."""
    goal, final = quat_matrix(goal_quat), quat_matrix(final_quat)
    if _is_sphere(spec):
        return None, math.nan
    symmetries, axisymmetric = shape_symmetries(spec)
    if axisymmetric:
        turns = _axis_turns(goal, final, _flips(symmetries))
        if not turns:
            return False, math.nan
        yaws = [abs(math.degrees(t)) for t in turns if t is not None]
        return True, (min(yaws) if yaws else math.nan)
    yaws = []
    for sym in symmetries:
        world = final @ sym @ goal.T  # the rotation that takes the demonstrated pose to the final
        if math.degrees(math.acos(float(np.clip(world[2, 2], -1.0, 1.0)))) < SAME_FACE_TILT_DEG:
            yaws.append(abs(math.degrees(math.atan2(world[1, 0], world[0, 0]))))
    return (True, min(yaws)) if yaws else (False, math.nan)


def planar_turn(goal_quat, quat, spec: ObjectSpec) -> float | None:
    """The turn about the vertical (radians, the smallest over the object's symmetries) that
    brings an object from orientation ``quat`` to ``goal_quat`` (w, x, y, z), or None when no
    turn does (it is not on the demonstrated face): what the oracle's place turns the object
    by. 0 for a sphere and an upright axisymmetric object."""
    if _is_sphere(spec):
        return 0.0
    goal, now = quat_matrix(goal_quat), quat_matrix(quat)
    symmetries, axisymmetric = shape_symmetries(spec)
    if axisymmetric:
        found = _axis_turns(goal, now, _flips(symmetries))
        turns = [0.0 if t is None else t for t in found]
    else:
        turns = []
        for sym in symmetries:
            world = goal @ sym @ now.T  # takes the current pose to the demonstrated one
            tilt = math.degrees(math.acos(float(np.clip(world[2, 2], -1.0, 1.0))))
            if tilt < SAME_FACE_TILT_DEG:
                turns.append(math.atan2(world[1, 0], world[0, 0]))
    return min(turns, key=abs) if turns else None


TURN_STEPS = 360
"""Turns about the vertical :func:`nearest_turn` tries (every degree)."""


def nearest_turn(goal_quat, quat, spec: ObjectSpec) -> float:
    """The turn about the vertical (radians, in (-pi, pi]) after which an object at ``quat``
    is nearest ``goal_quat`` (:func:`rotation_error_deg`, tried every degree; of equal ones
    the smallest turn): the best a planar place can do for an object held on another face
    than the demonstrated one. 0 for a sphere."""
    if _is_sphere(spec):
        return 0.0
    turns = np.linspace(-math.pi, math.pi, TURN_STEPS, endpoint=False) + 2 * math.pi / TURN_STEPS
    errors = []
    for t in turns:
        turned = np.array([math.cos(t / 2), 0.0, 0.0, math.sin(t / 2)])
        errors.append(rotation_error_deg(goal_quat, _quat_product(turned, quat), spec))
    best = min(range(len(turns)), key=lambda j: (round(errors[j], 6), abs(turns[j])))
    return float(turns[best])


def _quat_product(a, b) -> np.ndarray:
    """The quaternion (w, x, y, z) of rotation ``b`` followed by ``a``."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def translation_error_mm(goal_position, final_position) -> float:
    """Planar distance (x, y) between two positions, millimetres."""
    return 1e3 * float(np.hypot(*(np.asarray(final_position)[:2] - np.asarray(goal_position)[:2])))
