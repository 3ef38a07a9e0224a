"""The tuple dataset contract: one Parquet row per action (s, a, r, s'), in ``data/tuples/``.

Columns follow LeRobot's bookkeeping (``index``, ``episode_index``, ``frame_index``,
``timestamp``: seconds since the episode's first action, ``next.done``: the episode's last
row; the cell clock's log time stays in ``log_time_ns``) plus the action, its outcome and the
images before and after it, stored as lossless PNG bytes at the network's pixel size
(:data:`pipeline.geometry.NETWORK_PIXEL_SIZE_M`):

* depth: 16-bit PNG, ``value * DEPTH_PNG_SCALE_M`` metres along the view axis, 0 = no depth;
* colour: 8-bit RGB PNG (null where the cell logged no colour).

A successful grasp may also carry its object image (semantic grasping, thesis section 5.5.1,
:mod:`pipeline.object_image`): ``object_depth`` and ``object_color`` in the same PNG formats,
at the object camera's own resolution ``object_pixel_size_m`` (not resampled: the object
network takes the image whole, not a window of it), all three null without an object image.

Pick-and-place (thesis chapter 6) logs a grasp row and then a ``place`` row in the other bin:
the place row's ``grasp_index`` is the ``index`` of the grasp that held its object, and its
goal image (``goal_depth``, ``goal_color``: the place scene as it should look, same camera and
pixel size as the before-images) is null when the place had no goal. Both are null on every
other row.

The schema version and the units are stored in the Parquet key/value metadata. Every read
and write goes through :func:`read_tuples` / :func:`write_tuples`, which validate columns;
files of an older minor version read with the columns added since then as nulls.

Inspect with polars in one line::

    polars.read_parquet("data/tuples/tuples.parquet").select(~polars.selectors.binary()).describe()
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pipeline.geometry import OrthographicCamera

SCHEMA_VERSION = "1.4"
"""Tuple schema version; readers accept files of the same major version."""
DEPTH_PNG_SCALE_M = 1e-4
"""One unit of a 16-bit depth PNG is 0.1 mm; the range is 0.1 mm to 6.5535 m."""
METADATA_KEY = b"primitive_manipulation"

TUPLE_SCHEMA = pa.schema(
    [
        pa.field("index", pa.int64(), nullable=False),
        pa.field("episode_index", pa.int64(), nullable=False),
        pa.field("frame_index", pa.int64(), nullable=False),
        pa.field("timestamp", pa.float64(), nullable=False),
        pa.field("source_file", pa.string(), nullable=False),
        pa.field("action_id", pa.int64(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("round", pa.int64(), nullable=False),
        pa.field("scene", pa.string(), nullable=False),
        pa.field("object_set", pa.string(), nullable=False),
        pa.field("policy", pa.string(), nullable=False),
        pa.field("model_id", pa.string()),
        pa.field("primitive", pa.string(), nullable=False),
        pa.field("primitive_index", pa.int32(), nullable=False),
        pa.field("pose_x", pa.float64(), nullable=False),
        pa.field("pose_y", pa.float64(), nullable=False),
        pa.field("pose_z", pa.float64(), nullable=False),
        pa.field("pose_a", pa.float64(), nullable=False),
        pa.field("pose_b", pa.float64(), nullable=False),
        pa.field("pose_c", pa.float64(), nullable=False),
        pa.field("rotation_index", pa.int32(), nullable=False),
        pa.field("gripper_width_m", pa.float64(), nullable=False),
        pa.field("estimated_reward", pa.float64()),
        pa.field("reward", pa.float64(), nullable=False),
        pa.field("grasp_success", pa.bool_(), nullable=False),
        pa.field("collision", pa.bool_(), nullable=False),
        pa.field("final_gripper_width_m", pa.float64(), nullable=False),
        pa.field("duration_s", pa.float64(), nullable=False),
        pa.field("flags", pa.list_(pa.string()), nullable=False),
        pa.field("pixel_size_m", pa.float64(), nullable=False),
        pa.field("camera_height_m", pa.float64(), nullable=False),
        pa.field("image_width", pa.int32(), nullable=False),
        pa.field("image_height", pa.int32(), nullable=False),
        pa.field("depth_before", pa.binary(), nullable=False),
        pa.field("color_before", pa.binary()),
        pa.field("depth_after", pa.binary()),
        pa.field("color_after", pa.binary()),
        pa.field("object_depth", pa.binary()),
        pa.field("object_color", pa.binary()),
        pa.field("object_pixel_size_m", pa.float64()),
        pa.field("grasp_index", pa.int64()),
        pa.field("goal_depth", pa.binary()),
        pa.field("goal_color", pa.binary()),
        pa.field("executed_pose_x", pa.float64()),
        pa.field("executed_pose_y", pa.float64()),
        pa.field("executed_pose_z", pa.float64()),
        pa.field("executed_pose_a", pa.float64()),
        pa.field("executed_pose_b", pa.float64()),
        pa.field("executed_pose_c", pa.float64()),
        pa.field("log_time_ns", pa.int64()),
        pa.field("next.done", pa.bool_()),
    ]
)
"""Column names, types and nullability of ``data/tuples/*.parquet``."""

UNITS = {
    "timestamp": "s since the episode's first action (1.3 and before: the cell clock)",
    "log_time_ns": "ns, the cell clock's log time of the action",
    "pose_x": "m, bin frame",
    "pose_y": "m, bin frame",
    "pose_z": "m, bin frame",
    "pose_a": "rad, extrinsic about z",
    "pose_b": "rad, intrinsic about x'",
    "pose_c": "rad, intrinsic about y'",
    "gripper_width_m": "m",
    "final_gripper_width_m": "m",
    "duration_s": "s, simulated or real motion time",
    "pixel_size_m": "m per pixel of the stored images",
    "camera_height_m": "m above the bin floor (orthographic camera)",
    "depth_before": f"16-bit PNG, depth = value * {DEPTH_PNG_SCALE_M} m, 0 = missing",
    "color_before": "8-bit RGB PNG",
    "object_depth": f"16-bit PNG, depth = value * {DEPTH_PNG_SCALE_M} m, 0 = missing",
    "object_color": "8-bit RGB PNG",
    "object_pixel_size_m": "m per pixel of the object images (their native resolution)",
    "grasp_index": "index of the grasp row whose object this place row set down",
    "goal_depth": f"16-bit PNG, depth = value * {DEPTH_PNG_SCALE_M} m, 0 = missing",
    "goal_color": "8-bit RGB PNG",
    "executed_pose_x": "m, bin frame, measured where the primitive acted",
    "executed_pose_y": "m, bin frame, measured where the primitive acted",
    "executed_pose_z": "m, bin frame, measured where the primitive acted",
    "executed_pose_a": "rad, measured yaw (equivalent to pose_a under pi for the jaws)",
    "executed_pose_b": "rad, measured",
    "executed_pose_c": "rad, measured",
}

OBJECT_COLUMNS = ("object_depth", "object_color", "object_pixel_size_m")
"""The object image of a successful grasp (thesis 5.5.1); all null without one."""
PLACE_COLUMNS = ("grasp_index", "goal_depth", "goal_color")
"""Pick-and-place (thesis chapter 6): a place row's grasp and its goal image; null elsewhere."""
IMAGE_COLUMNS = (
    "depth_before",
    "color_before",
    "depth_after",
    "color_after",
    *OBJECT_COLUMNS[:2],
    "goal_depth",
    "goal_color",
)
"""The PNG columns."""
EXECUTED_POSE_COLUMNS = tuple(f"executed_pose_{key}" for key in "xyzabc")
"""The measured pose a primitive acted at (log format 1.3); null where the log has none. A row
whose executed pose is off its command carries the flag ``pose_error`` (``pipeline.convert``)."""
EPISODE_COLUMNS = ("log_time_ns", "next.done")
"""LeRobot's end-of-episode flag and the log time that ``timestamp`` no longer holds (1.4)."""
ADDED_COLUMNS = {
    "1.1": OBJECT_COLUMNS,
    "1.2": PLACE_COLUMNS,
    "1.3": EXECUTED_POSE_COLUMNS,
    "1.4": EPISODE_COLUMNS,
}
"""Nullable columns each minor version appended to :data:`TUPLE_SCHEMA`: null when reading a
file of an older minor version."""


class TupleSchemaError(ValueError):
    """A table or file that does not follow :data:`TUPLE_SCHEMA`."""


def validate_table(table: pa.Table) -> pa.Table:
    """``table`` cast to :data:`TUPLE_SCHEMA` (column order too); raises on bad columns and on
    object columns (:data:`OBJECT_COLUMNS`) that are not null together."""
    missing = [f.name for f in TUPLE_SCHEMA if f.name not in table.column_names]
    if missing:
        raise TupleSchemaError(f"tuple table lacks columns: {', '.join(missing)}")
    extra = [n for n in table.column_names if n not in TUPLE_SCHEMA.names]
    if extra:
        raise TupleSchemaError(f"tuple table has unknown columns: {', '.join(extra)}")
    table = table.select(TUPLE_SCHEMA.names)
    try:
        table = table.cast(TUPLE_SCHEMA)
    except (pa.ArrowInvalid, pa.ArrowTypeError, ValueError) as error:
        raise TupleSchemaError(f"tuple table does not match the schema: {error}") from error
    for f in TUPLE_SCHEMA:
        if not f.nullable and table.column(f.name).null_count:
            raise TupleSchemaError(f"column {f.name!r} has nulls but is not nullable")
    missing = [pc.is_null(table.column(name)) for name in OBJECT_COLUMNS]
    if not all(m.equals(missing[0]) for m in missing[1:]):
        raise TupleSchemaError(f"columns {', '.join(OBJECT_COLUMNS)} must be null together")
    return table


def _metadata(extra: dict[str, object] | None) -> dict[bytes, bytes]:
    info = {"schema_version": SCHEMA_VERSION, "units": UNITS, **(extra or {})}
    return {METADATA_KEY: json.dumps(info, sort_keys=True).encode()}


def write_tuples(
    table: pa.Table, path: Path, extra_metadata: dict[str, object] | None = None
) -> None:
    """Validate and write atomically (temporary file, then rename); row groups of 512 rows.

    ``extra_metadata`` (JSON-serialisable values) is stored beside the schema version and units.
    """
    table = validate_table(table)
    table = table.replace_schema_metadata(_metadata(extra_metadata))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        pq.write_table(table, tmp, row_group_size=512, compression="zstd")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # after a failed write: no half-written file stays


def read_metadata(path: Path) -> dict:
    """The schema version, units and extra metadata stored with a tuple file."""
    meta = pq.read_schema(path).metadata or {}
    if METADATA_KEY not in meta:
        raise TupleSchemaError(f"{path} is not a tuple file (no {METADATA_KEY.decode()} metadata)")
    return json.loads(meta[METADATA_KEY])


def read_tuples(path: Path, columns: list[str] | None = None) -> pa.Table:
    """Read a tuple file (or a directory of them); checks the schema version and columns."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no tuple dataset at {path}")
    files = sorted(path.glob("*.parquet")) if path.is_dir() else [path]
    if not files:
        raise FileNotFoundError(f"no .parquet files in {path}")
    unknown = [c for c in columns or [] if c not in TUPLE_SCHEMA.names]
    if unknown:
        raise TupleSchemaError(f"unknown tuple columns requested: {', '.join(unknown)}")
    tables = [_read_file(f, columns) for f in files]
    table = pa.concat_tables(tables)
    return table if columns is not None else validate_table(table)


def _version(text: str) -> tuple[int, int]:
    """``(major, minor)`` of a schema version such as ``"1.1"``; ValueError if it is none."""
    major, _, minor = text.partition(".")
    return int(major), int(minor or 0)


def _read_file(path: Path, columns: list[str] | None) -> pa.Table:
    """``columns`` (None: all) of one tuple file, with the columns added after its minor
    version (:data:`ADDED_COLUMNS`) as nulls. TupleSchemaError for another major version."""
    text = str(read_metadata(path).get("schema_version", ""))
    try:
        version = _version(text)
    except ValueError:
        version = (-1, 0)
    if version[0] != _version(SCHEMA_VERSION)[0]:
        raise TupleSchemaError(f"{path} has schema version {text}, expected {SCHEMA_VERSION}")
    wanted = TUPLE_SCHEMA.names if columns is None else columns
    added = [
        name
        for minor, names in ADDED_COLUMNS.items()
        if _version(minor) > version
        for name in names
        if name in wanted
    ]
    table = pq.read_table(
        path, columns=None if columns is None else [c for c in columns if c not in added]
    )
    for name in added:
        field = TUPLE_SCHEMA.field(name)
        table = table.append_column(field, pa.nulls(table.num_rows, field.type))
    return table if columns is None else table.select(columns)


def encode_depth_png(depth: np.ndarray) -> bytes:
    """(H, W) float32 metres (NaN = missing) -> 16-bit PNG bytes."""
    if depth.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {depth.shape}")
    units = np.round(np.nan_to_num(depth, nan=0.0) / DEPTH_PNG_SCALE_M)
    if np.any(units > np.iinfo(np.uint16).max) or np.any(units < 0):
        raise ValueError("depth outside the 16-bit PNG range (0-6.5535 m)")
    ok, png = cv2.imencode(".png", units.astype(np.uint16))
    if not ok:
        raise ValueError("PNG encoding of depth failed")
    return png.tobytes()


def decode_depth_png(data: bytes) -> np.ndarray:
    """16-bit PNG bytes -> (H, W) float32 metres, NaN where the depth is missing."""
    units = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if units is None or units.dtype != np.uint16 or units.ndim != 2:
        raise ValueError("not a 16-bit single-channel depth PNG")
    depth = units.astype(np.float32) * np.float32(DEPTH_PNG_SCALE_M)
    depth[units == 0] = np.nan
    return depth


def encode_color_png(rgb: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB -> 8-bit PNG bytes."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"colour must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("PNG encoding of colour failed")
    return png.tobytes()


def decode_color_png(data: bytes) -> np.ndarray:
    """8-bit PNG bytes -> (H, W, 3) uint8 RGB."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError("not a colour PNG")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def camera_of(row: dict) -> OrthographicCamera:
    """The orthographic camera of a tuple row's stored images."""
    return OrthographicCamera(
        width_px=int(row["image_width"]),
        height_px=int(row["image_height"]),
        pixel_size_m=float(row["pixel_size_m"]),
        height_m=float(row["camera_height_m"]),
    )
