"""Writing a log: :class:`LogWriter` (MCAP, zstd chunks, CRCs, atomic rename on close)."""

from __future__ import annotations

import json
import operator
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import register_schema as register_protobuf_schema

from pipeline.foxglove import action_scene, point_cloud, protobuf_time
from pipeline.geometry import OrthographicCamera, Pose
from pipeline.messages.format import (
    ACTION_SCENE_TOPIC,
    COLOR_ENCODING,
    DEPTH_ENCODING,
    FORMAT_METADATA,
    FORMAT_NAME,
    FORMAT_VERSION,
    ORTHOGRAPHIC,
    TF_TOPIC,
    calibration_topic,
    color_topic,
    depth_topic,
    partial_path,
    points_topic,
    projection_topic,
)
from pipeline.messages.schemas import JSON_SCHEMAS, PROJECTION_SCHEMA, validate_json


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
