"""The viewer's side of a tuple dataset: filtered pages of actions or episodes, one row's
images, label values, collection statistics and the exclusion list.

Nothing reads the whole dataset into memory: every query is a polars lazy scan of the
dataset's files without the image columns, filtered and sliced before it is collected; a
row's images are read by a scan filtered on its ``index`` (row-group statistics skip the rest).
The files are listed again on every query, so a dataset that grows while the viewer runs (a
folder that new tuple files are written into) is picked up: the "live" mode of the page.
A dataset is a tuple file or a folder of tuple files of one dataset (``index`` unique across
them, as :func:`pipeline.schema.read_tuples` reads it).
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import polars as pl

from pipeline.exclusions import (
    KEY_COLUMNS,
    ExclusionError,
    Exclusions,
    excluded_episode,
    read_exclusions,
    write_exclusions,
)
from pipeline.labels import label_metadata
from pipeline.schema import IMAGE_COLUMNS, TUPLE_SCHEMA, read_metadata
from pipeline.stats import dataset_statistics

SCHEMA = pl.from_arrow(TUPLE_SCHEMA.empty_table()).schema
"""The tuple schema as polars reads it; columns a file of an older minor version lacks are
inserted as nulls."""
TABLE_COLUMNS = [n for n in TUPLE_SCHEMA.names if n not in IMAGE_COLUMNS]
"""The columns of a page: everything but the image bytes."""
FILTER_COLUMNS = ("primitive", "policy", "round", "object_set")
"""Columns the page filters on by equality."""
LABEL_VALUE_COLUMNS = ("reward", "label")
"""A label file's value column: the first of these it has."""
LABEL_KEY_COLUMNS = ("index", "place_index")
"""A label file's tuple reference: the first of these it has."""
MAX_PAGE = 200


class ViewerError(ValueError):
    """A request the dataset cannot answer (an unknown row, filter or column)."""


@dataclass(frozen=True)
class Filters:
    """A page's filters: equality on :data:`FILTER_COLUMNS`, a range of the tuple's reward
    and of the first label's value, one episode."""

    primitive: str | None = None
    policy: str | None = None
    round: int | None = None
    object_set: str | None = None
    reward_min: float | None = None
    reward_max: float | None = None
    label_min: float | None = None
    label_max: float | None = None
    episode_index: int | None = None

    def expression(self, label: str | None) -> pl.Expr:
        """The polars predicate of these filters; ``label`` is the first label's column."""
        terms = [pl.lit(True)]
        for name in (*FILTER_COLUMNS, "episode_index"):
            value = getattr(self, name)
            if value is not None:
                terms.append(pl.col(name) == value)
        if self.reward_min is not None:
            terms.append(pl.col("reward") >= self.reward_min)
        if self.reward_max is not None:
            terms.append(pl.col("reward") <= self.reward_max)
        if (self.label_min is not None or self.label_max is not None) and label is None:
            raise ViewerError("a label filter needs a label file (--labels)")
        if self.label_min is not None:
            terms.append(pl.col(label) >= self.label_min)
        if self.label_max is not None:
            terms.append(pl.col(label) <= self.label_max)
        return pl.all_horizontal(terms)


@dataclass(frozen=True)
class LabelSource:
    """One label file joined to the rows: ``label:<kind>`` (the mean of its value column over
    the label rows of a tuple) and ``label:<kind>:count``."""

    path: Path
    kind: str
    key: str
    value: str

    @classmethod
    def of(cls, path: Path) -> LabelSource:
        kind = str(label_metadata(path).get("kind", path.stem))
        names = pl.scan_parquet(path).collect_schema().names()
        key = next((c for c in LABEL_KEY_COLUMNS if c in names), None)
        value = next((c for c in LABEL_VALUE_COLUMNS if c in names), None)
        if key is None or value is None:
            raise ViewerError(f"{path}: a label file needs {LABEL_KEY_COLUMNS[0]} and a value")
        return cls(Path(path), kind, key, value)

    @property
    def column(self) -> str:
        return f"label:{self.kind}"

    def frame(self) -> pl.LazyFrame:
        return (
            pl.scan_parquet(self.path)
            .group_by(self.key)
            .agg(
                pl.col(self.value).cast(pl.Float64).mean().alias(self.column),
                pl.len().alias(f"{self.column}:count"),
            )
            .rename({self.key: "index"})
        )


class ViewerDataset:
    """A tuple dataset, its optional label files and its exclusion list (written atomically;
    one writer at a time)."""

    def __init__(
        self, tuples: Path, labels: Sequence[Path] = (), exclusions: Path | None = None
    ) -> None:
        self.path = Path(tuples)
        if not self.path.exists():
            raise FileNotFoundError(f"no tuple dataset at {self.path}")
        self._lock = threading.Lock()
        self._checked: dict[Path, float] = {}
        """Modification time of each file when its schema was checked."""
        self.files()  # fails early on a folder without tuple files or a foreign file
        self.labels = [LabelSource.of(Path(p)) for p in labels]
        self.exclusions_path = None if exclusions is None else Path(exclusions)
        read_exclusions(self.exclusions_path)  # a corrupt list fails at start, not on a click

    def files(self) -> list[Path]:
        """The dataset's tuple files now (schema-checked once per file and modification)."""
        if self.path.is_dir():
            files = sorted(p for p in self.path.glob("*.parquet") if not p.name.startswith("."))
        else:
            files = [self.path]
        if not files:
            raise FileNotFoundError(f"no .parquet files in {self.path}")
        for f in files:
            stamp = f.stat().st_mtime
            if self._checked.get(f) != stamp:
                read_metadata(f)
                self._checked[f] = stamp
        return files

    def _tuples(self) -> pl.LazyFrame:
        """The dataset's files now, every column (images included, read only if selected)."""
        return pl.scan_parquet(self.files(), schema=SCHEMA, missing_columns="insert")

    def scan(self) -> pl.LazyFrame:
        """Every row without images, with the label columns and ``excluded`` (bool)."""
        frame = self._tuples().select(TABLE_COLUMNS)
        for label in self.labels:
            frame = frame.join(label.frame(), on="index", how="left")
        keys = self.exclusions().keys().with_columns(excluded=pl.lit(True)).lazy()
        return frame.join(keys, on=list(KEY_COLUMNS), how="left").with_columns(
            pl.col("excluded").fill_null(False)
        )

    @property
    def label_column(self) -> str | None:
        return self.labels[0].column if self.labels else None

    def choices(self) -> dict[str, list]:
        """The values each of :data:`FILTER_COLUMNS` takes, sorted."""
        values = (
            self._tuples()
            .select(pl.col(name).drop_nulls().unique().sort().implode() for name in FILTER_COLUMNS)
            .collect()
            .row(0, named=True)
        )
        return {name: list(values[name]) for name in FILTER_COLUMNS}

    def actions(self, filters: Filters, offset: int, limit: int) -> tuple[int, list[dict]]:
        """(rows matching ``filters``, the page of them from ``offset``), ordered by index."""
        _check_page(offset, limit)
        frame = self.scan().filter(filters.expression(self.label_column)).sort("index")
        total = frame.select(pl.len()).collect().item()
        return total, frame.slice(offset, limit).collect().to_dicts()

    def episodes(self, filters: Filters, offset: int, limit: int) -> tuple[int, list[dict]]:
        """(episodes with a row matching ``filters``, the page of them): each episode's
        actions, successes, first and last row, round, policy, object set and exclusion."""
        _check_page(offset, limit)
        frame = (
            self.scan()
            .filter(filters.expression(self.label_column))
            .group_by("episode_index")
            .agg(
                pl.len().alias("actions"),
                pl.col("grasp_success").sum().alias("successes"),
                pl.col("index").min().alias("first_index"),
                pl.col("index").max().alias("last_index"),
                pl.col("round").first(),
                pl.col("policy").first(),
                pl.col("object_set").first(),
                pl.col("source_file").first(),
                pl.col("excluded").all(),
            )
            .sort("episode_index")
        )
        total = frame.select(pl.len()).collect().item()
        return total, frame.slice(offset, limit).collect().to_dicts()

    def row(self, index: int, columns: Sequence[str] = ()) -> dict:
        """Row ``index``: its table columns and the image ``columns`` asked for."""
        unknown = [c for c in columns if c not in IMAGE_COLUMNS]
        if unknown:
            raise ViewerError(f"not an image column: {', '.join(unknown)}")
        found = self._tuples().filter(pl.col("index") == index).select([*TABLE_COLUMNS, *columns])
        rows = found.collect().to_dicts()
        if not rows:
            raise ViewerError(f"no row with index {index}")
        return rows[0]

    def statistics(self) -> dict:
        """:func:`pipeline.stats.dataset_statistics` plus the excluded episodes."""
        stats = dataset_statistics(self.path)
        stats["excluded_episodes"] = len(self.exclusions().episodes)
        return stats

    def grasp_outcomes(self) -> pl.DataFrame:
        """(index, round, grasp_success) of every grasp in order: the grasp rate over time."""
        return (
            self.scan()
            .filter(pl.col("primitive").str.starts_with("grasp"))
            .select("index", "round", "grasp_success")
            .sort("index")
            .collect()
        )

    def exclusions(self) -> Exclusions:
        return read_exclusions(self.exclusions_path)

    def set_excluded(self, episode_index: int, excluded: bool, reason: str = "") -> Exclusions:
        """Add (or, with ``excluded=False``, remove) episode ``episode_index`` in the list."""
        if self.exclusions_path is None:
            raise ExclusionError("the viewer was started without an exclusion list")
        rows = (
            self.scan()
            .filter(pl.col("episode_index") == episode_index)
            .select([*KEY_COLUMNS, "episode_index"])
            .collect()
        )
        episode = excluded_episode(rows, reason)  # raises on an unknown episode
        with self._lock:
            current = self.exclusions()
            if excluded:
                updated = current.with_episode(episode)
            else:
                updated = current.without_episode(episode.source_file, episode.action_ids)
            write_exclusions(self.exclusions_path, updated)
        return updated


def _check_page(offset: int, limit: int) -> None:
    if offset < 0 or not 1 <= limit <= MAX_PAGE:
        raise ViewerError(f"offset must be >= 0 and limit 1 to {MAX_PAGE}")
