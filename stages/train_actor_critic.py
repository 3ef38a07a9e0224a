"""DVC stage ``train_actor_critic``: the critic, then the actor, of 6-DoF grasping (5.3.2).

Reads one params section (``--section``: each round has its own, for the behaviour-cloning
weight w_b that the chain anneals from 1 to 0) as :class:`TrainActorCriticConfig` and writes
the model folder with ``metrics.json``, the critic's ``curves.csv``/``curves.png`` and the
actor's ``actor_curves.csv`` to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.tasks.actor_critic.training import TrainActorCriticConfig, train_actor_critic
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--section", required=True, help="params section with the config")
    parser.add_argument("--tuples", type=Path, required=True, help="tuple Parquet file or folder")
    parser.add_argument("--labels", type=Path, required=True, help="actor-critic label file")
    parser.add_argument("--out", type=Path, required=True, help="model folder to write")
    args = parser.parse_args(argv)
    try:
        config = TrainActorCriticConfig.from_dict(load_section(args.params, args.section))
    except ValueError as error:
        parser.error(str(error))
    summary = train_actor_critic(args.tuples, args.labels, args.out, config)
    for key, value in summary.items():
        print(f"{key:<24} {value:.4f}" if isinstance(value, float) else f"{key:<24} {value}")


if __name__ == "__main__":
    main()
