"""What the controller service and its client send: JSON bodies, images as base64 raw arrays.

A decision request holds the depth image ((H, W) float32 metres), the colour image ((H, W, 3)
uint8) or null, for a semantic grasping model the target's object image and omega_o, the camera
and the bin (as :class:`~pipeline.geometry.OrthographicCamera` and
:class:`~pipeline.geometry.BinGeometry`), the selection strategy (section 3.7), the primitive
kind and the seed of the selection's generator, so a request decides as an in-process call with
``np.random.default_rng(seed)`` does. A shift request may carry the exploration of section 5.4.1
(its thresholds and the mode the caller is in): the service updates the mode with the bin's
best grasp probability of the same inference and selects on 1 - rho in "decrease", answering
the new mode, so the state stays with the caller and one request is one inference. Arrays
travel as raw little-endian bytes in base64 (``{"shape", "dtype", "data"}``): no lossy or slow
image codec on the path.
"""

from __future__ import annotations

import base64
from dataclasses import asdict, dataclass

import numpy as np
from pydantic import BaseModel, Field

from pipeline.geometry import BinGeometry, OrthographicCamera, Pose

API_PREFIX = "/v1"
DTYPES = ("float32", "uint8")
"""Array dtypes a request may carry (depth: float32, colour: uint8)."""


class ArrayField(BaseModel):
    shape: list[int] = Field(min_length=1, max_length=3)
    dtype: str
    data: str
    """base64 of the array's raw little-endian bytes, C order."""


class CameraField(BaseModel):
    width_px: int
    height_px: int
    pixel_size_m: float
    height_m: float


class BinField(BaseModel):
    length_m: float
    width_m: float
    depth_m: float


class SceneField(BaseModel):
    """One top-down scene: its images, camera and bin."""

    depth: ArrayField
    color: ArrayField | None = None
    camera: CameraField
    bin: BinField


class ExplorationField(BaseModel):
    """The shift exploration of section 5.4.1
    (:class:`pipeline.tasks.shift.controller.ShiftExploration`): its thresholds on the bin's best
    grasp probability and the caller's current mode."""

    low: float
    high: float
    mode: str


class DecideRequest(SceneField):
    """A planar decision on one scene (grasp, grasp/shift or semantic grasping model)."""

    strategy: str = "top:1"
    kind: str = "grasp"
    seed: int = 0
    exploration: ExplorationField | None = None
    """A shift's exploration (kind ``"shift"`` of a grasp/shift model only)."""
    target: ArrayField | None = None
    """Semantic grasping (section 5.5): the object image (h, w, 3) uint8 of what to grasp."""
    object_weight: float | None = None
    """Semantic grasping: omega_o of eq. 5.11 (None: the controller's default)."""


class GoalField(BaseModel):
    """The goal image of the place scene (same camera)."""

    depth: ArrayField
    color: ArrayField | None = None


class PlaceRequest(BaseModel):
    """A pick-and-place decision (Fig. 6.7): the grasp scene, the place scene and its goal."""

    grasp: SceneField
    place: SceneField
    goal: GoalField
    n: int | None = None
    """Proposals per side (None: the controller's 200)."""
    strategy: str = "top"
    separated: bool = False
    seed: int = 0


def encode_array(array: np.ndarray) -> dict:
    """An array as an :class:`ArrayField` dict (float32 or uint8, any C-contiguous shape)."""
    array = np.asarray(array)
    if array.dtype.name not in DTYPES:
        raise ValueError(f"arrays travel as {' or '.join(DTYPES)}, not {array.dtype}")
    data = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
    return {
        "shape": list(array.shape),
        "dtype": array.dtype.name,
        "data": base64.b64encode(data.tobytes()).decode("ascii"),
    }


def decode_array(field: ArrayField, name: str) -> np.ndarray:
    """The array of an :class:`ArrayField`; ValueError naming ``name`` if it is malformed."""
    if field.dtype not in DTYPES:
        raise ValueError(f"{name}: dtype must be one of {DTYPES}, got {field.dtype!r}")
    if any(n < 1 for n in field.shape):
        raise ValueError(f"{name}: shape must be positive, got {field.shape}")
    try:
        raw = base64.b64decode(field.data, validate=True)
    except ValueError as error:
        raise ValueError(f"{name}: data is not base64: {error}") from error
    dtype = np.dtype(field.dtype).newbyteorder("<")
    expected = int(np.prod(field.shape)) * dtype.itemsize
    if len(raw) != expected:
        raise ValueError(
            f"{name}: {len(raw)} bytes for shape {field.shape} of {field.dtype} ({expected})"
        )
    return np.frombuffer(raw, dtype=dtype).reshape(field.shape).astype(field.dtype)


def decide_request(
    depth: np.ndarray,
    color: np.ndarray | None,
    camera: OrthographicCamera,
    bin_geometry: BinGeometry,
    strategy: str,
    kind: str,
    seed: int,
    target: np.ndarray | None = None,
    object_weight: float | None = None,
    exploration: dict | None = None,
) -> dict:
    """The JSON body of a decision request (``target``, ``object_weight``: semantic only;
    ``exploration``: ``{"low", "high", "mode"}`` of a shift, :class:`ExplorationField`)."""
    return {
        **_scene(depth, color, camera, bin_geometry),
        "strategy": strategy,
        "kind": kind,
        "seed": seed,
        "target": None if target is None else encode_array(target),
        "object_weight": object_weight,
        "exploration": exploration,
    }


def _scene(depth, color, camera, bin_geometry) -> dict:
    return {
        "depth": encode_array(depth),
        "color": None if color is None else encode_array(color),
        "camera": asdict(camera),
        "bin": asdict(bin_geometry),
    }


def place_request(
    grasp: tuple,
    place: tuple,
    goal: tuple,
    n: int | None,
    strategy: str,
    separated: bool,
    seed: int,
) -> dict:
    """The JSON body of a pick-and-place request: ``grasp`` and ``place`` are (depth, colour,
    camera, bin), ``goal`` (depth, colour) of the place scene."""
    goal_depth, goal_color = goal
    return {
        "grasp": _scene(*grasp),
        "place": _scene(*place),
        "goal": {
            "depth": encode_array(goal_depth),
            "color": None if goal_color is None else encode_array(goal_color),
        },
        "n": n,
        "strategy": strategy,
        "separated": separated,
        "seed": seed,
    }


@dataclass(frozen=True)
class RemotePlaceDecision:
    """A pick-and-place decision of the service
    (:class:`pipeline.tasks.place.controller.PickPlaceDecision` without the proposals and
    heatmaps)."""

    model_id: str
    backend: str
    grasp_primitive: str
    grasp_primitive_index: int
    gripper_width_m: float
    grasp_pose: Pose
    grasp_rotation_index: int
    place_pose: Pose
    place_rotation_index: int
    psi_g: float
    psi_p1: float
    psi_p: float
    reward: float
    timings_ms: dict[str, float]
    round_trip_ms: float = 0.0

    @classmethod
    def from_json(cls, body: dict, round_trip_ms: float = 0.0) -> RemotePlaceDecision:
        floats = ("gripper_width_m", "psi_g", "psi_p1", "psi_p", "reward")
        ints = ("grasp_primitive_index", "grasp_rotation_index", "place_rotation_index")
        return cls(
            model_id=body["model_id"],
            backend=body["backend"],
            grasp_primitive=body["grasp_primitive"],
            grasp_pose=Pose(**body["grasp_pose"]),
            place_pose=Pose(**body["place_pose"]),
            timings_ms=dict(body["timings_ms"]),
            round_trip_ms=round_trip_ms,
            **{name: float(body[name]) for name in floats},
            **{name: int(body[name]) for name in ints},
        )


@dataclass(frozen=True)
class RemoteDecision:
    """A decision of the service (:class:`pipeline.controller.Decision` without the heatmap)."""

    model_id: str
    backend: str
    primitive: str
    primitive_index: int
    """Output channel of the network (grasp primitives first, then shifts)."""
    kind: str
    gripper_width_m: float
    rotation_index: int
    pose: Pose
    pixel: tuple[float, float]
    estimated_reward: float
    timings_ms: dict[str, float]
    """The controller's steps as measured in the service."""
    round_trip_ms: float = 0.0
    """Request to response as the client measured it."""
    exploration_mode: str | None = None
    """The exploration's mode after this bin (a request with ``exploration``), else None."""

    @classmethod
    def from_json(cls, body: dict, round_trip_ms: float = 0.0) -> RemoteDecision:
        return cls(
            model_id=body["model_id"],
            backend=body["backend"],
            primitive=body["primitive"],
            primitive_index=int(body["primitive_index"]),
            kind=body["kind"],
            gripper_width_m=float(body["gripper_width_m"]),
            rotation_index=int(body["rotation_index"]),
            pose=Pose(**body["pose"]),
            pixel=tuple(body["pixel"]),
            estimated_reward=float(body["estimated_reward"]),
            timings_ms=dict(body["timings_ms"]),
            round_trip_ms=round_trip_ms,
            exploration_mode=body.get("exploration_mode"),
        )
