"""DVC stage ``label_shift``: the shift reward of eq. 5.10 for every shift tuple.

Runs the exported grasp model (``--grasp-model``) on the images before and after each shift
and writes r_s = (ceil(psi') - ceil(psi) + 1) / 2 with both window maxima, referencing the
tuples by ``index``. Reads the ``label_shift`` params section (window side, bin size, backend).
The stage depends on the grasp model in ``dvc.yaml``: retraining it relabels the shifts.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError
from pipeline.exclusions import read_exclusions
from pipeline.tasks.shift.labels import ShiftLabelConfig, label_shift
from stages.params import add_exclusions_argument, load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument(
        "--grasp-model", type=Path, required=True, help="exported grasp model folder"
    )
    parser.add_argument("--out", type=Path, required=True, help="shift label Parquet file to write")
    add_exclusions_argument(parser)
    args = parser.parse_args(argv)
    try:
        config = ShiftLabelConfig.from_dict(load_section(args.params, "label_shift"))
        summary = label_shift(
            args.tuples, args.grasp_model, args.out, config, read_exclusions(args.exclusions)
        )
    except (ValueError, ArtifactError) as error:
        parser.error(str(error))
    for key, value in summary.items():
        print(f"{key:<18} {value:.3f}" if isinstance(value, float) else f"{key:<18} {value}")


if __name__ == "__main__":
    main()
