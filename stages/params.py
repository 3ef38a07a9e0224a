"""Loading a stage's section of ``params.yaml``."""

from __future__ import annotations

import argparse
from pathlib import Path

import yaml


def load_section(path: Path, section: str) -> dict:
    """The ``section`` mapping of a params file; a clear error if the file or section is missing."""
    if not path.is_file():
        raise FileNotFoundError(f"params file not found: {path}")
    params = yaml.safe_load(path.read_text()) or {}
    if section not in params or not isinstance(params[section], dict):
        raise KeyError(f"{path} has no '{section}' section")
    return params[section]


def add_exclusions_argument(parser: argparse.ArgumentParser) -> None:
    """``--exclusions FILE``: the dataset viewer's exclusion list (:mod:`pipeline.exclusions`)."""
    parser.add_argument(
        "--exclusions",
        type=Path,
        default=None,
        help="exclusion list whose episodes are left out (default: none; a missing file "
        "excludes nothing)",
    )
