"""Collection jobs: validate the request, split it into shards, run them in parallel processes.

A shard is the unit of work and of output (one MCAP file, seeded by ``[seed, shard index]``),
so the logs do not depend on how many worker processes ran them. The same
:func:`sim_collect.loop.run_shard` is what a cluster engine (e.g. Ray tasks) would call.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import pickle
import shutil
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from pipeline.atomic import write_json_atomic
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, ShardSummary, run_shard
from sim_collect.objects import OBJECT_SETS, mean_volume_m3
from sim_collect.place_loop import run_place_shard
from sim_collect.place_policies import PLACE_POLICIES
from sim_collect.policies import POLICIES
from sim_collect.semantic_loop import run_semantic_shard
from sim_collect.shift_loop import run_shift_shard

SUMMARY_FILE = "collect_summary.json"
RUNNERS = {
    "grasp": run_shard,
    "shift": run_shift_shard,
    "semantic": run_semantic_shard,
    "place": run_place_shard,
}
"""Task -> the loop that runs one of its shards (``(config, shard, progress) -> summary``)."""
TASK_POLICIES = {**POLICIES, "place": PLACE_POLICIES}
"""Task -> policy name -> constructor (widths, options)."""
MODEL_POLICIES = ("model", "grasp_model")
"""Policies that run a model folder (``model_dir``) with a ``strategy``."""


def shard_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"shard-{index:04d}.mcap"


@dataclass(frozen=True)
class CollectJob:
    """A request for ``attempts`` grasp attempts, in shards of at most ``shard_attempts``."""

    config: CellConfig
    attempts: int
    seed: int
    out_dir: Path
    workers: int = 1
    shard_attempts: int = 500
    policy: str = "random"
    round: int = 0
    model_dir: Path | None = None
    """Model folder of the ``"model"`` policy."""
    strategy: str | None = None
    """Selection strategy of the ``"model"`` policy, e.g. ``"prob:2"`` (section 3.7)."""
    task: str = "grasp"
    """``"grasp"`` (bin picking, section 5.1.3), ``"shift"`` (section 5.4.1),
    ``"semantic"`` (bin picking with object images, section 5.5.3) or ``"place"``
    (pick-and-place, section 6.6)."""

    def shards(self) -> list[ShardSpec]:
        count = math.ceil(self.attempts / self.shard_attempts)
        sizes = [self.attempts // count + (i < self.attempts % count) for i in range(count)]
        return [
            ShardSpec(
                i,
                n,
                self.seed,
                shard_path(self.out_dir, i),
                self.policy,
                self.round,
                model_dir=self.model_dir,
                strategy=self.strategy,
                task=self.task,
            )
            for i, n in enumerate(sizes)
        ]


def _validate_policy(job: CollectJob) -> None:
    if job.task not in RUNNERS:
        raise ValueError(f"unknown task {job.task!r}; known: {', '.join(sorted(RUNNERS))}")
    if job.policy not in TASK_POLICIES[job.task]:
        known = ", ".join(sorted(TASK_POLICIES[job.task]))
        raise ValueError(f"unknown policy {job.policy!r}; known: {known}")
    if job.policy not in MODEL_POLICIES:
        if job.model_dir is not None or job.strategy is not None:
            raise ValueError(
                f"a model folder and strategy apply to policy 'model', not {job.policy!r}"
            )
        return
    if job.model_dir is None:
        raise ValueError(f"policy {job.policy!r} needs a model folder (--model)")
    if not Path(job.model_dir).is_dir():
        raise ValueError(f"no model folder at {job.model_dir}")
    options = job.shards()[0].policy_options()
    try:
        policy = TASK_POLICIES[job.task][job.policy](job.config.grasp_widths_m, **options)
    except (pickle.UnpicklingError, RuntimeError) as error:
        raise ValueError(f"cannot load the model at {job.model_dir}: {error}") from error
    if policy.controller.needs_color and not job.config.render_color:
        raise ValueError(f"the model at {job.model_dir} needs colour images: set render_color")


def _validate_objects(cfg: CellConfig) -> None:
    """Refuse more objects than fit the bin on average. Any count that fits on average is
    accepted: each shard draws its objects again until they fit
    (:func:`sim_collect.loop.shard_objects`), so no shard's unlucky draw refuses a job."""
    if cfg.num_objects < 1:
        raise ValueError(f"the cell needs at least one object, got {cfg.num_objects}")
    mean_m3 = mean_volume_m3(cfg.object_set)
    capacity_m3 = cfg.max_fill_fraction * cfg.bin.volume_m3
    if cfg.num_objects * mean_m3 > capacity_m3:
        raise ValueError(
            f"too many objects for the bin: {cfg.num_objects} {cfg.object_set} objects fill "
            f"{cfg.num_objects * mean_m3 * 1e6:.0f} cm^3 on average, more than "
            f"{cfg.max_fill_fraction:.0%} of the bin's {cfg.bin.volume_m3 * 1e6:.0f} cm^3 "
            f"(at most {math.floor(capacity_m3 / mean_m3)} fit)"
        )


def validate(job: CollectJob, force: bool) -> None:
    """Raise ValueError (or FileExistsError) with a clear message before any work starts."""
    cfg = job.config
    if cfg.object_set not in OBJECT_SETS:
        raise ValueError(
            f"unknown object set {cfg.object_set!r}; known sets: {', '.join(sorted(OBJECT_SETS))}"
        )
    _validate_policy(job)
    if job.attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {job.attempts}")
    if job.workers < 1:
        raise ValueError(f"workers must be >= 1, got {job.workers}")
    if job.shard_attempts < 1:
        raise ValueError(f"shard_attempts must be >= 1, got {job.shard_attempts}")
    _validate_objects(cfg)
    out = job.out_dir
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"output path {out} exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not force:
        raise FileExistsError(f"output directory {out} is not empty; pass --force to replace it")


def _run_with_queue(config: CellConfig, shard: ShardSpec, queue) -> ShardSummary:
    return RUNNERS[shard.task](config, shard, progress=queue.put)


@dataclass
class CollectSummary:
    """Totals over all shards; ``sim_time_s`` is simulated, ``wall_time_s`` real seconds."""

    attempts: int
    successes: int
    shifts: int
    grasp_rate: float
    sim_time_s: float
    picks_per_hour: float
    wall_time_s: float
    attempts_per_second: float
    workers: int
    flagged_unstable: int
    objects_reset: int
    max_penetration_m: float
    max_held_slip_m: float
    log_megabytes: float
    shards: list[dict]

    def lines(self) -> list[str]:
        return [
            f"attempts           {self.attempts}",
            f"successes          {self.successes}",
            f"shifts             {self.shifts}",
            f"grasp rate         {self.grasp_rate:.1%}",
            f"simulated time     {self.sim_time_s:.0f} s",
            f"picks per hour     {self.picks_per_hour:.0f} (simulated time)",
            f"wall time          {self.wall_time_s:.1f} s on {self.workers} worker(s)",
            f"attempts / second  {self.attempts_per_second:.2f}",
            f"flagged unstable   {self.flagged_unstable}",
            f"objects reset      {self.objects_reset}",
            f"log size           {self.log_megabytes:.1f} MB",
        ]


def summarise(shards: list[ShardSummary], wall_time_s: float, workers: int) -> CollectSummary:
    attempts = sum(s.attempts for s in shards)
    successes = sum(s.successes for s in shards)
    sim = sum(s.sim_time_s for s in shards)
    return CollectSummary(
        attempts=attempts,
        successes=successes,
        shifts=sum(s.shifts for s in shards),
        grasp_rate=successes / attempts if attempts else 0.0,
        sim_time_s=sim,
        picks_per_hour=successes / sim * 3600 if sim else 0.0,
        wall_time_s=wall_time_s,
        attempts_per_second=attempts / wall_time_s if wall_time_s else 0.0,
        workers=workers,
        flagged_unstable=sum(s.flagged_unstable for s in shards),
        objects_reset=sum(s.objects_reset for s in shards),
        max_penetration_m=max((s.max_penetration_m for s in shards), default=0.0),
        max_held_slip_m=max((s.max_held_slip_m for s in shards), default=0.0),
        log_megabytes=sum(s.log_bytes for s in shards) / 1e6,
        shards=[asdict(s) for s in sorted(shards, key=lambda s: s.index)],
    )


def collect(job: CollectJob, *, force: bool = False, progress: bool = True) -> CollectSummary:
    """Validate, run every shard (in ``job.workers`` processes) and write the summary JSON."""
    validate(job, force)
    if job.out_dir.exists() and force:
        shutil.rmtree(job.out_dir)
    job.out_dir.mkdir(parents=True, exist_ok=True)
    shards = job.shards()
    start = time.perf_counter()
    bar = tqdm(total=job.attempts, desc=f"{job.task} attempts", unit="att", disable=not progress)
    results: list[ShardSummary] = []
    if job.workers == 1:
        for shard in shards:
            results.append(RUNNERS[job.task](job.config, shard, progress=bar.update))
    else:
        ctx = mp.get_context("spawn")
        with (
            mp.Manager() as manager,
            ProcessPoolExecutor(job.workers, mp_context=ctx) as pool,
        ):
            queue = manager.Queue()
            futures = [pool.submit(_run_with_queue, job.config, s, queue) for s in shards]
            pending = set(futures)
            while pending:
                while not queue.empty():
                    bar.update(queue.get())
                done = {f for f in pending if f.done()}
                for future in as_completed(done):
                    results.append(future.result())
                pending -= done
                time.sleep(0.05)
            while not queue.empty():
                bar.update(queue.get())
    bar.close()
    summary = summarise(results, time.perf_counter() - start, job.workers)
    write_json_atomic(job.out_dir / SUMMARY_FILE, asdict(summary))
    return summary
