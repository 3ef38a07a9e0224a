"""Collection jobs: validate the request, split it into shards, run them in parallel processes.

A shard is the unit of work and of output (one MCAP file, seeded by ``[seed, shard index]``,
and its summary beside it), so the logs do not depend on how many worker processes ran them
and a killed run can be completed shard by shard (``resume``). The ``"ray"`` executor runs
the same shards as Ray tasks, locally or on a cluster (:mod:`sim_collect.ray_executor`).

The output directory holds the collector's own files only (:func:`is_own_file`): ``force``
removes those and nothing else, and a directory with any other file is refused. Worker
processes end with the process that started them, however it ends.

One module of about 520 lines, on purpose: a collection job's validation, resumption,
output-folder rules and local worker pool are one command's contract with its folder; the
shard loops, policies and the Ray executor are apart.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import pickle
import re
import struct
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from multiprocessing.connection import wait as wait_ready
from pathlib import Path
from queue import Empty

from mcap.exceptions import McapError
from mcap.reader import make_reader
from tqdm import tqdm

from pipeline.atomic import write_json_atomic
from pipeline.inference.backends import DEFAULT_BACKEND, resolve_backend
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, ShardSummary, grasp_policy_options, shard_metadata
from sim_collect.objects import OBJECT_SETS, mean_volume_m3
from sim_collect.ray_executor import import_ray, run_on_ray
from sim_collect.tasks import MODEL_BACKENDS, TASK_NAMES, policies, runner

SUMMARY_FILE = "collect_summary.json"
OWN_FILE = re.compile(
    r"shard-(?P<index>\d{4,})\.(?:mcap|mcap\.partial|summary\.json)|collect_summary\.json"
)
"""Names of the files the collector writes: shard logs (``.partial`` while being written),
shard summaries and the run summary (:data:`SUMMARY_FILE`)."""
EXECUTORS = ("local", "ray")
"""How shards run: worker processes of this machine, or Ray tasks (local or a cluster)."""
MODEL_POLICIES = ("model", "grasp_model")
"""Policies that run a model folder (``model_dir``) with a ``strategy``."""


def shard_path(out_dir: Path, index: int) -> Path:
    return out_dir / f"shard-{index:04d}.mcap"


def shard_summary_path(log: Path) -> Path:
    """Where a shard's :class:`ShardSummary` is written once its log is complete."""
    return log.with_suffix(".summary.json")


def _own_name(path: Path) -> re.Match | None:
    """The :data:`OWN_FILE` match of a file's name, or of the name whose atomic write left
    the temporary file ``.NAME.tmp`` (:mod:`pipeline.atomic`)."""
    name = path.name
    if name.startswith(".") and name.endswith(".tmp"):
        name = name[1:-4]
    return OWN_FILE.fullmatch(name)


def is_own_file(path: Path) -> bool:
    """Whether ``path`` is a plain file (no link, no directory) of a name the collector writes."""
    return _own_name(path) is not None and path.is_file() and not path.is_symlink()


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
    executor: str = "local"
    """``"local"``: ``workers`` processes of this machine; ``"ray"``: Ray tasks
    (:mod:`sim_collect.ray_executor`), the same logs."""
    address: str | None = None
    """The Ray cluster of the ``"ray"`` executor (None: a local instance of ``workers`` CPUs)."""
    controller_url: str | None = None
    """A controller service (:mod:`pipeline.serve`) the grasp task's ``"model"`` policy calls
    instead of loading ``model_dir``."""
    action_noise: float | None = None
    """epsilon_a of eq. 5.8: the exploration noise of an actor-critic ``"model"`` (5.3.2)."""
    collision_check: bool = False
    """The grasp task's ``"model"`` policy runs the model-based collision check of 5.3.3 on
    its grasps (a deviation from the thesis' rounds, docs/deviations.md)."""
    lateral: str = "adapted"
    """On a cell with lateral hinges, how the grasp policy completes its planar grasps:
    ``adapted`` (section 5.2.2) or ``planar_first`` (:mod:`pipeline.planar_first`)."""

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
                controller_url=self.controller_url,
                action_noise=self.action_noise,
                collision_check=self.collision_check,
                lateral=self.lateral,
            )
            for i, n in enumerate(sizes)
        ]


def _validate_policy(job: CollectJob) -> None:
    if job.task not in TASK_NAMES:
        raise ValueError(f"unknown task {job.task!r}; known: {', '.join(sorted(TASK_NAMES))}")
    task_policies = policies(job.task)
    if job.policy not in task_policies:
        known = ", ".join(sorted(task_policies))
        raise ValueError(f"unknown policy {job.policy!r}; known: {known}")
    options = grasp_policy_options(job.config, job.shards()[0])
    if job.policy not in MODEL_POLICIES:
        if (
            job.model_dir is not None
            or job.strategy is not None
            or job.controller_url
            or job.action_noise is not None
        ):
            raise ValueError(
                f"a model folder, controller URL, strategy and action noise apply to policy "
                f"'model', not {job.policy!r}"
            )
        return
    if job.controller_url is not None:
        if job.model_dir is not None:
            raise ValueError("pass a model folder or a controller URL, not both")
    elif job.model_dir is None:
        raise ValueError(f"policy {job.policy!r} needs a model folder (--model)")
    elif not Path(job.model_dir).is_dir():
        raise ValueError(f"no model folder at {job.model_dir}")
    model = job.model_dir or job.controller_url
    try:
        policy = task_policies[job.policy](job.config.grasp_widths_m, **options)
    except (pickle.UnpicklingError, RuntimeError, ConnectionError) as error:
        raise ValueError(f"cannot load the model at {model}: {error}") from error
    if policy.needs_color and not job.config.render_color:
        raise ValueError(f"the model at {model} needs colour images: set render_color")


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


def _check_writable(out: Path) -> None:
    """Refuse an output path that is not a directory, or cannot be made one, that this
    process may write into."""
    existing = next(p for p in (out, *out.parents) if p.exists())
    if not existing.is_dir():
        raise FileExistsError(f"output path {out} cannot be a directory: {existing} is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise PermissionError(f"output path {out} is not writable: {existing} is read-only")


def _validate_out_dir(out: Path, force: bool, resume: bool) -> None:
    """The output directory must hold nothing but the collector's files, and those only with
    ``force`` (replace them) or ``resume`` (complete them)."""
    if force and resume:
        raise ValueError("--force starts over and --resume completes a run: pass one of them")
    _check_writable(out)
    entries = sorted(out.iterdir()) if out.exists() else []
    foreign = [p.name for p in entries if not is_own_file(p)]
    if foreign:
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if foreign[3:] else "")
        raise FileExistsError(
            f"output directory {out} holds files the collector did not write ({shown}); "
            "choose another --out (--force removes only shard logs and summaries)"
        )
    if entries and not (force or resume):
        raise FileExistsError(
            f"output directory {out} is not empty; pass --force to replace its shards "
            "or --resume to complete them"
        )


def model_backend(job: CollectJob) -> str | None:
    """The inference backend a model policy of ``job`` decides with on this machine
    (``"service"`` through a controller URL); None for a policy without a model."""
    if job.policy not in MODEL_POLICIES:
        return None
    if job.controller_url is not None:
        return "service"
    if job.policy == "model" and job.task in MODEL_BACKENDS:
        return MODEL_BACKENDS[job.task]
    return resolve_backend(DEFAULT_BACKEND, Path(job.model_dir))


def validate(job: CollectJob, force: bool, resume: bool = False) -> None:
    """Raise ValueError (or an OSError: FileExistsError, PermissionError) with a clear
    message before any work starts."""
    cfg = job.config
    if cfg.object_set not in OBJECT_SETS:
        raise ValueError(
            f"unknown object set {cfg.object_set!r}; known sets: {', '.join(sorted(OBJECT_SETS))}"
        )
    if job.attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {job.attempts}")
    if job.workers < 1:
        raise ValueError(f"workers must be >= 1, got {job.workers}")
    if job.shard_attempts < 1:
        raise ValueError(f"shard_attempts must be >= 1, got {job.shard_attempts}")
    _validate_policy(job)
    if job.executor not in EXECUTORS:
        raise ValueError(f"unknown executor {job.executor!r}; known: {', '.join(EXECUTORS)}")
    if job.address is not None and job.executor != "ray":
        raise ValueError("a cluster address applies to --executor ray")
    if job.executor == "ray":
        import_ray()
    _validate_objects(cfg)
    _validate_out_dir(job.out_dir, force, resume)


def _log_metadata(path: Path) -> dict[str, dict[str, str]] | None:
    """The metadata records of a complete log (read through its MCAP summary), or None if
    it has no readable summary."""
    try:
        with path.open("rb") as stream:
            reader = make_reader(stream)
            if reader.get_summary() is None:
                return None
            return {record.name: dict(record.metadata) for record in reader.iter_metadata()}
    except (OSError, McapError, struct.error, ValueError):
        return None


def _metadata_fields(metadata: dict[str, dict[str, str]]) -> dict[str, str]:
    """Metadata as ``record.key`` -> value, the cell config's JSON field by field."""
    fields = {
        f"{name}.{key}": value
        for name, record in metadata.items()
        if name != "cell_config"
        for key, value in record.items()
    }
    config = json.loads(metadata.get("cell_config", {}).get("json", "{}"))
    return fields | {f"cell_config.{key}": json.dumps(value) for key, value in config.items()}


def _check_same_job(config: CellConfig, shard: ShardSpec, written: dict) -> None:
    """ValueError unless a complete log's metadata is what this job writes for the shard
    (config, seed, policy, round, code revision, versions)."""
    expected = shard_metadata(config, shard)
    want = _metadata_fields(expected)
    got = _metadata_fields({name: written.get(name, {}) for name in expected})
    for key in sorted(want.keys() | got.keys()):
        if want.get(key) != got.get(key):
            raise ValueError(
                f"{shard.path} is not a shard of this job: it has {key} {got.get(key)}, this "
                f"job writes {want.get(key)}; resume with the arguments and code of the run "
                "that wrote it, or pass --force to start over"
            )


def _complete_summary(config: CellConfig, shard: ShardSpec) -> ShardSummary | None:
    """The summary of a shard an earlier run completed, None if it is missing or partial.

    Complete: its summary was written (after the log), the log has the size the summary
    gives and a readable MCAP summary. ValueError if that log is not this job's shard.
    """
    try:
        summary = ShardSummary(**json.loads(shard_summary_path(shard.path).read_text()))
        if shard.path.stat().st_size != summary.log_bytes:
            return None
    except (OSError, ValueError, TypeError):
        return None
    metadata = _log_metadata(shard.path)
    if metadata is None:
        return None
    _check_same_job(config, shard, metadata)
    return replace(summary, path=str(shard.path))


def completed_shards(job: CollectJob) -> dict[int, ShardSummary]:
    """Shard index -> summary of the job's shards that an earlier run completed in its
    output directory; the others (missing, partial, truncated) are to be run again.

    ValueError if the directory holds a shard beyond the job's shards or a complete shard
    that the job would not write (another seed, config, policy, code revision, ...).
    """
    shards = job.shards()
    for path in sorted(job.out_dir.iterdir()) if job.out_dir.is_dir() else []:
        match = _own_name(path)
        if match and match["index"] and int(match["index"]) >= len(shards):
            raise ValueError(
                f"{path} is not a shard of this job (it has {len(shards)}); resume with the "
                "arguments of the run that wrote it, or pass --force to start over"
            )
    found = {s.index: _complete_summary(job.config, s) for s in shards}
    return {index: summary for index, summary in found.items() if summary is not None}


def run_and_record(
    config: CellConfig, shard: ShardSpec, progress: Callable[[int], None]
) -> ShardSummary:
    """Run a shard and write its summary beside its log once the log is complete (the
    summary marks the shard complete for ``resume``)."""
    summary_path = shard_summary_path(shard.path)
    summary_path.unlink(missing_ok=True)
    summary = runner(shard.task)(config, shard, progress=progress)
    write_json_atomic(summary_path, asdict(summary))
    return summary


_progress_queue = None
"""A worker process's queue to its parent's progress bar (set by :func:`_start_worker`)."""


def _start_worker(queue) -> None:
    """Initializer of a worker process: keep the progress queue, end with the parent."""
    global _progress_queue
    _progress_queue = queue
    threading.Thread(target=_exit_with_parent, name="exit-with-parent", daemon=True).start()


def _exit_with_parent() -> None:
    """Wait until the parent process ends, however it ends (SIGKILL, OOM killer), then end
    this worker at once: nobody would collect the shards it went on writing.

    ``multiprocessing`` gives every child the parent's sentinel, a pipe end that becomes
    ready when the parent is gone.
    """
    wait_ready([mp.parent_process().sentinel])
    os._exit(1)


def _run_in_worker(config: CellConfig, shard: ShardSpec) -> ShardSummary:
    return run_and_record(config, shard, _progress_queue.put)


def _drain(queue, bar: tqdm) -> None:
    """Move the workers' progress counts from the queue to the bar."""
    while True:
        try:
            bar.update(queue.get_nowait())
        except Empty:
            return


def _run_parallel(job: CollectJob, shards: list[ShardSpec], bar: tqdm) -> list[ShardSummary]:
    """Run the shards in ``job.workers`` spawned processes that end with this one; on an
    error the shards not yet started are dropped."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    results: list[ShardSummary] = []
    with ProcessPoolExecutor(
        job.workers, mp_context=ctx, initializer=_start_worker, initargs=(queue,)
    ) as pool:
        pending = {pool.submit(_run_in_worker, job.config, s) for s in shards}
        try:
            while pending:
                done, pending = wait(pending, timeout=0.05, return_when=FIRST_COMPLETED)
                results += [future.result() for future in done]
                _drain(queue, bar)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    _drain(queue, bar)
    return results


@dataclass
class CollectSummary:
    """Totals over all shards; ``sim_time_s`` is simulated, ``wall_time_s`` real seconds.

    ``wall_time_s`` and ``attempts_per_second`` are this run's: they leave out the
    ``resumed_shards`` that an earlier, killed run completed.
    """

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
    resumed_shards: int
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
            *([f"resumed shards     {self.resumed_shards}"] if self.resumed_shards else []),
        ]


def summarise(
    ran: list[ShardSummary],
    wall_time_s: float,
    workers: int,
    resumed: Sequence[ShardSummary] = (),
) -> CollectSummary:
    """Totals of the shards this run ran (in ``wall_time_s`` on ``workers`` processes) and of
    those an earlier run completed (``resumed``)."""
    shards = [*resumed, *ran]
    attempts = sum(s.attempts for s in shards)
    ran_attempts = sum(s.attempts for s in ran)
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
        attempts_per_second=ran_attempts / wall_time_s if wall_time_s else 0.0,
        workers=workers,
        flagged_unstable=sum(s.flagged_unstable for s in shards),
        objects_reset=sum(s.objects_reset for s in shards),
        max_penetration_m=max((s.max_penetration_m for s in shards), default=0.0),
        max_held_slip_m=max((s.max_held_slip_m for s in shards), default=0.0),
        log_megabytes=sum(s.log_bytes for s in shards) / 1e6,
        resumed_shards=len(resumed),
        shards=[asdict(s) for s in sorted(shards, key=lambda s: s.index)],
    )


def _make_out_dir(out: Path, force: bool) -> None:
    """Create the output directory; with ``force`` delete the collector's files in it
    (:func:`validate` refused a directory with any other file)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OSError(f"cannot create the output directory {out}: {error.strerror}") from error
    if not force:
        return
    for path in out.iterdir():
        if is_own_file(path):
            path.unlink()


def collect(
    job: CollectJob, *, force: bool = False, resume: bool = False, progress: bool = True
) -> CollectSummary:
    """Validate, run every shard (in ``job.workers`` processes) and write the summary JSON.

    ``force`` first deletes the collector's files in the output directory; ``resume`` keeps
    the shards an earlier run of the same job completed there and runs the others.
    """
    validate(job, force, resume)
    resumed = completed_shards(job) if resume else {}
    _make_out_dir(job.out_dir, force)
    shards = [s for s in job.shards() if s.index not in resumed]
    start = time.perf_counter()
    total = sum(s.attempts for s in shards)
    bar = tqdm(total=total, desc=f"{job.task} attempts", unit="att", disable=not progress)
    if job.executor == "ray":
        results = run_on_ray(job.config, shards, bar, job.workers, job.address)
    elif job.workers == 1:
        results = [run_and_record(job.config, s, bar.update) for s in shards]
    else:
        results = _run_parallel(job, shards, bar)
    bar.close()
    elapsed = time.perf_counter() - start
    summary = summarise(results, elapsed, job.workers, list(resumed.values()))
    write_json_atomic(job.out_dir / SUMMARY_FILE, asdict(summary))
    return summary
