"""The soak benchmark (benchmarks/soak.py): its physics monitor fires on what it claims to
catch, and a tiny run reports memory samples and no unflagged instability."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import sample_objects

SOAK = Path(__file__).parents[2] / "benchmarks" / "soak.py"


def load_soak():
    spec = importlib.util.spec_from_file_location("soak", SOAK)
    module = importlib.util.module_from_spec(spec)
    sys.modules["soak"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def soak():
    return load_soak()


@pytest.fixture
def watched_cell(soak):
    config = CellConfig(num_objects=2)
    cell = Cell(config, sample_objects(config.object_set, 2, np.random.default_rng(0)))
    cell.drop_objects(range(2), "bin_a", np.random.default_rng(0))
    monitor = soak.PhysicsMonitor()
    monitor._install(cell)
    monitor.attempts.append(soak.AttemptPhysics())
    yield cell, monitor
    cell.close()


def test_a_calm_bin_is_not_flagged(watched_cell):
    cell, monitor = watched_cell
    for _ in range(50):
        cell.step()
    assert monitor.attempts[-1].reasons(10.0) == []


def test_monitor_catches_a_fast_object(watched_cell):
    cell, monitor = watched_cell
    dof = cell._object_dof[0]
    cell.data.qvel[dof : dof + 3] = [0.0, 0.0, 40.0]
    cell.step()
    reasons = monitor.attempts[-1].reasons(10.0)
    assert len(reasons) == 1 and reasons[0].startswith("object at 3")


def test_monitor_catches_an_object_sinking_through_the_table(watched_cell):
    cell, monitor = watched_cell
    adr, dof = cell._object_qpos[0], cell._object_dof[0]
    cell.data.qpos[adr : adr + 3] = [0.3, 0.0, 0.01]  # on the table beside the bins
    cell.step()
    cell.data.qpos[adr + 2] = -0.004  # as if the table let it through
    cell.data.qvel[dof : dof + 3] = [0.0, 0.0, -1.0]
    cell.step()
    assert "object through the table" in monitor.attempts[-1].reasons(10.0)


def test_an_object_over_the_tables_edge_falls_off_it_and_not_through_it(watched_cell, soak):
    cell, monitor = watched_cell
    adr, dof = cell._object_qpos[0], cell._object_dof[0]
    edge_x = soak.TABLE_HALF_SIZE_M[0] + 0.08
    cell.data.qpos[adr : adr + 3] = [edge_x, 0.0, 0.03]  # past the edge, about to drop
    cell.data.qvel[dof : dof + 3] = [0.5, 0.0, -0.5]
    cell.step()
    for _ in range(1000):  # 2 s of free fall below the table: faster than --max-speed
        cell.step()
    attempt = monitor.attempts[-1]
    assert attempt.left_table and not attempt.through_table
    assert attempt.reasons(10.0) == []


def test_monitor_catches_a_non_finite_state(watched_cell):
    cell, monitor = watched_cell
    cell.step()
    cell.data.qvel[cell._object_dof[1]] = np.nan
    cell.step()  # MuJoCo warns, resets the data (finite again) and restarts its clock
    assert "non-finite state (or reset by MuJoCo)" in monitor.attempts[-1].reasons(10.0)


def test_tiny_soak_reports_memory_and_no_unflagged_instability(tmp_path):
    out = tmp_path / "soak.json"
    command = [sys.executable, str(SOAK), "--attempts", "4", "--every", "2", "--objects", "4"]
    run = subprocess.run([*command, "--json", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    figures = json.loads(out.read_text())
    assert figures["attempts"] == 4
    assert [s["attempts"] for s in figures["memory"]] == [2, 4]
    assert all(s["peak_rss_mb"] >= s["rss_mb"] > 0 for s in figures["memory"])
    assert figures["unflagged_instabilities"] == figures["unflagged_losses"] == 0
    assert run.stdout.strip().splitlines()[-2:] == [
        "unflagged_instabilities=0",
        "unflagged_losses=0",
    ]
