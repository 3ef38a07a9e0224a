"""The table of stage times, slowest first: ``python -m stages.times [FOLDER]``.

Reads the time files :mod:`stages.timed` wrote (``data/metrics/times/*.json``) and, where the
stage's metrics name one, the inference backend that ran (``backend``). ``make repro`` ends
with this table; the README's timings come from it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml

from stages.timed import TIMES_DIR

DVC_FILE = Path("dvc.yaml")


def stage_backends(dvc_file: Path) -> dict[str, str]:
    """Stage -> the ``backend`` its metrics files report (stages that run a model only)."""
    if not dvc_file.is_file():
        return {}
    backends = {}
    for name, stage in (yaml.safe_load(dvc_file.read_text()).get("stages") or {}).items():
        for entry in stage.get("metrics", []):
            path = Path(next(iter(entry)) if isinstance(entry, dict) else entry)
            try:
                backend = json.loads(path.read_text()).get("backend")
            except (OSError, ValueError, AttributeError):
                continue
            if isinstance(backend, str):
                backends[name] = backend
    return backends


def read_times(folder: Path) -> list[dict]:
    """Every readable time file of ``folder``, slowest first."""
    rows = []
    for path in sorted(folder.glob("*.json")):
        try:
            row = json.loads(path.read_text())
            float(row["wall_s"])
        except (OSError, ValueError, KeyError, TypeError):
            print(f"skipping {path}: not a stage time file", file=sys.stderr)
            continue
        rows.append(row)
    return sorted(rows, key=lambda r: -float(r["wall_s"]))


def render(rows: list[dict], backends: dict[str, str]) -> str:
    """A Markdown table: stage, wall and CPU minutes, peak memory, backend, CPU."""
    total = sum(float(r["wall_s"]) for r in rows)
    lines = [
        "| stage | wall (min) | CPU (min) | peak memory (MB) | backend | CPU (cores) |",
        "|---|---:|---:|---:|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['stage']} | {float(r['wall_s']) / 60:.1f} | {float(r['cpu_s']) / 60:.1f} | "
            f"{float(r['peak_rss_mb']):.0f} | {backends.get(r['stage'], '')} | "
            f"{r['cpu_model']} ({r['cores']}) |"
        )
    lines.append(f"| **all {len(rows)} stages** | **{total / 60:.1f}** | | | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", type=Path, default=TIMES_DIR, help="time files")
    parser.add_argument("--dvc-file", type=Path, default=DVC_FILE, help="for the backends")
    args = parser.parse_args(argv)
    if not args.folder.is_dir():
        print(f"no stage times in {args.folder}: run dvc repro first", file=sys.stderr)
        return 1
    rows = read_times(args.folder)
    if not rows:
        print(f"no stage times in {args.folder}: run dvc repro first", file=sys.stderr)
        return 1
    print(render(rows, stage_backends(args.dvc_file)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
