"""The command lines of convert: ``python -m pipeline.convert LOGS OUT`` for people, and the
DVC stage ``stages/convert.py``. Refusals are one line without a traceback; nothing is
written but the paths given."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.convert import main
from pipeline.geometry import NETWORK_PIXEL_SIZE_M
from pipeline.schema import read_tuples
from stages.convert import main as stage_main
from tests.pipeline.conftest import TINY_LOG_ATTEMPTS

ROOT = Path(__file__).resolve().parents[2]


def files_under(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def run_module(module: str, *args: object, cwd: Path) -> subprocess.CompletedProcess:
    """``python -m module args`` in ``cwd``, the project importable."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", module, *map(str, args)]
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def test_help_names_the_arguments_options_and_an_example(tmp_path):
    done = run_module("pipeline.convert", "--help", cwd=tmp_path)
    assert done.returncode == 0
    for text in ("LOGS", "OUT", "--report", "--skip-bad", "--skip-duplicates", "--force"):
        assert text in done.stdout
    assert "python -m pipeline.convert data/raw/r0 data/tuples/r0.parquet" in done.stdout


def test_converts_a_folder_and_writes_only_the_paths_given(tiny_log, tmp_path):
    shutil.copy(tiny_log, tmp_path / "shard-0000.mcap")
    done = run_module("pipeline.convert", ".", "t.parquet", "--report", "r.json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"rows                {TINY_LOG_ATTEMPTS}" in done.stdout
    assert files_under(tmp_path) == {"shard-0000.mcap", "t.parquet", "r.json"}
    assert json.loads((tmp_path / "r.json").read_text())["rows"] == TINY_LOG_ATTEMPTS
    assert read_tuples(tmp_path / "t.parquet").num_rows == TINY_LOG_ATTEMPTS


def test_a_foreign_file_is_one_line_without_a_traceback(tmp_path):
    (tmp_path / "photo.mcap").write_bytes(b"\xff\xd8\xff\xe0 a JPEG" * 50)
    done = run_module("pipeline.convert", "photo.mcap", "t.parquet", "-q", cwd=tmp_path)
    assert done.returncode == 1
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("convert: error: ") and "photo.mcap is not an MCAP" in done.stderr
    assert files_under(tmp_path) == {"photo.mcap"}


def test_skip_bad_lists_the_bad_files_in_the_report(tiny_log, tmp_path, capsys):
    shutil.copy(tiny_log, tmp_path / "good.mcap")
    (tmp_path / "bad.mcap").write_bytes(tiny_log.read_bytes()[:100])  # cut inside its header
    out, report = tmp_path / "t.parquet", tmp_path / "r.json"
    main([str(tmp_path), str(out), "--report", str(report), "--skip-bad", "-q"])
    bad = json.loads(report.read_text())["bad_files"]
    assert list(bad) == [f"{tmp_path.name}/bad.mcap"]
    printed = capsys.readouterr()
    assert f"left out            {tmp_path.name}/bad.mcap: " in printed.out
    assert "warning: convert: left out 1 of 2 logs that are not valid logs" in printed.err


def test_copies_of_a_shard_are_refused_or_skipped_with_a_warning(tiny_log, tmp_path, capsys):
    for name in ("a.mcap", "b.mcap"):
        shutil.copy(tiny_log, tmp_path / name)
    out = tmp_path / "t.parquet"
    with pytest.raises(SystemExit, match=r"^convert: error: .*b\.mcap: the same shard as"):
        main([str(tmp_path), str(out), "-q"])
    assert not out.exists()
    main([str(tmp_path), str(out), "-q", "--skip-duplicates"])
    assert read_tuples(out).num_rows == TINY_LOG_ATTEMPTS
    assert "logs that repeat a shard" in capsys.readouterr().err


def test_existing_outputs_are_kept_without_force(tiny_log, tmp_path):
    out = tmp_path / "t.parquet"
    out.write_text("a user's file")
    with pytest.raises(SystemExit) as refused:
        main([str(tiny_log), str(out), "-q"])
    assert refused.value.code == 2 and out.read_text() == "a user's file"
    main([str(tiny_log), str(out), "-q", "--force"])
    assert read_tuples(out).num_rows == TINY_LOG_ATTEMPTS


def params(tmp_path: Path) -> Path:
    path = tmp_path / "params.yaml"
    path.write_text(f"convert:\n  pixel_size_m: {NETWORK_PIXEL_SIZE_M}\n")
    return path


def test_stage_without_report_writes_nothing_but_its_output(tiny_log, tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    stage_main(["--params", str(params(tmp_path)), "--raw", str(tiny_log), "--out", "t.parquet"])
    assert files_under(work) == {"t.parquet"}


def test_stage_refuses_a_corrupt_log_in_one_line(tiny_log, tmp_path):
    data = bytearray(tiny_log.read_bytes())
    data[len(data) // 2] ^= 0x10
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw" / "shard-0000.mcap").write_bytes(data)
    argv = ["--params", params(tmp_path), "--raw", "raw", "--out", "t.parquet", "-q"]
    done = run_module("stages.convert", *argv, cwd=tmp_path)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("stages.convert: error: ") and done.stderr.count("\n") == 1
    assert "shard-0000.mcap: corrupt record" in done.stderr
    assert not (tmp_path / "t.parquet").exists()
