"""DVC stage ``label_contrastive``: the semantic grasping pairs of eq. 5.12 (thesis 5.5.1).

Pairs the window of every successful grasp that has an object image with its own object image
(r'_o = 1) and with ``negatives_per_positive`` object images of other grasps (r'_o = 0), and
writes them as a label table that references the tuples by ``index`` and ``object_index``.
Reads the ``label_contrastive`` params section (``negatives_per_positive``, ``seed``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.exclusions import read_exclusions
from pipeline.tasks.semantic.labels import (
    ContrastiveLabelConfig,
    contrastive_summary,
    label_contrastive,
    write_contrastive_labels,
)
from stages.params import add_exclusions_argument, load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument(
        "--out", type=Path, required=True, help="contrastive label Parquet file to write"
    )
    add_exclusions_argument(parser)
    args = parser.parse_args(argv)
    try:
        config = ContrastiveLabelConfig.from_dict(load_section(args.params, "label_contrastive"))
        labels = label_contrastive(args.tuples, config, read_exclusions(args.exclusions))
    except (FileNotFoundError, KeyError, ValueError) as error:
        parser.error(str(error.args[0]))
    write_contrastive_labels(labels, args.out, config)
    for key, value in contrastive_summary(labels).items():
        print(f"{key:<18} {value}")


if __name__ == "__main__":
    main()
