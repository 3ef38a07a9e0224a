"""Collection shards as Ray tasks: one machine's local Ray instance or a cluster (``--address``).

Each shard runs as one task (one CPU) through the same runner a local worker process calls
(:func:`sim_collect.tasks.runner`), seeded by ``[seed, shard index]`` as always, so its log
is the one a local run writes. The task writes the log on its own node and returns it as
bytes; this process stores it in the output directory and then its summary, which marks the
shard complete (``resume`` works the same). No shared filesystem is needed: a model policy's
folder is sent with the task and written out on a node that does not have it at the same path
(its log's metadata then names that copy). Every node needs this project installed
(``pip install .[ray]``) and MuJoCo's rendering (``MUJOCO_GL=egl``).

Ray is an optional dependency: ``pip install .[ray]``.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path

from tqdm import tqdm

from pipeline.atomic import write_json_atomic
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, ShardSummary

POLL_S = 0.05
"""How often the driver looks for finished tasks and progress counts."""


def import_ray():
    """The ``ray`` module, or ValueError saying how to install it."""
    try:
        import ray
    except ImportError as error:
        raise ValueError(
            "--executor ray needs Ray: pip install '.[ray]' (or pip install ray)"
        ) from error
    return ray


def folder_files(folder: Path | None) -> dict[str, bytes]:
    """Every file under ``folder`` by its relative path (empty for None)."""
    if folder is None:
        return {}
    root = Path(folder)
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _materialise(files: dict[str, bytes], root: Path) -> Path:
    for name, data in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return root


def run_shard_task(
    config: CellConfig, shard: ShardSpec, model_files: dict[str, bytes], progress
) -> tuple[ShardSummary, bytes]:
    """The body of one Ray task: run ``shard`` in a temporary folder of this node and return
    its summary and its log's bytes. ``progress``: a ``ray.util.queue.Queue`` of attempt
    counts."""
    from sim_collect.tasks import runner  # the task's process imports its runner itself

    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory(prefix="sim_collect-") as tmp:
        local = replace(shard, path=Path(tmp) / shard.path.name)
        if shard.model_dir is not None and not Path(shard.model_dir).is_dir():
            local = replace(local, model_dir=_materialise(model_files, Path(tmp) / "model"))
        summary = runner(shard.task)(config, local, progress=progress.put)
        return summary, local.path.read_bytes()


def _store(shard: ShardSpec, summary: ShardSummary, log: bytes) -> ShardSummary:
    """Write a task's log into the output directory (atomically), then its summary."""
    from sim_collect.collect import shard_summary_path

    partial = shard.path.with_name(shard.path.name + ".partial")
    partial.write_bytes(log)
    os.replace(partial, shard.path)
    summary = replace(summary, path=str(shard.path))
    write_json_atomic(shard_summary_path(shard.path), asdict(summary))
    return summary


def run_on_ray(
    config: CellConfig,
    shards: Sequence[ShardSpec],
    bar: tqdm,
    workers: int,
    address: str | None = None,
) -> list[ShardSummary]:
    """Run ``shards`` as Ray tasks and store their logs and summaries.

    Without ``address`` a local Ray instance with ``workers`` CPUs is started (and stopped at
    the end); with one (``"auto"``, ``"ray://host:10001"``) the cluster's CPUs run the
    shards. A connection this process already has is used as it is. On an error the tasks not
    yet finished are cancelled.
    """
    ray = import_ray()
    from ray.util.queue import Empty, Queue

    started = not ray.is_initialized()
    if started:
        options = {"address": address} if address else {"num_cpus": workers}
        ray.init(**options, include_dashboard=False, log_to_driver=False)
    try:
        queue = Queue()
        task = ray.remote(num_cpus=1, max_retries=0)(run_shard_task)
        files = ray.put(folder_files(shards[0].model_dir if shards else None))
        refs = {task.remote(config, s, files, queue): s for s in shards}
        results: list[ShardSummary] = []
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=len(pending), timeout=POLL_S)
                for ref in done:
                    summary, log = ray.get(ref)
                    results.append(_store(refs[ref], summary, log))
                with contextlib.suppress(Empty):
                    bar.update(sum(queue.get_nowait_batch(queue.qsize())))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        return results
    finally:
        if started:
            ray.shutdown()
