"""The samples of pick-and-place training (thesis sections 6.4, 6.7.1), decoded once.

:func:`load_place_samples` reads the hindsight labels (:func:`read_hindsight_labels`) and the
tuple rows they show, decodes every image once and crops every window once: a (tuple index,
image column, window pose) triple shared by several samples is cropped once. A sample's
place windows are cropped at the place pose composed with its jiggle
(:func:`place_window_poses`); :func:`mirror_windows` and :func:`random_mirrors` are the
augmentation, :func:`step_windows` the windows of one optimiser step.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch

from pipeline.geometry import (
    WINDOW_PX,
)
from pipeline.provenance import DataHasher
from pipeline.schema import camera_of, decode_color_png, decode_depth_png, read_tuples
from pipeline.training.dataset import (
    CAMERA_COLUMNS,
    INPUT_CHANNELS,
    ActionWindows,
)
from pipeline.windows import crop_windows, network_input

HINDSIGHT_COLUMNS = {
    "sample_index": pa.int64(),
    "kind": pa.string(),
    "label": pa.float64(),
    "grasp_index": pa.int64(),
    "place_index": pa.int64(),
    "before_index": pa.int64(),
    "before_column": pa.string(),
    "after_index": pa.int64(),
    "after_column": pa.string(),
    "jiggle_x_m": pa.float64(),
    "jiggle_y_m": pa.float64(),
    "jiggle_a_rad": pa.float64(),
    "episode_index": pa.int64(),
}
"""The hindsight label columns training reads (``pipeline.tasks.place.labels``), non-null."""
COLOR_OF = {
    "depth_before": "color_before",
    "depth_after": "color_after",
    "goal_depth": "goal_color",
}
"""Depth image column -> its colour column; the keys are the image columns a sample may name."""
_ROW_COLUMNS = ("grasp_index", "place_index", "before_index", "after_index")
"""The tuple rows a hindsight sample shows."""
_NUMERIC_LABELS = [n for n, t in HINDSIGHT_COLUMNS.items() if t != pa.string()]
_TEXT_LABELS = [n for n, t in HINDSIGHT_COLUMNS.items() if t == pa.string()]


def read_hindsight_labels(path: Path) -> pa.Table:
    """The hindsight label file's :data:`HINDSIGHT_COLUMNS`, cast; ``ValueError`` on missing
    or null columns, no samples, labels other than 0/1 or only one of them, or an image
    column that is not one of :data:`COLOR_OF`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no hindsight label file at {path}")
    names = pq.read_schema(path).names
    missing = [n for n in HINDSIGHT_COLUMNS if n not in names]
    if missing:
        raise ValueError(f"{path} is not a hindsight label file: no columns {', '.join(missing)}")
    table = pq.read_table(path, columns=list(HINDSIGHT_COLUMNS))
    try:
        table = table.cast(pa.schema(list(HINDSIGHT_COLUMNS.items())))
    except (pa.ArrowInvalid, pa.ArrowTypeError, ValueError) as error:
        raise ValueError(f"{path}: hindsight label columns of the wrong type: {error}") from error
    nulls = [n for n in HINDSIGHT_COLUMNS if table.column(n).null_count]
    if nulls:
        raise ValueError(f"{path}: hindsight label columns with nulls: {', '.join(nulls)}")
    if table.num_rows == 0:
        raise ValueError(f"{path} has no hindsight samples: nothing to train the place NN on")
    label = table.column("label").to_numpy()
    if not np.isin(label, (0.0, 1.0)).all() or len(np.unique(label)) < 2:
        raise ValueError(
            f"{path}: hindsight labels must be 0 and 1, both present, got {np.unique(label)}"
        )
    for name in ("before_column", "after_column"):
        bad = set(pc.unique(table.column(name)).to_pylist()) - set(COLOR_OF)
        if bad:
            raise ValueError(f"{path}: {name} {sorted(bad)} is not one of {list(COLOR_OF)}")
    return table


def place_window_poses(place_xya: np.ndarray, jiggle_xya: np.ndarray) -> np.ndarray:
    """(N, 3) place poses (x, y, a) and (N, 3) jiggles (local x, local y, angle) -> (N, 3).

    The window centre moves by R(a) (jx, jy) and the window turns by ja (section 6.4,
    augmented hindsight), so both images of a pair are cropped at the jiggled pose.
    """
    x, y, a = place_xya.T
    jx, jy, ja = jiggle_xya.T
    c, s = np.cos(a), np.sin(a)
    return np.stack([x + c * jx - s * jy, y + s * jx + c * jy, a + ja], axis=1)


@dataclass(frozen=True)
class PlaceSamples:
    """Hindsight samples in memory: indices into one tensor of distinct cropped windows."""

    crops: torch.Tensor
    """(M, C, 32, 32) float32 network input windows, each cropped once."""
    grasp_row: np.ndarray
    """(N,) int64 row of ``crops`` of the sample's grasp window."""
    before_row: np.ndarray
    """(N,) int64 row of ``crops`` of the place-scene window."""
    after_row: np.ndarray
    """(N,) int64 row of ``crops`` of the result (or goal) window."""
    label: torch.Tensor
    """(N,) float32 C of eq. 6.1: 1 real (hindsight), 0 noise."""
    kind: np.ndarray
    """(N,) str hindsight kind."""
    episode_index: np.ndarray
    """(N,) int64 episode of the place row."""
    grasp_index: np.ndarray
    """(N,) int64 tuple index of the sample's grasp row (pairs for :func:`rank_fraction`)."""
    place_index: np.ndarray
    """(N,) int64 tuple index of the row whose pose centres the place pair."""
    row_episodes: np.ndarray
    """(N, 4) int64 episodes of the rows the sample shows: grasp, place, before, after row
    (for the split: an other-hindsight pair may come from another episode)."""
    pixel_size_m: float
    data_hash: str

    def __len__(self) -> int:
        return len(self.label)

    def subset(self, mask: np.ndarray) -> PlaceSamples:
        """The samples where ``mask`` ((N,) bool) is true (the crops are shared)."""
        rows = np.flatnonzero(mask)
        return PlaceSamples(
            crops=self.crops,
            grasp_row=self.grasp_row[rows],
            before_row=self.before_row[rows],
            after_row=self.after_row[rows],
            label=self.label[torch.from_numpy(rows)],
            kind=self.kind[rows],
            episode_index=self.episode_index[rows],
            grasp_index=self.grasp_index[rows],
            place_index=self.place_index[rows],
            row_episodes=self.row_episodes[rows],
            pixel_size_m=self.pixel_size_m,
            data_hash=self.data_hash,
        )

    def grasp_windows(self, rows: np.ndarray) -> torch.Tensor:
        """(B, C, 32, 32) grasp windows of the samples ``rows``."""
        return self.crops[torch.from_numpy(self.grasp_row[rows])]

    def place_windows(self, rows: np.ndarray) -> torch.Tensor:
        """(B, 2C, 32, 32): place-scene and result windows of the samples ``rows``, stacked."""
        before = self.crops[torch.from_numpy(self.before_row[rows])]
        after = self.crops[torch.from_numpy(self.after_row[rows])]
        return torch.cat([before, after], dim=1)


def tuple_rows(tuples_path: Path, indices: np.ndarray, channels: str) -> pa.Table:
    """The tuple rows of ``indices`` (any order) with poses, cameras and image columns."""
    images = [*COLOR_OF, *COLOR_OF.values()] if channels == "rgbd" else list(COLOR_OF)
    columns = ["index", "episode_index", "primitive", "pose_x", "pose_y", "pose_a"]
    columns += [*CAMERA_COLUMNS, *images]
    tuples = read_tuples(tuples_path, columns=columns)
    rows = tuples.filter(pc.is_in(tuples.column("index"), value_set=pa.array(indices)))
    found = rows.column("index").to_numpy()
    if len(np.unique(found)) != len(found):
        raise ValueError(f"{tuples_path} has repeated tuple indices")
    absent = np.setdiff1d(indices, found)
    if len(absent):
        raise ValueError(
            f"{len(absent)} tuple indices of the hindsight labels are not in {tuples_path} "
            f"(e.g. {absent[:5].tolist()}): the labels were made from other tuples"
        )
    return rows


def _check_primitives(rows: pa.Table, position: dict[int, int], labels: pa.Table) -> None:
    """Raises unless every ``place_index`` is a place row and every ``grasp_index`` a grasp."""
    primitive = rows.column("primitive").to_pylist()
    for column, wanted in (("place_index", "place"), ("grasp_index", "grasp")):
        for index in np.unique(labels.column(column).to_numpy()):
            name = primitive[position[int(index)]]
            if not name.startswith(wanted):
                raise ValueError(
                    f"hindsight {column} {index} is a {name!r} row, not a {wanted} row"
                )


Window = tuple[int, str, float, float, float]
"""A window to crop: tuple index, image column, pose (x, y, a) in the bin frame."""


def _windows_of(labels: pa.Table, poses: np.ndarray, position: dict[int, int]) -> dict:
    """Role (``"grasp"``, ``"before"``, ``"after"``) -> the (N,) list of :data:`Window` of
    each sample; ``poses`` (M, 3) are the tuple rows' at ``position[index]``."""

    def at(column: str) -> np.ndarray:
        return poses[[position[int(i)] for i in labels.column(column).to_numpy()]]

    jiggle = np.stack(
        [labels.column(c).to_numpy() for c in ("jiggle_x_m", "jiggle_y_m", "jiggle_a_rad")], 1
    )
    place = place_window_poses(at("place_index"), jiggle).tolist()
    grasp = labels.column("grasp_index").to_pylist()
    windows = {
        "grasp": [
            (i, "depth_before", *p) for i, p in zip(grasp, at("grasp_index").tolist(), strict=True)
        ]
    }
    for role in ("before", "after"):
        images = zip(
            labels.column(f"{role}_index").to_pylist(),
            labels.column(f"{role}_column").to_pylist(),
            place,
            strict=True,
        )
        windows[role] = [(i, column, *p) for i, column, p in images]
    return windows


def _crop_windows_once(
    rows: pa.Table,
    position: dict[int, int],
    windows: list[Window],
    channels: str,
    hasher: DataHasher,
) -> torch.Tensor:
    """(len(windows), C, 32, 32): each distinct image decoded once, cropped at all its poses.

    Adds each image's PNG bytes to ``hasher`` (in sorted order); raises ``ValueError`` on a
    null image or, for ``"rgbd"``, a null colour image.
    """
    use_color = channels == "rgbd"
    by_image: dict[tuple[int, str], list[int]] = {}
    for k, (index, column, *_) in enumerate(windows):
        by_image.setdefault((index, column), []).append(k)
    crops = torch.empty((len(windows), len(INPUT_CHANNELS[channels]), WINDOW_PX, WINDOW_PX))
    for (index, column), targets in sorted(by_image.items()):
        row = rows.slice(position[index], 1).to_pylist()[0]
        if row[column] is None:
            raise ValueError(f"a hindsight sample names the {column} of tuple {index}: it is null")
        if use_color and row[COLOR_OF[column]] is None:
            raise ValueError(
                f"tuple {index} has no {COLOR_OF[column]}: train with channels 'depth'"
            )
        hasher.add_bytes(row[column])
        hasher.add_bytes(row[COLOR_OF[column]] if use_color else None)
        camera = camera_of(row)
        color = decode_color_png(row[COLOR_OF[column]]) if use_color else None
        image = torch.from_numpy(network_input(decode_depth_png(row[column]), color, camera))
        poses = np.array([windows[k][2:] for k in targets])
        crops[targets] = crop_windows(image[None].expand(len(targets), -1, -1, -1), camera, poses)
    return crops


def load_place_samples(tuples_path: Path, labels: pa.Table, channels: str) -> PlaceSamples:
    """Crop every window the hindsight ``labels`` (:data:`HINDSIGHT_COLUMNS`) need, once.

    Grasp windows at the grasp row's pose in its ``depth_before``; the place pair at the place
    row's pose composed with the jiggle (:func:`place_window_poses`), each image at that pose.
    A window shared by several samples (same image, same pose) is cropped once. Raises
    ``ValueError`` on indices missing from the tuples, a ``place_index`` that is not a place
    row or a ``grasp_index`` that is not a grasp, a named image that is null, mixed pixel
    sizes, or colour missing where ``channels`` is ``"rgbd"``.
    """
    needed = np.unique(np.concatenate([labels.column(c).to_numpy() for c in _ROW_COLUMNS]))
    rows = tuple_rows(tuples_path, needed, channels)
    position = {int(i): p for p, i in enumerate(rows.column("index").to_pylist())}
    _check_primitives(rows, position, labels)
    pixel_sizes = np.unique(rows.column("pixel_size_m").to_numpy())
    if len(pixel_sizes) != 1:
        raise ValueError(f"tuples mix pixel sizes {pixel_sizes.tolist()}: one model needs one")
    poses = np.stack([rows.column(c).to_numpy() for c in ("pose_x", "pose_y", "pose_a")], 1)
    episodes = rows.column("episode_index").to_numpy()

    def at(column: str) -> np.ndarray:  # the episodes of the rows of a label column
        return episodes[[position[int(i)] for i in labels.column(column).to_numpy()]]

    crop_of: dict[Window, int] = {}
    sample_rows = {
        role: np.array([crop_of.setdefault(w, len(crop_of)) for w in windows], np.int64)
        for role, windows in _windows_of(labels, poses, position).items()
    }
    hasher = DataHasher()
    hasher.add_table(labels.select(_NUMERIC_LABELS))
    for name in _TEXT_LABELS:
        hasher.add_bytes("\n".join(labels.column(name).to_pylist()).encode())
    hashed = ["index", "episode_index", "pose_x", "pose_y", "pose_a", *CAMERA_COLUMNS]
    hasher.add_table(rows.select(hashed))
    crops = _crop_windows_once(rows, position, list(crop_of), channels, hasher)
    return PlaceSamples(
        crops=crops,
        grasp_row=sample_rows["grasp"],
        before_row=sample_rows["before"],
        after_row=sample_rows["after"],
        label=torch.from_numpy(labels.column("label").to_numpy().astype(np.float32)),
        kind=np.asarray(labels.column("kind").to_pylist(), dtype=str),
        episode_index=labels.column("episode_index").to_numpy().astype(np.int64),
        grasp_index=labels.column("grasp_index").to_numpy().astype(np.int64),
        place_index=labels.column("place_index").to_numpy().astype(np.int64),
        row_episodes=np.stack([at(c) for c in _ROW_COLUMNS], axis=1).astype(np.int64),
        pixel_size_m=float(pixel_sizes[0]),
        data_hash=hasher.hexdigest(),
    )


def mirror_windows(windows: torch.Tensor, flip_x: np.ndarray, flip_y: np.ndarray) -> torch.Tensor:
    """(B, C, H, W) windows, window b mirrored x -> -x (the last axis) where ``flip_x[b]`` and
    y -> -y (the rows) where ``flip_y[b]``; both (B,) bool. The window centre is the pose, so a
    mirror is a reflection about the gripper frame's axis."""
    fx = torch.from_numpy(np.asarray(flip_x, bool))[:, None, None, None]
    fy = torch.from_numpy(np.asarray(flip_y, bool))[:, None, None, None]
    windows = torch.where(fx, windows.flip(-1), windows)
    return torch.where(fy, windows.flip(-2), windows)


def random_mirrors(size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(flip_x, flip_y): two (size,) bool arrays, each true with probability 1/2."""
    flips = rng.random((2, size)) < 0.5
    return flips[0], flips[1]


def step_windows(
    grasps: ActionWindows,
    grasp_rows: torch.Tensor,
    samples: PlaceSamples,
    rows: np.ndarray,
    rng: np.random.Generator | None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The windows of one optimiser step: the grasp-label windows ``grasp_rows`` (B_g, C, 32,
    32), the hindsight samples' grasp windows (B, C, 32, 32) and place pairs (B, 2C, 32, 32).

    With an ``rng`` (``augment``) they are mirrored by :func:`random_mirrors`: one draw per
    grasp-label window, and one per hindsight sample for its grasp window and both place
    windows alike; ``None`` leaves them as cropped.
    """
    grasp_windows = grasps.centre()[grasp_rows]
    sample_windows, place_windows = samples.grasp_windows(rows), samples.place_windows(rows)
    if rng is not None:
        grasp_windows = mirror_windows(grasp_windows, *random_mirrors(len(grasp_windows), rng))
        flips = random_mirrors(len(rows), rng)
        sample_windows = mirror_windows(sample_windows, *flips)
        place_windows = mirror_windows(place_windows, *flips)
    return grasp_windows, sample_windows, place_windows
