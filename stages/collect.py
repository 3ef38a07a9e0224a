"""DVC stage ``collect``: run the simulated cell and write MCAP shards to ``--out``.

Reads one section of the params file (``--section``, e.g. ``collect_r1`` for round 1 of the
self-supervised loop) and writes a metrics file with the collection summary. Rounds after
the first name the previous round's exported model (``model``) and a selection strategy
(``strategy``, section 3.7). ``task: shift`` runs the shifting loop of section 5.4.1 instead
of bin picking. ``executor: ray`` (and ``address``) runs the shards as Ray tasks
(:mod:`sim_collect.ray_executor`), with the same logs. ``action_noise`` is eq. 5.8's
exploration noise of an actor-critic model (section 5.3.2). ``collision_check: true`` makes a
grasp round's model policy rule out grasps the model-based check of section 5.3.3 predicts to
collide (a deviation: the thesis collects without it, docs/deviations.md). ``lateral:
planar_first`` completes a 6-DoF cell's grasps planar wherever the hand clears the scene
(:mod:`pipeline.planar_first`; default ``adapted``, section 5.2.2).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path

from pipeline.atomic import write_json_atomic
from pipeline.config import check_keys
from sim_collect.collect import CollectJob, collect, model_backend
from sim_collect.config import CellConfig
from stages.params import load_section

KEYS = {
    "attempts",
    "seed",
    "workers",
    "shard_attempts",
    "policy",
    "model",
    "strategy",
    "round",
    "task",
    "cell",
    "executor",
    "address",
    "action_noise",
    "collision_check",
    "lateral",
}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument("--section", default="collect", help="params section to read")
    parser.add_argument("--out", type=Path, required=True, help="directory for the MCAP shards")
    parser.add_argument(
        "--metrics",
        type=Path,
        default=Path("data/metrics/collect.json"),
        help="where to write the summary as DVC metrics",
    )
    args = parser.parse_args(argv)
    section = load_section(args.params, args.section)
    try:
        check_keys(section, KEYS, args.section)
    except ValueError as error:
        parser.error(str(error))
    if not isinstance(section.get("collision_check", False), bool):
        parser.error(f"{args.section}.collision_check must be true or false")
    job = CollectJob(
        config=CellConfig.from_dict(section.get("cell", {})),
        attempts=int(section["attempts"]),
        seed=int(section.get("seed", 0)),
        out_dir=args.out,
        workers=int(section.get("workers", 1)),
        shard_attempts=int(section.get("shard_attempts", 500)),
        policy=str(section.get("policy", "random")),
        round=int(section.get("round", 0)),
        model_dir=Path(section["model"]) if section.get("model") else None,
        strategy=section.get("strategy"),
        task=str(section.get("task", "grasp")),
        executor=str(section.get("executor", "local")),
        address=section.get("address"),
        action_noise=section.get("action_noise"),
        collision_check=section.get("collision_check", False),
        lateral=str(section.get("lateral", "adapted")),
    )
    try:
        summary = collect(job, force=True)
    except (ValueError, OSError) as error:
        parser.error(str(error))
    for line in summary.lines():
        print(line)
    metrics = {k: v for k, v in asdict(summary).items() if k != "shards"}
    backend = model_backend(job)
    if backend is not None:  # the model policy's, for the stage times (stages/times.py)
        metrics["backend"] = backend
    write_json_atomic(args.metrics, metrics)


if __name__ == "__main__":
    main()
