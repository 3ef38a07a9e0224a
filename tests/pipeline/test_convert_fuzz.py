"""Fuzz: random truncations and byte flips of a real log of the collector.

Convert either warns and keeps only complete, valid actions (rows the original held), or
refuses the file with ``LogFormatError``: never another exception, never a row the original
did not hold, never a changed file accepted in silence. Seeded; 100 cases of each kind in
batches of 25.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.convert import ConvertWarning, convert_logs
from pipeline.messages import LogFormatError
from pipeline.schema import read_tuples

CASES = 100
BATCH = 25
NUMBERING = ("index", "episode_index", "frame_index", "grasp_index", "source_file", "next.done")
"""Columns that number rows within the output, not facts of the log (``next.done`` marks the
last row of an episode that a truncation may have cut short)."""


def rows_of(out: Path) -> list[tuple]:
    """The rows of a tuple file without the :data:`NUMBERING` columns, comparable."""
    table = read_tuples(out).drop_columns(list(NUMBERING))
    return [tuple(map(repr, row.values())) for row in table.to_pylist()]


def convert(data: bytes, tmp_path: Path) -> tuple[list[tuple] | None, list[str]]:
    """``(rows, warnings)`` of converting ``data`` as a log; rows None if it is refused with
    LogFormatError. Any other exception fails the test."""
    path, out = tmp_path / "fuzz.mcap", tmp_path / "fuzz.parquet"
    path.write_bytes(data)
    out.unlink(missing_ok=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            convert_logs([path], out, progress=False)
        except LogFormatError:
            return None, []
    return rows_of(out), [str(w.message) for w in caught if w.category is ConvertWarning]


@pytest.fixture(scope="module")
def original(tiny_log, tmp_path_factory) -> tuple[bytes, set[tuple]]:
    """``(the log's bytes, its rows)``."""
    rows, warned = convert(tiny_log.read_bytes(), tmp_path_factory.mktemp("original"))
    assert rows and not warned
    return tiny_log.read_bytes(), set(rows)


def truncated(data: bytes, rng: np.random.Generator) -> bytes:
    return data[: rng.integers(0, len(data))]


def flipped(data: bytes, rng: np.random.Generator) -> bytes:
    changed = bytearray(data)
    changed[rng.integers(0, len(data))] ^= 1 << int(rng.integers(0, 8))
    return bytes(changed)


@pytest.mark.parametrize("batch", range(CASES // BATCH))
@pytest.mark.parametrize("mutate", [truncated, flipped], ids=["truncation", "flip"])
def test_a_damaged_log_is_refused_or_keeps_only_its_intact_actions(
    original, tmp_path, mutate, batch
):
    data, rows = original
    rng = np.random.default_rng([batch, mutate is flipped])
    kept_any = False
    for case in range(BATCH):
        damaged = mutate(data, rng)
        got, warned = convert(damaged, tmp_path)
        if got is None:
            continue
        where = f"case {case}: {len(damaged)} bytes"
        assert set(got) <= rows, f"{where}: a row the original did not hold"
        assert len(set(got)) == len(got), f"{where}: a row twice"
        assert warned, f"{where}: a damaged log converted without a warning"
        kept_any |= bool(got)
    assert kept_any or mutate is flipped  # some cuts keep complete actions
