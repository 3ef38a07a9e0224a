"""The exclusion list: episodes a person marked as bad, which no label learns from.

The thesis' database viewer could delete bad episodes (section 4.4); here the tuples are never
edited in place. The dataset viewer (:mod:`pipeline.viewer`) writes a small JSON file instead,
``data/exclusions.json`` by default, tracked in git and a dependency of every labelling stage,
so that excluding an episode relabels and retrains what learned from it::

    {"version": 1, "episodes": [{"source_file": "r0/shard-0000.mcap", "action_ids": [3, 4],
      "episode_index": 1, "reason": "object fell out of the bin", "excluded_at": "..."}]}

An episode is named by its log file and the ``action_id`` of each of its actions: both are
stable across conversions, while ``episode_index`` (kept for people to read) is renumbered
whenever a dataset gathers more logs. Writes are atomic (:mod:`pipeline.atomic`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import polars as pl
import pyarrow as pa

from pipeline.atomic import write_json_atomic

EXCLUSIONS_VERSION = 1
DEFAULT_EXCLUSIONS = Path("data/exclusions.json")
KEY_COLUMNS = ("source_file", "action_id")
"""The tuple columns that name an action across conversions."""


class ExclusionError(ValueError):
    """An exclusion file that cannot be read, or an exclusion that names no actions."""


@dataclass(frozen=True)
class ExcludedEpisode:
    """One excluded episode: its log file and the ``action_id`` of each of its actions."""

    source_file: str
    action_ids: tuple[int, ...]
    episode_index: int
    reason: str = ""
    excluded_at: str = ""

    def __post_init__(self) -> None:
        if not self.source_file or not self.action_ids:
            raise ExclusionError("an excluded episode needs its source file and action ids")


@dataclass(frozen=True)
class Exclusions:
    """The excluded episodes, in the order they were marked."""

    episodes: tuple[ExcludedEpisode, ...] = field(default_factory=tuple)

    def contains(self, source_file: str, action_id: int) -> bool:
        return any(
            e.source_file == source_file and action_id in e.action_ids for e in self.episodes
        )

    def with_episode(self, episode: ExcludedEpisode) -> Exclusions:
        """These exclusions plus ``episode`` (replacing an entry for the same actions)."""
        kept = tuple(e for e in self.episodes if not _same(e, episode))
        return Exclusions((*kept, episode))

    def without_episode(self, source_file: str, action_ids: tuple[int, ...]) -> Exclusions:
        """These exclusions less the entry naming ``action_ids`` of ``source_file``."""
        probe = ExcludedEpisode(source_file, tuple(action_ids), -1)
        return Exclusions(tuple(e for e in self.episodes if not _same(e, probe)))

    def keys(self) -> pl.DataFrame:
        """(source_file str, action_id int64) of every excluded action."""
        return pl.DataFrame(
            {
                "source_file": [e.source_file for e in self.episodes for _ in e.action_ids],
                "action_id": [a for e in self.episodes for a in e.action_ids],
            },
            schema={"source_file": pl.String, "action_id": pl.Int64},
        )

    def to_dict(self) -> dict:
        return {
            "version": EXCLUSIONS_VERSION,
            "episodes": [{**asdict(e), "action_ids": list(e.action_ids)} for e in self.episodes],
        }


def _same(a: ExcludedEpisode, b: ExcludedEpisode) -> bool:
    return a.source_file == b.source_file and set(a.action_ids) == set(b.action_ids)


def excluded_episode(
    rows: pl.DataFrame, reason: str = "", now: datetime | None = None
) -> ExcludedEpisode:
    """The exclusion of the episode whose tuple ``rows`` (``source_file``, ``action_id``,
    ``episode_index``; all one episode of one file) are given."""
    if rows.is_empty():
        raise ExclusionError("no actions to exclude")
    if rows["source_file"].n_unique() != 1 or rows["episode_index"].n_unique() != 1:
        raise ExclusionError("the rows of one episode of one log file are expected")
    stamp = (now or datetime.now(UTC)).isoformat(timespec="seconds")
    return ExcludedEpisode(
        source_file=str(rows["source_file"][0]),
        action_ids=tuple(int(a) for a in rows["action_id"].sort()),
        episode_index=int(rows["episode_index"][0]),
        reason=reason,
        excluded_at=stamp,
    )


def read_exclusions(path: Path | None) -> Exclusions:
    """The exclusions of ``path``; none for ``None`` or a file that does not exist yet."""
    if path is None or not Path(path).exists():
        return Exclusions()
    try:
        data = json.loads(Path(path).read_text())
        if data.get("version") != EXCLUSIONS_VERSION:
            raise ExclusionError(f"unknown exclusion file version {data.get('version')!r}")
        episodes = tuple(
            ExcludedEpisode(
                source_file=str(e["source_file"]),
                action_ids=tuple(int(a) for a in e["action_ids"]),
                episode_index=int(e["episode_index"]),
                reason=str(e.get("reason", "")),
                excluded_at=str(e.get("excluded_at", "")),
            )
            for e in data["episodes"]
        )
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError, ValueError) as error:
        if isinstance(error, ExclusionError):
            raise
        raise ExclusionError(f"{path}: not an exclusion file ({error})") from error
    return Exclusions(episodes)


def write_exclusions(path: Path, exclusions: Exclusions) -> None:
    """Write ``exclusions`` to ``path`` atomically."""
    write_json_atomic(Path(path), exclusions.to_dict())


def drop_excluded(table: pa.Table, exclusions: Exclusions) -> pa.Table:
    """The rows of ``table`` (with :data:`KEY_COLUMNS`) that no exclusion names, in order."""
    missing = [c for c in KEY_COLUMNS if c not in table.column_names]
    if missing:
        raise ExclusionError(f"the table lacks the key columns {missing}")
    if not exclusions.episodes:
        return table
    frame = pl.from_arrow(table.select(list(KEY_COLUMNS))).with_row_index("_row")
    kept = frame.join(exclusions.keys(), on=list(KEY_COLUMNS), how="anti")["_row"].sort()
    return table.take(pa.array(kept.to_numpy()))
