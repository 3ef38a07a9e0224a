"""What convert is told and what it tells: its config, its report and counts, its errors and
warnings, and the tolerance of the executed-pose check."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from pipeline.config import load_config
from pipeline.geometry import NETWORK_PIXEL_SIZE_M

LOG_PATTERNS = ("*.mcap", "*.mcap.partial")
"""File names searched for in input directories: complete and unfinished logs."""
POSE_TOLERANCE_M = 0.005
"""An executed pose further than this from its command (x, y, or z without a force stop) is
a ``pose_error``."""
POSE_TOLERANCE_RAD = np.deg2rad(3.0)
"""An executed orientation further than this (3 degrees; the jaws are symmetric under a half
turn, :class:`pipeline.geometry.PoseError`) from its command is a ``pose_error``."""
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
class Counts:
    truncated_files: int = 0
    actions: int = 0
    skipped_unstable: int = 0
    skipped_incomplete: int = 0
    missing_object_images: int = 0
    missing_goal_images: int = 0
    pose_errors: int = 0
    without_executed_pose: int = 0
    truncated_names: list[str] = field(default_factory=list)

    def add(self, other: Counts) -> None:
        """Add the counts (and truncated names) of another log."""
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
