"""DVC stage ``label_actor_critic``: the grasp and behaviour-cloning rewards of 6-DoF grasping.

Reads a section of the params file (``--section``, default ``label_actor_critic``: collisions
as failures, the noise samples per demonstration of eq. 5.6, the seed) and writes the label table of
:mod:`pipeline.tasks.actor_critic.labels` (section 5.3.2), referencing the tuples by ``index``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.exclusions import read_exclusions
from pipeline.geometry import GRASP_WIDTHS_M
from pipeline.tasks.actor_critic.labels import ActorCriticLabelConfig, label_actor_critic
from stages.params import add_exclusions_argument, load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument("--out", type=Path, required=True, help="label Parquet file to write")
    parser.add_argument(
        "--section", default="label_actor_critic", help="params section with the label config"
    )
    add_exclusions_argument(parser)
    args = parser.parse_args(argv)
    try:
        config = ActorCriticLabelConfig.from_dict(load_section(args.params, args.section))
        exclusions = read_exclusions(args.exclusions)
    except ValueError as error:
        parser.error(str(error))
    summary = label_actor_critic(args.tuples, args.out, config, len(GRASP_WIDTHS_M), exclusions)
    for key, value in summary.items():
        print(f"{key:<22} {value:.3f}" if isinstance(value, float) else f"{key:<22} {value}")


if __name__ == "__main__":
    main()
