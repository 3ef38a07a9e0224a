"""A small real dataset for the viewer's tests: logs of the real collector, converted."""

from __future__ import annotations

from pathlib import Path

from pipeline.convert import convert_logs
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard

ATTEMPTS = 3
ROUNDS = (0, 1, 1)
"""The round of each log: the first two make the dataset, the third arrives later (live)."""


def collect_logs(folder: Path) -> list[Path]:
    """Three logs of ``ATTEMPTS`` random grasps each, one episode per log."""
    logs = []
    for index, round_index in enumerate(ROUNDS):
        path = folder / f"shard-{index:04d}.mcap"
        spec = ShardSpec(index, ATTEMPTS, seed=11 + index, path=path, round=round_index)
        run_shard(CellConfig(num_objects=3), spec)
        logs.append(path)
    return logs


def write_dataset(folder: Path, logs: list[Path]) -> tuple[Path, Path]:
    """The tuples of ``logs`` in ``folder/tuples/tuples.parquet`` and their grasp labels."""
    tuples = folder / "tuples" / "tuples.parquet"
    convert_logs(logs, tuples, progress=False)
    labels = folder / "labels" / "grasp.parquet"
    label_grasp(tuples, labels, GraspLabelConfig())
    return tuples, labels
