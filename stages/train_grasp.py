"""DVC stage ``train_grasp``: train the planar grasp network (section 5.1) into a model folder.

Reads one params section (``--section``, default ``train_grasp``; a per-round section lets
``dvc.yaml`` override fields for later rounds) as :class:`TrainGraspConfig` and writes the
model folder with ``metrics.json``, ``curves.csv`` and ``curves.png`` to ``--out``. Repeated
``--tuples``/``--labels`` pairs are trained on as one dataset, in the order given.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.tasks.grasp.training import train_grasp
from pipeline.training.config import TrainGraspConfig
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument(
        "--section", default="train_grasp", help="params section with the training config"
    )
    parser.add_argument(
        "--tuples",
        type=Path,
        action="append",
        required=True,
        help="tuple Parquet file or folder; repeat with --labels to train on several datasets",
    )
    parser.add_argument(
        "--labels",
        type=Path,
        action="append",
        required=True,
        help="grasp label Parquet file of the --tuples in the same position",
    )
    parser.add_argument("--out", type=Path, required=True, help="model folder to write")
    args = parser.parse_args(argv)
    if len(args.tuples) != len(args.labels):
        parser.error(
            f"{len(args.tuples)} --tuples but {len(args.labels)} --labels: give them in pairs"
        )
    try:
        config = TrainGraspConfig.from_dict(load_section(args.params, args.section))
    except ValueError as error:
        parser.error(str(error))
    summary = train_grasp(list(zip(args.tuples, args.labels, strict=True)), args.out, config)
    for key, value in summary.items():
        print(f"{key:<22} {value:.4f}" if isinstance(value, float) else f"{key:<22} {value}")


if __name__ == "__main__":
    main()
