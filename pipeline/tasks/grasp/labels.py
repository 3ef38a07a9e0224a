"""The grasp label: the binary reward of eq. 5.1 per grasp action (thesis section 5.1.1).

``r = 1`` if the grasp succeeded until filing (the object was still held above the other bin),
else 0. With ``collision_as_failure`` (section 5.3.3, "collisions as failures"; off by
default, as planar grasping in section 5.1 uses eq. 5.1 alone) a grasp whose approach was
stopped by the force sensor counts as a failure even when an object ended up in the gripper,
so the network learns to avoid collisions. Section 5.3.3 also keeps the pose just above the
collision as an extra successful sample; that part is not implemented (the planar network
does not take z as an input).

Only grasp primitives (``primitive`` starting with ``"grasp"``) are labelled; attempts flagged
``"unstable"`` (the simulator reset its physics during them) are left out, as their outcome
cannot be trusted, and so are the episodes of the exclusion list (:mod:`pipeline.exclusions`).
One row per labelled tuple, sorted by ``index``; no images are copied.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import polars as pl
import pyarrow as pa

from pipeline.config import load_config
from pipeline.exclusions import Exclusions
from pipeline.labels import (
    ACTION_LABEL_FIELDS,
    flagged,
    read_label_tuples,
    read_labels,
    write_labels,
)

KIND = "grasp"
VERSION = "1.0"

GRASP_LABEL_SCHEMA = pa.schema(ACTION_LABEL_FIELDS)
"""Columns of ``data/labels/grasp.parquet``: ``index`` is the tuple row, ``reward`` 0.0 or 1.0."""

TUPLE_COLUMNS = [
    "index",
    "episode_index",
    "round",
    "primitive",
    "primitive_index",
    "grasp_success",
    "collision",
    "flags",
]
"""The tuple columns the label is computed from (no images are read)."""


@dataclass(frozen=True)
class GraspLabelConfig:
    """Params section ``label_grasp``."""

    collision_as_failure: bool = False
    """A grasp whose approach was force-stopped is a failure (section 5.3.3)."""

    def __post_init__(self) -> None:
        if not isinstance(self.collision_as_failure, bool):
            raise ValueError(
                f"collision_as_failure must be a bool, got {self.collision_as_failure}"
            )

    @classmethod
    def from_dict(cls, d: dict) -> GraspLabelConfig:
        return load_config(cls, d, "label_grasp")


def grasp_labels(tuples: pa.Table, config: GraspLabelConfig) -> pa.Table:
    """Tuple rows (at least :data:`TUPLE_COLUMNS`) -> a :data:`GRASP_LABEL_SCHEMA` table."""
    frame = pl.from_arrow(tuples.select(TUPLE_COLUMNS))
    success = pl.col("grasp_success")
    if config.collision_as_failure:
        success = success & ~pl.col("collision")
    labels = (
        frame.filter(pl.col("primitive").str.starts_with("grasp") & ~flagged())
        .with_columns(reward=success.cast(pl.Float64))
        .select(GRASP_LABEL_SCHEMA.names)
        .sort("index")
    )
    if (labels["primitive_index"] < 0).any():
        raise ValueError("grasp tuples with a negative primitive_index")
    return labels.to_arrow().cast(GRASP_LABEL_SCHEMA)


def write_grasp_labels(table: pa.Table, path: Path, config: GraspLabelConfig) -> None:
    """Validate and write atomically; the options are stored in the file's metadata."""
    write_labels(table, path, GRASP_LABEL_SCHEMA, KIND, VERSION, asdict(config))


def read_grasp_labels(path: Path) -> pa.Table:
    """Read and validate ``data/labels/grasp.parquet``."""
    return read_labels(path, GRASP_LABEL_SCHEMA, KIND, VERSION)


def label_grasp(
    tuples_path: Path,
    out_path: Path,
    config: GraspLabelConfig,
    exclusions: Exclusions | None = None,
) -> dict:
    """Label every grasp tuple of ``tuples_path`` outside ``exclusions`` and write
    ``out_path``; returns a summary."""
    tuples, excluded = read_label_tuples(tuples_path, TUPLE_COLUMNS, exclusions)
    labels = grasp_labels(tuples, config)
    write_grasp_labels(labels, out_path, config)
    grasps = pl.from_arrow(tuples).filter(pl.col("primitive").str.starts_with("grasp"))
    stable = grasps.filter(~flagged())
    rewards = labels.column("reward").to_numpy()
    return {
        "tuples": tuples.num_rows,
        "excluded_episode_rows": excluded,
        "grasps": grasps.height,
        "excluded_flagged": grasps.height - stable.height,
        "labels": labels.num_rows,
        "successes": int(rewards.sum()),
        "collisions": int(stable["collision"].sum()),
        "success_rate": float(rewards.mean()) if len(rewards) else 0.0,
    }
