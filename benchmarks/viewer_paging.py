"""Memory and time of the dataset viewer's queries on a large tuple file (issue 20: paging
never loads a whole dataset into memory).

Converts a short real log, then writes a tuple file of ``--rows`` rows by repeating its rows
(fresh ``index``, ``episode_index`` and ``action_id``, each image with a little noise so that
no two are the same bytes and Parquet cannot share them), and times the
viewer's queries on it, each with the growth of the process's peak RSS it caused, beside
reading the file whole with polars (the baseline, last: peak RSS only grows). The queries run
in a fresh process (``--measure FILE``), so that building the file does not hide their memory:

    MUJOCO_GL=egl python benchmarks/viewer_paging.py [--rows 20000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.convert import convert_logs
from pipeline.schema import (
    decode_color_png,
    decode_depth_png,
    encode_color_png,
    encode_depth_png,
    read_tuples,
    write_tuples,
)
from pipeline.viewer.dataset import Filters, ViewerDataset
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard


def _peak_mb() -> float:
    """This process's peak resident memory (VmHWM: unlike ``ru_maxrss``, not inherited from
    the parent across ``exec``), MB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc/self/status (Linux only)")


def _large_dataset(folder: Path, rows: int) -> Path:
    log = folder / "shard-0000.mcap"
    run_shard(CellConfig(num_objects=5), ShardSpec(index=0, attempts=40, seed=1, path=log))
    small = folder / "small.parquet"
    convert_logs([log], small, progress=False)
    table = read_tuples(small)
    copies = -(-rows // table.num_rows)
    big = pa.concat_tables([table] * copies).slice(0, rows)
    rng = np.random.default_rng(0)
    for name, decode, encode in (
        ("depth_before", decode_depth_png, encode_depth_png),
        ("depth_after", decode_depth_png, encode_depth_png),
        ("color_before", decode_color_png, encode_color_png),
        ("color_after", decode_color_png, encode_color_png),
    ):
        images = []
        for data in big.column(name).to_pylist():
            if data is None:
                images.append(None)
                continue
            image = decode(data)
            noise = rng.integers(0, 2, image.shape).astype(image.dtype)
            images.append(encode(image + noise * (1e-4 if image.dtype.kind == "f" else 1)))
        big = big.set_column(big.schema.get_field_index(name), name, pa.array(images, pa.binary()))
    numbers = pa.array(range(rows), pa.int64())
    for name in ("index", "action_id"):
        big = big.set_column(big.schema.get_field_index(name), name, numbers)
    episodes = pc.divide(numbers, pa.scalar(20, pa.int64()))
    big = big.set_column(big.schema.get_field_index("episode_index"), "episode_index", episodes)
    path = folder / "large.parquet"
    write_tuples(big, path)
    return path


def measure(path: Path) -> None:
    """Time the viewer's queries on the tuple file ``path`` with their peak RSS growth."""
    rows = pl.scan_parquet(path).select(pl.len()).collect().item()
    dataset = ViewerDataset(path)
    size_mb = path.stat().st_size / 2**20
    print(f"{rows} rows, {size_mb:.0f} MB of tuples; peak RSS at start {_peak_mb():.0f} MB")
    queries = {
        "summary choices": lambda: dataset.choices(),
        "first page (12 actions)": lambda: dataset.actions(Filters(), 0, 12),
        "last page": lambda: dataset.actions(Filters(), rows - 12, 12),
        "filtered page (round 0, failures)": lambda: dataset.actions(
            Filters(round=0, reward_max=0.5), 0, 12
        ),
        "episodes page": lambda: dataset.episodes(Filters(), 0, 12),
        "one row's images": lambda: dataset.row(rows // 2, ["depth_before", "color_before"]),
        "statistics": lambda: dataset.statistics(),
        "read whole (polars, baseline)": lambda: pl.read_parquet(path),
    }
    print(f"{'query':<36}{'ms':>9}{'peak RSS growth MB':>20}")
    for name, query in queries.items():
        before, start = _peak_mb(), time.perf_counter()
        query()
        elapsed = 1e3 * (time.perf_counter() - start)
        print(f"{name:<36}{elapsed:>9.1f}{_peak_mb() - before:>20.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=20000)
    parser.add_argument("--measure", type=Path, help="time the queries on this tuple file")
    args = parser.parse_args()
    if args.measure is not None:
        measure(args.measure)
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = _large_dataset(Path(tmp), args.rows)
        subprocess.run([sys.executable, __file__, "--measure", str(path)], check=True)


if __name__ == "__main__":
    main()
