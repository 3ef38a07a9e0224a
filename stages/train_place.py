"""DVC stage ``train_place``: the pick-and-place networks (thesis sections 6.4, 6.5, 6.7.1).

Reads one params section (``--section``, default ``train_place``) as
:class:`TrainPlaceConfig` and trains the grasp, place and merge NNs of Fig. 6.4 on the grasp
labels (``--grasp-labels``, eq. 5.1) and the hindsight samples (``--labels``, section 6.4) of
the tuples. Writes the model folder with ``metrics.json``, ``curves.csv`` and ``curves.png``
to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.tasks.place.training import TrainPlaceConfig, train_place
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument(
        "--section", default="train_place", help="params section with the training config"
    )
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument("--grasp-labels", type=Path, required=True, help="grasp label Parquet")
    parser.add_argument("--labels", type=Path, required=True, help="hindsight label Parquet")
    parser.add_argument("--out", type=Path, required=True, help="model folder to write")
    args = parser.parse_args(argv)
    try:
        config = TrainPlaceConfig.from_dict(load_section(args.params, args.section))
        summary = train_place(args.tuples, args.grasp_labels, args.labels, args.out, config)
    except (ValueError, FileNotFoundError, KeyError) as error:
        parser.error(str(error))
    for key, value in summary.items():
        print(f"{key:<32} {value:.4f}" if isinstance(value, float) else f"{key:<32} {value}")


if __name__ == "__main__":
    main()
