"""Collection as Ray tasks: the logs of a local Ray instance started here are the local run's."""

from __future__ import annotations

import json
import shutil
import sys
from types import SimpleNamespace

import pytest

from pipeline import messages as msg
from sim_collect.collect import CollectJob, collect, shard_summary_path, validate
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.ray_executor import folder_files, run_shard_task
from tests.models import write_model_folder
from tests.sim_collect.test_collect import comparable

TINY = CellConfig(num_objects=3, render_color=True)
SHARDS = ("shard-0000.mcap", "shard-0001.mcap")


def test_ray_tasks_write_the_logs_of_a_local_run(tmp_path):
    local = collect(CollectJob(TINY, 8, 5, tmp_path / "local", shard_attempts=4), progress=False)
    job = CollectJob(TINY, 8, 5, tmp_path / "ray", workers=2, shard_attempts=4, executor="ray")
    on_ray = collect(job, progress=False)
    assert on_ray.attempts == local.attempts == 8
    assert on_ray.successes == local.successes
    for name in SHARDS:
        a, b = (msg.read_log(tmp_path / run / name) for run in ("local", "ray"))
        assert comparable(a) == comparable(b) and a.metadata == b.metadata
        summary = json.loads(shard_summary_path(tmp_path / "ray" / name).read_text())
        assert summary["path"] == str(tmp_path / "ray" / name)
    assert not list((tmp_path / "ray").glob("*.partial"))


def test_a_task_on_a_node_without_the_model_folder_gets_the_one_sent_with_it(tmp_path):
    folder = tmp_path / "model"
    write_model_folder(folder)
    reference = tmp_path / "reference.mcap"
    shard = ShardSpec(0, 2, 11, reference, policy="model", model_dir=folder, strategy="top:1")
    run_shard(TINY, shard)
    files = folder_files(folder)
    moved = tmp_path / "elsewhere"  # the path the driver names does not exist on this "node"
    shutil.move(folder, moved)
    counts: list[int] = []
    summary, log = run_shard_task(TINY, shard, files, SimpleNamespace(put=counts.append))
    assert summary.attempts == 2 and sum(counts) == 2
    sent = tmp_path / "sent.mcap"
    sent.write_bytes(log)
    actions = [
        [m.data for m in msg.read_log(p).messages if m.topic == msg.ACTION_TOPIC]
        for p in (reference, sent)
    ]
    assert actions[0] == actions[1]


def test_bad_executor_settings_and_a_missing_ray_are_refused(tmp_path, monkeypatch):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        validate(CollectJob(TINY, 2, 0, out, executor="dask"), force=False)
    with pytest.raises(ValueError, match="applies to --executor ray"):
        validate(CollectJob(TINY, 2, 0, out, address="auto"), force=False)
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ValueError, match=r"pip install '\.\[ray\]'"):
        validate(CollectJob(TINY, 2, 0, out, executor="ray"), force=False)
    assert not out.exists()


def test_the_cli_names_the_executor_options():
    from typer.testing import CliRunner

    from sim_collect.cli import app

    result = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "200"})
    assert "--executor" in result.output and "--address" in result.output
    assert "the project's ray extra" in result.output  # no text lost to rich's markup
