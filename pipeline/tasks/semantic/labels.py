"""The contrastive label of semantic grasping: the pairs of eq. 5.12 (thesis section 5.5.1).

r'_o = 1 if the grasp window s^ and the object image s_o come from the same grasp measurement,
else 0. Every successful grasp i with an object image (``grasp_success``, not flagged
``"unstable"``, object columns of :mod:`pipeline.schema` set) gives one positive, its window
with its own object image (r'_o = 1), and ``negatives_per_positive`` negatives, its window with
the object images of other such grasps j drawn uniformly at random without replacement
(r'_o = 0), the "distribution of false temporal causality" of section 5.5.1. A row references
the window's tuple by ``index`` and the object image's tuple by ``object_index``; no images are
copied.

r'_o equals the object correspondence r_o only where all grasped objects differ in class: two
grasps of the same class give false negatives. The thesis mitigates this by augmenting the
object image (translate, rotate, mirror) in training, which is not part of the label.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipeline.config import load_config
from pipeline.exclusions import Exclusions
from pipeline.labels import flagged, read_label_tuples, read_labels, write_labels

KIND = "contrastive"
VERSION = "1.0"
POSITIVE = "positive"
NEGATIVE = "negative"

CONTRASTIVE_LABEL_SCHEMA = pa.schema(
    [
        pa.field("index", pa.int64(), nullable=False),
        pa.field("object_index", pa.int64(), nullable=False),
        pa.field("episode_index", pa.int64(), nullable=False),
        pa.field("primitive_index", pa.int32(), nullable=False),
        pa.field("reward", pa.float64(), nullable=False),
        pa.field("sample", pa.string(), nullable=False),
    ]
)
"""Columns of ``data/labels/contrastive.parquet``: ``index`` is the tuple row of the grasp
whose window and primitive are used (``episode_index`` is its episode, for splitting),
``object_index`` the tuple row whose object image is paired with it, ``reward`` r'_o of
eq. 5.12 (1.0 or 0.0), ``sample`` :data:`POSITIVE` or :data:`NEGATIVE`."""

TUPLE_COLUMNS = [
    "index",
    "episode_index",
    "primitive",
    "primitive_index",
    "grasp_success",
    "flags",
    "object_pixel_size_m",
]
"""The tuple columns the pairs are drawn from; ``object_pixel_size_m`` marks an object image
(the schema keeps the object columns null together), so no image is read."""


class ContrastiveLabelWarning(UserWarning):
    """Fewer negatives per positive than configured: too few grasps with object images."""


@dataclass(frozen=True)
class ContrastiveLabelConfig:
    """Params section ``label_contrastive``."""

    negatives_per_positive: int = 3
    """Negatives (window of grasp i, object image of another grasp) per positive."""
    seed: int = 0
    """Seed of the draw of the negatives' object images."""

    def __post_init__(self) -> None:
        for name in ("negatives_per_positive", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"label_contrastive {name} must be an integer >= 0, got {value!r}")

    @classmethod
    def from_dict(cls, d: dict) -> ContrastiveLabelConfig:
        return load_config(cls, d, "label_contrastive")


def _grasps_with_object_images(tuples: pa.Table) -> pl.DataFrame:
    """The successful, stable grasps that have an object image, sorted by ``index``."""
    frame = pl.from_arrow(tuples.select(TUPLE_COLUMNS))
    return frame.filter(
        pl.col("primitive").str.starts_with("grasp")
        & pl.col("grasp_success")
        & ~flagged()
        & pl.col("object_pixel_size_m").is_not_null()
    ).sort("index")


def _negatives_per_positive(grasps: int, config: ContrastiveLabelConfig) -> int:
    """The configured negatives per positive, capped (with a warning) at the other grasps."""
    if grasps == 0:
        raise ValueError(
            "no successful grasp with an object image in the tuples: semantic grasping needs "
            "logs whose results carry object_image_time_ns (docs/log_format.md)"
        )
    wanted = config.negatives_per_positive
    if wanted and grasps < 2:
        raise ValueError(
            f"{wanted} negatives per positive need at least 2 grasps with object images, "
            f"got {grasps}"
        )
    if wanted > grasps - 1:
        warnings.warn(
            f"label_contrastive: {wanted} negatives per positive asked for, but only "
            f"{grasps - 1} other grasps have object images: using {grasps - 1}",
            ContrastiveLabelWarning,
            stacklevel=3,
        )
    return min(wanted, grasps - 1)


def _object_positions(grasps: int, negatives: int, rng: np.random.Generator) -> np.ndarray:
    """(grasps, 1 + negatives) positions of the object images paired with each grasp: column 0
    the grasp itself, then ``negatives`` other grasps drawn uniformly without replacement."""
    positions = np.empty((grasps, 1 + negatives), np.int64)
    for i in range(grasps):
        others = rng.choice(grasps - 1, size=negatives, replace=False)
        positions[i] = [i, *(others + (others >= i))]  # skip position i itself
    return positions


def contrastive_labels(tuples: pa.Table, config: ContrastiveLabelConfig) -> pa.Table:
    """Tuple rows (at least :data:`TUPLE_COLUMNS`) -> a :data:`CONTRASTIVE_LABEL_SCHEMA` table.

    Rows follow the grasps' ``index``: each positive, then its negatives in the order drawn.
    The same tuples and config give the same table. ValueError without grasps that have an
    object image, or with negatives asked for and only one such grasp.
    """
    grasps = _grasps_with_object_images(tuples)
    negatives = _negatives_per_positive(grasps.height, config)
    positions = _object_positions(grasps.height, negatives, np.random.default_rng(config.seed))
    window = np.repeat(np.arange(grasps.height), 1 + negatives)
    paired = positions.reshape(-1)
    positive = paired == window
    index = grasps["index"].to_numpy()
    table = {
        "index": index[window],
        "object_index": index[paired],
        "episode_index": grasps["episode_index"].to_numpy()[window],
        "primitive_index": grasps["primitive_index"].to_numpy()[window],
        "reward": positive.astype(np.float64),
        "sample": np.where(positive, POSITIVE, NEGATIVE),
    }
    return pa.table(table, schema=CONTRASTIVE_LABEL_SCHEMA)


def label_contrastive(
    tuples_path: Path, config: ContrastiveLabelConfig, exclusions: Exclusions | None = None
) -> pa.Table:
    """The pairs of eq. 5.12 from the tuple file (or directory) at ``tuples_path``, without
    the episodes of ``exclusions`` (:mod:`pipeline.exclusions`)."""
    tuples, _ = read_label_tuples(tuples_path, TUPLE_COLUMNS, exclusions)
    return contrastive_labels(tuples, config)


def write_contrastive_labels(table: pa.Table, path: Path, config: ContrastiveLabelConfig) -> None:
    """Validate and write atomically; the options are stored in the file's metadata."""
    write_labels(table, path, CONTRASTIVE_LABEL_SCHEMA, KIND, VERSION, asdict(config))


def read_contrastive_labels(path: Path) -> pa.Table:
    """Read and validate ``data/labels/contrastive.parquet``."""
    return read_labels(path, CONTRASTIVE_LABEL_SCHEMA, KIND, VERSION)


def contrastive_summary(labels: pa.Table) -> dict:
    """Pairs, positives and negatives of a :data:`CONTRASTIVE_LABEL_SCHEMA` table."""
    positives = labels.column("sample").to_pylist().count(POSITIVE)
    return {
        "pairs": labels.num_rows,
        "positives": positives,
        "negatives": labels.num_rows - positives,
    }
