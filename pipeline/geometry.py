"""The one geometry module: bin frame, pixel size, pixel <-> pose, rotation index <-> angle.

Conventions (thesis section 3.3.2):

* The *bin frame* (scene frame) has its origin at the centre of the bin's inner floor, x along
  the bin's long side, y along its short side, z up. Every pose of an action is in this frame.
* A pose is ``(x, y, z, a, b, c)`` in metres and radians: an extrinsic rotation ``a`` (alpha)
  about z, followed by intrinsic rotations ``b`` (beta) about x' and ``c`` (gamma) about y'.
  Planar actions have ``b = c = 0``.
* The gripper frame's origin is the tool centre point (TCP) between the fingertips, x is the
  closing direction of the jaws and z runs along the fingers from the fingertips up to the
  hand; a planar action (b = c = 0) approaches along -z, straight down into the bin.
* Images are top-down and orthographic: pixel ``(u, v)`` is column ``u`` and row ``v`` with
  ``(0, 0)`` at the top-left; image right is +x of the bin frame, image up is +y.

Nobody else writes a pixel size, a window size or a rotation count: import them from here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

WINDOW_SIZE_M = 0.10
"""Side of the grasp window seen by the network (section 5.1.2)."""
WINDOW_PX = 32
"""Side of the grasp window at the network input, in pixels."""
NETWORK_PIXEL_SIZE_M = WINDOW_SIZE_M / WINDOW_PX
"""3.125 mm per pixel at the network input."""

NUM_ROTATIONS = 20
"""Grasp rotations alpha evaluated per image (section 5.1.2)."""
ROTATION_LIMIT_RAD = 1.484
"""Rotations span [-limit, +limit]; a parallel gripper is symmetric under pi."""

GRIPPER_STROKE_M = 0.087
"""Maximum opening of the parallel-jaw gripper (Franka hand: 0-87 mm)."""
GRASP_WIDTHS_M = (0.025, 0.05, 0.07, 0.086)
"""Pre-shaped gripper widths d_m of the four grasp primitives (section 5.1.1)."""
SHIFT_DISTANCE_M = 0.03
"""Distance of a shift primitive along its direction in the gripper frame (section 5.4)."""
SHIFT_DIRECTIONS = ("+x", "+y", "-x", "-y")
"""Directions of the shift primitives in the gripper frame (section 5.4). The thesis shifts
along +x and +y over a full turn of rotations (its author's code: 26 over +-3 rad); the closed
gripper is symmetric under pi, so +x at alpha + pi is -x at alpha, and the four directions at
the 20 grasp rotations over +-1.484 rad cover every push direction with the grasp network's
rotations. Rotating a window by pi maps direction k to ``(k + 2) % 4``."""
SHIFT_WINDOW_M = 0.13
"""Side of the window about a shift pose in which the maximum grasp probability is taken
(eq. 5.10: about 50 % larger than the gripper; the thesis author's code: 0.13 m)."""
SHIFT_HEIGHT_M = 0.008
"""Fingertip height above the bin floor that a shift descends to; a guarded approach stops
earlier on an object in the way (section 5.4)."""
GRASP_DEPTH_OFFSET_M = 0.025
"""The grasp TCP goes this far below the surface read in the depth image (section 5.1.1)."""

BIN_MARGIN_M = 0.01
"""Actions keep their TCP this far inside the bin's inner walls (the bin mask, section 4.1)."""

DEFAULT_BIN_INNER_M = (0.25, 0.15, 0.09)
"""Inner length (x), width (y) and depth (z) of the default bin (15 x 25 x 9 cm)."""
SHIFT_BIN_INNER_M = (0.28, 0.18, 0.09)
"""Inner size of the small bin of the shifting experiments (18 x 28 cm, section 5.4.3)."""


def grasp_primitive_name(index: int) -> str:
    """Name of grasp primitive ``index`` (one per pre-shaped width, section 5.1.1)."""
    return f"grasp_{index}"


def shift_primitive_name(index: int) -> str:
    """Name of shift primitive ``index``, e.g. ``"shift_+x"`` (:data:`SHIFT_DIRECTIONS`)."""
    return f"shift_{SHIFT_DIRECTIONS[index]}"


def shift_offset_local(direction: str, distance_m: float = SHIFT_DISTANCE_M) -> tuple[float, float]:
    """(dx, dy) in the gripper frame of a shift in ``direction`` (one of SHIFT_DIRECTIONS)."""
    if direction not in SHIFT_DIRECTIONS:
        raise ValueError(f"shift direction must be one of {SHIFT_DIRECTIONS}, got {direction!r}")
    sign = 1.0 if direction[0] == "+" else -1.0
    return (sign * distance_m, 0.0) if direction[1] == "x" else (0.0, sign * distance_m)


def rotation_angles(num_rotations: int = NUM_ROTATIONS) -> np.ndarray:
    """Angles alpha (radians) of the rotation indices, shape (num_rotations,), ascending."""
    if num_rotations < 1:
        raise ValueError(f"num_rotations must be >= 1, got {num_rotations}")
    if num_rotations == 1:
        return np.zeros(1)
    return np.linspace(-ROTATION_LIMIT_RAD, ROTATION_LIMIT_RAD, num_rotations)


def rotation_index_to_angle(index: int, num_rotations: int = NUM_ROTATIONS) -> float:
    """Angle alpha (radians) of rotation ``index`` in ``[0, num_rotations)``."""
    if not 0 <= index < num_rotations:
        raise ValueError(f"rotation index {index} outside [0, {num_rotations})")
    return float(rotation_angles(num_rotations)[index])


def wrap_gripper_angle(angle: float) -> float:
    """Map an angle to the equivalent one in [-pi/2, pi/2) (the jaws are symmetric under pi)."""
    return (angle + math.pi / 2) % math.pi - math.pi / 2


def angle_to_rotation_index(angle: float, num_rotations: int = NUM_ROTATIONS) -> int:
    """Nearest rotation index to ``angle``, using the gripper's symmetry under pi."""
    angles = rotation_angles(num_rotations)
    wrapped = wrap_gripper_angle(angle)
    diff = np.abs(wrap_gripper_np(angles - wrapped))
    return int(np.argmin(diff))


def wrap_gripper_np(angles: np.ndarray) -> np.ndarray:
    """Vectorised :func:`wrap_gripper_angle`."""
    return (angles + np.pi / 2) % np.pi - np.pi / 2


@dataclass(frozen=True)
class Pose:
    """A pose in the bin frame: metres and radians, thesis Euler convention (section 3.3.2)."""

    x: float
    y: float
    z: float
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0

    def rotation_matrix(self) -> np.ndarray:
        """(3, 3) rotation: extrinsic a about z, then intrinsic b about x', c about y'."""
        return rot_z(self.a) @ rot_x(self.b) @ rot_y(self.c)

    def matrix(self) -> np.ndarray:
        """(4, 4) homogeneous transform from the gripper frame to the bin frame."""
        m = np.eye(4)
        m[:3, :3] = self.rotation_matrix()
        m[:3, 3] = (self.x, self.y, self.z)
        return m

    def translated_local(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Pose:
        """The pose moved by (dx, dy, dz) metres along its own axes."""
        offset = self.rotation_matrix() @ np.array([dx, dy, dz])
        return Pose(
            self.x + offset[0], self.y + offset[1], self.z + offset[2], self.a, self.b, self.c
        )

    def quaternion(self) -> tuple[float, float, float, float]:
        """Quaternion (w, x, y, z) of :meth:`rotation_matrix`: q_z(a) q_x(b) q_y(c)."""
        w, x, y, z = yaw_quaternion(self.a)
        cb, sb = math.cos(self.b / 2), math.sin(self.b / 2)
        w, x, y, z = w * cb - x * sb, w * sb + x * cb, y * cb + z * sb, z * cb - y * sb
        cc, sc = math.cos(self.c / 2), math.sin(self.c / 2)
        return (w * cc - y * sc, x * cc - z * sc, y * cc + w * sc, z * cc + x * sc)

    def jaw_flipped(self) -> Pose:
        """The same jaws turned by a half turn about their own z: ``(a + pi, -b, -c)``.

        ``rot_z(a + pi) rot_x(-b) rot_y(-c) = rot_z(a) rot_x(b) rot_y(c) rot_z(pi)``; empty
        parallel jaws are symmetric under it, so either pose grasps alike.
        """
        return Pose(self.x, self.y, self.z, self.a + np.pi, -self.b, -self.c)

    @property
    def is_planar(self) -> bool:
        """Whether the pose approaches straight down (b = c = 0)."""
        return self.b == 0.0 and self.c == 0.0

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, float]) -> Pose:
        return cls(**{k: float(d[k]) for k in ("x", "y", "z", "a", "b", "c") if k in d})


@dataclass(frozen=True)
class PoseError:
    """How far an executed pose is from its command: metres and radians.

    The position error is split along the commanded finger axis (the gripper's z; the bin's z
    for a planar pose): ``rise_m`` is how far the executed TCP lies back along it (positive
    when a guarded approach stopped before its target on contact), ``planar_m`` how far off
    that axis (for a planar pose: the distance in x, y). ``rotation_rad`` is the angle
    of the rotation from the commanded to the executed orientation in [0, pi], using the
    symmetry of the jaws under a half turn about their own z (:meth:`Pose.jaw_flipped`): for
    planar poses (b = c = 0) it is the yaw difference in [0, pi/2].
    """

    planar_m: float
    rise_m: float
    rotation_rad: float

    @classmethod
    def between(cls, commanded: Pose, executed: Pose) -> PoseError:
        rotation = commanded.rotation_matrix()
        relative = rotation.T @ executed.rotation_matrix()
        offset = np.array([executed.x - commanded.x, executed.y - commanded.y, executed.z])
        offset[2] -= commanded.z
        rise = float(offset @ rotation[:, 2])
        return cls(
            planar_m=float(np.linalg.norm(offset - rise * rotation[:, 2])),
            rise_m=rise,
            rotation_rad=min(_rotation_angle(relative), _rotation_angle(relative @ rot_z(np.pi))),
        )

    def exceeds(self, tolerance_m: float, tolerance_rad: float, stopped_on_contact: bool) -> bool:
        """Whether the pose is off its command: more than ``tolerance_m`` off the finger axis
        or beyond the target along it, more than ``tolerance_rad`` in orientation, or more than
        ``tolerance_m`` back along the axis unless a force stop (``stopped_on_contact``)
        explains it."""
        too_high = self.rise_m > tolerance_m and not stopped_on_contact
        return (
            self.planar_m > tolerance_m
            or self.rise_m < -tolerance_m
            or too_high
            or self.rotation_rad > tolerance_rad
        )


def _rotation_angle(rotation: np.ndarray) -> float:
    """Angle in [0, pi] of a (3, 3) rotation matrix (axis-angle)."""
    cos = (np.trace(rotation) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) of a rotation by ``angle`` radians about z."""
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


@dataclass(frozen=True)
class OrthographicCamera:
    """A top-down orthographic camera centred over the bin frame's origin.

    ``height_m`` is the camera's height above the bin floor (bin frame z), so a depth ``d``
    (metres along the viewing direction) is a surface at ``z = height_m - d``.
    """

    width_px: int
    height_px: int
    pixel_size_m: float
    height_m: float

    def __post_init__(self) -> None:
        if self.width_px < 1 or self.height_px < 1:
            raise ValueError(f"image size must be positive, got {self.width_px}x{self.height_px}")
        if not self.pixel_size_m > 0:
            raise ValueError(f"pixel size must be positive, got {self.pixel_size_m}")

    @property
    def view_width_m(self) -> float:
        return self.width_px * self.pixel_size_m

    @property
    def view_height_m(self) -> float:
        return self.height_px * self.pixel_size_m

    def pixel_to_xy(self, u: np.ndarray | float, v: np.ndarray | float) -> tuple:
        """Pixel centres (column u, row v) -> bin-frame (x, y) in metres."""
        x = (np.asarray(u, dtype=float) - (self.width_px - 1) / 2) * self.pixel_size_m
        y = ((self.height_px - 1) / 2 - np.asarray(v, dtype=float)) * self.pixel_size_m
        return x, y

    def xy_to_pixel(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple:
        """Bin-frame (x, y) in metres -> fractional pixel (column u, row v)."""
        u = np.asarray(x, dtype=float) / self.pixel_size_m + (self.width_px - 1) / 2
        v = (self.height_px - 1) / 2 - np.asarray(y, dtype=float) / self.pixel_size_m
        return u, v

    def depth_to_z(self, depth: np.ndarray | float) -> np.ndarray:
        """Depth (metres along the view axis) -> surface height z in the bin frame."""
        return self.height_m - np.asarray(depth, dtype=float)

    def z_to_depth(self, z: np.ndarray | float) -> np.ndarray:
        return self.height_m - np.asarray(z, dtype=float)

    def resized(self, pixel_size_m: float) -> OrthographicCamera:
        """The same view resampled to another pixel size (image size rounded)."""
        scale = self.pixel_size_m / pixel_size_m
        return OrthographicCamera(
            width_px=round(self.width_px * scale),
            height_px=round(self.height_px * scale),
            pixel_size_m=pixel_size_m,
            height_m=self.height_m,
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> OrthographicCamera:
        return cls(
            width_px=int(d["width_px"]),
            height_px=int(d["height_px"]),
            pixel_size_m=float(d["pixel_size_m"]),
            height_m=float(d["height_m"]),
        )


@dataclass(frozen=True)
class BinGeometry:
    """The inner box of a bin in its own frame: x in [-l/2, l/2], y in [-w/2, w/2], z in [0, d]."""

    length_m: float = DEFAULT_BIN_INNER_M[0]
    width_m: float = DEFAULT_BIN_INNER_M[1]
    depth_m: float = DEFAULT_BIN_INNER_M[2]

    def __post_init__(self) -> None:
        if min(self.length_m, self.width_m, self.depth_m) <= 0:
            raise ValueError(f"bin dimensions must be positive, got {self}")

    @property
    def volume_m3(self) -> float:
        return self.length_m * self.width_m * self.depth_m

    def contains_xy(self, x: np.ndarray | float, y: np.ndarray | float, margin_m: float = 0.0):
        """Whether (x, y) lies inside the bin, at least ``margin_m`` from the inner walls."""
        return (np.abs(x) <= self.length_m / 2 - margin_m) & (
            np.abs(y) <= self.width_m / 2 - margin_m
        )

    def pixel_mask(self, camera: OrthographicCamera, margin_m: float = 0.0) -> np.ndarray:
        """(H, W) bool: pixels whose centre lies inside the bin with ``margin_m`` to the walls."""
        u, v = np.meshgrid(np.arange(camera.width_px), np.arange(camera.height_px))
        x, y = camera.pixel_to_xy(u, v)
        return self.contains_xy(x, y, margin_m)
