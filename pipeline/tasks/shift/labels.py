"""The shift label: eq. 5.10 from the grasp model applied before and after (thesis 5.4.1).

r_s = 1/2 (ceil(psi') - ceil(psi) + 1), where ceil(psi) and ceil(psi') are the grasp model's
highest grasp probability in a square window of side ``window_m`` (0.13 m, about 50 % larger
than the gripper) centred on the shift pose and turned by its angle, in the images before
and after the shift. A grasp counts as inside the window when its pose (x, y) is, over every
rotation and grasp primitive; only the grasps the controller may select count (inside the
bin mask, both open jaws inside the walls). r_s is 0.5 when the
shift changed nothing, above 0.5 when it made a grasp more likely.

Only shift primitives are labelled; attempts flagged ``unstable`` (physics reset) or
``objects_reset`` (objects that left the workspace were put back before the after-image) and
tuples without an after-image are left out. The grasp model runs through the deployable
controller (:class:`pipeline.controller.GraspController`), so retraining it relabels the
shifts. Besides the reward the label keeps both window maxima and the bin-wide maxima.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
from tqdm import tqdm

from pipeline.config import load_config
from pipeline.controller import GraspController, Inference
from pipeline.exclusions import Exclusions
from pipeline.geometry import (
    SHIFT_BIN_INNER_M,
    SHIFT_DIRECTIONS,
    SHIFT_WINDOW_M,
    BinGeometry,
    shift_primitive_name,
)
from pipeline.inference.backends import AUTO_BACKEND, BACKEND_CHOICES
from pipeline.labels import (
    ACTION_LABEL_FIELDS,
    flagged,
    read_label_tuples,
    read_labels,
    write_labels,
)
from pipeline.messages import EXCLUDED_FLAGS as UNTRUSTED_FLAGS
from pipeline.messages import FLAG_OBJECTS_RESET
from pipeline.schema import camera_of, decode_color_png, decode_depth_png

KIND = "shift"
VERSION = "1.0"

SHIFT_LABEL_SCHEMA = pa.schema(
    [
        *ACTION_LABEL_FIELDS,
        pa.field("grasp_before", pa.float64(), nullable=False),
        pa.field("grasp_after", pa.float64(), nullable=False),
        pa.field("bin_grasp_before", pa.float64(), nullable=False),
        pa.field("bin_grasp_after", pa.float64(), nullable=False),
    ]
)
"""Columns of ``data/labels/shift.parquet``: ``index`` is the tuple row, ``primitive_index``
the shift direction (``SHIFT_DIRECTIONS``), ``reward`` r_s of eq. 5.10, ``grasp_before`` /
``grasp_after`` the window maxima ceil(psi), ceil(psi'), ``bin_grasp_*`` the bin's maxima."""

TUPLE_COLUMNS = [
    "index",
    "episode_index",
    "round",
    "primitive",
    "primitive_index",
    "pose_x",
    "pose_y",
    "pose_a",
    "flags",
    "pixel_size_m",
    "camera_height_m",
    "image_width",
    "image_height",
    "depth_before",
    "color_before",
    "depth_after",
    "color_after",
]
EXCLUDED_FLAGS = (*UNTRUSTED_FLAGS, FLAG_OBJECTS_RESET)


@dataclass(frozen=True)
class ShiftLabelConfig:
    """Params section ``label_shift``."""

    window_m: float = SHIFT_WINDOW_M
    """Side of the square window about the shift pose (eq. 5.10)."""
    bin_inner_m: tuple[float, float, float] = SHIFT_BIN_INNER_M
    """Inner size of the bin the shifts were made in (the grasp mask keeps clear of its walls)."""
    backend: str = AUTO_BACKEND
    """Backend of the grasp model (``pipeline.inference.backends.BACKEND_CHOICES``; auto: by
    CPU)."""
    num_threads: int = 0
    """CPU threads of the grasp model; 0 keeps the default."""

    def __post_init__(self) -> None:
        if not self.window_m > 0:
            raise ValueError(f"label_shift window_m must be positive, got {self.window_m}")
        if self.backend not in BACKEND_CHOICES:
            raise ValueError(f"label_shift backend must be one of {list(BACKEND_CHOICES)}")
        if self.num_threads < 0:
            raise ValueError("label_shift num_threads must be >= 0")
        BinGeometry(*self.bin_inner_m)

    @classmethod
    def from_dict(cls, d: dict) -> ShiftLabelConfig:
        return load_config(cls, d, "label_shift")


def window_max(
    rewards: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    mask: np.ndarray,
    centre: tuple[float, float],
    angle: float,
    side_m: float,
) -> float:
    """Highest reward of the valid actions whose pose lies in a turned square window.

    rewards: (R, K, H', W') grasp probabilities; x, y: (R, H', W') bin-frame metres of each
    output; mask: (R, H', W') or (R, K, H', W') valid actions; the window of side ``side_m``
    is centred on ``centre`` and turned by ``angle`` (radians). 0 when no valid action lies
    inside.
    """
    dx, dy = x - centre[0], y - centre[1]
    cos, sin = np.cos(angle), np.sin(angle)
    half = side_m / 2
    inside = (np.abs(cos * dx + sin * dy) <= half) & (np.abs(-sin * dx + cos * dy) <= half)
    valid = np.broadcast_to(mask if mask.ndim == 4 else mask[:, None], rewards.shape)
    valid = valid & inside[:, None]
    if not valid.any():
        return 0.0
    return float(rewards[valid].max())


def shift_reward(grasp_before: float, grasp_after: float) -> float:
    """Eq. 5.10: r_s = (ceil(psi') - ceil(psi) + 1) / 2, in [0, 1]."""
    return 0.5 * (grasp_after - grasp_before + 1.0)


INFERENCE_CACHE_SIZE = 16
"""Grasp inferences kept by image: a shift's after image is mostly the next one's before image
(and an unchanged scene renders the same bytes), so 4000 shifts need ~3800 inferences, not 8000."""


class _GraspInferences:
    """The grasp model's inference per (image bytes, camera), with a small LRU cache."""

    def __init__(self, controller: GraspController, bin_geometry: BinGeometry) -> None:
        self.controller, self.bin_geometry = controller, bin_geometry
        self._cache: OrderedDict[tuple, Inference] = OrderedDict()

    def __call__(self, depth_png: bytes, color_png: bytes | None, camera) -> Inference:
        controller = self.controller
        if controller.needs_color and color_png is None:
            raise ValueError("the grasp model takes colour but a shift tuple has no colour image")
        colour_bytes = color_png if controller.needs_color else b""
        key = (hashlib.blake2b(depth_png + b"|" + colour_bytes).digest(), camera)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        color = decode_color_png(color_png) if controller.needs_color else None
        inference = controller.infer(decode_depth_png(depth_png), color, camera, self.bin_geometry)
        self._cache[key] = inference
        if len(self._cache) > INFERENCE_CACHE_SIZE:
            self._cache.popitem(last=False)
        return inference


def _labelled_rows(tuples: pa.Table) -> pl.DataFrame:
    """The shift tuples that can be labelled, sorted by ``index``."""
    frame = pl.from_arrow(tuples)
    rows = frame.filter(
        pl.col("primitive").str.starts_with("shift")
        & ~flagged(EXCLUDED_FLAGS)
        & pl.col("depth_after").is_not_null()
    ).sort("index")
    for name, index in zip(rows["primitive"], rows["primitive_index"], strict=True):
        if not 0 <= index < len(SHIFT_DIRECTIONS) or shift_primitive_name(index) != name:
            raise ValueError(
                f"shift tuple {name!r} has primitive_index {index}; expected the index of its "
                f"direction in {SHIFT_DIRECTIONS}"
            )
    return rows


def shift_labels(
    tuples: pa.Table, controller: GraspController, config: ShiftLabelConfig
) -> pa.Table:
    """Tuple rows (at least :data:`TUPLE_COLUMNS`) -> a :data:`SHIFT_LABEL_SCHEMA` table."""
    rows = _labelled_rows(tuples)
    infer = _GraspInferences(controller, BinGeometry(*config.bin_inner_m))
    grasps = controller.primitive_indices("grasp")
    records = []
    for row in tqdm(rows.iter_rows(named=True), total=rows.height, desc="label_shift"):
        camera = camera_of(row)
        centre, angle = (row["pose_x"], row["pose_y"]), row["pose_a"]
        maxima = []
        for when in ("before", "after"):
            inference = infer(row[f"depth_{when}"], row[f"color_{when}"], camera)
            window = window_max(
                inference.rewards[:, grasps],
                inference.x,
                inference.y,
                inference.valid[:, grasps],
                centre,
                angle,
                config.window_m,
            )
            maxima.append((window, controller.max_reward(inference, "grasp")))
        (before, bin_before), (after, bin_after) = maxima
        records.append(
            {
                "index": row["index"],
                "episode_index": row["episode_index"],
                "round": row["round"],
                "primitive_index": row["primitive_index"],
                "reward": shift_reward(before, after),
                "grasp_before": before,
                "grasp_after": after,
                "bin_grasp_before": bin_before,
                "bin_grasp_after": bin_after,
            }
        )
    if not records:
        return SHIFT_LABEL_SCHEMA.empty_table()
    return pa.Table.from_pylist(records, schema=SHIFT_LABEL_SCHEMA)


def write_shift_labels(table: pa.Table, path: Path, options: dict) -> None:
    """Validate and write atomically; ``options`` (config, grasp model id) go to the metadata."""
    write_labels(table, path, SHIFT_LABEL_SCHEMA, KIND, VERSION, options)


def read_shift_labels(path: Path) -> pa.Table:
    """Read and validate ``data/labels/shift.parquet``."""
    return read_labels(path, SHIFT_LABEL_SCHEMA, KIND, VERSION)


def label_shift(
    tuples_path: Path,
    grasp_model: Path,
    out_path: Path,
    config: ShiftLabelConfig,
    exclusions: Exclusions | None = None,
) -> dict:
    """Label every shift tuple of ``tuples_path`` outside ``exclusions`` (the viewer's list,
    :mod:`pipeline.exclusions`) with ``grasp_model``; returns a summary."""
    controller = GraspController.from_folder(
        grasp_model, backend=config.backend, num_threads=config.num_threads or None
    )
    tuples, excluded = read_label_tuples(tuples_path, TUPLE_COLUMNS, exclusions)
    labels = shift_labels(tuples, controller, config)
    options = {**asdict(config), "grasp_model_id": controller.manifest.model_id}
    write_shift_labels(labels, out_path, options)
    shifts = pl.from_arrow(tuples.select(["primitive"])).filter(
        pl.col("primitive").str.starts_with("shift")
    )
    rewards = labels.column("reward").to_numpy()
    return {
        "tuples": tuples.num_rows,
        "excluded_episode_rows": excluded,
        "shifts": shifts.height,
        "labels": labels.num_rows,
        "excluded": shifts.height - labels.num_rows,
        "mean_reward": float(rewards.mean()) if len(rewards) else 0.0,
        "std_reward": float(rewards.std()) if len(rewards) else 0.0,
        "improved_fraction": float((rewards > 0.5).mean()) if len(rewards) else 0.0,
        "grasp_model_id": controller.manifest.model_id,
    }
