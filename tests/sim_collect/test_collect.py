"""The self-supervised loop end to end: real cell, real MCAP logs, the CLI."""

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline import messages as msg
from sim_collect.collect import SUMMARY_FILE, CollectJob, collect, validate
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard, shard_objects
from sim_collect.objects import sample_objects

TINY = CellConfig(num_objects=4, render_color=True)


def tiny_shard(tmp_path: Path, name: str, attempts: int = 6, seed: int = 3) -> Path:
    path = tmp_path / f"{name}.mcap"
    run_shard(TINY, ShardSpec(index=0, attempts=attempts, seed=seed, path=path))
    return path


def comparable(result: msg.LogReadResult) -> list:
    out = []
    for m in result.messages:
        data = m.data.tobytes() if hasattr(m.data, "tobytes") else repr(m.data)
        out.append((m.topic, m.log_time_ns, data))
    return out


def test_same_config_and_seed_give_the_same_messages(tmp_path):
    a = msg.read_log(tiny_shard(tmp_path, "a"))
    b = msg.read_log(tiny_shard(tmp_path, "b"))
    assert comparable(a) == comparable(b)
    c = msg.read_log(tiny_shard(tmp_path, "c", seed=4))
    assert comparable(a) != comparable(c)


def test_log_reads_back_with_schemas_and_one_result_per_action(tmp_path):
    path = tiny_shard(tmp_path, "log", attempts=8)
    log = msg.read_log(path)
    assert not log.truncated
    by_topic: dict[str, list] = {}
    for m in log.messages:
        by_topic.setdefault(m.topic, []).append(m)
    actions = [m.data for m in by_topic[msg.ACTION_TOPIC]]
    results = [m.data for m in by_topic[msg.RESULT_TOPIC]]
    assert [a["action_id"] for a in actions] == list(range(8))
    assert sorted(r["action_id"] for r in results) == list(range(8))
    image_times = {m.log_time_ns for m in by_topic[msg.depth_topic("bin_a")]} | {
        m.log_time_ns for m in by_topic.get(msg.depth_topic("bin_b"), [])
    }
    for a, r in zip(actions, results, strict=True):
        assert a["image_time_ns"] in image_times
        assert r["image_time_ns"] is None or r["image_time_ns"] in image_times
        assert r["duration_s"] > 0
        validate_pose = a["pose"]
        assert set(validate_pose) == {"x", "y", "z", "a", "b", "c"}
    depth = by_topic[msg.depth_topic("bin_a")][0].data
    assert depth.dtype.name == "float32" and depth.ndim == 2
    assert by_topic[msg.color_topic("bin_a")][0].data.shape == (*depth.shape, 3)
    assert "scene.xml" in log.attachments
    assert {"cell_config", "run", "versions"} <= set(log.metadata)
    assert msg.GROUND_TRUTH_TOPIC in by_topic


def test_foxglove_schema_names_are_exact(tmp_path):
    from mcap.reader import make_reader

    path = tiny_shard(tmp_path, "schemas", attempts=2)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    names = {s.name for s in summary.schemas.values()}
    assert {"foxglove.RawImage", "foxglove.CameraCalibration", "foxglove.FrameTransforms"} <= names
    assert {"cell.Action", "cell.Result", "sim.GroundTruth"} <= names


@pytest.fixture(scope="module")
def thirty_attempt_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "big.mcap"
    run_shard(TINY, ShardSpec(index=0, attempts=30, seed=1, path=path, chunk_bytes=64 * 1024))
    return path


@pytest.mark.parametrize("fraction", [0.2, 0.45, 0.6, 0.85])
def test_truncated_log_yields_its_complete_messages(tmp_path, thirty_attempt_log, fraction):
    path = thirty_attempt_log
    complete = msg.read_log(path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * fraction)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        partial = msg.read_log(cut)
    assert partial.truncated
    assert caught
    assert 0 < len(partial.messages) < len(complete.messages)
    kept = comparable(partial)
    assert kept == comparable(complete)[: len(kept)]


def test_parallel_workers_write_the_same_shards_as_one(tmp_path):
    serial = collect(
        CollectJob(TINY, 6, 5, tmp_path / "serial", workers=1, shard_attempts=3), progress=False
    )
    parallel = collect(
        CollectJob(TINY, 6, 5, tmp_path / "parallel", workers=2, shard_attempts=3),
        progress=False,
    )
    assert serial.attempts == parallel.attempts == 6
    for name in ("shard-0000.mcap", "shard-0001.mcap"):
        a = msg.read_log(tmp_path / "serial" / name)
        b = msg.read_log(tmp_path / "parallel" / name)
        assert comparable(a) == comparable(b)
    assert (tmp_path / "parallel" / SUMMARY_FILE).is_file()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"config": CellConfig(object_set="nonsense")}, "unknown object set"),
        ({"config": CellConfig(num_objects=200)}, "too many objects"),
        ({"attempts": 0}, "attempts must be"),
        ({"policy": "clairvoyant"}, "unknown policy"),
    ],
)
def test_bad_jobs_are_rejected_before_any_work(tmp_path, change, message):
    values = {"config": TINY, "attempts": 5, "seed": 0, "out_dir": tmp_path / "out"}
    values.update(change)
    with pytest.raises(ValueError, match=message):
        validate(CollectJob(**values), force=False)
    assert not (tmp_path / "out").exists()


def test_a_count_that_fits_on_average_is_never_refused_for_one_shards_draw(tmp_path):
    """Shard 21 of seed 0 first draws 20 primitives of 1718 cm^3, more than half the bin: it
    draws again from its own generator instead of refusing the job."""
    config = CellConfig(num_objects=20)
    job = CollectJob(config, 100_000, 0, tmp_path / "out")
    validate(job, force=False)
    capacity_m3 = config.max_fill_fraction * config.bin.volume_m3
    first = sample_objects("primitives", 20, np.random.default_rng([0, 21]))
    assert sum(o.volume_m3 for o in first) > capacity_m3
    objects, _ = shard_objects(config, job.shards()[21])
    assert sum(o.volume_m3 for o in objects) <= capacity_m3
    assert shard_objects(config, job.shards()[21])[0] == objects
    unchanged = sample_objects("primitives", 20, np.random.default_rng([0, 0]))
    assert shard_objects(config, job.shards()[0])[0] == unchanged


def test_existing_output_needs_force(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "shard-0000.mcap").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="--force"):
        validate(CollectJob(TINY, 5, 0, out), force=False)
    validate(CollectJob(TINY, 5, 0, out), force=True)


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "sim_collect", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_runs_a_tiny_job_and_prints_a_summary(tmp_path):
    out = tmp_path / "raw"
    done = run_cli("--attempts", "4", "--objects", "3", "--seed", "2", "--out", str(out), "-q")
    assert done.returncode == 0, done.stderr
    assert "grasp rate" in done.stdout and "attempts / second" in done.stdout
    assert (out / "shard-0000.mcap").is_file()
    assert not list(out.glob("*.partial"))
    again = run_cli("--attempts", "4", "--objects", "3", "--out", str(out), "-q")
    assert again.returncode == 2
    assert "--force" in again.stderr


def test_cli_rejects_an_unknown_object_set(tmp_path):
    done = run_cli("--attempts", "4", "--object-set", "teapots", "--out", str(tmp_path / "x"))
    assert done.returncode == 2
    assert "unknown object set 'teapots'" in done.stderr
    assert "primitives" in done.stderr
