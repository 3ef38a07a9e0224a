"""Soak: one long collection run, memory over time and instabilities the cell did not flag.

Runs one shard of ``--attempts`` grasp attempts (random policy, 20 objects) in this process,
as ``sim_collect`` runs each shard, and prints:

- the resident memory (VmRSS) and its peak (VmHWM) every ``--every`` attempts, and the peak's
  growth from attempt 1000 to the end: a flat run grows by a few MB at most;
- an independent physics check of every simulation step, by quantities rather than by
  MuJoCo's warning counters (which the cell's own check reads): a non-finite state or the
  clock going back (MuJoCo resets the simulation when it meets a non-finite value), an object
  faster than ``--max-speed`` (nothing in the cell moves faster than the arm's 1.7 m/s, a 1 m
  fall reaches 4.4 m/s), an object whose centre sinks through the table top (z = 0 inside
  the table's footprint). Every attempt in which it fires must carry the log's ``unstable``
  flag; the rest are *unflagged instabilities* (target: 0). An object flung over the table's
  edge falls freely below it: that is no instability (its fall is left out of the speeds), but
  the attempt must carry the log's ``objects_reset`` flag (the loop puts it back), else it
  counts as an *unflagged loss* (target: 0). Steps between two attempts (refilling a bin,
  putting lost objects back) count towards the attempt before them;
- the deepest contact penetration (p99 over attempts, and the maximum): a figure, not a check.
  MuJoCo's contacts are soft, and at the default ``solref`` time constant (0.02 s) an object
  landing at 1-2 m/s, or pressed by the arm, sinks 1-5 cm into what it hits before it is
  pushed back (a lone 10 cm box-on-box drop: 11 mm);
- the log's own figures after converting it: flagged ``unstable``, ``pose_error`` and
  ``objects_reset`` attempts, throughput and log size.

    MUJOCO_GL=egl python benchmarks/soak.py [--attempts 10000] [--every 1000] [--json OUT]

The last lines are ``unflagged_instabilities=<count>`` and ``unflagged_losses=<count>``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import polars as pl
from tqdm import tqdm

from pipeline import messages as msg
from pipeline.convert import convert_logs
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, grasp_into_other_bin, run_shard
from sim_collect.scene import TABLE_HALF_SIZE_M

TELEPORT_M = 0.05
"""A step that moves an object's centre further than this is the cell setting the object
somewhere (parking it below the table, dropping it), not the object moving."""


EDGE_MARGIN_M = 0.05
"""An object whose centre crosses the table top this close to its edge, or outside it, is
tipping over the edge (the largest objects are about 10 cm across), not sinking through."""


def memory_mb() -> tuple[float, float]:
    """(current resident set, peak resident set) of this process in MB, from /proc."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            fields[key] = int(value.split()[0]) / 1024
    return fields["VmRSS"], fields["VmHWM"]


@dataclass
class AttemptPhysics:
    """Worst values the monitor saw during one attempt (and the steps after it)."""

    max_object_speed_mps: float = 0.0
    max_penetration_m: float = 0.0
    non_finite: bool = False
    through_table: bool = False
    left_table: bool = False
    """An object fell over the table's edge (not an instability; the log must say so)."""

    def reasons(self, max_speed_mps: float) -> list[str]:
        """Why this attempt counts as unstable (empty: it does not)."""
        found = []
        if self.non_finite:
            found.append("non-finite state (or reset by MuJoCo)")
        if self.max_object_speed_mps > max_speed_mps:
            found.append(f"object at {self.max_object_speed_mps:.1f} m/s")
        if self.through_table:
            found.append("object through the table")
        return found


@dataclass
class PhysicsMonitor:
    """Checks every physics step of a cell; one :class:`AttemptPhysics` per attempt.

    Installed on the cell at its first attempt by :meth:`execute`, which stands in for the
    loop's ``execute`` (it calls the real grasp primitive) and opens a new attempt record.
    """

    attempts: list[AttemptPhysics] = field(default_factory=list)
    _cell: Cell | None = None
    _linear_dofs: np.ndarray | None = None
    _object_qpos_adr: np.ndarray | None = None
    _previous_z: np.ndarray | None = None
    _previous_time_s: float = -np.inf

    def execute(self, rec, scene, action):
        if self._cell is not rec.cell:
            self._install(rec.cell)
        self.attempts.append(AttemptPhysics())
        return grasp_into_other_bin(rec, scene, action)

    def _install(self, cell: Cell) -> None:
        self._cell = cell
        model = cell.model
        free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self._linear_dofs = np.array([model.jnt_dofadr[j] + k for j in free for k in range(3)])
        self._object_qpos_adr = np.array([model.jnt_qposadr[j] for j in free])
        step = cell.step

        def checked_step() -> None:
            step()
            if self.attempts:
                self._check(cell.data, self.attempts[-1])

        cell.step = checked_step

    def _check(self, data, record: AttemptPhysics) -> None:
        velocity = data.qvel[self._linear_dofs].reshape(-1, 3)
        went_back, self._previous_time_s = data.time < self._previous_time_s, data.time
        if went_back or not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            record.non_finite = True
            return
        x, y, z = (data.qpos[self._object_qpos_adr + k] for k in range(3))
        above = z > -2 * TABLE_HALF_SIZE_M[2]  # not (yet) fallen off the table, nor parked
        if above.any():
            speed = float(np.sqrt((velocity[above] ** 2).sum(axis=1).max()))
            record.max_object_speed_mps = max(record.max_object_speed_mps, speed)
        if data.ncon:
            depth = -float(data.contact.dist[: data.ncon].min())
            record.max_penetration_m = max(record.max_penetration_m, depth)
        if self._previous_z is not None:
            crossed = (self._previous_z >= 0.0) & (z < 0.0) & (self._previous_z - z < TELEPORT_M)
            hx, hy = (h - EDGE_MARGIN_M for h in TABLE_HALF_SIZE_M[:2])
            inside = (np.abs(x) <= hx) & (np.abs(y) <= hy)
            record.through_table |= bool((crossed & inside).any())
            record.left_table |= bool((crossed & ~inside).any())
        self._previous_z = z.copy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--attempts", type=int, default=10_000)
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--every", type=int, default=1000, help="memory sample interval")
    parser.add_argument("--max-speed", type=float, default=10.0, help="m/s (default 10)")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()
    if args.attempts < 1 or args.every < 1:
        parser.error("--attempts and --every must be at least 1")

    config = CellConfig(num_objects=args.objects)
    monitor = PhysicsMonitor()
    samples: list[dict] = []
    bar = tqdm(total=args.attempts, unit="att", desc="soak")

    def progress(count: int) -> None:
        bar.update(count)
        if bar.n % args.every == 0 or bar.n == args.attempts:
            rss, peak = memory_mb()
            samples.append({"attempts": bar.n, "rss_mb": rss, "peak_rss_mb": peak})

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "soak.mcap"
        start = time.perf_counter()
        summary = run_shard(
            config, ShardSpec(0, args.attempts, args.seed, path), progress, monitor.execute
        )
        wall = time.perf_counter() - start
        bar.close()
        convert_logs([path], Path(tmp) / "soak.parquet", progress=False)
        flags = pl.read_parquet(Path(tmp) / "soak.parquet", columns=["action_id", "flags"])
    flagged = {
        name: set(flags.filter(pl.col("flags").list.contains(name))["action_id"].to_list())
        for name in (msg.FLAG_UNSTABLE, msg.FLAG_POSE_ERROR, msg.FLAG_OBJECTS_RESET)
    }
    detected = {
        i: why
        for i, attempt in enumerate(monitor.attempts)
        if (why := attempt.reasons(args.max_speed))
    }
    unflagged = {i: why for i, why in detected.items() if i not in flagged[msg.FLAG_UNSTABLE]}
    fell_off = {i for i, attempt in enumerate(monitor.attempts) if attempt.left_table}
    unflagged_losses = sorted(fell_off - flagged[msg.FLAG_OBJECTS_RESET])
    speeds = np.array([a.max_object_speed_mps for a in monitor.attempts])
    depths = np.array([a.max_penetration_m for a in monitor.attempts]) * 1e3
    first = next((s for s in samples if s["attempts"] >= 1000), samples[0])
    figures = {
        "attempts": summary.attempts,
        "objects": args.objects,
        "wall_s": round(wall, 1),
        "attempts_per_s": round(summary.attempts / wall, 2),
        "log_mb": round(summary.log_bytes / 1e6, 1),
        "memory": samples,
        "peak_rss_growth_mb_after_first_1000": round(
            samples[-1]["peak_rss_mb"] - first["peak_rss_mb"], 1
        ),
        "flagged": {name: len(ids) for name, ids in flagged.items()},
        "monitor_detected": len(detected),
        "unflagged_instabilities": len(unflagged),
        "unflagged_examples": {str(i): why for i, why in list(unflagged.items())[:10]},
        "fell_off_the_table": len(fell_off),
        "unflagged_losses": len(unflagged_losses),
        "unflagged_loss_examples": unflagged_losses[:10],
        "object_speed_mps_p99_max": [
            round(float(np.percentile(speeds, 99)), 2),
            round(float(speeds.max()), 2),
        ],
        "penetration_mm_p99_max": [
            round(float(np.percentile(depths, 99)), 2),
            round(float(depths.max()), 2),
        ],
        "grasp_rate": round(summary.successes / summary.attempts, 4),
    }
    print(
        f"attempts                      {summary.attempts} ({args.objects} objects, random policy)"
    )
    rate = summary.attempts / wall
    print(f"wall time                     {wall / 60:.1f} min ({rate:.2f} attempts/s)")
    print(f"log size                      {summary.log_bytes / 1e6:.0f} MB")
    for sample in samples:
        print(
            f"RSS at {sample['attempts']:>6} attempts       "
            f"{sample['rss_mb']:7.1f} MB (peak {sample['peak_rss_mb']:.1f} MB)"
        )
    print(f"peak RSS growth after 1000    {figures['peak_rss_growth_mb_after_first_1000']:.1f} MB")
    print(f"flagged by the log            {figures['flagged']}")
    print(f"object speed p99 / max        {figures['object_speed_mps_p99_max']} m/s")
    depth = figures["penetration_mm_p99_max"]
    print(f"penetration p99 / max         {depth} mm (soft contacts, see the docstring)")
    print(f"monitor detected              {len(detected)} attempts")
    for i, why in list(unflagged.items())[:10]:
        print(f"  unflagged attempt {i}: {', '.join(why)}")
    print(
        f"fell off the table            {len(fell_off)} attempts, {len(unflagged_losses)} not reset"
    )
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    print(f"unflagged_instabilities={len(unflagged)}")
    print(f"unflagged_losses={len(unflagged_losses)}")


if __name__ == "__main__":
    main()
