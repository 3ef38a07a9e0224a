"""All logs to one tuple file: :func:`convert_logs`, which leaves out bad or duplicate logs
when told to, and warns with the counts."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, TypeVar

import numpy as np
from tqdm import tqdm

from pipeline.convert.log import find_logs, read_convertible, shard_identity
from pipeline.convert.report import (
    POSE_TOLERANCE_M,
    POSE_TOLERANCE_RAD,
    ConvertConfig,
    ConvertError,
    ConvertReport,
    ConvertWarning,
    Counts,
)
from pipeline.convert.rows import Columns, LogRows, convert_log
from pipeline.geometry import NETWORK_PIXEL_SIZE_M
from pipeline.messages import (
    ACTION_TOPIC,
    FLAG_POSE_ERROR,
    FLAG_UNSTABLE,
    LogFormatError,
    LogReadResult,
    message_count,
)
from pipeline.object_image import OBJECT_SCENE
from pipeline.schema import (
    write_tuples,
)

T = TypeVar("T")


class _Kept(NamedTuple):
    """A converted log: its source name and rows."""

    source: str
    rows: LogRows


@dataclass
class _Batch:
    """The logs converted so far, and those left out: what :func:`convert_logs` gathers."""

    skip_bad: bool
    skip_duplicates: bool
    kept: dict[str, _Kept] = field(default_factory=dict)
    """Shard identity (:func:`shard_identity`) -> its converted log, in file order."""
    bad: dict[str, str] = field(default_factory=dict)
    duplicates: dict[str, str] = field(default_factory=dict)
    _actions_seen: int = 0

    def actions(self) -> int:
        """Actions seen so far in the logs converted or left out (for the progress bar)."""
        return self._actions_seen

    def convert(self, path: Path, source: str, pixel_size_m: float) -> None:
        """Convert one log, or (as the options say) refuse it or leave it out."""
        log = self._unless_bad(source, lambda: read_convertible(path))
        if log is None:
            return
        self._actions_seen += sum(m.topic == ACTION_TOPIC for m in log.messages)
        identity = shard_identity(path, log)
        kept = self.kept.get(identity)
        if kept is not None and not self._replaces(kept, path, source, log, identity):
            return
        rows = self._unless_bad(source, lambda: convert_log(path, source, log, pixel_size_m))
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

    def rows(self) -> LogRows:
        """The rows and counts of the converted logs, numbered in file order."""
        columns, counts = Columns(), Counts()
        for kept in self.kept.values():
            columns.extend(kept.rows.columns)
            counts.add(kept.rows.counts)
        return LogRows(columns, counts)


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


def _warn(counts: Counts, files: int) -> None:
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
