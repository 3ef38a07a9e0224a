"""What a trained model was built from: the code revision and a hash of its training data."""

from __future__ import annotations

import hashlib
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa


def code_revision() -> str:
    """The git commit of the code (with ``-dirty`` if modified), or ``unknown``."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--abbrev=12"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev or "unknown"


class DataHasher:
    """SHA-256 over tables' columns and byte strings, in the order they are added."""

    def __init__(self) -> None:
        self._digest = hashlib.sha256()

    def add_table(self, table: pa.Table) -> None:
        """Column names and values of a table of fixed-width, non-null columns."""
        for name in table.column_names:
            self._digest.update(name.encode())
            self._digest.update(np.ascontiguousarray(table.column(name).to_numpy()).tobytes())

    def add_bytes(self, data: bytes | None) -> None:
        self._digest.update(len(data or b"").to_bytes(8, "little"))
        self._digest.update(data or b"")

    def hexdigest(self) -> str:
        """The first 16 hex digits."""
        return self._digest.hexdigest()[:16]
