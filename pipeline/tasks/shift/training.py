"""Training the shift network (thesis section 5.4.1) and combining it with the grasp network.

:func:`train_shift` joins the shift labels (eq. 5.10) with the tuples, crops the window at
every shift pose, splits by episode and trains a :class:`~pipeline.networks.GraspFCN`-shaped
network with one output per shift direction (its convolutions start from the grasp
network's, ``init_from_grasp``) on the masked MSE between rho = sigmoid(logit) and r_s (a
regression; the shifts that changed the grasp probability are repeated to half of every
epoch; a window turned by pi shows the opposite direction, so the augmentation swaps +x/-x
and +y/-y). The trained shift branch and the
exported grasp model are then put together into one
:class:`~pipeline.networks.GraspShiftFCN`, so that one inference yields all grasp and shift
rewards (section 5.4.1: "all predictions for the ... grasping and shifting primitives are
combined, and computed by a single NN"). The output folder is that of
:mod:`pipeline.training.common`; its manifest lists the grasp primitives, then the shifts.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import ModelManifest, PrimitiveInfo
from pipeline.geometry import SHIFT_DIRECTIONS, shift_primitive_name
from pipeline.networks import GraspFCN, GraspShiftFCN
from pipeline.provenance import code_revision
from pipeline.tasks.shift.labels import read_shift_labels
from pipeline.training.common import (
    final_metrics,
    load_grasp_model,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import TrainShiftConfig
from pipeline.training.dataset import load_action_windows
from pipeline.training.loop import Task, fit
from pipeline.training.metrics import shift_metrics

NETWORK = "grasp_shift"


def masked_mse(
    logits: torch.Tensor, primitive_index: torch.Tensor, reward: torch.Tensor
) -> torch.Tensor:
    """(B, P) logits, (B,) executed shift, (B,) r_s -> mean (sigmoid(logit) - r_s)^2."""
    executed = logits.gather(1, primitive_index[:, None])[:, 0]  # (B,)
    return torch.mean((torch.sigmoid(executed) - reward) ** 2)


SHIFT_TASK = Task(
    "train_shift",
    masked_mse,
    shift_metrics,
    "mse",
    flip_primitive=tuple((k + 2) % len(SHIFT_DIRECTIONS) for k in range(len(SHIFT_DIRECTIONS))),
)
SHIFT_CURVES = {
    "loss_name": "mse",
    "loss_title": "Loss (MSE, section 5.4.1)",
    "quality": (
        ("val_mae_probability", "error of the grasp-probability change"),
        ("val_direction_accuracy", "direction accuracy"),
        ("val_mean_reward", "mean reward"),
    ),
}


def shift_primitives() -> tuple[PrimitiveInfo, ...]:
    """The shift outputs: one primitive per direction of ``SHIFT_DIRECTIONS`` (section 5.4)."""
    return tuple(
        PrimitiveInfo(shift_primitive_name(k), "shift", shift_direction=d)
        for k, d in enumerate(SHIFT_DIRECTIONS)
    )


def _check_labels(labels) -> None:
    if labels.num_rows == 0:
        raise ValueError("no shift labels: nothing to train on")
    primitive = labels.column("primitive_index").to_numpy()
    if primitive.min() < 0 or primitive.max() >= len(SHIFT_DIRECTIONS):
        raise ValueError(f"shift primitive_index outside [0, {len(SHIFT_DIRECTIONS)})")


def combine(grasp: GraspFCN, shift: GraspFCN) -> GraspShiftFCN:
    """One network with the grasp outputs first, then the shift outputs (eval mode)."""
    combined = GraspShiftFCN(grasp.in_channels, grasp.num_primitives, shift.num_primitives)
    combined.grasp.load_state_dict(grasp.state_dict())
    combined.shift.load_state_dict(shift.state_dict())
    return combined.eval()


def combined_manifest(
    grasp_manifest: ModelManifest,
    config: TrainShiftConfig,
    pixel_size_m: float,
    data_hash: str,
    metrics: dict,
) -> ModelManifest:
    """The grasp model's manifest with the shift outputs added and this training's record."""
    return replace(
        grasp_manifest,
        network=NETWORK,
        network_args={
            "in_channels": len(grasp_manifest.input_channels),
            "num_grasp_primitives": len(grasp_manifest.primitives),
            "num_shift_primitives": len(SHIFT_DIRECTIONS),
        },
        pixel_size_m=pixel_size_m,
        primitives=(*grasp_manifest.primitives, *shift_primitives()),
        bin_size_m=config.bin_size_m,
        training_data_hash=data_hash,
        code_revision=code_revision(),
        metrics={**metrics, "grasp_model_id": grasp_manifest.model_id},
        training={**asdict(config), "grasp_training": grasp_manifest.training},
        model_id="",
    )


def train_shift(
    tuples_path: Path,
    labels_path: Path,
    grasp_model: Path,
    out_dir: Path,
    config: TrainShiftConfig,
) -> dict:
    """Train the shift network, combine it with ``grasp_model`` and write ``out_dir``.

    Returns the metrics. Raises ``ValueError`` on no labels, indices missing from the tuples,
    an input that differs from the grasp model's, or an episode split with an empty side.
    """
    grasp, grasp_manifest = load_grasp_model(grasp_model, config)
    labels = read_shift_labels(labels_path)
    _check_labels(labels)
    data = load_action_windows(tuples_path, labels, config.channels, config.margin_px)
    if not np.isclose(data.pixel_size_m, grasp_manifest.pixel_size_m):
        raise ValueError(
            f"the shift tuples are at {data.pixel_size_m} m per pixel, the grasp model at "
            f"{grasp_manifest.pixel_size_m}"
        )
    train, val, split = split_by_episode(data, config)
    rng = np.random.default_rng([config.seed, 2])
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        shift = GraspFCN(grasp.in_channels, len(SHIFT_DIRECTIONS))
        if config.init_from_grasp:
            shift.features.load_state_dict(grasp.features.state_dict())
        result = fit(shift, train, val, config, rng, SHIFT_TASK)
    metrics = final_metrics(result, split)
    manifest = combined_manifest(grasp_manifest, config, data.pixel_size_m, data.data_hash, metrics)
    return write_training_folder(out_dir, combine(grasp, shift), manifest, result, SHIFT_CURVES)
