"""One log as convert reads it: finding logs, checking their records and run metadata, and a
scene's camera and images resampled and PNG-encoded once."""

from __future__ import annotations

import bisect
import hashlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.convert.report import LOG_PATTERNS, RUN_METADATA, ConvertError
from pipeline.geometry import OrthographicCamera
from pipeline.messages import (
    ORTHOGRAPHIC,
    LogFormatError,
    LogMessage,
    LogReadResult,
    calibration_topic,
    color_topic,
    depth_topic,
    projection_topic,
    read_log,
    validate_json,
)
from pipeline.resample import resample_color, resample_depth
from pipeline.schema import (
    encode_color_png,
    encode_depth_png,
)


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


def read_convertible(path: Path) -> LogReadResult:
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


def run_fields(path: Path, log: LogReadResult) -> tuple[int, int, str]:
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


def shard_identity(path: Path, log: LogReadResult) -> str:
    """What makes a log one shard of one collection, in words: the task, round, seed and
    shard index of its "run" record, or for a log without a shard index (a real cell's) the
    SHA-256 of the file. Two logs of one identity hold the same attempts."""
    run = log.metadata.get(RUN_METADATA, {})
    if "shard_index" not in run:
        with path.open("rb") as stream:
            return f"SHA-256 {hashlib.file_digest(stream, 'sha256').hexdigest()[:16]}"
    keys = ("task", "round", "seed", "shard_index")
    return ", ".join(f"{key} {run.get(key, '-')}" for key in keys)


def checked_messages(path: Path, log: LogReadResult, topic: str, schema: dict) -> list[LogMessage]:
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


class Scene:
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
