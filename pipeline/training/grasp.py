"""Training the planar grasp network (thesis sections 5.1.2 and 5.1.3) into a model folder.

:func:`train_grasp` joins the grasp labels (eq. 5.1) with the tuples, crops the window at
every action pose, splits by episode, trains :class:`~pipeline.networks.GraspFCN` on the
masked BCE of eq. 5.2 with Adam, L2 regularisation, oversampling to a mean reward of 0.5 and
the gripper's pi symmetry as augmentation, stops early on the validation BCE, and writes the
output folder of :mod:`pipeline.training.common`.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import ModelManifest, PrimitiveInfo
from pipeline.geometry import (
    GRASP_WIDTHS_M,
    NUM_ROTATIONS,
    ROTATION_LIMIT_RAD,
    WINDOW_PX,
    grasp_primitive_name,
)
from pipeline.labels.grasp import read_grasp_labels
from pipeline.networks import STRIDE, GraspFCN
from pipeline.provenance import code_revision
from pipeline.training.common import (
    final_metrics,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import INPUT_CHANNELS, load_grasp_windows
from pipeline.training.loop import fit
from pipeline.windows import HEIGHT_SCALE_M

NETWORK = "grasp"


def grasp_primitives() -> tuple[PrimitiveInfo, ...]:
    """The network's output channels: one grasp primitive per pre-shaped width (5.1.1)."""
    return tuple(
        PrimitiveInfo(grasp_primitive_name(i), "grasp", width)
        for i, width in enumerate(GRASP_WIDTHS_M)
    )


def _network_args(config: TrainGraspConfig) -> dict:
    return {
        "in_channels": len(INPUT_CHANNELS[config.channels]),
        "num_primitives": len(GRASP_WIDTHS_M),
    }


def _manifest(
    config: TrainGraspConfig, pixel_size_m: float, data_hash: str, metrics: dict
) -> ModelManifest:
    return ModelManifest(
        network=NETWORK,
        network_args=_network_args(config),
        input_channels=INPUT_CHANNELS[config.channels],
        pixel_size_m=pixel_size_m,
        height_scale_m=HEIGHT_SCALE_M,
        window_px=WINDOW_PX,
        stride=STRIDE,
        num_rotations=NUM_ROTATIONS,
        rotation_limit_rad=ROTATION_LIMIT_RAD,
        primitives=grasp_primitives(),
        bin_size_m=config.bin_size_m,
        training_data_hash=data_hash,
        code_revision=code_revision(),
        metrics=metrics,
        training=asdict(config),
    )


def train_grasp(
    tuples_path: Path, labels_path: Path, out_dir: Path, config: TrainGraspConfig
) -> dict:
    """Train the grasp network and write the model folder ``out_dir``; returns its metrics.

    Raises ``ValueError`` on no labels, labels of one class, labelled indices missing from
    the tuples, or a split that leaves the training or validation side empty.
    """
    out_dir = Path(out_dir)
    labels = read_grasp_labels(labels_path)
    data = load_grasp_windows(
        tuples_path, labels, config.channels, config.margin_px, GRASP_WIDTHS_M
    )
    train, val, split = split_by_episode(data, config)
    rng = np.random.default_rng([config.seed, 1])
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        model = GraspFCN(**_network_args(config))
        result = fit(model, train, val, config, rng)
    metrics = final_metrics(result, split)
    manifest = _manifest(config, data.pixel_size_m, data.data_hash, metrics)
    return write_training_folder(out_dir, model, manifest, result)
