"""DVC stage ``label_hindsight``: the pick-and-place NCE samples of thesis section 6.4.

Pairs the grasp window of every successful, stable pick-and-place with place image pairs from
the data distribution (hindsight, further hindsight) and the noise distribution (negative
foresight, augmented hindsight, goal, other hindsight), and writes them as a label table that
references the tuples by index (pipeline/tasks/place/labels.py). Reads the ``label_hindsight``
params section (``further_hindsight_steps``, ``augmented_per_place``, ``other_per_place``,
``jiggle_max_m``, ``jiggle_max_rad``, ``seed``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.exclusions import read_exclusions
from pipeline.tasks.place.labels import HindsightLabelConfig, label_hindsight
from stages.params import add_exclusions_argument, load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument(
        "--out", type=Path, required=True, help="hindsight label Parquet file to write"
    )
    add_exclusions_argument(parser)
    args = parser.parse_args(argv)
    try:
        config = HindsightLabelConfig.from_dict(load_section(args.params, "label_hindsight"))
        summary = label_hindsight(args.tuples, args.out, config, read_exclusions(args.exclusions))
    except (FileNotFoundError, KeyError, ValueError) as error:
        parser.error(str(error.args[0]))
    for key, value in summary.items():
        print(f"{key:<20} {value}")


if __name__ == "__main__":
    main()
