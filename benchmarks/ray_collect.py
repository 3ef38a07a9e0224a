"""Ray against local collection: the same job twice, its logs compared message for message.

Runs ``--shards`` x ``--attempts`` random grasp attempts (20 primitives) once with local
worker processes and once as Ray tasks on a local Ray instance (both ``--workers``), then
compares every shard's messages and metadata and prints both wall times (Ray's start
included) and their ratio.

    MUJOCO_GL=egl python benchmarks/ray_collect.py [--shards 2] [--attempts 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from pipeline import messages as msg
from sim_collect.collect import CollectJob, collect, shard_path
from sim_collect.config import CellConfig


def messages(path: Path) -> tuple[list[tuple], dict]:
    """(topic, log time, payload) of every message of a log, and its metadata."""
    log = msg.read_log(path)
    return [
        (m.topic, m.log_time_ns, m.data.tobytes() if hasattr(m.data, "tobytes") else repr(m.data))
        for m in log.messages
    ], log.metadata


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shards", type=int, default=2)
    parser.add_argument("--attempts", type=int, default=100, help="attempts per shard")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--objects", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    config = CellConfig(num_objects=args.objects)
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("local", "ray"):
            job = CollectJob(
                config,
                args.shards * args.attempts,
                args.seed,
                Path(tmp) / executor,
                workers=args.workers,
                shard_attempts=args.attempts,
                executor=executor,
            )
            start = time.perf_counter()
            collect(job, progress=False)
            times[executor] = time.perf_counter() - start
        same = 0
        for index in range(args.shards):
            a, b = (messages(shard_path(Path(tmp) / e, index)) for e in ("local", "ray"))
            same += a == b
            print(f"shard {index}: {len(a[0])} messages, identical: {a == b}")
    print(
        f"{args.shards} x {args.attempts} attempts on {args.workers} workers: local "
        f"{times['local']:.1f} s, ray {times['ray']:.1f} s (x{times['ray'] / times['local']:.2f}, "
        f"Ray's start included); {same} of {args.shards} shards message-identical"
    )


if __name__ == "__main__":
    main()
