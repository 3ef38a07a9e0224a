"""The DVC graph: ``dvc.yaml`` is written from this module, never edited by hand.

``python -m stages.graph`` writes ``dvc.yaml`` (``--check`` only compares) from the chains of
:mod:`stages.chains`, each a list of :class:`stages.dvc_stages.Stage` whose dependencies are
derived from the code (:func:`stages.dvc_stages.code_dependencies`) and the params.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

import yaml

from stages.chains import CHAINS
from stages.dvc_stages import PARAMS, ROOT, Stage, code_dependencies, params_data_paths
from stages.timed import time_file

__all__ = ["CHAINS", "ROOT", "code_dependencies", "main", "params_data_paths", "render"]

HEADER = "# Written by `python -m stages.graph` from stages/chains.py: edit that, not this file.\n"


# --- dvc.yaml ----------------------------------------------------------------------------------


def _flow(items: Iterable[str]) -> str:
    return "[" + ", ".join(items) + "]"


def _uncached(key: str, paths: Iterable[str]) -> list[str]:
    return [f"    {key}:", *(f"      - {p}: {{cache: false}}" for p in paths)]


def _stage_lines(stage: Stage, params: dict) -> list[str]:
    lines = [f"  {stage.name}:", f"    cmd: {stage.cmd}", f"    deps: {_flow(stage.deps(params))}"]
    if stage.params:
        lines.append(f"    params: {_flow(stage.params)}")
    if stage.outs:
        lines.append(f"    outs: {_flow(stage.outs)}")
    if stage.reports:
        lines += _uncached("outs", stage.reports)
    if stage.plots:
        lines += _uncached("plots", stage.plots)
    lines += _uncached("metrics", [*stage.metrics, time_file(stage.name).as_posix()])
    return lines


def render(params: dict) -> str:
    """The text of ``dvc.yaml`` for ``params`` (the parsed ``params.yaml``)."""
    lines = []
    seen: set[str] = set()
    for make in CHAINS:
        chain = make()
        lines += ["", *(f"  # {line}".rstrip() for line in chain.comment.splitlines())]
        for stage in chain.stages:
            if stage.name in seen:
                raise ValueError(f"stage {stage.name!r} defined twice")
            seen.add(stage.name)
            missing = [s for s in stage.params if s not in params]
            if missing:
                raise ValueError(f"stage {stage.name}: no params section {missing}")
            lines += _stage_lines(stage, params)
    return HEADER + "stages:" + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--params", type=Path, default=ROOT / PARAMS, help="params.yaml to read")
    parser.add_argument("--out", type=Path, default=ROOT / "dvc.yaml", help="file to write")
    parser.add_argument(
        "--check", action="store_true", help="only compare; exit 1 if the file differs"
    )
    args = parser.parse_args(argv)
    text = render(yaml.safe_load(args.params.read_text()))
    if args.check:
        current = args.out.read_text() if args.out.is_file() else ""
        if current != text:
            print(f"{args.out} is out of date: run python -m stages.graph", file=sys.stderr)
            return 1
        return 0
    args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
