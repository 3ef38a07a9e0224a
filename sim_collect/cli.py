"""Command line of the simulated cell: ``python -m sim_collect --attempts N ...``."""

from __future__ import annotations

from pathlib import Path

import typer
import yaml

from sim_collect.collect import CollectJob, collect
from sim_collect.config import CellConfig
from sim_collect.objects import OBJECT_SETS
from sim_collect.tasks import TASK_NAMES, policies

app = typer.Typer(add_completion=False, help=__doc__)

TASK_HELP = {
    "grasp": "bin picking between two bins (5.1.3)",
    "shift": "the shifting loop (5.4.1)",
    "semantic": "bin picking that images every grasped object on the object table (5.5.3)",
    "place": "pick-and-place from one bin into the other towards goal images (6.6)",
}
"""What each task of :data:`sim_collect.tasks.TASKS` collects, for ``--help``."""


def _policies_help() -> str:
    per_task = "; ".join(f"{t}: {', '.join(sorted(policies(t)))}" for t in TASK_NAMES)
    return f"Policy of the task ({per_task})."


@app.command()
def main(
    attempts: int = typer.Option(..., "--attempts", "-n", help="Attempts (actions) in total."),
    task: str = typer.Option(
        "grasp",
        "--task",
        help="; ".join(f"{task}: {text}" for task, text in TASK_HELP.items()) + ".",
    ),
    out: Path = typer.Option(..., "--out", "-o", help="Output directory for the MCAP shards."),
    objects: int = typer.Option(20, "--objects", "-m", help="Objects in the cell."),
    object_set: str = typer.Option(
        "primitives", "--object-set", help=f"One of: {', '.join(sorted(OBJECT_SETS))}."
    ),
    seed: int = typer.Option(
        0, "--seed", "-s", help="Base seed; shard i is seeded by the pair (seed, i)."
    ),
    workers: int = typer.Option(
        1,
        "--workers",
        "-j",
        help="Parallel worker processes (with --executor ray: the CPUs of the local Ray instance).",
    ),
    executor: str = typer.Option(
        "local",
        "--executor",
        help="local: worker processes of this machine; ray: one Ray task per shard, the same "
        "logs (needs Ray: the project's ray extra).",
    ),
    address: str | None = typer.Option(
        None,
        "--address",
        help="Ray cluster for --executor ray (auto, ray://host:10001); default: start a local "
        "instance.",
    ),
    shard_attempts: int = typer.Option(
        500, "--shard-attempts", help="Attempts per shard (one MCAP file each)."
    ),
    policy: str = typer.Option("random", "--policy", help=_policies_help()),
    model: Path | None = typer.Option(
        None, "--model", help="Model folder for --policy model (data/models/grasp)."
    ),
    controller_url: str | None = typer.Option(
        None,
        "--controller-url",
        help="For --policy model (every task) and grasp_model (place): call this controller "
        "service (python -m pipeline.serve) instead of loading --model.",
    ),
    strategy: str | None = typer.Option(
        None,
        "--strategy",
        help="Selection for --policy model: top:N, prob:n, egreedy:EPS:<fallback>:<greedy>, "
        "random (default prob:2).",
    ),
    action_noise: float | None = typer.Option(
        None,
        "--action-noise",
        help="For --policy model with an actor-critic model (6-DoF, section 5.3): the scale "
        "epsilon_a of the Gaussian exploration noise on (dz, b, c) (eq. 5.8).",
    ),
    collision_check: bool = typer.Option(
        False,
        "--collision-check",
        help="For the grasp task's --policy model: rule out grasps the model-based check "
        "(section 5.3.3) predicts to collide with the depth image, and choose the next.",
    ),
    lateral: str = typer.Option(
        "adapted",
        "--lateral",
        help="On a cell with lateral hinges, how grasps get their lateral angles: adapted "
        "(section 5.2.2's controller) or planar_first (planar where the hand clears the "
        "depth image, tilted only where it does not).",
    ),
    round_index: int = typer.Option(
        0, "--round", help="Self-supervised round, recorded in the logs' metadata."
    ),
    config: Path | None = typer.Option(
        None, "--config", help="YAML file of further cell settings (CellConfig fields)."
    ),
    force: bool = typer.Option(
        False,
        "--force",
        help="Delete the shards and summaries in the output directory first (a directory "
        "with any other file is refused).",
    ),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="Complete a killed run: keep its complete shards, run its missing and partial "
        "ones (pass the killed run's arguments).",
    ),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Collect self-supervised attempts of a task (grasp, shift, semantic, place) in the
    simulated cell as MCAP logs."""
    values = {}
    if config is not None:
        if not config.is_file():
            raise typer.BadParameter(f"no such file: {config}", param_hint="--config")
        values = yaml.safe_load(config.read_text()) or {}
    values.update(object_set=object_set, num_objects=objects)
    try:
        cell_config = CellConfig.from_dict(values)
        job = CollectJob(
            cell_config,
            attempts,
            seed,
            out,
            workers,
            shard_attempts,
            policy,
            round_index,
            model_dir=model,
            strategy=strategy,
            task=task,
            executor=executor,
            address=address,
            controller_url=controller_url,
            action_noise=action_noise,
            collision_check=collision_check,
            lateral=lateral,
        )
        summary = collect(job, force=force, resume=resume, progress=not quiet)
    except (ValueError, OSError) as error:
        typer.secho(f"error: {error}", fg=typer.colors.RED, err=True)
        raise typer.Exit(2) from error
    for line in summary.lines():
        typer.echo(line)
