"""DVC stage ``train_shift``: the shift network (section 5.4.1), combined with the grasp model.

Reads one params section (``--section``, default ``train_shift``) as
:class:`TrainShiftConfig`, trains the shift FCN on the shift labels (MSE) and writes one model
folder holding the grasp network of ``--grasp-model`` and the shift network side by side,
so that one inference yields every grasp and shift reward; plus ``metrics.json``,
``curves.csv`` and ``curves.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError
from pipeline.tasks.shift.training import train_shift
from pipeline.training.config import TrainShiftConfig
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument(
        "--section", default="train_shift", help="params section with the training config"
    )
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument("--labels", type=Path, required=True, help="shift label Parquet file")
    parser.add_argument(
        "--grasp-model", type=Path, required=True, help="exported grasp model folder to combine"
    )
    parser.add_argument("--out", type=Path, required=True, help="model folder to write")
    args = parser.parse_args(argv)
    try:
        config = TrainShiftConfig.from_dict(load_section(args.params, args.section))
        summary = train_shift(args.tuples, args.labels, args.grasp_model, args.out, config)
    except (ValueError, ArtifactError) as error:
        parser.error(str(error))
    for key, value in summary.items():
        print(f"{key:<22} {value:.4f}" if isinstance(value, float) else f"{key:<22} {value}")


if __name__ == "__main__":
    main()
