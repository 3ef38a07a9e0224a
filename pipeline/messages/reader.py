"""Reading a log: whole (:func:`read_log`) or streamed (:func:`iter_log`), a truncated file
read up to its last complete chunk, a corrupt one refused with :class:`LogFormatError`."""

from __future__ import annotations

import json
import os
import struct
import warnings
import zlib
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import zstandard
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.json_format import MessageToDict
from google.protobuf.message import DecodeError
from mcap.exceptions import McapError, RecordLengthLimitExceeded
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding
from mcap.writer import MCAP0_MAGIC
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory

from pipeline.geometry import OrthographicCamera
from pipeline.messages.format import (
    COLOR_ENCODING,
    DEPTH_ENCODING,
    FORMAT_METADATA,
    FORMAT_NAME,
    FORMAT_VERSION,
    ORTHOGRAPHIC,
)
from pipeline.messages.schemas import PROJECTION_SCHEMA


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
