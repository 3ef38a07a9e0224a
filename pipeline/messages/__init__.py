"""The one module that owns the log format: MCAP files a robot cell writes, real or simulated.

A log is an MCAP file (zstd chunks, chunk and data-section CRCs) whose header profile is
:data:`FORMAT_NAME`. Images, calibrations and transforms use Foxglove's well-known protobuf
schemas, so a log opens in Foxglove as is; the cell's own records (actions, results,
episodes, gripper state, simulation ground truth) are JSON messages with titled JSON
schemas, defined here as module constants. All times are integer nanoseconds of the cell's
clock (simulated time in simulation), used as both log time and publish time.

``docs/log_format.md`` documents the format for people who log a real cell with it.

The package is the format's one home, in four parts: :mod:`.format` (name, version, topics,
flags), :mod:`.schemas` (the JSON schemas and their validator), :mod:`.writer`
(:class:`LogWriter`) and :mod:`.reader` (:func:`read_log`, :func:`iter_log`). Import from
``pipeline.messages``; the parts are an implementation detail.
"""

from pipeline.messages.format import (
    ACTION_SCENE_TOPIC,
    ACTION_TOPIC,
    COLOR_ENCODING,
    DEPTH_ENCODING,
    EPISODE_TOPIC,
    EXCLUDED_FLAGS,
    FLAG_OBJECTS_RESET,
    FLAG_POSE_ERROR,
    FLAG_UNSTABLE,
    FORMAT_METADATA,
    FORMAT_NAME,
    FORMAT_VERSION,
    GRIPPER_TOPIC,
    GROUND_TRUTH_TOPIC,
    ORTHOGRAPHIC,
    RESULT_TOPIC,
    TF_TOPIC,
    calibration_topic,
    color_topic,
    depth_topic,
    partial_path,
    points_topic,
    projection_topic,
)
from pipeline.messages.reader import (
    LogFormatError,
    LogMessage,
    LogReadResult,
    TruncatedLogWarning,
    iter_log,
    message_count,
    read_log,
)
from pipeline.messages.schemas import (
    ACTION_SCHEMA,
    EPISODE_SCHEMA,
    GRIPPER_SCHEMA,
    GROUND_TRUTH_SCHEMA,
    JSON_SCHEMAS,
    PROJECTION_SCHEMA,
    RESULT_SCHEMA,
    validate_json,
)
from pipeline.messages.writer import (
    LogWriter,
)

__all__ = [
    "ACTION_SCENE_TOPIC",
    "ACTION_SCHEMA",
    "ACTION_TOPIC",
    "COLOR_ENCODING",
    "DEPTH_ENCODING",
    "EPISODE_SCHEMA",
    "EPISODE_TOPIC",
    "EXCLUDED_FLAGS",
    "FLAG_OBJECTS_RESET",
    "FLAG_POSE_ERROR",
    "FLAG_UNSTABLE",
    "FORMAT_METADATA",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GRIPPER_SCHEMA",
    "GRIPPER_TOPIC",
    "GROUND_TRUTH_SCHEMA",
    "GROUND_TRUTH_TOPIC",
    "JSON_SCHEMAS",
    "ORTHOGRAPHIC",
    "PROJECTION_SCHEMA",
    "RESULT_SCHEMA",
    "RESULT_TOPIC",
    "TF_TOPIC",
    "LogFormatError",
    "LogMessage",
    "LogReadResult",
    "LogWriter",
    "TruncatedLogWarning",
    "calibration_topic",
    "color_topic",
    "depth_topic",
    "iter_log",
    "message_count",
    "partial_path",
    "points_topic",
    "projection_topic",
    "read_log",
    "validate_json",
]
