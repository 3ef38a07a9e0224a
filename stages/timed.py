"""Run one stage's command and write how long it took: ``python -m stages.timed STAGE ENTRY ...``.

Every ``dvc.yaml`` command goes through this wrapper (:mod:`stages.graph`), so each stage
leaves ``data/metrics/times/<stage>.json`` (committed, uncached): wall time, CPU time and
peak memory of the stage's process, the CPU model and the cores it had. ``python -m
stages.times`` tabulates them (``make repro`` ends with that table). The stage runs as a child
process (``python -m stages.<ENTRY> ARGS``); its exit status is this command's, and the time
file is written only when it succeeds. The wrapper is not a code dependency of the stages:
changing how time is recorded does not change any result.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from pipeline.atomic import write_json_atomic

TIMES_DIR = Path("data/metrics/times")
"""Where each stage's time file is written (relative to the DVC root)."""


def time_file(stage: str) -> Path:
    return TIMES_DIR / f"{stage}.json"


def cpu_model() -> str:
    """The CPU's model name with its family and model numbers (``/proc/cpuinfo``; elsewhere
    ``platform.processor()``): a name alone can hide the generation, e.g. "AMD EPYC" for a
    Zen 1 (family 23, model 1) whose AVX2 runs on 128-bit units at half a Zen 2's speed."""
    try:
        fields: dict[str, str] = {}
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
            if not line.strip():
                break  # the first processor's block
        if "model name" in fields:
            numbers = [f"{k} {fields[k]}" for k in ("cpu family", "model") if fields.get(k)]
            return fields["model name"] + (f" ({', '.join(numbers)})" if numbers else "")
    except OSError:
        pass
    return platform.processor() or "unknown"


def usable_cores() -> int:
    """Cores this process may run on (its affinity), not the machine's count."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Run python -m stages.ENTRY ARGS and write data/metrics/times/STAGE.json."
    )
    parser.add_argument("stage", help="the DVC stage's name (the time file's name)")
    parser.add_argument("entry", help="module under stages/ to run, e.g. train_grasp")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="the stage's own arguments")
    args = parser.parse_args(argv)
    started = datetime.now(UTC)
    start = time.perf_counter()
    status = subprocess.call([sys.executable, "-m", f"stages.{args.entry}", *args.args])
    wall = time.perf_counter() - start
    if status != 0:
        return status
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    write_json_atomic(
        time_file(args.stage),
        {
            "stage": args.stage,
            "wall_s": round(wall, 1),
            "cpu_s": round(usage.ru_utime + usage.ru_stime, 1),
            "peak_rss_mb": round(usage.ru_maxrss / 1024, 1),  # Linux: KiB
            "cpu_model": cpu_model(),
            "cores": usable_cores(),
            "started_utc": started.isoformat(timespec="seconds"),
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
