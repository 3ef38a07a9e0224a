"""DVC stage ``label_grasp``: the binary grasp reward (eq. 5.1) of every grasp tuple.

Reads the ``label_grasp`` section of the params file (``collision_as_failure``) and writes a
label table that references the tuples by ``index``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.exclusions import read_exclusions
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp
from stages.params import add_exclusions_argument, load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument("--out", type=Path, required=True, help="grasp label Parquet file to write")
    add_exclusions_argument(parser)
    args = parser.parse_args(argv)
    try:
        config = GraspLabelConfig.from_dict(load_section(args.params, "label_grasp"))
        exclusions = read_exclusions(args.exclusions)
    except ValueError as error:
        parser.error(str(error))
    summary = label_grasp(args.tuples, args.out, config, exclusions)
    for key, value in summary.items():
        print(f"{key:<18} {value:.3f}" if isinstance(value, float) else f"{key:<18} {value}")


if __name__ == "__main__":
    main()
