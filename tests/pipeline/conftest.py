"""Fixtures shared by the pipeline's tests."""

from pathlib import Path

import pytest

from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard

TINY_LOG_ATTEMPTS = 4


@pytest.fixture(scope="session")
def tiny_log(tmp_path_factory) -> Path:
    """A fresh log of the real collector: 4 grasp attempts, 3 objects, colour on, 16 KiB
    chunks (so that a cut keeps some of them). Read-only: copy it to change it."""
    path = tmp_path_factory.mktemp("tiny_log") / "shard-0000.mcap"
    spec = ShardSpec(index=0, attempts=TINY_LOG_ATTEMPTS, seed=7, path=path, chunk_bytes=16 << 10)
    run_shard(CellConfig(num_objects=3), spec)
    return path
