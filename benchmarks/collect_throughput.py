"""Collection throughput and physical health of the simulated cell (20 objects, random policy).

Prints: grasp attempts per second on one core, ms per rendered image (depth, colour), MB of
log per 1000 attempts, the random grasp rate (thesis: 2-3 % on the real robot), simulated
seconds per attempt, and health figures: flagged instabilities, deepest contact penetration,
how far held objects slip in the fingers while moving between bins, and whether the cell
executes what it is told (the share of grasps whose executed pose is within 5 mm and 0.05 rad,
modulo pi, of the command; the grasps convert flags ``pose_error``).

    python benchmarks/collect_throughput.py [--attempts 400] [--objects 20]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.convert import convert_logs
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.objects import sample_objects

POSE_COLUMNS = [f"{kind}_{key}" for kind in ("pose", "executed_pose") for key in "xya"]


def render_ms(cell: Cell, repeats: int = 30) -> tuple[float, float]:
    cell.render("bin_a")
    start = time.perf_counter()
    for _ in range(repeats):
        cell.render("bin_a", color=False)
    depth_ms = (time.perf_counter() - start) / repeats * 1e3
    start = time.perf_counter()
    for _ in range(repeats):
        cell.render("bin_a", color=True)
    both_ms = (time.perf_counter() - start) / repeats * 1e3
    return depth_ms, both_ms - depth_ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--attempts", type=int, default=400)
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    config = CellConfig(num_objects=args.objects)

    objects = sample_objects(config.object_set, config.num_objects, np.random.default_rng(0))
    cell = Cell(config, objects)
    cell.drop_objects(range(len(objects)), "bin_a", np.random.default_rng(0))
    depth_ms, color_ms = render_ms(cell)
    cell.close()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        start = time.perf_counter()
        summary = run_shard(config, ShardSpec(0, args.attempts, args.seed, path))
        wall = time.perf_counter() - start
        report = convert_logs([path], Path(tmp) / "bench.parquet", progress=False)
        rows = pl.read_parquet(Path(tmp) / "bench.parquet", columns=POSE_COLUMNS)
    planar = np.hypot(
        rows["executed_pose_x"] - rows["pose_x"], rows["executed_pose_y"] - rows["pose_y"]
    ).to_numpy()
    yaw = np.abs((rows["executed_pose_a"] - rows["pose_a"] + np.pi / 2) % np.pi - np.pi / 2)
    executed = float(np.mean((planar <= 0.005) & (yaw.to_numpy() <= 0.05)))

    rate = summary.successes / summary.attempts
    se = (rate * (1 - rate) / summary.attempts) ** 0.5
    print(f"objects                     {args.objects} ({config.object_set}), random policy")
    print(f"attempts                    {summary.attempts}")
    print(f"attempts/s per core         {summary.attempts / wall:.2f}")
    print(f"ms per depth image          {depth_ms:.2f}")
    print(f"ms per colour image         {color_ms:.2f}")
    print(f"MB of log per 1000 attempts {summary.log_bytes / 1e6 / summary.attempts * 1000:.1f}")
    print(f"random grasp rate           {rate:.1%} +- {se:.1%}")
    print(f"simulated s per attempt     {summary.sim_time_s / summary.attempts:.2f}")
    print(f"flagged unstable attempts   {summary.flagged_unstable}")
    print(f"objects reset (left bins)   {summary.objects_reset}")
    print(f"max contact penetration mm  {summary.max_penetration_m * 1e3:.2f}")
    print(f"max held-object slip mm     {summary.max_held_slip_m * 1e3:.2f} (during transfers)")
    print(f"executed as commanded       {executed:.1%} (within 5 mm and 0.05 rad; target >= 95 %)")
    print(f"median yaw error deg        {np.degrees(np.median(yaw.to_numpy())):.3f}")
    print(f"flagged pose_error          {report.pose_errors} of {report.rows}")
    print(f"attempts_per_second={summary.attempts / wall:.2f}")


if __name__ == "__main__":
    main()
