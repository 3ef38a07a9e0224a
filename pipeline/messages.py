"""The one module that owns the log format: MCAP files a robot cell writes, real or simulated.

A log is an MCAP file (zstd chunks, chunk and data-section CRCs) whose header profile is
:data:`FORMAT_NAME`. Images, calibrations and transforms use Foxglove's well-known protobuf
schemas, so a log opens in Foxglove as is; the cell's own records (actions, results,
episodes, gripper state, simulation ground truth) are JSON messages with titled JSON
schemas, defined here as module constants. All times are integer nanoseconds of the cell's
clock (simulated time in simulation), used as both log time and publish time.

``docs/log_format.md`` documents the format for people who log a real cell with it.
"""

from __future__ import annotations

import json
import operator
import os
import struct
import warnings
import zlib
from collections.abc import Callable, Collection, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import zstandard
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.json_format import MessageToDict
from google.protobuf.message import DecodeError
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_protobuf.schema import register_schema as register_protobuf_schema

from pipeline.foxglove import action_scene, point_cloud, protobuf_time
from pipeline.geometry import OrthographicCamera, Pose

FORMAT_NAME = "primitive-manipulation-log"
"""MCAP header profile and ``name`` of the "format" metadata record."""
FORMAT_VERSION = "1.4"
"""Format version; readers accept every file of the same major version. 1.1 added the optional
``object_image_time_ns`` of :data:`RESULT_SCHEMA`, 1.2 the optional ``grasp_action_id`` and
``goal_image_time_ns`` of :data:`ACTION_SCHEMA` (pick-and-place), 1.3 the optional
``executed_pose`` of :data:`RESULT_SCHEMA` (the measured pose the primitive acted at), 1.4 the
optional Foxglove 3D topics :func:`points_topic` and :data:`ACTION_SCENE_TOPIC`."""
FORMAT_METADATA = "format"
"""Name of the metadata record that holds ``{"name": FORMAT_NAME, "version": ...}``."""

FLAG_UNSTABLE = "unstable"
"""Result flag: the physics went wrong during the action; its outcome must not be learned from."""
FLAG_OBJECTS_RESET = "objects_reset"
"""Result flag: objects that left the workspace were put back after the action."""
FLAG_POSE_ERROR = "pose_error"
"""Tuple flag set by ``pipeline.convert``: the executed pose is too far from the commanded one
(the cell did not do what the action says); labels exclude such rows."""
EXCLUDED_FLAGS = (FLAG_UNSTABLE, FLAG_POSE_ERROR)
"""Flags whose rows no label learns from: untrusted physics, or an action not executed as
commanded."""

TF_TOPIC = "/tf"
ACTION_TOPIC = "/cell/action"
RESULT_TOPIC = "/cell/result"
EPISODE_TOPIC = "/cell/episode"
GRIPPER_TOPIC = "/gripper/state"
GROUND_TRUTH_TOPIC = "/sim/ground_truth"
ACTION_SCENE_TOPIC = "/cell/action_scene"
"""Each action's jaws at its executed pose, ``foxglove.SceneUpdate`` (:mod:`pipeline.foxglove`)."""

DEPTH_ENCODING = "32FC1"
"""Depth images: one little-endian float32 per pixel, metres along the view axis, NaN = none."""
COLOR_ENCODING = "rgb8"
"""Colour images: three uint8 per pixel, R, G, B."""
ORTHOGRAPHIC = "orthographic"
"""``distortion_model`` of an orthographic camera's calibration, and its projection name."""


def depth_topic(scene: str) -> str:
    """Topic of the depth images of ``scene`` (``foxglove.RawImage``, ``32FC1``, metres)."""
    return f"/camera/{scene}/depth"


def color_topic(scene: str) -> str:
    """Topic of the colour images of ``scene`` (``foxglove.RawImage``, ``rgb8``)."""
    return f"/camera/{scene}/color"


def calibration_topic(scene: str) -> str:
    """Topic of the camera calibration of ``scene`` (``foxglove.CameraCalibration``)."""
    return f"/camera/{scene}/calibration"


def projection_topic(scene: str) -> str:
    """Topic of the camera projection of ``scene`` (JSON ``camera.Projection``)."""
    return f"/camera/{scene}/projection"


def points_topic(scene: str) -> str:
    """Topic of the point clouds of ``scene``'s depth images (``foxglove.PointCloud``, bin
    frame; :mod:`pipeline.foxglove`)."""
    return f"/camera/{scene}/points"


def partial_path(path: Path) -> Path:
    """Where :class:`LogWriter` writes ``path`` until it is complete: ``<path>.partial``."""
    return path.with_name(path.name + ".partial")


# --- JSON schemas -------------------------------------------------------------------------


def _numbers(names: str, description: str) -> dict:
    """Properties ``names`` (space separated), each a JSON number described by ``description``."""
    return {name: {"type": "number", "description": description} for name in names.split()}


def _object(description: str, properties: dict) -> dict:
    """A JSON-schema object whose properties are all required."""
    return {
        "type": "object",
        "description": description,
        "required": list(properties),
        "properties": properties,
    }


def _titled(title: str, description: str, properties: dict) -> dict:
    """A top-level channel schema: a titled object with every property required."""
    return {"title": title, **_object(description, properties)}


_POSE = _object(
    "Pose (x, y, z) metres, (a, b, c) radians: extrinsic a about z, then intrinsic b, c "
    "(thesis section 3.3.2).",
    _numbers("x y z", "metres") | _numbers("a b c", "radians"),
)
_INT = {"type": "integer"}
_NUMBER = {"type": "number"}
_STRING = {"type": "string"}
_BOOLEAN = {"type": "boolean"}
_OPTIONAL_INT = {"type": ["integer", "null"]}
_OPTIONAL_STRING = {"type": ["string", "null"]}
_STRINGS = {"type": "array", "items": _STRING}


def _described(schema: dict, description: str) -> dict:
    """``schema`` with a description."""
    return {**schema, "description": description}


def _with_optional(schema: dict, properties: dict) -> dict:
    """An object ``schema`` with more ``properties`` that may be absent (minor additions)."""
    return {**schema, "properties": {**schema["properties"], **properties}}


ACTION_SCHEMA = _with_optional(
    _titled(
        "cell.Action",
        "An action the cell is about to execute, chosen on the before-images.",
        {
            "action_id": _described(_INT, "Unique in the file."),
            "episode_index": _INT,
            "scene": _described(_STRING, "The bin (scene) the action acts in, e.g. bin_a."),
            "primitive": _described(_STRING, "grasp_0..grasp_3, shift_x, shift_y, place, ..."),
            "primitive_index": _INT,
            "pose": _described(_POSE, "The primitive's pose in the scene's bin frame."),
            "pixel": _object(
                "Image pixel (column u, row v) of the pose in the before-image.",
                _numbers("u v", "pixels"),
            ),
            "rotation_index": _INT,
            "gripper_width_m": _described(_NUMBER, "Pre-shaped gripper width, metres."),
            "policy": _described(_STRING, "How the action was chosen, e.g. random, top5, max."),
            "estimated_reward": _described({"type": ["number", "null"]}, "Null without a model."),
            "model_id": _described(_OPTIONAL_STRING, "Id of the model used, null without one."),
            "image_time_ns": _described(_INT, "Log time of the before-images of the scene."),
        },
    ),
    {
        "grasp_action_id": _described(
            _OPTIONAL_INT,
            "Optional (since 1.2), pick-and-place: the grasp whose object a place sets down; "
            "absent or null otherwise.",
        ),
        "goal_image_time_ns": _described(
            _OPTIONAL_INT,
            "Optional (since 1.2), pick-and-place: log time of the goal images of the place, "
            "on the action scene's own camera topics; absent or null without a goal.",
        ),
    },
)
RESULT_SCHEMA = _with_optional(
    _titled(
        "cell.Result",
        "The outcome of the action with the same action_id.",
        {
            "action_id": _INT,
            "reward": _NUMBER,
            "grasp_success": _BOOLEAN,
            "collision": _described(_BOOLEAN, "A force stop during the approach."),
            "final_gripper_width_m": _described(_NUMBER, "Jaw opening after closing, metres."),
            "durations_s": {
                "type": "object",
                "description": "Seconds of cell time per phase of the action.",
                "additionalProperties": _NUMBER,
            },
            "duration_s": _described(_NUMBER, "Total seconds of cell time of the action."),
            "image_time_ns": _described(_OPTIONAL_INT, "Log time of the after-images, or null."),
            "flags": _described(_STRINGS, "Anomalies, e.g. simulation warnings; empty if none."),
        },
    ),
    {
        "object_image_time_ns": _described(
            _OPTIONAL_INT,
            "Optional (since 1.1): log time of this grasp's object image on "
            "/camera/object/{depth,color} (semantic grasping, thesis 5.5.1); absent or null "
            "when none was taken.",
        ),
        "executed_pose": _described(
            {**_POSE, "type": ["object", "null"]},
            "Optional (since 1.3): the measured tool centre point in the action's bin frame "
            "where the primitive acted (grasp: when the fingers start to close; shift: when "
            "the push starts; place: when the fingers open); absent or null if not measured.",
        ),
    },
)
EPISODE_SCHEMA = _titled(
    "cell.Episode",
    "Start or end of an episode: a run of actions on one task in one scene.",
    {
        "episode_index": _INT,
        "task": _STRING,
        "scene": _STRING,
        "event": {"type": "string", "enum": ["start", "end"]},
        "goal_image_time_ns": _described(_OPTIONAL_INT, "Log time of the goal images, or null."),
        "reason": _described(_OPTIONAL_STRING, "Why the episode ended, null at its start."),
    },
)
GRIPPER_SCHEMA = _titled(
    "cell.GripperState",
    "The gripper, sampled during motions.",
    {
        "width_m": _described(_NUMBER, "Jaw opening, metres."),
        "force_n": _described(_NUMBER, "Wrist force magnitude, newtons."),
        "pose": _described(_POSE, "Tool centre point in the scene's bin frame."),
        "phase": _described(_STRING, "Phase of the action, e.g. approach, close, lift."),
    },
)
_OBJECT_STATE = _object(
    "One object and its pose.",
    {
        "id": _INT,
        "name": _STRING,
        "object_set": _STRING,
        "shape": _STRING,
        "object_class": _described(
            _STRING, "Its class in a semantic object set (section 5.5), else empty."
        ),
        "scene": _described(_OPTIONAL_STRING, "The bin it lies in, null outside the bins."),
        "position": {
            "type": "array",
            "description": "[x, y, z] metres, world frame.",
            "items": _NUMBER,
            "minItems": 3,
            "maxItems": 3,
        },
        "quaternion": {
            "type": "array",
            "description": "[w, x, y, z] orientation in the world frame.",
            "items": _NUMBER,
            "minItems": 4,
            "maxItems": 4,
        },
    },
)
GROUND_TRUTH_SCHEMA = _titled(
    "sim.GroundTruth",
    "SIMULATION-ONLY ground truth, absent on real cells: never an input of learning.",
    {
        "event": _described(_STRING, "When it was taken, e.g. reset, before, after."),
        "action_id": _described(_OPTIONAL_INT, "The action it belongs to, or null."),
        "held_object_ids": {"type": "array", "items": _INT},
        "objects": {"type": "array", "items": _OBJECT_STATE},
    },
)
PROJECTION_SCHEMA = _titled(
    "camera.Projection",
    "How the camera's pixels map to its scene's bin frame (pipeline.geometry).",
    {
        "projection": {"type": "string", "enum": [ORTHOGRAPHIC]},
        "width_px": _INT,
        "height_px": _INT,
        "pixel_size_m": _described(_NUMBER, "Metres per pixel."),
        "height_m": _described(_NUMBER, "Camera height above the bin floor, metres."),
    },
)

JSON_SCHEMAS: dict[str, dict] = {
    ACTION_TOPIC: ACTION_SCHEMA,
    RESULT_TOPIC: RESULT_SCHEMA,
    EPISODE_TOPIC: EPISODE_SCHEMA,
    GRIPPER_TOPIC: GRIPPER_SCHEMA,
    GROUND_TRUTH_TOPIC: GROUND_TRUTH_SCHEMA,
}
"""Schema of each topic that :meth:`LogWriter.write_json` writes."""

_JSON_TYPES: dict[str, type | tuple[type, ...]] = {
    "object": dict,
    "array": list,
    "string": str,
    "integer": int,
    "number": (int, float),
    "boolean": bool,
    "null": type(None),
}


def _has_type(value: Any, type_name: str) -> bool:
    """Whether ``value`` is of JSON type ``type_name`` (a bool is not a number)."""
    if isinstance(value, bool) and type_name in ("integer", "number"):
        return False
    return isinstance(value, _JSON_TYPES[type_name])


def validate_json(value: Any, schema: dict, where: str = "payload") -> None:
    """Check ``value`` against the subset of JSON Schema used here; ValueError naming the field.

    Supports ``type`` (one or a list), ``enum``, ``required``, ``properties``,
    ``additionalProperties`` (a schema), ``items``, ``minItems`` and ``maxItems``.
    """
    types = schema.get("type")
    if types is not None:
        names = [types] if isinstance(types, str) else types
        if not any(_has_type(value, name) for name in names):
            raise ValueError(f"{where}: expected {' or '.join(names)}, got {value!r}")
    if "enum" in schema and value not in schema["enum"]:
        raise ValueError(f"{where}: expected one of {schema['enum']}, got {value!r}")
    if isinstance(value, dict):
        _validate_object(value, schema, where)
    elif isinstance(value, list):
        _validate_array(value, schema, where)


def _validate_object(value: dict, schema: dict, where: str) -> None:
    missing = [key for key in schema.get("required", ()) if key not in value]
    if missing:
        raise ValueError(f"{where}: missing required keys {missing}")
    properties = schema.get("properties", {})
    extra = schema.get("additionalProperties", {})
    for key, item in value.items():
        validate_json(item, properties.get(key, extra), f"{where}.{key}")


def _validate_array(value: list, schema: dict, where: str) -> None:
    if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
        raise ValueError(f"{where}: {len(value)} items outside the allowed count")
    for index, item in enumerate(value):
        validate_json(item, schema.get("items", {}), f"{where}[{index}]")


# --- writing ------------------------------------------------------------------------------


def _check_time(t_ns: int) -> int:
    """``t_ns`` as a non-negative int (TypeError for a float, ValueError if negative)."""
    t_ns = operator.index(t_ns)
    if t_ns < 0:
        raise ValueError(f"log time must be >= 0 ns, got {t_ns}")
    return t_ns


def _timestamp(t_ns: int) -> Timestamp:
    """Protobuf timestamp of a checked log time ``t_ns``."""
    return protobuf_time(_check_time(t_ns))


def _check_image(image: np.ndarray, what: str, dtype: type, channels: int | None) -> None:
    """ValueError unless ``image`` is (H, W) (``channels`` None) or (H, W, channels) of dtype."""
    ndim = 2 if channels is None else 3
    shape = "(H, W)" if channels is None else f"(H, W, {channels})"
    ok = (
        isinstance(image, np.ndarray)
        and image.dtype == dtype
        and image.ndim == ndim
        and (channels is None or image.shape[2] == channels)
        and image.size > 0
    )
    if not ok:
        got = f"{image.dtype} {image.shape}" if isinstance(image, np.ndarray) else type(image)
        raise ValueError(f"{what} must be a non-empty {shape} {np.dtype(dtype)} array, got {got}")


def _check_metadata(metadata: dict[str, dict[str, str]]) -> None:
    if FORMAT_METADATA in metadata:
        raise ValueError(f"metadata record {FORMAT_METADATA!r} is reserved for the format marker")
    for name, record in metadata.items():
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in record.items()):
            raise ValueError(f"metadata record {name!r} must map str to str, got {record!r}")


class LogWriter:
    """Writes one log file; use as a context manager.

    The file is written to :func:`partial_path` and renamed to ``path`` on :meth:`close` (or
    on leaving the ``with`` block without an exception). After an exception the ``.partial``
    file stays as it is: :func:`read_log` reads its complete chunks. The file is flushed to the
    OS after every chunk, so a killed process loses at most the chunk in flight.

    ``metadata`` adds metadata records (name -> str -> str) to the "format" record;
    ``attachments`` are ``(name, media_type, data)``. Both are written at the start of the
    file, so they survive truncation. ``flush_every_s`` ends the chunk in progress once that
    many seconds of log time passed since the last such flush (deterministic in simulation).
    The output depends only on the calls made: the same calls give byte-identical files.
    """

    def __init__(
        self,
        path: Path,
        *,
        metadata: dict[str, dict[str, str]],
        attachments: Sequence[tuple[str, str, bytes]] = (),
        chunk_size: int = 1 << 20,
        flush_every_s: float | None = None,
    ) -> None:
        _check_metadata(metadata)
        names = [name for name, _, _ in attachments]
        if len(set(names)) != len(names):
            raise ValueError(f"attachment names must be unique, got {names}")
        self.path = Path(path)
        self._file: IO[bytes] = open(partial_path(self.path), "wb")  # noqa: SIM115
        self._writer = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,
        )
        self._flush_every_ns = None if flush_every_s is None else round(flush_every_s * 1e9)
        self._last_flush_ns: int | None = None
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._closed = False
        self._start(metadata, attachments)

    def _start(self, metadata: dict, attachments: Sequence[tuple[str, str, bytes]]) -> None:
        self._writer.start(profile=FORMAT_NAME)
        self._writer.add_metadata(FORMAT_METADATA, {"name": FORMAT_NAME, "version": FORMAT_VERSION})
        for name, record in metadata.items():
            self._writer.add_metadata(name, dict(record))
        for name, media_type, data in attachments:
            self._writer.add_attachment(0, 0, name, media_type, bytes(data))
        self._file.flush()
        self._flushed_at = self._file.tell()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        if exc_type is None:
            self.close()
        else:
            self._closed = True
            self._file.close()

    def close(self) -> None:
        """Finish the file (summary, indexes), fsync it and rename it to ``path``."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(partial_path(self.path), self.path)

    def write_depth(self, scene: str, t_ns: int, depth: np.ndarray, frame_id: str) -> None:
        """Depth image (H, W) float32, metres along the view axis, NaN = no depth."""
        _check_image(depth, "depth image", np.float32, None)
        data = depth.astype("<f4", copy=False).tobytes()
        self._write_image(depth_topic(scene), t_ns, depth.shape, DEPTH_ENCODING, data, frame_id)

    def write_color(self, scene: str, t_ns: int, rgb: np.ndarray, frame_id: str) -> None:
        """Colour image (H, W, 3) uint8, R, G, B."""
        _check_image(rgb, "colour image", np.uint8, 3)
        self._write_image(
            color_topic(scene), t_ns, rgb.shape, COLOR_ENCODING, rgb.tobytes(), frame_id
        )

    def _write_image(
        self, topic: str, t_ns: int, shape: tuple, encoding: str, data: bytes, frame_id: str
    ) -> None:
        height, width = shape[:2]
        image = RawImage(
            timestamp=_timestamp(t_ns),
            frame_id=frame_id,
            width=width,
            height=height,
            encoding=encoding,
            step=len(data) // height,
            data=data,
        )
        self._write_protobuf(topic, t_ns, image)

    def write_calibration(
        self, scene: str, t_ns: int, camera: OrthographicCamera, frame_id: str
    ) -> None:
        """Calibration of an orthographic camera, as ``foxglove.CameraCalibration`` and as
        a ``camera.Projection`` message from which :func:`read_log` rebuilds ``camera``.

        K and P map camera-frame metres (x right, y down) to pixels: ``1 / pixel_size_m``
        pixels per metre, principal point at the image centre; P is affine (last row 0 0 0 1).
        """
        scale = 1.0 / camera.pixel_size_m
        cx, cy = (camera.width_px - 1) / 2, (camera.height_px - 1) / 2
        calibration = CameraCalibration(
            timestamp=_timestamp(t_ns),
            frame_id=frame_id,
            width=camera.width_px,
            height=camera.height_px,
            distortion_model=ORTHOGRAPHIC,
            K=[scale, 0, cx, 0, scale, cy, 0, 0, 1],
            R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
            P=[scale, 0, 0, cx, 0, scale, 0, cy, 0, 0, 0, 1],
        )
        self._write_protobuf(calibration_topic(scene), t_ns, calibration)
        projection = {"projection": ORTHOGRAPHIC, **camera.to_dict()}
        self._write_json(projection_topic(scene), PROJECTION_SCHEMA, t_ns, projection)

    def write_point_cloud(
        self,
        scene: str,
        t_ns: int,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
    ) -> None:
        """The depth image of ``scene`` at ``t_ns`` as a point cloud in the bin frame ``scene``
        (:func:`pipeline.foxglove.point_cloud`), for Foxglove's 3D panel."""
        _check_image(depth, "depth image", np.float32, None)
        self._write_protobuf(
            points_topic(scene), t_ns, point_cloud(t_ns, depth, color, camera, scene)
        )

    def write_action_scene(
        self,
        scene: str,
        t_ns: int,
        action_id: int,
        primitive: str,
        pose: Pose,
        gripper_width_m: float,
        success: bool,
        reward: float,
    ) -> None:
        """An action's jaws at ``pose`` in the bin frame ``scene``, coloured by its result
        (:func:`pipeline.foxglove.action_scene`), for Foxglove's 3D panel."""
        update = action_scene(
            _check_time(t_ns), scene, action_id, primitive, pose, gripper_width_m, success, reward
        )
        self._write_protobuf(ACTION_SCENE_TOPIC, t_ns, update)

    def write_transforms(
        self,
        t_ns: int,
        transforms: Sequence[tuple[str, str, Sequence[float], Sequence[float]]],
    ) -> None:
        """Transforms ``(parent, child, (x, y, z) metres, (w, x, y, z) quaternion)``: the
        child frame's pose in the parent frame."""
        stamp = _timestamp(t_ns)
        message = FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=parent,
                    child_frame_id=child,
                    translation=Vector3(x=x, y=y, z=z),
                    rotation=Quaternion(w=qw, x=qx, y=qy, z=qz),
                )
                for parent, child, (x, y, z), (qw, qx, qy, qz) in transforms
            ]
        )
        self._write_protobuf(TF_TOPIC, t_ns, message)

    def write_json(self, topic: str, t_ns: int, payload: dict) -> None:
        """A message on one of the :data:`JSON_SCHEMAS` topics, validated against its schema."""
        if topic not in JSON_SCHEMAS:
            raise ValueError(f"no JSON schema for topic {topic!r}; known: {list(JSON_SCHEMAS)}")
        self._write_json(topic, JSON_SCHEMAS[topic], t_ns, payload)

    def _write_json(self, topic: str, schema: dict, t_ns: int, payload: dict) -> None:
        self._require_open()
        _check_time(t_ns)
        validate_json(payload, schema, where=f"{topic} payload")
        data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
        schema_id = self._schema_id(
            schema["title"],
            lambda: self._writer.register_schema(
                schema["title"], SchemaEncoding.JSONSchema, json.dumps(schema).encode()
            ),
        )
        self._add_message(topic, MessageEncoding.JSON, schema_id, t_ns, data)

    def _write_protobuf(self, topic: str, t_ns: int, message: Any) -> None:
        self._require_open()
        schema_id = self._schema_id(
            message.DESCRIPTOR.full_name,
            lambda: register_protobuf_schema(self._writer, type(message)),
        )
        data = message.SerializeToString()
        self._add_message(topic, MessageEncoding.Protobuf, schema_id, t_ns, data)

    def _require_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the LogWriter is closed")

    def _schema_id(self, name: str, register: Callable[[], int]) -> int:
        """Id of schema ``name``, registered by ``register`` on first use."""
        if name not in self._schemas:
            self._schemas[name] = register()
        return self._schemas[name]

    def _add_message(
        self, topic: str, encoding: str, schema_id: int, t_ns: int, data: bytes
    ) -> None:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, encoding, schema_id)
        self._writer.add_message(self._channels[topic], t_ns, data, t_ns)
        self._maybe_end_chunk(t_ns)
        self._flush_written_chunk()

    def _maybe_end_chunk(self, t_ns: int) -> None:
        """End the chunk in progress when ``flush_every_s`` of log time passed."""
        if self._flush_every_ns is None:
            return
        if self._last_flush_ns is None:
            self._last_flush_ns = t_ns
        elif t_ns - self._last_flush_ns >= self._flush_every_ns:
            self._writer.flush()
            self._last_flush_ns = t_ns

    def _flush_written_chunk(self) -> None:
        """Flush the file to the OS if the MCAP writer wrote a chunk (its position moved)."""
        position = self._file.tell()
        if position != self._flushed_at:
            self._file.flush()
            self._flushed_at = position


# --- reading ------------------------------------------------------------------------------


class LogFormatError(ValueError):
    """The file is not a log of this format, or it is corrupt (not merely truncated)."""


_BROKEN_RECORD = (McapError, struct.error, ValueError, zstandard.ZstdError)
"""What mcap raises on a record that is cut off or corrupt (CRC errors are ValueErrors)."""


class TruncatedLogWarning(UserWarning):
    """A log ended early (writer killed); only the messages of its complete chunks were read."""


@dataclass(frozen=True)
class LogMessage:
    """One decoded message.

    ``data`` is (H, W) float32 metres for depth, (H, W, 3) uint8 for colour, a dict for JSON
    channels and for calibrations (protobuf field names), an :class:`OrthographicCamera` for
    projections, and for ``/tf`` a list of dicts with ``parent_frame_id``,
    ``child_frame_id``, ``translation`` (x, y, z) and ``rotation`` (w, x, y, z).
    """

    topic: str
    log_time_ns: int
    data: Any


@dataclass
class LogReadResult:
    """A whole log: messages in log-time order, metadata records and attachments by name.

    ``truncated`` is True when the file ended early; ``skipped_bytes_hint`` is then the number
    of trailing bytes that were not read (the chunk in flight), else None.
    """

    messages: list[LogMessage] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    truncated: bool = False
    skipped_bytes_hint: int | None = None


_IMAGE_LAYOUTS: dict[str, tuple[np.dtype, int]] = {
    DEPTH_ENCODING: (np.dtype("<f4"), 1),
    COLOR_ENCODING: (np.dtype(np.uint8), 3),
}


def _image_array(image: RawImage) -> np.ndarray:
    """(H, W) or (H, W, 3) writable array of a RawImage (row padding ``step`` removed)."""
    if image.encoding not in _IMAGE_LAYOUTS:
        raise ValueError(f"unsupported image encoding {image.encoding!r}")
    dtype, channels = _IMAGE_LAYOUTS[image.encoding]
    row_bytes = image.width * channels * dtype.itemsize
    rows = np.frombuffer(image.data, np.uint8).reshape(image.height, image.step)[:, :row_bytes]
    shape = (image.height, image.width) if channels == 1 else (image.height, image.width, 3)
    return rows.copy().view(dtype).reshape(shape)


def _transform_dicts(message: FrameTransforms) -> list[dict]:
    return [
        {
            "parent_frame_id": t.parent_frame_id,
            "child_frame_id": t.child_frame_id,
            "translation": (t.translation.x, t.translation.y, t.translation.z),
            "rotation": (t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z),
        }
        for t in message.transforms
    ]


def _calibration_dict(message: CameraCalibration) -> dict:
    return MessageToDict(
        message, always_print_fields_with_no_presence=True, preserving_proto_field_name=True
    )


def _camera(projection: dict) -> OrthographicCamera:
    if projection.get("projection") != ORTHOGRAPHIC:
        raise ValueError(f"unsupported projection {projection.get('projection')!r}")
    return OrthographicCamera.from_dict(projection)


_PROTOBUF_DECODERS: dict[str, Callable[[bytes], Any]] = {
    "foxglove.RawImage": lambda data: _image_array(RawImage.FromString(data)),
    "foxglove.CameraCalibration": lambda data: _calibration_dict(
        CameraCalibration.FromString(data)
    ),
    "foxglove.FrameTransforms": lambda data: _transform_dicts(FrameTransforms.FromString(data)),
}
_JSON_DECODERS: dict[str, Callable[[bytes], Any]] = {
    PROJECTION_SCHEMA["title"]: lambda data: _camera(json.loads(data)),
}


class _Decoder:
    """Decodes messages, choosing (and caching) a decoder per channel from its schema."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._by_channel: dict[int, Callable[[bytes], Any]] = {}
        self._protobuf = ProtobufDecoderFactory()

    def __call__(self, schema: Schema | None, channel: Channel, message: Message) -> LogMessage:
        try:
            if channel.id not in self._by_channel:
                self._by_channel[channel.id] = self._decoder_for(schema, channel)
            data = self._by_channel[channel.id](message.data)
        except (ValueError, KeyError, TypeError, DecodeError, McapError) as err:
            raise LogFormatError(
                f"{self._path}: cannot decode {channel.topic} at {message.log_time} ns: {err}"
            ) from err
        return LogMessage(channel.topic, message.log_time, data)

    def _decoder_for(self, schema: Schema | None, channel: Channel) -> Callable[[bytes], Any]:
        name = schema.name if schema is not None else ""
        if channel.message_encoding == MessageEncoding.JSON:
            return _JSON_DECODERS.get(name, json.loads)
        if channel.message_encoding == MessageEncoding.Protobuf and name in _PROTOBUF_DECODERS:
            return _PROTOBUF_DECODERS[name]
        decoder = self._protobuf.decoder_for(channel.message_encoding, schema)
        if decoder is None:
            raise ValueError(f"no decoder for message encoding {channel.message_encoding!r}")
        return decoder


def _open_log(path: Path) -> IO[bytes]:
    """Open ``path`` for reading; FileNotFoundError naming it if it does not exist."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no log file at {path}")
    return open(path, "rb")


def _size(stream: IO[bytes]) -> int:
    """Size of the open file in bytes: no valid record is longer."""
    return os.fstat(stream.fileno()).st_size


def _check_header(path: Path, records: Iterator) -> None:
    """Read the magic and header from ``records``; LogFormatError unless they are ours."""
    try:
        header = next(records)
    except (McapError, struct.error, ValueError, StopIteration) as err:
        raise LogFormatError(f"{path} is not an MCAP file ({err or 'empty'})") from err
    if not isinstance(header, Header) or header.profile != FORMAT_NAME:
        profile = getattr(header, "profile", None)
        raise LogFormatError(f"{path} is not a {FORMAT_NAME} log (MCAP header profile {profile!r})")


def _check_format_metadata(
    path: Path, metadata: dict[str, dict[str, str]], truncated: bool
) -> None:
    """LogFormatError unless the "format" record names this format and major version.

    A truncated file may have lost the record (another writer may put metadata last): then
    the header profile, checked before, is the only marker.
    """
    if truncated and FORMAT_METADATA not in metadata:
        return
    marker = metadata.get(FORMAT_METADATA, {})
    major = FORMAT_VERSION.split(".")[0]
    if marker.get("name") != FORMAT_NAME or marker.get("version", "").split(".")[0] != major:
        raise LogFormatError(
            f"{path}: format metadata {marker!r} is not {FORMAT_NAME} version {major}.x"
        )


def _scan(path: Path, topics: Collection[str] | None, result: LogReadResult) -> Iterator:
    """Yield the messages of ``path`` in file order, filling ``result``'s other fields.

    A file that ends early (inside a record, or before the footer) sets ``truncated``. A
    broken record before the end of the file, any broken record of a file that ends with the
    closing MCAP magic (its writer finished it: nothing is cut), and a summary section whose
    CRC does not match raise LogFormatError.
    """
    decode = _Decoder(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with _open_log(path) as stream:
        size = _size(stream)
        closed = _ends_with_magic(stream, size)
        records = StreamReader(stream, validate_crcs=True, record_size_limit=size).records
        _check_header(path, records)
        good_end = stream.tell()
        try:
            for record in records:
                good_end = stream.tell()
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = _channel_of(path, channels, record, good_end)
                    if topics is None or channel.topic in topics:
                        yield decode(schemas.get(channel.schema_id), channel, record)
                elif isinstance(record, Metadata):
                    result.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Attachment):
                    result.attachments[record.name] = record.data
                elif isinstance(record, Footer):
                    if _check_end(path, stream, record, size):
                        return
                    break
        except LogFormatError:
            raise
        except (RecordLengthLimitExceeded, *_BROKEN_RECORD) as err:
            # A record longer than the whole file, or cut off at its end: the file was cut
            # inside that record, unless the file is complete.
            cut = isinstance(err, RecordLengthLimitExceeded) or stream.tell() >= size
            if closed or not cut:
                raise LogFormatError(
                    f"{path}: corrupt record after byte {good_end}: {err}"
                ) from err
        result.truncated = True
        result.skipped_bytes_hint = size - good_end


def _ends_with_magic(stream: IO[bytes], size: int) -> bool:
    """Whether the file ends with the closing MCAP magic; leaves ``stream`` at its start."""
    stream.seek(max(size - len(MCAP0_MAGIC), 0))
    closed = stream.read() == MCAP0_MAGIC and size > 2 * len(MCAP0_MAGIC)
    stream.seek(0)
    return closed


def _channel_of(path: Path, channels: dict[int, Channel], message: Message, at: int) -> Channel:
    """The channel of ``message``; LogFormatError if the file never declared it."""
    if message.channel_id not in channels:
        raise LogFormatError(
            f"{path}: corrupt record before byte {at}: message on undeclared channel "
            f"{message.channel_id}"
        )
    return channels[message.channel_id]


_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
"""Footer record: opcode, record length, summary start, summary offset start, summary CRC."""


def _check_end(path: Path, stream: IO[bytes], footer: Footer, size: int) -> bool:
    """Check what follows the data section, ``stream`` just past the footer record.

    True when the summary CRC (when written) matches and the closing magic follows; False
    when the file was cut inside the closing magic (truncated, every message read);
    LogFormatError for anything else: a summary or magic that is not what was written.
    """
    footer_end = stream.tell()
    tail = stream.read()
    if len(tail) < len(MCAP0_MAGIC) and MCAP0_MAGIC.startswith(tail):
        return False
    if tail != MCAP0_MAGIC:
        raise LogFormatError(f"{path}: corrupt end of file after byte {footer_end}")
    if footer.summary_crc != 0:
        start = footer.summary_start or footer_end - _FOOTER_BYTES
        stream.seek(start)
        covered = stream.read(footer_end - 4 - start)  # up to the CRC field
        if zlib.crc32(covered) != footer.summary_crc:
            raise LogFormatError(
                f"{path}: corrupt summary section (CRC mismatch after byte {start})"
            )
    return True


def _warn_truncated(path: Path, result: LogReadResult, kept: int) -> None:
    warnings.warn(
        f"{path}: truncated log (writer killed?): kept {kept} messages of its complete chunks, "
        f"skipped the last {result.skipped_bytes_hint} bytes",
        TruncatedLogWarning,
        stacklevel=3,
    )


def read_log(path: Path, topics: Collection[str] | None = None) -> LogReadResult:
    """Read a whole log (only ``topics`` if given): messages sorted by log time (stable).

    A truncated file (writer killed, or a ``.partial`` file) gives the messages of its
    complete chunks with ``truncated=True`` and a :class:`TruncatedLogWarning`. Raises
    FileNotFoundError if ``path`` is missing and LogFormatError if it is not such a log.
    """
    path = Path(path)
    result = LogReadResult()
    result.messages = list(_scan(path, topics, result))
    result.messages.sort(key=lambda message: message.log_time_ns)
    _check_format_metadata(path, result.metadata, result.truncated)
    if result.truncated:
        _warn_truncated(path, result, len(result.messages))
    return result


def iter_log(path: Path, topics: Collection[str] | None = None) -> Iterator[LogMessage]:
    """Stream the messages of a log (only ``topics`` if given) without loading them all.

    A complete file streams in log-time order through MCAP's index. A truncated file streams
    the messages of its complete chunks in file order (log-time order when the writer's times
    never decreased) and warns at the end, like :func:`read_log`. The file and its header are
    checked before this returns.
    """
    path = Path(path)
    with _open_log(path) as stream:
        _check_header(path, StreamReader(stream).records)
        stream.seek(0)
        complete = _has_summary(SeekingReader(stream, record_size_limit=_size(stream)))
    return _iter_complete(path, topics) if complete else _iter_scanned(path, topics)


def message_count(path: Path, topic: str) -> int | None:
    """How many messages on ``topic`` a complete log holds, from its summary's statistics
    without reading the messages; None for a file without a readable summary (truncated,
    foreign or corrupt: :func:`read_log` says which)."""
    try:
        with _open_log(path) as stream:
            summary = SeekingReader(stream, record_size_limit=_size(stream)).get_summary()
    except (LogFormatError, OSError, *_BROKEN_RECORD):
        return None
    if summary is None or summary.statistics is None:
        return None
    counts = summary.statistics.channel_message_counts
    return sum(counts.get(i, 0) for i, c in summary.channels.items() if c.topic == topic)


def _has_summary(reader: SeekingReader) -> bool:
    """Whether the file ends with a readable footer and summary (it is complete)."""
    try:
        return reader.get_summary() is not None
    except _BROKEN_RECORD:
        return False


def _iter_complete(path: Path, topics: Collection[str] | None) -> Iterator[LogMessage]:
    with _open_log(path) as stream:
        reader = SeekingReader(stream, validate_crcs=True, record_size_limit=_size(stream))
        try:
            metadata = {record.name: record.metadata for record in reader.iter_metadata()}
            _check_format_metadata(path, metadata, truncated=False)
            decode = _Decoder(path)
            for schema, channel, message in reader.iter_messages(topics, log_time_order=True):
                yield decode(schema, channel, message)
        except LogFormatError:
            raise
        except _BROKEN_RECORD as err:
            raise LogFormatError(f"{path}: corrupt record: {err}") from err


def _iter_scanned(path: Path, topics: Collection[str] | None) -> Iterator[LogMessage]:
    result = LogReadResult()
    kept = 0
    for message in _scan(path, topics, result):
        kept += 1
        yield message
    _check_format_metadata(path, result.metadata, result.truncated)
    if result.truncated:
        _warn_truncated(path, result, kept)
