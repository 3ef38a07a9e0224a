"""The collector's output directory: --force, --resume, unusable paths, killed runs."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import messages as msg
from sim_collect.cli import app
from sim_collect.collect import SUMMARY_FILE, CollectJob, collect
from tests.sim_collect.test_collect import TINY, comparable

OLD_FILES = (
    "shard-0007.mcap",
    "shard-0003.mcap.partial",
    "shard-0007.summary.json",
    ".shard-0002.summary.json.tmp",
    SUMMARY_FILE,
)
"""Files of an earlier collection in the same directory (all the collector's)."""


def names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_force_removes_only_the_collectors_files_and_refuses_other_files(tmp_path):
    out = tmp_path / "data"
    out.mkdir()
    for name in OLD_FILES:
        (out / name).write_bytes(b"old")
    (out / "notes.txt").write_text("mine")
    (out / "images").mkdir()
    before = names(out)
    job = CollectJob(TINY, 1, 0, out)
    with pytest.raises(FileExistsError, match=r"did not write \(images, notes.txt\)"):
        collect(job, force=True, progress=False)
    assert names(out) == before
    (out / "notes.txt").unlink()
    (out / "images").rmdir()
    collect(job, force=True, progress=False)
    assert names(out) == [SUMMARY_FILE, "shard-0000.mcap", "shard-0000.summary.json"]


def cli_error(*args: str) -> str:
    """Run the command line, which must fail with exit code 2; its one line of stderr."""
    result = CliRunner().invoke(app, ["--attempts", "2", "--objects", "3", "-q", *args])
    assert result.exit_code == 2, (result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("under_a_file", "afile is a file"),
        ("in_proc", "/proc/sim_collect/raw"),
        ("other_files_with_force", "did not write (thesis.tex)"),
        ("force_and_resume", "pass one of them"),
    ],
)
def test_unusable_output_paths_give_a_one_line_error(tmp_path, case, message):
    afile = tmp_path / "afile"
    afile.write_text("x")
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("mine")
    args = {
        "under_a_file": ["--out", str(afile / "raw")],
        "in_proc": ["--out", "/proc/sim_collect/raw"],
        "other_files_with_force": ["--out", str(home), "--force"],
        "force_and_resume": ["--out", str(tmp_path / "raw"), "--force", "--resume"],
    }[case]
    assert message in cli_error(*args)
    assert (home / "thesis.tex").is_file()


def resume_job(out: Path, seed: int = 7, attempts: int = 3) -> CollectJob:
    """Shards of one attempt each."""
    return CollectJob(TINY, attempts, seed, out, shard_attempts=1)


def test_resume_completes_a_killed_runs_shards_as_an_uninterrupted_run_wrote_them(tmp_path):
    fresh = tmp_path / "fresh"
    collect(resume_job(fresh), progress=False)
    out = tmp_path / "killed"
    shutil.copytree(fresh, out)
    (out / SUMMARY_FILE).unlink()
    kept = (out / "shard-0000.mcap").stat().st_mtime_ns
    log_1 = out / "shard-0001.mcap"  # truncated: its log is shorter than its summary says
    log_1.write_bytes(log_1.read_bytes()[: log_1.stat().st_size // 2])
    log_2 = out / "shard-0002.mcap"  # in flight when killed: only a partial log
    log_2.with_name("shard-0002.mcap.partial").write_bytes(log_2.read_bytes()[:5000])
    log_2.unlink()
    (out / "shard-0002.summary.json").unlink()

    summary = collect(resume_job(out), resume=True, progress=False)

    assert summary.resumed_shards == 1 and summary.attempts == 3
    assert (out / "shard-0000.mcap").stat().st_mtime_ns == kept
    assert names(out) == names(fresh)
    for name in ("shard-0000.mcap", "shard-0001.mcap", "shard-0002.mcap"):
        assert comparable(msg.read_log(out / name)) == comparable(msg.read_log(fresh / name))
    resumed = json.loads((out / SUMMARY_FILE).read_text())
    uninterrupted = json.loads((fresh / SUMMARY_FILE).read_text())
    for key in ("attempts", "successes", "sim_time_s", "flagged_unstable", "log_megabytes"):
        assert resumed[key] == uninterrupted[key]


def test_resume_refuses_the_shards_of_another_job(tmp_path):
    out = tmp_path / "raw"
    collect(resume_job(out, attempts=1), progress=False)
    with pytest.raises(ValueError, match=r"has run\.seed 7, this job writes 8"):
        collect(resume_job(out, seed=8, attempts=1), resume=True, progress=False)
    with pytest.raises(ValueError, match=r"has cell_config\.num_objects 4, this job writes 3"):
        job = CollectJob(replace(TINY, num_objects=3), 1, 7, out, shard_attempts=1)
        collect(job, resume=True, progress=False)
    (out / "shard-0005.mcap.partial").write_bytes(b"")
    with pytest.raises(ValueError, match=r"shard-0005\.mcap\.partial is not a shard of this job"):
        collect(resume_job(out, attempts=1), resume=True, progress=False)


def session_processes(sid: int) -> set[int]:
    """Process ids of the live (not zombie) processes of session ``sid``, from /proc."""
    pids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            state, _, _, session = stat.read_text().rpartition(")")[2].split()[:4]
        except OSError:
            continue
        if int(session) == sid and state != "Z":
            pids.add(int(stat.parent.name))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_no_process_of_a_run_outlives_its_sigkilled_parent(tmp_path):
    out = tmp_path / "raw"
    command = [sys.executable, "-m", "sim_collect", "--attempts", "400", "--objects", "3"]
    command += ["--workers", "2", "--shard-attempts", "100", "--out", str(out), "-q"]
    parent = subprocess.Popen(command, start_new_session=True, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 600
        while len(list(out.glob("*.partial"))) < 2:  # both workers write a shard
            assert parent.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        assert len(session_processes(parent.pid)) >= 3
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        time.sleep(5)
        assert session_processes(parent.pid) == set()
    finally:
        for pid in session_processes(parent.pid):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
