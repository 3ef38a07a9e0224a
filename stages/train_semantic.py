"""DVC stage ``train_semantic``: semantic grasping (section 5.5), object and manipulation NNs.

Reads one params section (``--section``, default ``train_semantic``) as
:class:`TrainSemanticConfig`, pre-trains the object network on the object images of the
tuples (contrastive loss, eq. 5.13), then trains the manipulation network, started from the
grasp network of ``--grasp-model``, on the grasp labels and the contrastive labels (eq. 5.12).
Writes the manipulation model folder ``--out`` with the object model folder in
``--out``/object, each with ``metrics.json``, ``curves.csv`` and ``curves.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError
from pipeline.tasks.semantic.training import train_semantic
from pipeline.training.config import TrainSemanticConfig
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument(
        "--section", default="train_semantic", help="params section with the training config"
    )
    parser.add_argument(
        "--tuples", type=Path, required=True, help="tuple Parquet file or folder (object images)"
    )
    parser.add_argument("--grasp-labels", type=Path, required=True, help="grasp label Parquet")
    parser.add_argument(
        "--contrastive-labels", type=Path, required=True, help="contrastive label Parquet"
    )
    parser.add_argument(
        "--grasp-model", type=Path, required=True, help="exported grasp model folder to start from"
    )
    parser.add_argument("--out", type=Path, required=True, help="model folder to write")
    args = parser.parse_args(argv)
    try:
        config = TrainSemanticConfig.from_dict(load_section(args.params, args.section))
        summary = train_semantic(
            args.tuples,
            args.grasp_labels,
            args.contrastive_labels,
            args.grasp_model,
            args.out,
            config,
        )
    except (ValueError, ArtifactError) as error:
        parser.error(str(error))
    for key, value in summary.items():
        print(f"{key:<32} {value:.4f}" if isinstance(value, float) else f"{key:<32} {value}")


if __name__ == "__main__":
    main()
