"""MCAP logs -> the tuple dataset: one row per complete action (s, a, r, s').

Each log is decoded once (:func:`pipeline.messages.read_log`). Actions and results are paired
by ``action_id``; the before-images are the scene's depth and colour images at the action's
``image_time_ns``, the after-images those at the result's. Images are resampled from the
camera's pixel size to the network's (:data:`pipeline.geometry.NETWORK_PIXEL_SIZE_M`), area
averaged, and stored as PNG through :mod:`pipeline.schema`. Results flagged ``unstable``
(physics the simulator could not trust) and actions whose result or before-images are missing
(a truncated log) are counted and skipped.

A result's ``object_image_time_ns`` names the object image of semantic grasping (thesis
section 5.5.1) on ``/camera/object/*``; its depth and colour are stored at their native
resolution in ``object_depth`` / ``object_color`` with ``object_pixel_size_m``. A result that
names an object image the log lacks keeps its row, with the object columns null, and is
counted.

A result's ``executed_pose`` (log format 1.3) is the measured pose the primitive acted at; it
goes into the ``executed_pose_*`` columns, and a row whose executed pose is more than
:data:`POSE_TOLERANCE_M` or :data:`POSE_TOLERANCE_RAD` off its command (see
:meth:`pipeline.geometry.PoseError.exceeds`) gets the flag ``pose_error``, is counted and
warned about, and no label learns from it: the cell did not do what its action says.

Pick-and-place (thesis chapter 6): a place action's ``grasp_action_id`` becomes the
``grasp_index`` of the grasp's row, and its ``goal_image_time_ns`` names images on the place
scene's own topics, stored like the before-images in ``goal_depth`` / ``goal_color``; a goal
the log lacks is counted and left null.

A file that is not a valid log (foreign, corrupt, a payload that breaks its schema, a camera
that is not orthographic) is refused naming the file, or with ``skip_bad`` left out and
listed in the report. Two logs of the same shard (the same file copied twice) are refused, or
with ``skip_duplicates`` all but one (a complete one if there is one) are left out and
listed. ``python -m pipeline.convert`` is the command line (``--help``); ``stages/convert.py``
is the DVC stage.
"""

from __future__ import annotations

import argparse
import bisect
import hashlib
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import NamedTuple, TypeVar

import cv2
import numpy as np
import pyarrow as pa
from tqdm import tqdm

from pipeline.atomic import write_json_atomic
from pipeline.config import load_config
from pipeline.geometry import NETWORK_PIXEL_SIZE_M, OrthographicCamera, Pose, PoseError
from pipeline.messages import (
    ACTION_SCHEMA,
    ACTION_TOPIC,
    FLAG_POSE_ERROR,
    FLAG_UNSTABLE,
    ORTHOGRAPHIC,
    RESULT_SCHEMA,
    RESULT_TOPIC,
    LogFormatError,
    LogMessage,
    LogReadResult,
    calibration_topic,
    color_topic,
    depth_topic,
    message_count,
    projection_topic,
    read_log,
    validate_json,
)
from pipeline.object_image import OBJECT_SCENE
from pipeline.schema import (
    EXECUTED_POSE_COLUMNS,
    OBJECT_COLUMNS,
    TUPLE_SCHEMA,
    encode_color_png,
    encode_depth_png,
    write_tuples,
)

LOG_PATTERNS = ("*.mcap", "*.mcap.partial")
"""File names searched for in input directories: complete and unfinished logs."""
POSE_TOLERANCE_M = 0.005
"""An executed pose further than this from its command (x, y, or z without a force stop) is
a ``pose_error``."""
POSE_TOLERANCE_RAD = np.deg2rad(3.0)
"""An executed yaw further than this (3 degrees, modulo pi) from its command is a
``pose_error``."""
T = TypeVar("T")
RUN_METADATA = "run"
"""Metadata record with the log's ``seed``, ``object_set`` and ``round``, and for a log of the
simulated cell its ``task`` and ``shard_index``."""


class ConvertWarning(UserWarning):
    """Convert skipped actions or logs, or read truncated logs; the counts are in the message."""


class ConvertError(ValueError):
    """Convert refuses its input: logs it cannot convert, or that must not be converted together."""


@dataclass(frozen=True)
class ConvertConfig:
    """The ``convert`` section of ``params.yaml``."""

    pixel_size_m: float = NETWORK_PIXEL_SIZE_M
    """Pixel size of the stored images, metres; the network's input pixel size."""

    def __post_init__(self) -> None:
        if not self.pixel_size_m > 0:
            raise ValueError(f"pixel_size_m must be positive, got {self.pixel_size_m}")

    @classmethod
    def from_dict(cls, values: dict) -> ConvertConfig:
        """The config from a params section (:func:`pipeline.config.load_config`)."""
        return load_config(cls, values, "convert")


@dataclass(frozen=True)
class ConvertReport:
    """What :func:`convert_logs` did. MB are 10^6 bytes of log files read."""

    files: int
    """Logs converted (those left out are in ``bad_files`` and ``duplicate_files``)."""
    truncated_files: int
    actions: int
    rows: int
    skipped_unstable: int
    skipped_incomplete: int
    """Actions without a result, or without the images they reference."""
    missing_object_images: int
    """Rows whose result names an object image the log lacks (object columns left null)."""
    missing_goal_images: int
    """Place rows whose action names a goal image the log lacks (goal columns left null)."""
    pose_errors: int
    """Rows flagged ``pose_error``: executed pose off its command (labels exclude them)."""
    without_executed_pose: int
    """Rows whose result has no ``executed_pose`` (logs before format 1.3): not checked."""
    mb_read: float
    seconds: float
    mb_per_s: float
    actions_per_s: float
    bad_files: dict[str, str] = field(default_factory=dict)
    """Logs left out with ``skip_bad``: source name -> why it is not a valid log."""
    duplicate_files: dict[str, str] = field(default_factory=dict)
    """Logs left out with ``skip_duplicates``: source name -> the converted log of its shard."""

    def lines(self) -> list[str]:
        """The report for people, one fact a line."""
        left_out = [f"{name}: {why}" for name, why in self.bad_files.items()] + [
            f"{name}: same shard as {first}" for name, first in self.duplicate_files.items()
        ]
        return [
            f"logs                {self.files} ({self.truncated_files} truncated)",
            *[f"left out            {line}" for line in left_out],
            f"actions             {self.actions}",
            f"rows                {self.rows}",
            f"skipped unstable    {self.skipped_unstable}",
            f"skipped incomplete  {self.skipped_incomplete}",
            f"no object image     {self.missing_object_images} (referenced, not in the log)",
            f"no goal image       {self.missing_goal_images} (referenced, not in the log)",
            f"pose errors         {self.pose_errors} (executed pose off its command)",
            f"no executed pose    {self.without_executed_pose} (not checked)",
            f"read                {self.mb_read:.1f} MB in {self.seconds:.2f} s",
            f"speed               {self.mb_per_s:.1f} MB/s, {self.actions_per_s:.0f} actions/s",
        ]


@dataclass
class _Counts:
    truncated_files: int = 0
    actions: int = 0
    skipped_unstable: int = 0
    skipped_incomplete: int = 0
    missing_object_images: int = 0
    missing_goal_images: int = 0
    pose_errors: int = 0
    without_executed_pose: int = 0
    truncated_names: list[str] = field(default_factory=list)

    def add(self, other: _Counts) -> None:
        """Add the counts (and truncated names) of another log."""
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


# --- resampling ---------------------------------------------------------------------------


def resample_depth(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) float32 metres, NaN = missing -> (h, w) float32, ``size`` = (w, h).

    Area averaging (``cv2.INTER_AREA``) over the valid source pixels only: an output pixel is
    the weighted mean of the finite depths it covers, and NaN where it covers none.
    """
    valid = np.isfinite(depth)
    weight = cv2.resize(valid.astype(np.float32), size, interpolation=cv2.INTER_AREA)
    total = cv2.resize(
        np.where(valid, depth, 0).astype(np.float32), size, interpolation=cv2.INTER_AREA
    )
    out = np.full(weight.shape, np.nan, np.float32)
    np.divide(total, weight, out=out, where=weight > 0)
    return out


def resample_color(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 -> (h, w, 3) uint8 by area averaging; ``size`` = (w, h)."""
    return cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)


# --- finding logs -------------------------------------------------------------------------


def find_logs(inputs: Sequence[Path]) -> list[tuple[Path, str]]:
    """``(path, source name)`` of every log in ``inputs``, sorted by path.

    A directory is searched recursively for :data:`LOG_PATTERNS`; its logs are named by the
    directory's own name and their path inside it (``r1/shard-0000.mcap``), so logs of
    several input directories keep distinct names. A file is taken as is and named by its
    file name. A ``.partial`` file next to the complete file of the same name is a stale
    leftover and skipped. Two logs of the same name are an error.
    """
    found: dict[Path, str] = {}
    for root in map(Path, inputs):
        if root.is_dir():
            for pattern in LOG_PATTERNS:
                found |= {
                    p: p.relative_to(root.resolve().parent).as_posix()
                    for p in root.resolve().rglob(pattern)
                }
        elif root.is_file():
            found[root.resolve()] = root.name
        else:
            raise FileNotFoundError(f"convert input does not exist: {root}")
    stale = {p for p in found if p.name.endswith(".partial") and p.with_suffix("") in found}
    logs = sorted((p, name) for p, name in found.items() if p not in stale)
    names = [name for _, name in logs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConvertError(f"several input logs share the names {', '.join(duplicates)}")
    if not logs:
        patterns = " or ".join(LOG_PATTERNS)
        raise FileNotFoundError(f"no logs ({patterns}) in {', '.join(map(str, inputs))}")
    return logs


# --- one log ------------------------------------------------------------------------------


def _read(path: Path) -> LogReadResult:
    """The whole log; a non-orthographic camera gives a ConvertError that says so."""
    # read_log rejects a projection it cannot rebuild as a LogFormatError without a subtype.
    try:
        return read_log(path)
    except LogFormatError as error:
        if "unsupported projection" in str(error):
            raise ConvertError(_not_orthographic(path, str(error.__cause__ or error))) from error
        raise


def _not_orthographic(path: Path, what: str) -> str:
    return (
        f"{path}: camera is not orthographic ({what}); re-projection to a top-down "
        "orthographic image is not supported: log orthographic depth (docs/log_format.md)"
    )


def _run_fields(path: Path, log: LogReadResult) -> tuple[int, int, str]:
    """``(seed, round, object_set)`` from the "run" metadata record; round defaults to 0."""
    run = log.metadata.get(RUN_METADATA, {})
    missing = [key for key in ("seed", "object_set") if key not in run]
    if missing:
        raise LogFormatError(
            f"{path}: metadata record {RUN_METADATA!r} lacks {', '.join(missing)} (got {run})"
        )
    try:
        return int(run["seed"]), int(run.get("round", 0)), run["object_set"]
    except ValueError as error:
        raise LogFormatError(
            f"{path}: metadata record {RUN_METADATA!r}: seed and round must be integers ({run})"
        ) from error


def _shard_identity(path: Path, log: LogReadResult) -> str:
    """What makes a log one shard of one collection, in words: the task, round, seed and
    shard index of its "run" record, or for a log without a shard index (a real cell's) the
    SHA-256 of the file. Two logs of one identity hold the same attempts."""
    run = log.metadata.get(RUN_METADATA, {})
    if "shard_index" not in run:
        with path.open("rb") as stream:
            return f"SHA-256 {hashlib.file_digest(stream, 'sha256').hexdigest()[:16]}"
    keys = ("task", "round", "seed", "shard_index")
    return ", ".join(f"{key} {run.get(key, '-')}" for key in keys)


def _checked(path: Path, log: LogReadResult, topic: str, schema: dict) -> list[LogMessage]:
    """The messages on ``topic``, each checked against ``schema``; LogFormatError naming the
    file, the message's log time and the field."""
    messages = [m for m in log.messages if m.topic == topic]
    for m in messages:
        try:
            validate_json(m.data, schema, where=f"{topic} at {m.log_time_ns} ns")
        except ValueError as error:
            raise LogFormatError(f"{path}: {error}") from error
    return messages


def _expect(path: Path, message: LogMessage, kind: type, what: str) -> None:
    """LogFormatError unless ``message.data`` is a ``kind`` (``what`` says which, in words)."""
    if not isinstance(message.data, kind):
        raise LogFormatError(
            f"{path}: {message.topic} at {message.log_time_ns} ns is not {what} "
            f"(got {type(message.data).__name__})"
        )


class _Scene:
    """The camera and images of one scene of one log, resampled and encoded on first use.

    An action's after-images are usually the next action's before-images: each image is
    resampled and PNG-encoded once. ``pixel_size_m`` None keeps the camera's own pixel size.
    """

    def __init__(
        self, path: Path, scene: str, log: LogReadResult, pixel_size_m: float | None
    ) -> None:
        self.path, self.scene, self.pixel_size_m = path, scene, pixel_size_m
        self.depth_topic, self.color_topic = depth_topic(scene), color_topic(scene)
        self._images: dict[tuple[str, int], np.ndarray] = {}
        self._png: dict[tuple[str, int], bytes | None] = {}
        self._camera_times: list[int] = []
        self._cameras: list[OrthographicCamera] = []
        models = []
        for m in log.messages:
            if m.topic in (self.depth_topic, self.color_topic):
                _expect(path, m, np.ndarray, "an image")
                self._images[m.topic, m.log_time_ns] = m.data
            elif m.topic == projection_topic(scene):
                _expect(path, m, OrthographicCamera, "a camera.Projection")
                self._camera_times.append(m.log_time_ns)
                self._cameras.append(m.data)
            elif m.topic == calibration_topic(scene):
                _expect(path, m, dict, "a foxglove.CameraCalibration")
                models.append(m.data.get("distortion_model", ""))
        if not self._cameras and any(model != ORTHOGRAPHIC for model in models):
            raise ConvertError(_not_orthographic(path, f"{scene}: distortion models {models}"))

    def camera(self, t_ns: int) -> OrthographicCamera:
        """The source camera at log time ``t_ns``: the last projection at or before it."""
        at = bisect.bisect_right(self._camera_times, t_ns)
        if at == 0:
            raise LogFormatError(f"{self.path}: no {projection_topic(self.scene)} before {t_ns} ns")
        return self._cameras[at - 1]

    def has_depth(self, t_ns: int) -> bool:
        return (self.depth_topic, t_ns) in self._images

    def has_color(self, t_ns: int) -> bool:
        return (self.color_topic, t_ns) in self._images

    def pngs(self, t_ns: int) -> tuple[OrthographicCamera, tuple[bytes, bytes | None]]:
        """``(stored camera, (depth PNG, colour PNG or None))`` of the images at ``t_ns``."""
        camera = self._stored(self.camera(t_ns))
        return camera, (self._png_of(self.depth_topic, t_ns), self._png_of(self.color_topic, t_ns))

    def _stored(self, source: OrthographicCamera) -> OrthographicCamera:
        """The camera of the stored images: ``source`` resampled to ``pixel_size_m``."""
        return source if self.pixel_size_m is None else source.resized(self.pixel_size_m)

    def _png_of(self, topic: str, t_ns: int) -> bytes | None:
        key = (topic, t_ns)
        if key not in self._png:
            self._png[key] = None if key not in self._images else self._encode(topic, t_ns)
        return self._png[key]

    def _encode(self, topic: str, t_ns: int) -> bytes:
        image = self._images[topic, t_ns]
        source = self.camera(t_ns)
        if image.shape[:2] != (source.height_px, source.width_px):
            raise LogFormatError(
                f"{self.path}: {topic} at {t_ns} ns is {image.shape[1]}x{image.shape[0]} px, "
                f"its projection says {source.width_px}x{source.height_px}"
            )
        try:
            return self._resampled_png(topic, image, source)
        except ValueError as error:  # wrong dtype or channels, depth outside the PNG range
            raise LogFormatError(f"{self.path}: {topic} at {t_ns} ns: {error}") from error

    def _resampled_png(self, topic: str, image: np.ndarray, source: OrthographicCamera) -> bytes:
        """PNG of ``image`` (taken by ``source``) at the stored pixel size."""
        target = self._stored(source)
        size = (target.width_px, target.height_px)
        if topic == self.depth_topic:
            return encode_depth_png(image if target == source else resample_depth(image, size))
        return encode_color_png(image if target == source else resample_color(image, size))


_ACTION_COLUMNS = (
    "action_id",
    "scene",
    "policy",
    "model_id",
    "primitive",
    "primitive_index",
    "rotation_index",
    "gripper_width_m",
    "estimated_reward",
)
_RESULT_COLUMNS = (
    "reward",
    "grasp_success",
    "collision",
    "final_gripper_width_m",
    "duration_s",
    "flags",
)
_POSE_KEYS = ("x", "y", "z", "a", "b", "c")


_OFFSET_COLUMNS = ("index", "grasp_index")
"""Columns that hold row numbers: shifted when the rows of one log join those before it."""


class _Columns:
    """Tuple columns as Python lists, filled row by row, turned into one Arrow table.

    The rows of one log are added with :meth:`add` (row and episode numbers from 0), and the
    logs are put together with :meth:`extend`, which renumbers them.
    """

    def __init__(self) -> None:
        self.data: dict[str, list] = {name: [] for name in TUPLE_SCHEMA.names}
        self._episodes: dict[int, int] = {}
        self._frames: dict[int, int] = {}
        self._starts_ns: dict[int, int] = {}
        """Log time of each episode's first action."""

    def __len__(self) -> int:
        return len(self.data["index"])

    def extend(self, other: _Columns) -> None:
        """Append the rows of ``other``, their row and episode numbers after those here."""
        rows, episodes = len(self), max(self.data["episode_index"], default=-1) + 1
        for name, values in other.data.items():
            if name in _OFFSET_COLUMNS:
                values = [None if v is None else v + rows for v in values]
            elif name == "episode_index":
                values = [v + episodes for v in values]
            self.data[name].extend(values)

    def add(
        self,
        source: str,
        run: tuple,
        action: LogMessage,
        result: dict,
        images: tuple,
        obj: dict,
        place: dict,
        executed: dict,
    ) -> None:
        """One row: ``run`` ``(seed, round, object_set)``, ``images`` from :func:`_row_images`,
        ``obj`` the :data:`~pipeline.schema.OBJECT_COLUMNS` from :func:`_object_image`,
        ``place`` the :data:`~pipeline.schema.PLACE_COLUMNS` from :func:`_place_columns`,
        ``executed`` the :data:`~pipeline.schema.EXECUTED_POSE_COLUMNS` from
        :func:`_executed_pose` (``result["flags"]`` already holds its ``pose_error``)."""
        a = action.data
        episode = self._episodes.setdefault(a["episode_index"], len(self._episodes))
        frame = self._frames.get(episode, 0)
        self._frames[episode] = frame + 1
        start_ns = self._starts_ns.setdefault(episode, action.log_time_ns)
        camera, (depth_before, color_before), (depth_after, color_after) = images
        seed, round_index, object_set = run
        row = {
            "index": len(self),
            "episode_index": episode,
            "frame_index": frame,
            "timestamp": (action.log_time_ns - start_ns) / 1e9,
            "log_time_ns": action.log_time_ns,
            "source_file": source,
            "seed": seed,
            "round": round_index,
            "object_set": object_set,
            "pixel_size_m": camera.pixel_size_m,
            "camera_height_m": camera.height_m,
            "image_width": camera.width_px,
            "image_height": camera.height_px,
            "depth_before": depth_before,
            "color_before": color_before,
            "depth_after": depth_after,
            "color_after": color_after,
        }
        row |= {name: a[name] for name in _ACTION_COLUMNS}
        row |= {f"pose_{key}": a["pose"][key] for key in _POSE_KEYS}
        row |= {name: result[name] for name in _RESULT_COLUMNS}
        row |= obj | place | executed
        for name, value in row.items():
            self.data[name].append(value)

    def table(self) -> pa.Table:
        """The rows, ``next.done`` set on the last row of each episode."""
        episodes = self.data["episode_index"]
        last = {episode: row for row, episode in enumerate(episodes)}
        done = [last[episode] == row for row, episode in enumerate(episodes)]
        return pa.table({**self.data, "next.done": done}, schema=TUPLE_SCHEMA)


class _LogRows(NamedTuple):
    """One log converted: its rows (numbered from 0) and its counts."""

    columns: _Columns
    counts: _Counts


def _convert_log(path: Path, source: str, log: LogReadResult, pixel_size_m: float) -> _LogRows:
    """The rows of the complete actions of one log, and the counts of the others."""
    rows = _LogRows(_Columns(), _Counts())
    columns, counts = rows
    if log.truncated:
        counts.truncated_files += 1
        counts.truncated_names.append(source)
    run = _run_fields(path, log)
    actions = _checked(path, log, ACTION_TOPIC, ACTION_SCHEMA)
    results = {
        m.data["action_id"]: m.data for m in _checked(path, log, RESULT_TOPIC, RESULT_SCHEMA)
    }
    names = sorted({m.data["scene"] for m in actions})
    scenes = {name: _Scene(path, name, log, pixel_size_m) for name in names}
    objects = _Scene(path, OBJECT_SCENE, log, pixel_size_m=None)
    counts.actions += len(actions)
    rows_of_actions: dict[int, int] = {}
    for action in actions:
        result = results.get(action.data["action_id"])
        scene = scenes[action.data["scene"]]
        before_t = action.data["image_time_ns"]
        after_t = None if result is None else result["image_time_ns"]
        if result is not None and FLAG_UNSTABLE in result["flags"]:
            counts.skipped_unstable += 1
        elif result is None or not _has_images(scene, before_t, after_t):
            counts.skipped_incomplete += 1
        else:
            images = _row_images(scene, before_t, after_t)
            place = _place_columns(scene, action.data, rows_of_actions, counts)
            rows_of_actions[action.data["action_id"]] = len(columns)
            obj = _object_image(objects, result, counts)
            result, executed = _executed_pose(action.data, result, counts)
            columns.add(source, run, action, result, images, obj, place, executed)
    return rows


def _has_images(scene: _Scene, before_t: int, after_t: int | None) -> bool:
    """Whether the depth images an action and its result reference are in the log."""
    return scene.has_depth(before_t) and (after_t is None or scene.has_depth(after_t))


def _row_images(scene: _Scene, before_t: int, after_t: int | None) -> tuple:
    """``(camera, (depth, colour) before, (depth, colour) after)`` PNGs of one action."""
    camera, before = scene.pngs(before_t)
    if after_t is None:
        return camera, before, (None, None)
    after_camera, after = scene.pngs(after_t)
    if after_camera != camera:
        raise LogFormatError(
            f"{scene.path}: {scene.scene} camera changed between {before_t} and {after_t} ns "
            f"({camera} -> {after_camera}); one row holds images of one camera"
        )
    return camera, before, after


_NO_EXECUTED_POSE = dict.fromkeys(EXECUTED_POSE_COLUMNS)


def _executed_pose(action: dict, result: dict, counts: _Counts) -> tuple[dict, dict]:
    """``(result, executed pose columns)``: the columns of the result's ``executed_pose``
    (null without one, counted), and the result with ``pose_error`` added to its flags when
    that pose is off the action's command (counted)."""
    executed = result.get("executed_pose")
    if executed is None:
        counts.without_executed_pose += 1
        return result, _NO_EXECUTED_POSE
    error = PoseError.between(Pose.from_dict(action["pose"]), Pose.from_dict(executed))
    if error.exceeds(POSE_TOLERANCE_M, POSE_TOLERANCE_RAD, stopped_on_contact=result["collision"]):
        counts.pose_errors += 1
        result = result | {"flags": [*result["flags"], FLAG_POSE_ERROR]}
    pose = Pose.from_dict(executed).to_dict()
    return result, {f"executed_pose_{key}": pose[key] for key in _POSE_KEYS}


_NO_OBJECT_IMAGE = dict.fromkeys(OBJECT_COLUMNS)


def _object_image(objects: _Scene, result: dict, counts: _Counts) -> dict:
    """The object columns of a result: its object image's PNGs at their own pixel size, or
    nulls when it names none or (counted in ``counts``) one the log lacks."""
    t_ns = result.get("object_image_time_ns")
    if t_ns is None:
        return _NO_OBJECT_IMAGE
    if not (objects.has_depth(t_ns) and objects.has_color(t_ns)):
        counts.missing_object_images += 1
        return _NO_OBJECT_IMAGE
    camera, (depth, color) = objects.pngs(t_ns)
    return {
        "object_depth": depth,
        "object_color": color,
        "object_pixel_size_m": camera.pixel_size_m,
    }


def _place_columns(scene: _Scene, action: dict, rows: dict[int, int], counts: _Counts) -> dict:
    """The :data:`~pipeline.schema.PLACE_COLUMNS` of an action: the row index of the grasp a
    place sets down (``rows`` maps the log's action ids to rows written so far; null if that
    grasp was skipped) and the goal image on the place scene's topics; a goal the log lacks
    is counted in ``counts.missing_goal_images`` and left null."""
    grasp_id = action.get("grasp_action_id")
    goal_t = action.get("goal_image_time_ns")
    goal: tuple[bytes | None, bytes | None] = (None, None)
    if goal_t is not None:
        if scene.has_depth(goal_t):
            _, goal = scene.pngs(goal_t)
        else:
            counts.missing_goal_images += 1
    return {
        "grasp_index": None if grasp_id is None else rows.get(grasp_id),
        "goal_depth": goal[0],
        "goal_color": goal[1],
    }


# --- all logs -----------------------------------------------------------------------------


class _Kept(NamedTuple):
    """A converted log: its source name and rows."""

    source: str
    rows: _LogRows


@dataclass
class _Batch:
    """The logs converted so far, and those left out: what :func:`convert_logs` gathers."""

    skip_bad: bool
    skip_duplicates: bool
    kept: dict[str, _Kept] = field(default_factory=dict)
    """Shard identity (:func:`_shard_identity`) -> its converted log, in file order."""
    bad: dict[str, str] = field(default_factory=dict)
    duplicates: dict[str, str] = field(default_factory=dict)
    _actions_seen: int = 0

    def actions(self) -> int:
        """Actions seen so far in the logs converted or left out (for the progress bar)."""
        return self._actions_seen

    def convert(self, path: Path, source: str, pixel_size_m: float) -> None:
        """Convert one log, or (as the options say) refuse it or leave it out."""
        log = self._unless_bad(source, lambda: _read(path))
        if log is None:
            return
        self._actions_seen += sum(m.topic == ACTION_TOPIC for m in log.messages)
        identity = _shard_identity(path, log)
        kept = self.kept.get(identity)
        if kept is not None and not self._replaces(kept, path, source, log, identity):
            return
        rows = self._unless_bad(source, lambda: _convert_log(path, source, log, pixel_size_m))
        if rows is None:
            return
        if kept is not None:
            del self.kept[identity]
            self.duplicates[kept.source] = source
        self.kept[identity] = _Kept(source, rows)

    def _unless_bad(self, source: str, work: Callable[[], T]) -> T | None:
        """``work()``; None, the error listed in ``bad``, if it finds the log is not valid
        (LogFormatError or ConvertError) and ``skip_bad`` is set."""
        try:
            return work()
        except (LogFormatError, ConvertError) as error:
            if not self.skip_bad:
                raise
            self.bad[source] = str(error)
            return None

    def _replaces(
        self, kept: _Kept, path: Path, source: str, log: LogReadResult, identity: str
    ) -> bool:
        """Whether a second log of a kept shard replaces it (with ``skip_duplicates``: a
        complete log replaces a truncated one; any other is listed in ``duplicates``).
        ConvertError without ``skip_duplicates``."""
        if not self.skip_duplicates:
            raise ConvertError(
                f"{path}: the same shard as {kept.source} ({identity}): its attempts would be "
                "converted twice; remove the copy, or leave copies out with skip_duplicates "
                "(--skip-duplicates)"
            )
        if kept.rows.counts.truncated_files and not log.truncated:
            return True
        self.duplicates[source] = kept.source
        return False

    def rows(self) -> _LogRows:
        """The rows and counts of the converted logs, numbered in file order."""
        columns, counts = _Columns(), _Counts()
        for kept in self.kept.values():
            columns.extend(kept.rows.columns)
            counts.add(kept.rows.counts)
        return _LogRows(columns, counts)


def convert_logs(
    inputs: Sequence[Path],
    out_path: Path,
    pixel_size_m: float = NETWORK_PIXEL_SIZE_M,
    progress: bool = True,
    skip_bad: bool = False,
    skip_duplicates: bool = False,
) -> ConvertReport:
    """Convert every log in ``inputs`` (files, or directories searched recursively) into one
    tuple file at ``out_path``, written once, atomically, through
    :func:`pipeline.schema.write_tuples`; nothing else is written.

    Rows follow the sorted file order, then the actions' log order: ``index`` is the global
    row number, ``episode_index`` numbers (file, episode) in order of first appearance and
    ``frame_index`` counts rows within an episode. Warns (:class:`ConvertWarning`) with the
    counts of truncated files and skipped actions and logs. Raises FileNotFoundError without
    logs, LogFormatError (naming the file) for a file that is not a valid log, ConvertError
    for a camera that is not orthographic, for two logs of the same shard (the same task,
    round, seed and shard index: a copy) and when no log is left to convert. ``skip_bad``
    leaves out (and reports) the logs that would raise LogFormatError or ConvertError;
    ``skip_duplicates`` converts one log of each shard, the first complete one in file order
    (a truncated one only if none is complete), and reports the others.
    """
    config = ConvertConfig(pixel_size_m=pixel_size_m)
    start = time.perf_counter()
    logs = find_logs(inputs)
    batch = _Batch(skip_bad=skip_bad, skip_duplicates=skip_duplicates)
    counted = [message_count(path, ACTION_TOPIC) for path, _ in logs] if progress else []
    total = None if None in counted else sum(counted)  # a truncated log: no total, a count
    with tqdm(total=total, desc="convert", unit="action", disable=not progress) as bar:
        for (path, source), count in zip(logs, counted or [None] * len(logs), strict=True):
            before = batch.actions()
            batch.convert(path, source, config.pixel_size_m)
            bar.update(batch.actions() - before if total is None else count)
    if not batch.kept:
        why = "; ".join(batch.bad.values())
        raise ConvertError(f"none of the {len(logs)} logs could be converted: {why}")
    columns, counts = batch.rows()
    sources = [kept.source for kept in batch.kept.values()]
    summary = {
        "files": len(sources),
        "truncated_files": counts.truncated_files,
        "actions": counts.actions,
        "rows": len(columns),
        "skipped_unstable": counts.skipped_unstable,
        "skipped_incomplete": counts.skipped_incomplete,
        "missing_object_images": counts.missing_object_images,
        "missing_goal_images": counts.missing_goal_images,
        "pose_errors": counts.pose_errors,
        "without_executed_pose": counts.without_executed_pose,
        "bad_files": batch.bad,
        "duplicate_files": batch.duplicates,
    }
    write_tuples(
        columns.table(),
        out_path,
        extra_metadata={
            "source_files": sources,
            "pixel_size_m": config.pixel_size_m,
            "convert": summary,
        },
    )
    _warn(counts, len(sources))
    _warn_left_out(batch, len(logs))
    seconds = time.perf_counter() - start
    mb_read = sum(path.stat().st_size for path, _ in logs) / 1e6
    return ConvertReport(
        **summary,
        mb_read=mb_read,
        seconds=seconds,
        mb_per_s=mb_read / seconds,
        actions_per_s=counts.actions / seconds,
    )


def _warn_left_out(batch: _Batch, files: int) -> None:
    if batch.bad:
        warnings.warn(
            f"convert: left out {len(batch.bad)} of {files} logs that are not valid logs: "
            + "; ".join(f"{name} ({why})" for name, why in batch.bad.items()),
            ConvertWarning,
            stacklevel=3,
        )
    if batch.duplicates:
        warnings.warn(
            f"convert: left out {len(batch.duplicates)} of {files} logs that repeat a shard: "
            + ", ".join(f"{name} (= {first})" for name, first in batch.duplicates.items()),
            ConvertWarning,
            stacklevel=3,
        )


def _warn(counts: _Counts, files: int) -> None:
    if counts.truncated_files:
        warnings.warn(
            f"convert: {counts.truncated_files} of {files} logs truncated "
            f"({', '.join(counts.truncated_names)}): only their complete chunks were read",
            ConvertWarning,
            stacklevel=3,
        )
    skipped = counts.skipped_unstable + counts.skipped_incomplete
    if skipped:
        warnings.warn(
            f"convert: skipped {skipped} of {counts.actions} actions: "
            f"{counts.skipped_unstable} flagged {FLAG_UNSTABLE!r}, "
            f"{counts.skipped_incomplete} without a result or images",
            ConvertWarning,
            stacklevel=3,
        )
    if counts.pose_errors:
        warnings.warn(
            f"convert: {counts.pose_errors} of {counts.actions} actions were executed more "
            f"than {POSE_TOLERANCE_M * 1e3:.0f} mm or {np.rad2deg(POSE_TOLERANCE_RAD):.0f} deg "
            f"from their command: flagged {FLAG_POSE_ERROR!r}, no label learns from them; "
            "check the cell (executed_pose_* against pose_*)",
            ConvertWarning,
            stacklevel=3,
        )
    if counts.missing_object_images:
        warnings.warn(
            f"convert: {counts.missing_object_images} results name an object image "
            f"(/camera/{OBJECT_SCENE}/*) that is not in their log: object columns left null",
            ConvertWarning,
            stacklevel=3,
        )
    if counts.missing_goal_images:
        warnings.warn(
            f"convert: {counts.missing_goal_images} places name a goal image that is not in "
            "their log: goal columns left null",
            ConvertWarning,
            stacklevel=3,
        )


# --- command line -------------------------------------------------------------------------

REFUSALS = (LogFormatError, ConvertError, OSError)
"""What a command line reports in one line instead of a traceback: invalid input, missing or
unwritable files."""


def run_command(
    prog: str,
    inputs: Sequence[Path],
    out_path: Path,
    report_path: Path | None,
    progress: bool = True,
    **options,
) -> ConvertReport:
    """:func:`convert_logs` (``options`` are its keyword arguments) for a command line named
    ``prog``: prints the report, and its warnings one to a line, writes the report as JSON to
    ``report_path`` (atomically; nowhere without one), and exits with status 1 and a one-line
    message for a :data:`REFUSALS` error."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvertWarning)
            report = convert_logs(inputs, out_path, progress=progress, **options)
        print("\n".join(report.lines()))
        for warning in caught:
            print(f"warning: {warning.message}", file=sys.stderr)
        if report_path is not None:
            write_json_atomic(report_path, asdict(report))
    except REFUSALS as error:
        raise SystemExit(f"{prog}: error: {error}") from None
    return report


_EPILOG = """
examples:
  python -m pipeline.convert data/raw/r0 data/tuples/r0.parquet
  python -m pipeline.convert lab/*.mcap lab.parquet --report lab.json --skip-bad

Logs are MCAP files of the format in docs/log_format.md; a folder is searched recursively for
*.mcap and *.mcap.partial (an unfinished log; its complete chunks are read). Nothing is
written but OUT (and --report): both atomically, and only when the conversion succeeded.
Exit status 1 with a one-line message when a log is not valid, or two logs hold the same
shard (task, round, seed and shard index of their "run" metadata: a copy).
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m pipeline.convert",
        description="Convert MCAP logs of a robot cell into one tuple dataset (Parquet, one "
        "row per complete action: images before and after, action, reward).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("logs", nargs="+", type=Path, metavar="LOGS", help="log files or folders")
    parser.add_argument("out", type=Path, metavar="OUT", help="the tuple file to write (.parquet)")
    parser.add_argument(
        "--pixel-size-m",
        type=float,
        default=NETWORK_PIXEL_SIZE_M,
        help="pixel size of the stored images in metres (default: %(default)s, the network's)",
    )
    parser.add_argument("--report", type=Path, help="also write the report as JSON to this file")
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave out the files that are not valid logs (listed in the report) instead of "
        "stopping at the first",
    )
    parser.add_argument(
        "--skip-duplicates",
        action="store_true",
        help="convert one log of each shard (the first complete one in file order), leave out "
        "and list its copies, instead of refusing them",
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite OUT and the report if they exist"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.convert LOGS... OUT`` (see ``--help``)."""
    parser = _parser()
    args = parser.parse_args(argv)
    outputs = [args.out] if args.report is None else [args.out, args.report]
    for path in outputs:
        if path.is_dir():
            parser.error(f"{path} is a folder; name the file to write")
        if path.exists() and not args.force:
            parser.error(f"{path} exists; pass --force to overwrite it")
    if not args.pixel_size_m > 0:
        parser.error(f"--pixel-size-m must be positive, got {args.pixel_size_m}")
    run_command(
        "convert",
        args.logs,
        args.out,
        args.report,
        progress=not args.quiet,
        pixel_size_m=args.pixel_size_m,
        skip_bad=args.skip_bad,
        skip_duplicates=args.skip_duplicates,
    )


if __name__ == "__main__":
    main()
