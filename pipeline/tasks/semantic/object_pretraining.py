"""Pre-training the object network of semantic grasping (thesis sections 5.5.1, 5.5.2).

:class:`~pipeline.networks.ObjectNet` learns embeddings of the object images with the
contrastive loss of eq. 5.13 (:func:`contrastive_loss`): an equality pair (y = 1) is two
different augmentations (eq. 5.12's translation, rotation and mirroring,
:func:`augment_object_images`) of one object image, an inequality pair (y = 0) the
augmentations of the object images of two different grasps (:func:`pretrain_object_net`).
The manipulation training that follows is :mod:`pipeline.tasks.semantic.training`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import torch
import torch.nn.functional as F
from torch import nn

from pipeline.networks import ObjectNet
from pipeline.object_image import (
    OBJECT_IMAGE_PX,
    object_network_input,
)
from pipeline.provenance import DataHasher
from pipeline.schema import decode_color_png, read_tuples
from pipeline.training.config import TrainSemanticConfig
from pipeline.training.dataset import (
    validation_mask,
)
from pipeline.training.loop import (
    EVAL_BATCH,
    FitResult,
    fit_epochs,
)
from pipeline.windows import CHANNELS_RGBD

OBJECT_CHANNELS = CHANNELS_RGBD[1:]
"""The object network's input: the colour channels of the object image."""
MAX_SHIFT_PX = 8
"""Largest translation of an augmented object image along each axis, in pixels."""
PRETRAIN_CURVES = {
    "loss_name": "contrastive",
    "loss_title": "Contrastive loss (eq. 5.13)",
    "quality": (("val_pair_accuracy", "pair accuracy at m / 2"),),
}


def contrastive_loss(
    x1: torch.Tensor, x2: torch.Tensor, y: torch.Tensor, margin: float
) -> torch.Tensor:
    """Eq. 5.13, mean over the batch: (B, E), (B, E) embeddings, (B,) y in {0, 1} -> scalar.

    y / 2 ||x1 - x2||^2 + (1 - y) / 2 max(0, m - ||x1 - x2||)^2 with m = ``margin``.
    """
    if x1.shape != x2.shape or x1.ndim != 2 or y.shape != x1.shape[:1]:
        raise ValueError(
            f"need (B, E) embeddings and (B,) labels: {tuple(x1.shape)}, {tuple(x2.shape)}, "
            f"{tuple(y.shape)}"
        )
    squared = ((x1 - x2) ** 2).sum(dim=1)  # (B,)
    distance = torch.linalg.vector_norm(x1 - x2, dim=1)  # (B,), zero gradient at 0
    loss = y * squared + (1 - y) * torch.clamp(margin - distance, min=0) ** 2
    return 0.5 * loss.mean()


def warp_object_images(
    images: torch.Tensor, angle: torch.Tensor, mirror: torch.Tensor, shift_px: torch.Tensor
) -> torch.Tensor:
    """(B, 3, S, S) images -> (B, 3, S, S), each mirrored, turned and shifted (one grid_sample).

    ``mirror`` (B,) bool flips the image left-right first; ``angle`` (B,) radians then turns it
    about its centre, clockwise as displayed (rows pointing down); ``shift_px`` (B, 2) then
    moves it by (columns, rows) pixels. Bilinear interpolation, so the values stay within the
    input's range; pixels from outside the image repeat its edge, which in an object image is
    the table around the object.
    """
    if images.ndim != 4 or images.shape[-1] != images.shape[-2]:
        raise ValueError(f"expected (B, C, S, S) images, got {tuple(images.shape)}")
    b, size = len(images), images.shape[-1]
    if angle.shape != (b,) or mirror.shape != (b,) or shift_px.shape != (b, 2):
        raise ValueError(
            f"need (B,) angles and mirrors and (B, 2) shifts for B = {b}: {tuple(angle.shape)}, "
            f"{tuple(mirror.shape)}, {tuple(shift_px.shape)}"
        )
    # Output point p samples the input at M^-1 (p - t), M = R(angle) diag(+-1, 1), in the
    # normalised coordinates of affine_grid (square images: one scale for both axes).
    cos, sin = torch.cos(angle), torch.sin(angle)
    sign = 1.0 - 2.0 * mirror.to(images.dtype)
    inverse = torch.stack(
        [torch.stack([sign * cos, sign * sin], -1), torch.stack([-sin, cos], -1)], 1
    )  # (B, 2, 2)
    shift = shift_px.to(images.dtype) * (2.0 / size)  # (B, 2)
    theta = torch.cat([inverse, -(inverse @ shift[:, :, None])], dim=2)  # (B, 2, 3)
    grid = F.affine_grid(theta, list(images.shape), align_corners=False)
    return F.grid_sample(images, grid, padding_mode="border", align_corners=False)


def augment_object_images(
    images: torch.Tensor, generator: torch.Generator, max_shift_px: float = MAX_SHIFT_PX
) -> torch.Tensor:
    """(B, 3, 64, 64) float images -> (B, 3, 64, 64) randomly translated, rotated, mirrored.

    Section 5.5.1: a uniform angle in [0, 2 pi), a mirror with probability 1/2 and a uniform
    shift of up to ``max_shift_px`` pixels along each axis per image, drawn from
    ``generator``; see :func:`warp_object_images` for the border.
    """
    b = len(images)
    angle = torch.rand(b, generator=generator) * (2 * math.pi)
    mirror = torch.rand(b, generator=generator) < 0.5
    shift = (torch.rand(b, 2, generator=generator) * 2 - 1) * max_shift_px
    return warp_object_images(images, angle, mirror, shift)


@dataclass(frozen=True)
class ObjectImages:
    """The object images of the tuples that have one, as network input."""

    images: torch.Tensor
    """(M, 3, 64, 64) float32 RGB in [0, 1]."""
    index: np.ndarray
    """(M,) int64 tuple index of each image's grasp."""
    episode_index: np.ndarray
    """(M,) int64."""
    pixel_size_m: float
    data_hash: str


def load_object_images(tuples_path: Path) -> ObjectImages:
    """Decode every ``object_color`` of the tuples; raises ``ValueError`` if there is none,
    on mixed or missing object pixel sizes, or on an image that is not 64 x 64 RGB."""
    tuples = read_tuples(
        tuples_path, columns=["index", "episode_index", "object_color", "object_pixel_size_m"]
    )
    rows = tuples.filter(pc.is_valid(tuples.column("object_color")))
    if rows.num_rows == 0:
        raise ValueError(
            f"no tuple of {tuples_path} has an object image: semantic grasping needs the "
            "object images taken after successful grasps (section 5.5.3)"
        )
    pixel_sizes = pc.unique(rows.column("object_pixel_size_m")).to_pylist()
    if len(pixel_sizes) != 1 or pixel_sizes[0] is None:
        raise ValueError(f"object images at pixel sizes {pixel_sizes}: one model needs one")
    hasher = DataHasher()
    hasher.add_table(rows.select(["index", "episode_index"]))
    images = torch.empty((rows.num_rows, 3, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX))
    for i, png in enumerate(rows.column("object_color").to_pylist()):
        hasher.add_bytes(png)
        images[i] = torch.from_numpy(object_network_input(decode_color_png(png)))
    return ObjectImages(
        images=images,
        index=rows.column("index").to_numpy(),
        episode_index=rows.column("episode_index").to_numpy(),
        pixel_size_m=float(pixel_sizes[0]),
        data_hash=hasher.hexdigest(),
    )


def calibrate_batch_norm(
    net: nn.Module, images: torch.Tensor, generator: torch.Generator, batch: int
) -> None:
    """Recompute the batch-norm statistics as plain means over augmented ``images``.

    With a few hundred object images an epoch is a handful of steps, and the running averages
    (momentum 0.1) lag far behind the weights: in eval mode the embeddings then collapse.
    ``torch.optim.swa_utils.update_bn`` resets them and averages over one pass instead.
    """
    batches = [
        augment_object_images(images[i : i + batch], generator)
        for i in range(0, len(images), batch)
    ]
    torch.optim.swa_utils.update_bn(batches, net)


@torch.no_grad()
def embed(object_net: ObjectNet, images: torch.Tensor) -> torch.Tensor:
    """(M, 3, 64, 64) -> (M, E) embeddings, network in eval mode."""
    object_net.eval()
    return torch.cat(
        [object_net(images[i : i + EVAL_BATCH]) for i in range(0, len(images), EVAL_BATCH)]
    )


def pair_metrics(
    anchor: torch.Tensor, same: torch.Tensor, other: torch.Tensor, margin: float
) -> dict[str, float]:
    """(N, E) embeddings of images, of other augmentations of them and of other grasps'
    images -> validation metrics of the N equality and N inequality pairs.

    ``contrastive`` (eq. 5.13 over both), the mean ``positive_distance`` and
    ``negative_distance``, and ``pair_accuracy``: equality pairs closer than m / 2,
    inequality pairs at least m / 2 apart.
    """
    y = torch.cat([torch.ones(len(anchor)), torch.zeros(len(anchor))])
    loss = contrastive_loss(torch.cat([anchor, anchor]), torch.cat([same, other]), y, margin)
    positive = torch.linalg.vector_norm(anchor - same, dim=1)
    negative = torch.linalg.vector_norm(anchor - other, dim=1)
    right = torch.cat([positive < margin / 2, negative >= margin / 2])
    return {
        "contrastive": float(loss),
        "positive_distance": float(positive.mean()),
        "negative_distance": float(negative.mean()),
        "pair_accuracy": float(right.float().mean()),
    }


def pretrain_object_net(
    objects: ObjectImages, config: TrainSemanticConfig
) -> tuple[ObjectNet, FitResult, dict[str, int]]:
    """Section 5.5.2: train an :class:`ObjectNet` on eq. 5.13 with the object images of the
    training episodes; validation pairs (fixed augmentations) from the held-out episodes.

    Each step takes ``batch_size`` images: every image makes an equality pair with another
    augmentation of itself and an inequality pair with an augmentation of a random other
    image. Returns the network (eval mode), its training history and the split sizes.
    """
    is_val = validation_mask(objects.episode_index, config.validation_fraction, config.seed)
    if is_val.sum() < 2 or (~is_val).sum() < 2:
        raise ValueError(
            f"the episode split leaves {int((~is_val).sum())} training and {int(is_val.sum())} "
            "validation object images: pre-training needs at least two on each side"
        )
    train, val = objects.images[~is_val], objects.images[is_val]
    rng = np.random.default_rng([config.seed, 3])
    generator = torch.Generator().manual_seed(config.seed)
    fixed = torch.Generator().manual_seed(config.seed + 1)
    partner = (np.arange(len(val)) + rng.integers(1, len(val), size=len(val))) % len(val)
    val_pairs = [augment_object_images(x, fixed) for x in (val, val, val[partner])]
    net = ObjectNet(len(OBJECT_CHANNELS), config.embedding_dim)
    optimizer = torch.optim.Adam(net.parameters(), lr=config.pretrain_learning_rate)

    def run_epoch() -> tuple[dict[str, float], int]:
        net.train()
        order = rng.permutation(len(train))
        loss_sum = 0.0
        for start in range(0, len(order), config.batch_size):
            rows = order[start : start + config.batch_size]
            others = (rows + rng.integers(1, len(train), size=len(rows))) % len(train)
            images = torch.cat([train[rows], train[rows], train[others]])  # (3B, 3, 64, 64)
            z = net(augment_object_images(images, generator))
            anchor, same, other = z.split(len(rows))
            y = torch.cat([torch.ones(len(rows)), torch.zeros(len(rows))])
            loss = contrastive_loss(
                torch.cat([anchor, anchor]), torch.cat([same, other]), y, config.margin
            )
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            loss_sum += loss.item() * len(rows)
        return {"train_contrastive": loss_sum / len(order)}, 3 * len(order)

    def validate() -> dict[str, float]:
        calibrate_batch_norm(net, train, generator, config.batch_size)
        return pair_metrics(*(embed(net, x) for x in val_pairs), config.margin)

    result = fit_epochs(
        net,
        run_epoch,
        validate,
        epochs=config.pretrain_epochs,
        patience=config.patience,
        monitor="val_contrastive",
        name="pretrain_object",
    )
    split = {
        "num_train": int((~is_val).sum()),
        "num_val": int(is_val.sum()),
        "train_episodes": len(np.unique(objects.episode_index[~is_val])),
        "val_episodes": len(np.unique(objects.episode_index[is_val])),
    }
    return net, result, split
