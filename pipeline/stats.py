"""Statistics of a tuple dataset, read lazily with polars and without the image columns.

``python -m pipeline.stats data/tuples/tuples.parquet`` prints them; ``--json`` prints them as
JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import polars as pl

from pipeline.schema import IMAGE_COLUMNS, TUPLE_SCHEMA, read_metadata


def _files(path: Path) -> list[Path]:
    """The tuple files of ``path`` (a file, or a directory of ``*.parquet``); schema checked."""
    path = Path(path)
    files = sorted(path.glob("*.parquet")) if path.is_dir() else [path]
    if not files or not all(f.is_file() for f in files):
        raise FileNotFoundError(f"no tuple dataset at {path}")
    for f in files:
        read_metadata(f)
    return files


def _rates(frame: pl.LazyFrame, by: str) -> dict:
    """``{value of by: {"rows", "success_rate", "collision_rate"}}``, sorted by value."""
    grouped = (
        frame.group_by(by)
        .agg(
            pl.len().alias("rows"),
            pl.col("grasp_success").mean().alias("success_rate"),
            pl.col("collision").mean().alias("collision_rate"),
        )
        .sort(by)
        .collect()
    )
    return {row[by]: {k: v for k, v in row.items() if k != by} for row in grouped.to_dicts()}


def dataset_statistics(path: Path) -> dict:
    """Rows, episodes, actions per primitive, success rate per round and object set, and the
    success and collision rates (fractions of rows) of a tuple file or directory."""
    names = [n for n in TUPLE_SCHEMA.names if n not in IMAGE_COLUMNS]
    frame = pl.scan_parquet(_files(path)).select(names)
    totals = (
        frame.select(
            pl.len().alias("rows"),
            pl.col("episode_index").n_unique().alias("episodes"),
            pl.col("source_file").n_unique().alias("source_files"),
            pl.col("grasp_success").mean().alias("success_rate"),
            pl.col("collision").mean().alias("collision_rate"),
        )
        .collect()
        .to_dicts()[0]
    )
    return {
        **totals,
        "primitives": _rates(frame, "primitive"),
        "rounds": _rates(frame, "round"),
        "object_sets": _rates(frame, "object_set"),
    }


def format_statistics(stats: dict) -> list[str]:
    """Human-readable lines of :func:`dataset_statistics`."""
    lines = [
        f"rows            {stats['rows']}",
        f"episodes        {stats['episodes']}",
        f"source files    {stats['source_files']}",
        f"success rate    {_percent(stats['success_rate'])}",
        f"collision rate  {_percent(stats['collision_rate'])}",
    ]
    for title, key in (
        ("primitive", "primitives"),
        ("round", "rounds"),
        ("object set", "object_sets"),
    ):
        lines.append(f"{'per ' + title:<16}{'actions':>8} {'success':>8} {'collision':>9}")
        for value, rates in stats[key].items():
            lines.append(
                f"  {value!s:<14}{rates['rows']:>8} {_percent(rates['success_rate']):>8} "
                f"{_percent(rates['collision_rate']):>9}"
            )
    return lines


def _percent(rate: float | None) -> str:
    return "-" if rate is None else f"{100 * rate:.1f}%"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("path", type=Path, help="tuple file or directory of tuple files")
    parser.add_argument("--json", action="store_true", help="print the statistics as JSON")
    args = parser.parse_args(argv)
    try:
        stats = dataset_statistics(args.path)
    except (FileNotFoundError, ValueError) as error:
        parser.error(str(error))
    print(json.dumps(stats, indent=2) if args.json else "\n".join(format_statistics(stats)))


if __name__ == "__main__":
    main()
