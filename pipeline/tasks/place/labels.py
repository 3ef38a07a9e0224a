"""The NCE samples of one-shot imitation learning for pick-and-place (thesis section 6.4).

The place reward r_p = p(C = 1 | s^, s^_grasp, s^_place) is learned by noise contrastive
estimation: a classifier tells real pick-and-place outcomes (C = 1) from a designed noise
distribution (C = 0). One sample is a grasp window (the grasp row's ``depth_before`` at its
pose and primitive) and a *pair* of place-scene images, both cropped at one place pose; the
place NN sees the pair stacked on channels. No image is copied: a sample references the grasp
row (``grasp_index``), the row whose pose centres the place windows (``place_index``) and the
rows and image columns of the pair (``before_index``/``before_column``,
``after_index``/``after_column``; the colour columns follow from the depth ones, see
:data:`COLOR_COLUMNS`).

A place row i is *eligible* when it is a ``place`` with a ``grasp_index`` whose grasp row
succeeded (``grasp_success``), it has a result image (``depth_after``), and neither it nor its
grasp row is flagged ``"unstable"``. Each eligible row i gives, with its own grasp window:

- ``hindsight`` (C = 1): the measured pair (i ``depth_before``, i ``depth_after``).
- ``further_hindsight`` (C = 1): (i ``depth_before``, k ``depth_after``) for the eligible
  places k that put further objects into the same bin 1 <= n <= ``further_hindsight_steps``
  places after i (Fig. 6.3). n counts the episode's places into i's scene; the run ends at the
  first other action (grasp, shift) in that scene, since then the bin may have lost objects
  and k's result no longer shows i's.
- ``foresight_identical`` (C = 0): the same image twice, i ``depth_before`` or i
  ``depth_after`` (negative foresight, chosen uniformly by the seeded generator).
- ``foresight_reversed`` (C = 0): the measured pair in the wrong temporal order
  (i ``depth_after``, i ``depth_before``).
- ``augmented_hindsight`` (C = 0): ``augmented_per_place`` copies of the hindsight pair with
  the place pose jiggled, see below, then ``coarse_per_place`` copies jiggled in a wider box.
- ``goal`` (C = 0): (i ``depth_before``, i ``goal_depth``) where the place had a goal image.
  Confident learning removes these in training once predicted real (section 6.7.1), which is
  not part of the label.
- ``other_hindsight`` (C = 0): the hindsight pair and place pose of ``other_per_place`` other
  eligible rows j != i, drawn uniformly without replacement: mostly mismatching objects.

Jiggle convention: ``jiggle_x_m``, ``jiggle_y_m`` and ``jiggle_a_rad`` offset the place pose
(x, y, a) of ``place_index`` in its own frame, local x/y along the rotated window axes, then the
rotation: (x + cos(a) jx - sin(a) jy, y + sin(a) jx + cos(a) jy, a + ja), as
``pipeline.tasks.place.training.place_window_poses`` composes them. The jiggled pose applies to
*both* windows of the pair: the pair stays the real (before, result) of the place, but seen at
a place pose that was not executed, so the result no longer follows from the grasp and the
place: a negative. Offsets are uniform in +-``jiggle_max_m`` per axis and +-``jiggle_max_rad``
(the coarse copies: +-``coarse_jiggle_max_m``, +-``coarse_jiggle_max_rad``), redrawn until
they move the window by at least 1 mm or 3 degrees (section 6.4, which sets no largest
jiggle). They are 0 for every other kind.

Why two boxes: with fine jiggles alone (<= 10 mm, the window is 100 mm) no negative shows the
placed object half in the window or turned by more than 20 degrees, and a model trained so
put its argmax a median 23-50 mm from the executed place on the validation places of the default
repro (the offline place error of :mod:`pipeline.tasks.place.place_error`).

Sample rows follow the eligible place rows sorted by (``episode_index``, ``index``), and for
each row the kinds in :data:`KINDS` order. ``episode_index`` is that of the anchor row i (for
the split by episode); for ``other_hindsight`` the place images come from j, possibly of
another episode. The generator draws, in this order, the identical images, the jiggles and
the other rows, then the coarse jiggles (so ``coarse_per_place: 0`` draws what it did before
they existed), and the same tuples and config give the same table.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.config import load_config
from pipeline.exclusions import KEY_COLUMNS, Exclusions, drop_excluded
from pipeline.labels import flagged, read_labels, write_labels
from pipeline.schema import read_tuples

KIND = "hindsight"
VERSION = "1.0"
PLACE_PRIMITIVE = "place"

HINDSIGHT = "hindsight"
FURTHER_HINDSIGHT = "further_hindsight"
FORESIGHT_IDENTICAL = "foresight_identical"
FORESIGHT_REVERSED = "foresight_reversed"
AUGMENTED_HINDSIGHT = "augmented_hindsight"
GOAL = "goal"
OTHER_HINDSIGHT = "other_hindsight"
KINDS = (
    HINDSIGHT,
    FURTHER_HINDSIGHT,
    FORESIGHT_IDENTICAL,
    FORESIGHT_REVERSED,
    AUGMENTED_HINDSIGHT,
    GOAL,
    OTHER_HINDSIGHT,
)
"""The sample kinds of section 6.4, in the order of the rows of one place."""
POSITIVE_KINDS = (HINDSIGHT, FURTHER_HINDSIGHT)
"""Kinds of the data distribution (label 1.0); every other kind is noise (label 0.0)."""

COLOR_COLUMNS = {
    "depth_before": "color_before",
    "depth_after": "color_after",
    "goal_depth": "goal_color",
}
"""The colour column that goes with each depth column of a pair (for RGBD inputs)."""

MIN_JIGGLE_M = 0.001
"""A jiggle moves the window by at least this distance or :data:`MIN_JIGGLE_RAD`."""
MIN_JIGGLE_RAD = math.radians(3.0)

HINDSIGHT_LABEL_SCHEMA = pa.schema(
    [
        pa.field("sample_index", pa.int64(), nullable=False),
        pa.field("kind", pa.string(), nullable=False),
        pa.field("label", pa.float64(), nullable=False),
        pa.field("grasp_index", pa.int64(), nullable=False),
        pa.field("place_index", pa.int64(), nullable=False),
        pa.field("before_index", pa.int64(), nullable=False),
        pa.field("before_column", pa.string(), nullable=False),
        pa.field("after_index", pa.int64(), nullable=False),
        pa.field("after_column", pa.string(), nullable=False),
        pa.field("jiggle_x_m", pa.float64(), nullable=False),
        pa.field("jiggle_y_m", pa.float64(), nullable=False),
        pa.field("jiggle_a_rad", pa.float64(), nullable=False),
        pa.field("episode_index", pa.int64(), nullable=False),
    ]
)
"""Columns of ``data/labels/hindsight.parquet``, one row per NCE sample: ``sample_index``
0..n-1, ``kind`` one of :data:`KINDS`, ``label`` C (1.0 or 0.0), the tuple ``index`` of the
grasp row (grasp window), of the place row whose pose centres the place windows, and of the
rows and depth columns of the pair's first and second image, the jiggle of the place pose
(metres, metres, radians; module docstring) and the anchor place row's ``episode_index``."""

TUPLE_COLUMNS = [
    "index",
    "episode_index",
    "primitive",
    "scene",
    "flags",
    "grasp_success",
    "grasp_index",
]
"""The tuple columns the samples are drawn from, besides the null masks of
:data:`PRESENCE_COLUMNS`."""
PRESENCE_COLUMNS = ["depth_after", "goal_depth"]
"""Image columns of which only the null mask is used (a result image, a goal image)."""


class HindsightLabelWarning(UserWarning):
    """Fewer other-hindsight samples per place than configured: too few eligible places."""


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_length(value: object) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and value >= 0
    )


@dataclass(frozen=True)
class HindsightLabelConfig:
    """Params section ``label_hindsight``."""

    further_hindsight_steps: int = 3
    """t_bin: later places into the same bin whose result is a further hindsight positive."""
    augmented_per_place: int = 2
    """Jiggled copies of the hindsight pair per place (negatives)."""
    other_per_place: int = 1
    """Pairs of other places per place (negatives), drawn without replacement."""
    jiggle_max_m: float = 0.01
    """Largest jiggle along each local axis of the place window, metres."""
    jiggle_max_rad: float = 0.35
    """Largest jiggle of the place window's rotation, radians."""
    coarse_per_place: int = 0
    """Further jiggled copies per place (negatives) drawn from the wider box of
    ``coarse_jiggle_max_m`` and ``coarse_jiggle_max_rad``: windows that show part of the
    placed object, or the object turned, which the fine jiggles never reach."""
    coarse_jiggle_max_m: float = 0.05
    """Largest coarse jiggle along each local axis of the place window, metres."""
    coarse_jiggle_max_rad: float = math.pi / 2
    """Largest coarse jiggle of the place window's rotation, radians."""
    seed: int = 0
    """Seed of the identical-image choice, the jiggles and the other places."""

    def __post_init__(self) -> None:
        counts = (
            "further_hindsight_steps",
            "augmented_per_place",
            "coarse_per_place",
            "other_per_place",
            "seed",
        )
        for name in counts:
            value = getattr(self, name)
            if not _is_count(value):
                raise ValueError(f"label_hindsight {name} must be an integer >= 0, got {value!r}")
        self._check_box("jiggle_max_m", "jiggle_max_rad", self.augmented_per_place)
        self._check_box("coarse_jiggle_max_m", "coarse_jiggle_max_rad", self.coarse_per_place)

    def _check_box(self, max_m: str, max_rad: str, copies: int) -> None:
        """ValueError unless the fields ``max_m`` and ``max_rad`` bound a jiggle box that
        ``copies`` > 0 jiggles can be drawn from (:data:`MIN_JIGGLE_M`, :data:`MIN_JIGGLE_RAD`)."""
        metres, radians = getattr(self, max_m), getattr(self, max_rad)
        for name, value in ((max_m, metres), (max_rad, radians)):
            if not _is_length(value):
                raise ValueError(f"label_hindsight {name} must be a number >= 0, got {value!r}")
        if radians > math.pi:
            raise ValueError(f"label_hindsight {max_rad} must be <= pi, got {radians!r}")
        if copies and not (metres >= MIN_JIGGLE_M or radians >= 2 * MIN_JIGGLE_RAD):
            raise ValueError(
                f"label_hindsight jiggles must reach the minimum of {MIN_JIGGLE_M} m or "
                f"{math.degrees(MIN_JIGGLE_RAD):.0f} deg often: need {max_m} >= "
                f"{MIN_JIGGLE_M} or {max_rad} >= {2 * MIN_JIGGLE_RAD:.4f}, got "
                f"{metres!r} m and {radians!r} rad"
            )

    @classmethod
    def from_dict(cls, d: dict) -> HindsightLabelConfig:
        return load_config(cls, d, "label_hindsight")


def _as_frame(rows: pl.DataFrame | pa.Table) -> pl.DataFrame:
    """The needed columns as polars, the image columns replaced by boolean presence."""
    frame = rows if isinstance(rows, pl.DataFrame) else pl.from_arrow(rows)
    missing = [c for c in TUPLE_COLUMNS + PRESENCE_COLUMNS if c not in frame.columns]
    if missing:
        raise ValueError(f"hindsight labels need the tuple columns: {', '.join(missing)}")
    return frame.select(
        *TUPLE_COLUMNS,
        *(pl.col(c).is_not_null().alias(f"has_{c}") for c in PRESENCE_COLUMNS),
    ).sort("episode_index", "index")


def _place_rows(frame: pl.DataFrame) -> pl.DataFrame:
    """Every place row (sorted by episode and index) with its grasp's outcome and ``eligible``.

    ValueError where a ``grasp_index`` does not name a grasp row of the tuples.
    """
    grasps = frame.select(
        pl.col("index").alias("grasp_index"),
        pl.col("primitive").alias("grasp_primitive"),
        pl.col("grasp_success").alias("grasp_succeeded"),
        pl.col("flags").alias("grasp_flags"),
    )
    places = frame.filter(pl.col("primitive") == PLACE_PRIMITIVE).join(
        grasps, on="grasp_index", how="left", maintain_order="left"
    )
    bad = places.filter(
        pl.col("grasp_index").is_not_null()
        & ~pl.col("grasp_primitive").str.starts_with("grasp").fill_null(False)
    )
    if bad.height:
        raise ValueError(
            f"place rows {bad['index'].head(5).to_list()} have a grasp_index that names no "
            f"grasp row of the tuples ({bad['grasp_index'].head(5).to_list()})"
        )
    return places.with_columns(
        eligible=(
            pl.col("grasp_index").is_not_null()
            & pl.col("grasp_succeeded").fill_null(False)
            & pl.col("has_depth_after")
            & ~flagged()
            & ~flagged(column="grasp_flags").fill_null(False)
        )
    )


def _further_pairs(frame: pl.DataFrame, eligible: np.ndarray, steps: int) -> np.ndarray:
    """(M, 2) positions (among the eligible places) of the pairs (i, k) of further hindsight.

    ``frame`` is every tuple row sorted by (episode, index), ``eligible`` the flag of each of
    its place rows in that order. k is the n-th later place (1 <= n <= steps) of i's episode
    into i's scene, with no other action (grasp, shift) in that scene since i.
    """
    places = (
        frame.with_columns(
            # actions other than places so far in the row's scene, in frame order
            acted=(pl.col("primitive") != PLACE_PRIMITIVE).cum_sum().over("scene"),
        )
        .filter(pl.col("primitive") == PLACE_PRIMITIVE)
        .with_columns(
            eligible=pl.Series(eligible),
            position=pl.Series(np.cumsum(eligible) - 1),
        )
        .sort("episode_index", "scene", maintain_order=True)  # runs of one bin in time order
    )
    episode, scene, acted = (places[c].to_numpy() for c in ("episode_index", "scene", "acted"))
    continues = (
        (episode[1:] == episode[:-1]) & (scene[1:] == scene[:-1]) & (acted[1:] == acted[:-1])
    )
    run = np.concatenate([[0], np.cumsum(~continues)])
    ok_place, position = places["eligible"].to_numpy(), places["position"].to_numpy()
    pairs = [np.empty((0, 2), np.int64)]
    for n in range(1, steps + 1):
        i = np.arange(len(run) - n)
        k = i + n
        ok = ok_place[i] & ok_place[k] & (run[i] == run[k])
        pairs.append(np.stack([position[i[ok]], position[k[ok]]], axis=1))
    pairs = np.concatenate(pairs)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _jiggles(count: int, max_m: float, max_rad: float, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) jiggles (x m, y m, a rad), uniform in +-``max_m`` per axis and +-``max_rad``
    and redrawn until they move by at least :data:`MIN_JIGGLE_M` or :data:`MIN_JIGGLE_RAD`."""
    scale = np.array([max_m, max_m, max_rad])
    jiggles = np.empty((count, 3))
    todo = np.arange(count)
    while todo.size:
        draw = rng.uniform(-1.0, 1.0, (todo.size, 3)) * scale
        ok = (np.hypot(draw[:, 0], draw[:, 1]) >= MIN_JIGGLE_M) | (
            np.abs(draw[:, 2]) >= MIN_JIGGLE_RAD
        )
        jiggles[todo[ok]] = draw[ok]
        todo = todo[~ok]
    return jiggles


def _others(count: int, per_place: int, rng: np.random.Generator) -> np.ndarray:
    """(count, per_place) other positions j != i for each position i, without replacement."""
    others = np.empty((count, per_place), np.int64)
    for i in range(count):
        drawn = rng.choice(count - 1, size=per_place, replace=False)
        others[i] = drawn + (drawn >= i)  # skip i itself
    return others


def _other_per_place(eligible: int, config: HindsightLabelConfig) -> int:
    """The configured other places per place, capped (with a warning) at the other places."""
    wanted = config.other_per_place
    if wanted > eligible - 1:
        warnings.warn(
            f"label_hindsight: {wanted} other-hindsight samples per place asked for, but only "
            f"{eligible - 1} other eligible places: using {eligible - 1}",
            HindsightLabelWarning,
            stacklevel=3,
        )
    return min(wanted, eligible - 1)


def _part(
    kind: str,
    anchor: np.ndarray,
    before: np.ndarray,
    before_column: str | np.ndarray,
    after: np.ndarray,
    after_column: str | np.ndarray,
    jiggles: np.ndarray | None = None,
) -> pl.DataFrame:
    """The samples of one kind: positions (among the eligible places) of the anchor i, of the
    rows of the pair's images and their columns; the place pose is that of the pair's first
    image's row (i, or j for other hindsight)."""
    n = len(anchor)
    jiggles = np.zeros((n, 3)) if jiggles is None else jiggles
    return pl.DataFrame(
        {
            "anchor": anchor.astype(np.int64),
            "rank": np.full(n, KINDS.index(kind), np.int64),
            "kind": np.full(n, kind),
            "before": before.astype(np.int64),
            "before_column": np.broadcast_to(before_column, n).astype(str),
            "after": after.astype(np.int64),
            "after_column": np.broadcast_to(after_column, n).astype(str),
            "jiggle_x_m": jiggles[:, 0],
            "jiggle_y_m": jiggles[:, 1],
            "jiggle_a_rad": jiggles[:, 2],
        }
    )


def hindsight_samples(rows: pl.DataFrame | pa.Table, config: HindsightLabelConfig) -> pa.Table:
    """Tuple rows -> a :data:`HINDSIGHT_LABEL_SCHEMA` table of the NCE samples of section 6.4.

    ``rows`` holds at least :data:`TUPLE_COLUMNS` and :data:`PRESENCE_COLUMNS` (only their
    nulls matter) of every row, grasp rows included. ValueError without an eligible place row,
    or with a ``grasp_index`` that names no grasp row.
    """
    frame = _as_frame(rows)
    places = _place_rows(frame)
    eligible = places.filter(pl.col("eligible"))
    count = eligible.height
    if count == 0:
        raise ValueError(
            f"no eligible place row among {places.height} place rows of {frame.height} tuples: "
            "hindsight labels need place rows with a grasp_index whose grasp succeeded, a "
            "depth_after image and no 'unstable' flag"
        )
    rng = np.random.default_rng(config.seed)
    own = np.arange(count)
    further = _further_pairs(frame, places["eligible"].to_numpy(), config.further_hindsight_steps)
    i, k = further[:, 0], further[:, 1]
    same = np.where(rng.integers(0, 2, count) == 0, "depth_before", "depth_after")
    copies = np.repeat(own, config.augmented_per_place)
    jiggles = _jiggles(len(copies), config.jiggle_max_m, config.jiggle_max_rad, rng)
    goal = own[eligible["has_goal_depth"].to_numpy()]
    per_place = _other_per_place(count, config)
    j = _others(count, per_place, rng).reshape(-1)
    coarse = np.repeat(own, config.coarse_per_place)
    coarse_jiggles = _jiggles(
        len(coarse), config.coarse_jiggle_max_m, config.coarse_jiggle_max_rad, rng
    )
    samples = pl.concat(
        [
            _part(HINDSIGHT, own, own, "depth_before", own, "depth_after"),
            _part(FURTHER_HINDSIGHT, i, i, "depth_before", k, "depth_after"),
            _part(FORESIGHT_IDENTICAL, own, own, same, own, same),
            _part(FORESIGHT_REVERSED, own, own, "depth_after", own, "depth_before"),
            _part(
                AUGMENTED_HINDSIGHT, copies, copies, "depth_before", copies, "depth_after", jiggles
            ),
            _part(
                AUGMENTED_HINDSIGHT,
                coarse,
                coarse,
                "depth_before",
                coarse,
                "depth_after",
                coarse_jiggles,
            ),
            _part(GOAL, goal, goal, "depth_before", goal, "goal_depth"),
            _part(OTHER_HINDSIGHT, np.repeat(own, per_place), j, "depth_before", j, "depth_after"),
        ]
    ).sort("anchor", "rank", maintain_order=True)  # keeps the order drawn within a kind
    index = eligible["index"].to_numpy()
    anchor = samples["anchor"].to_numpy()
    table = {
        "sample_index": np.arange(samples.height),
        "kind": samples["kind"].to_numpy(),
        "label": samples["kind"].is_in(POSITIVE_KINDS).cast(pl.Float64).to_numpy(),
        "grasp_index": eligible["grasp_index"].to_numpy()[anchor],
        "place_index": index[samples["before"].to_numpy()],  # the first image's row: i or j
        "before_index": index[samples["before"].to_numpy()],
        "before_column": samples["before_column"].to_numpy(),
        "after_index": index[samples["after"].to_numpy()],
        "after_column": samples["after_column"].to_numpy(),
        "jiggle_x_m": samples["jiggle_x_m"].to_numpy(),
        "jiggle_y_m": samples["jiggle_y_m"].to_numpy(),
        "jiggle_a_rad": samples["jiggle_a_rad"].to_numpy(),
        "episode_index": eligible["episode_index"].to_numpy()[anchor],
    }
    return pa.table(table, schema=HINDSIGHT_LABEL_SCHEMA)


def hindsight_summary(labels: pa.Table) -> dict:
    """Samples, positives, negatives and the count of each kind of a label table."""
    kinds = labels.column("kind").to_pylist()
    positives = int(pc.sum(labels.column("label")).as_py() or 0)
    return {
        "samples": labels.num_rows,
        "positives": positives,
        "negatives": labels.num_rows - positives,
        **{kind: kinds.count(kind) for kind in KINDS},
    }


def _present(path: Path, column: str) -> pa.ChunkedArray:
    """``column`` of the tuples at ``path`` as empty bytes where set, null where not: one image
    column in memory at a time, dropped once its null mask is taken."""
    values = read_tuples(path, columns=[column]).column(column)
    return pc.if_else(pc.is_null(values), pa.scalar(None, pa.binary()), pa.scalar(b"", pa.binary()))


def write_hindsight_labels(table: pa.Table, path: Path, config: HindsightLabelConfig) -> None:
    """Validate and write atomically; the options are stored in the file's metadata."""
    write_labels(table, path, HINDSIGHT_LABEL_SCHEMA, KIND, VERSION, asdict(config))


def read_hindsight_labels(path: Path) -> pa.Table:
    """Read and validate ``data/labels/hindsight.parquet``."""
    return read_labels(path, HINDSIGHT_LABEL_SCHEMA, KIND, VERSION)


def label_hindsight(
    tuples_path: Path,
    out_path: Path,
    config: HindsightLabelConfig,
    exclusions: Exclusions | None = None,
) -> dict:
    """The samples of the tuple file (or folder) ``tuples_path`` without the episodes of
    ``exclusions`` (:mod:`pipeline.exclusions`), written to ``out_path``.

    Reads no image bytes beyond one image column at a time for its null mask. Returns
    :func:`hindsight_summary` with the tuple, place and eligible place counts first.
    """
    keys = [c for c in KEY_COLUMNS if c not in TUPLE_COLUMNS]
    tuples = read_tuples(tuples_path, columns=[*TUPLE_COLUMNS, *keys])
    for column in PRESENCE_COLUMNS:
        tuples = tuples.append_column(column, _present(tuples_path, column))
    read = tuples.num_rows
    tuples = drop_excluded(tuples, exclusions or Exclusions()).drop_columns(keys)
    labels = hindsight_samples(tuples, config)
    write_hindsight_labels(labels, out_path, config)
    places = _place_rows(_as_frame(tuples))
    return {
        "tuples": tuples.num_rows,
        "excluded_episode_rows": read - tuples.num_rows,
        "place_rows": places.height,
        "eligible_places": int(places["eligible"].sum()),
        **hindsight_summary(labels),
    }
