"""Training data of the networks: windows at the action poses, split, balance, augment.

Every labelled action (a grasp or a shift) becomes the window :math:`\\hat s` cropped at its
pose (x, y, alpha), the
very window the fully convolutional inference sees at that pose (section 5.1.2,
:func:`pipeline.windows.crop_windows`). Each before-image is decoded once and the windows kept
in memory; a window is cropped ``margin_px`` larger on each side, room for the translation
jitter of the augmentation.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Self

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pipeline.geometry import WINDOW_PX
from pipeline.provenance import DataHasher
from pipeline.schema import camera_of, decode_color_png, decode_depth_png, read_tuples
from pipeline.windows import CHANNELS_RGBD, HEIGHT_SCALE_M, crop_windows, network_input

INPUT_CHANNELS = {"rgbd": CHANNELS_RGBD, "depth": CHANNELS_RGBD[:1]}
"""Channel mode of the config -> names of the network's input channels."""
TUPLE_COLUMNS = [
    "index",
    "pose_x",
    "pose_y",
    "pose_a",
    "gripper_width_m",
    "pixel_size_m",
    "camera_height_m",
    "image_width",
    "image_height",
    "depth_before",
    "color_before",
]
CAMERA_COLUMNS = ("image_width", "image_height", "pixel_size_m", "camera_height_m")
WIDTH_TOLERANCE_M = 1e-4


@dataclass(frozen=True)
class ActionWindows:
    """Labelled action windows in memory, one per label row."""

    windows: torch.Tensor
    """(N, C, S, S) float32 network input, S = 32 + 2 * margin_px, centred at the pose."""
    primitive_index: torch.Tensor
    """(N,) int64: the executed primitive, the network output the label belongs to."""
    reward: torch.Tensor
    """(N,) float32: the label, 0 or 1 for a grasp (eq. 5.1), in [0, 1] for a shift (eq. 5.10)."""
    episode_index: np.ndarray
    """(N,) int64."""
    margin_px: int
    pixel_size_m: float
    data_hash: str
    """Hash of the labels and of the tuple rows (poses, images) they reference."""

    def __len__(self) -> int:
        return len(self.reward)

    def subset(self, mask: np.ndarray) -> Self:
        """The windows where ``mask`` ((N,) bool) is true (every per-window field)."""
        rows = np.flatnonzero(mask)
        index = torch.from_numpy(rows)
        per_window = {
            f.name: getattr(self, f.name)[
                index if isinstance(getattr(self, f.name), torch.Tensor) else rows
            ]
            for f in fields(self)
            if isinstance(getattr(self, f.name), torch.Tensor | np.ndarray)
        }
        return replace(self, **per_window)

    def centre(self) -> torch.Tensor:
        """(N, C, 32, 32): the windows without the jitter margin."""
        m = self.margin_px
        return self.windows[..., m : m + WINDOW_PX, m : m + WINDOW_PX]


def _check_labels(labels: pa.Table, widths_m: tuple[float, ...]) -> None:
    if labels.num_rows == 0:
        raise ValueError("no grasp labels: nothing to train on")
    reward = labels.column("reward").to_numpy()
    if np.all(reward == reward[0]):
        raise ValueError(
            f"all {len(reward)} grasp labels have reward {reward[0]:g}: training needs both "
            "successes and failures"
        )
    primitive = labels.column("primitive_index").to_numpy()
    if primitive.min() < 0 or primitive.max() >= len(widths_m):
        raise ValueError(
            f"primitive_index outside [0, {len(widths_m)}) in the labels: the network has one "
            f"output per grasp width {widths_m}"
        )


def _joined_tuples(tuples_path: Path, labels: pa.Table) -> pa.Table:
    """The tuple row of every label, in label order; raises on missing or repeated indices."""
    tuples = read_tuples(tuples_path, columns=TUPLE_COLUMNS)
    index = tuples.column("index")
    if pc.count_distinct(index).as_py() != len(index):
        raise ValueError(f"{tuples_path} has repeated tuple indices")
    positions = pc.index_in(labels.column("index"), value_set=index)
    if positions.null_count:
        missing = labels.column("index").filter(pc.is_null(positions)).to_pylist()
        raise ValueError(
            f"{len(missing)} labelled indices are not in {tuples_path} (e.g. {missing[:5]}): "
            "the labels were made from other tuples"
        )
    return tuples.take(positions)


def _pixel_size(rows: pa.Table) -> float:
    """The common pixel size of the rows; raises on mixed pixel sizes."""
    pixel_sizes = np.unique(rows.column("pixel_size_m").to_numpy())
    if len(pixel_sizes) != 1:
        raise ValueError(f"tuples mix pixel sizes {pixel_sizes.tolist()}: one model needs one")
    return float(pixel_sizes[0])


def _check_widths(rows: pa.Table, widths_m: tuple[float, ...], primitive: np.ndarray) -> None:
    """Raises if a grasp used another width than its primitive's."""
    width = rows.column("gripper_width_m").to_numpy()
    wrong = np.abs(width - np.asarray(widths_m)[primitive]) > WIDTH_TOLERANCE_M
    if wrong.any():
        i = int(np.flatnonzero(wrong)[0])
        raise ValueError(
            f"{int(wrong.sum())} grasps used a gripper width other than their primitive's "
            f"(e.g. primitive {primitive[i]} at {width[i]} m, expected {widths_m[primitive[i]]} m)"
        )


def load_grasp_windows(
    tuples_path: Path,
    labels: pa.Table,
    channels: str,
    margin_px: int,
    widths_m: tuple[float, ...],
) -> ActionWindows:
    """Join ``labels`` (grasp label schema) with the tuples on ``index`` and crop the windows.

    ``widths_m`` are the gripper widths of the network's primitives; every labelled grasp must
    have used its primitive's width. Raises ``ValueError`` on no labels, labels of one class
    only, indices missing from the tuples, or colour missing where ``channels`` is ``"rgbd"``.
    """
    _check_labels(labels, widths_m)
    rows = _joined_tuples(tuples_path, labels)
    primitive = labels.column("primitive_index").to_numpy().astype(np.int64)
    _check_widths(rows, widths_m, primitive)
    return _crop_labelled(rows, labels, channels, margin_px)


def load_action_windows(
    tuples_path: Path, labels: pa.Table, channels: str, margin_px: int
) -> ActionWindows:
    """Join any label table (``index``, ``episode_index``, ``primitive_index``, ``reward``)
    with the tuples on ``index`` and crop the window at every labelled pose.

    Raises ``ValueError`` on no labels, indices missing from the tuples, or colour missing
    where ``channels`` is ``"rgbd"``.
    """
    if labels.num_rows == 0:
        raise ValueError("no labels: nothing to train on")
    return _crop_labelled(_joined_tuples(tuples_path, labels), labels, channels, margin_px)


def _crop_labelled(
    rows: pa.Table, labels: pa.Table, channels: str, margin_px: int
) -> ActionWindows:
    """The windows of the tuple ``rows`` (one per label, same order) with their labels."""
    primitive = labels.column("primitive_index").to_numpy().astype(np.int64)
    pixel_size_m = _pixel_size(rows)
    use_color = channels == "rgbd"
    colors = rows.column("color_before")
    if use_color and colors.null_count:
        raise ValueError(
            f"{colors.null_count} tuples have no colour image: train with channels 'depth'"
        )

    hasher = DataHasher()
    hasher.add_table(labels)
    hasher.add_table(rows.select(["index", "pose_x", "pose_y", "pose_a", *CAMERA_COLUMNS]))
    poses = np.stack([rows.column(c).to_numpy() for c in ("pose_x", "pose_y", "pose_a")], 1)
    cameras = np.stack([rows.column(c).to_numpy().astype(float) for c in CAMERA_COLUMNS], 1)
    size = WINDOW_PX + 2 * margin_px
    windows = torch.empty((rows.num_rows, len(INPUT_CHANNELS[channels]), size, size))
    for i, (depth_png, color_png) in enumerate(
        zip(rows.column("depth_before").to_pylist(), colors.to_pylist(), strict=True)
    ):
        hasher.add_bytes(depth_png)
        hasher.add_bytes(color_png if use_color else None)
        width, height, pixel_size, camera_height = cameras[i]
        camera = camera_of(
            {
                "image_width": width,
                "image_height": height,
                "pixel_size_m": pixel_size,
                "camera_height_m": camera_height,
            }
        )
        color = decode_color_png(color_png) if use_color else None
        image = network_input(decode_depth_png(depth_png), color, camera)  # (C, H, W)
        windows[i] = crop_windows(torch.from_numpy(image)[None], camera, poses[i : i + 1], size)[0]
    return ActionWindows(
        windows=windows,
        primitive_index=torch.from_numpy(primitive),
        reward=torch.from_numpy(labels.column("reward").to_numpy().astype(np.float32)),
        episode_index=labels.column("episode_index").to_numpy().astype(np.int64),
        margin_px=margin_px,
        pixel_size_m=pixel_size_m,
        data_hash=hasher.hexdigest(),
    )


def concat_windows(parts: Sequence[ActionWindows]) -> ActionWindows:
    """The windows of several datasets as one, in the order given.

    Each part's episodes are renumbered past the episodes of the parts before it (an episode
    of one dataset never merges with an episode of another, and the first part keeps its
    numbers, so the episode split of section 5.1.3 stays a split of whole episodes). One part
    comes back unchanged; more get a data hash over the parts' hashes. Raises ``ValueError``
    on no parts or parts of other pixel sizes or margins.
    """
    if not parts:
        raise ValueError("no datasets to train on")
    if len(parts) == 1:
        return parts[0]
    for name in ("pixel_size_m", "margin_px"):
        values = sorted({getattr(p, name) for p in parts})
        if len(values) > 1:
            raise ValueError(f"the datasets mix {name} {values}: one model needs one")
    episodes, offset = [], 0
    for part in parts:
        episodes.append(part.episode_index + offset)
        offset = int(episodes[-1].max()) + 1
    hasher = DataHasher()
    for part in parts:
        hasher.add_bytes(part.data_hash.encode())
    return replace(
        parts[0],
        windows=torch.cat([p.windows for p in parts]),
        primitive_index=torch.cat([p.primitive_index for p in parts]),
        reward=torch.cat([p.reward for p in parts]),
        episode_index=np.concatenate(episodes),
        data_hash=hasher.hexdigest(),
    )


def _unit_hash(seed: int, episode: int) -> float:
    digest = hashlib.blake2b(f"{seed}:{episode}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") / 2.0**64


def validation_mask(episode_index: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """(N,) bool, true for the windows of validation episodes.

    An episode is in validation when a hash of (seed, episode index) falls below ``fraction``:
    no episode is on both sides, the split does not depend on row order, and an episode keeps
    its side when later rounds add data.
    """
    episodes = np.unique(episode_index)
    chosen = [e for e in episodes if _unit_hash(seed, int(e)) < fraction]
    return np.isin(episode_index, chosen)


def oversampled_order(reward: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Shuffled indices of one epoch with mean reward 0.5 (section 5.1.3).

    Every window appears at least once; the rarer outcome is repeated (whole copies, then a
    random subset without replacement) until both outcomes are equally frequent.
    """
    positives, negatives = np.flatnonzero(reward >= 0.5), np.flatnonzero(reward < 0.5)
    if not len(positives) or not len(negatives):
        raise ValueError("oversampling needs both successes and failures in the training split")
    minority, majority = sorted((positives, negatives), key=len)
    copies, rest = divmod(len(majority), len(minority))
    extra = rng.choice(minority, size=rest, replace=False)
    return rng.permutation(np.concatenate([majority, np.tile(minority, copies), extra]))


def augment(
    windows: torch.Tensor, margin_px: int, rng: np.random.Generator, height_noise_m: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, C, S, S) windows with margin -> (B, C, 32, 32) randomly jittered and rotated by pi.

    Each window is shifted by up to ``margin_px`` pixels along both axes, rotated by pi with
    probability 1/2 (the parallel gripper's symmetry), and the height channel gets Gaussian
    noise of ``height_noise_m`` metres. Returns the windows and the (B,) bool of the rotated
    ones (a rotated shift window shows the opposite direction, ``SHIFT_DIRECTIONS``).
    """
    b = len(windows)
    offsets = torch.from_numpy(rng.integers(0, 2 * margin_px + 1, size=(b, 2)))
    steps = torch.arange(WINDOW_PX)
    rows = (offsets[:, 0, None] + steps)[:, :, None]  # (B, 32, 1)
    cols = (offsets[:, 1, None] + steps)[:, None, :]  # (B, 1, 32)
    batch = torch.arange(b)[:, None, None]
    out = windows.permute(0, 2, 3, 1)[batch, rows, cols].permute(0, 3, 1, 2)  # (B, C, 32, 32)
    flipped = torch.from_numpy(rng.random(b) < 0.5)
    out = torch.where(flipped[:, None, None, None], out.flip(-2, -1), out)
    if height_noise_m > 0:
        noise = rng.normal(0.0, height_noise_m / HEIGHT_SCALE_M, size=(b, WINDOW_PX, WINDOW_PX))
        out[:, 0] += torch.from_numpy(noise.astype(np.float32))
    return out.contiguous(), flipped
