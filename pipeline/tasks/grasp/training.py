"""Training the planar grasp network (thesis sections 5.1.2 and 5.1.3) into a model folder.

:func:`train_grasp` joins the grasp labels (eq. 5.1) with the tuples, crops the window at
every action pose, splits by episode, trains :class:`~pipeline.networks.GraspFCN` on the
masked BCE of eq. 5.2 with Adam, L2 regularisation, oversampling to a mean reward of 0.5 and
the gripper's pi symmetry as augmentation, stops early on the validation BCE, and writes the
output folder of :mod:`pipeline.training.common`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from pipeline.geometry import (
    GRASP_WIDTHS_M,
)
from pipeline.networks import GraspFCN
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.training.common import (
    final_metrics,
    planar_manifest,
    split_by_episode,
    torch_threads,
    write_training_folder,
)
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import INPUT_CHANNELS, concat_windows, load_grasp_windows
from pipeline.training.loop import fit

NETWORK = "grasp"


def _network_args(config: TrainGraspConfig) -> dict:
    return {
        "in_channels": len(INPUT_CHANNELS[config.channels]),
        "num_primitives": len(GRASP_WIDTHS_M),
    }


def train_grasp(
    sources: Sequence[tuple[Path, Path]], out_dir: Path, config: TrainGraspConfig
) -> dict:
    """Train the grasp network on ``sources`` and write the model folder ``out_dir``; returns
    its metrics.

    ``sources`` are ``(tuples, grasp labels)`` pairs, trained on as one dataset in the order
    given (:func:`~pipeline.training.dataset.concat_windows`): one pair for a chain's own
    grasps, more to add another chain's (the 6-DoF chain's last round learns the planar
    rounds' grasps too, docs/deviations.md). Raises ``ValueError`` on no sources, no labels,
    labels of one class, labelled indices missing from their tuples, or a split that leaves
    the training or validation side empty.
    """
    out_dir = Path(out_dir)
    data = concat_windows(
        [
            load_grasp_windows(
                tuples_path,
                read_grasp_labels(labels_path),
                config.channels,
                config.margin_px,
                GRASP_WIDTHS_M,
            )
            for tuples_path, labels_path in sources
        ]
    )
    train, val, split = split_by_episode(data, config)
    rng = np.random.default_rng([config.seed, 1])
    with torch.random.fork_rng(devices=[]), torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        model = GraspFCN(**_network_args(config))
        result = fit(model, train, val, config, rng)
    metrics = final_metrics(result, split)
    manifest = planar_manifest(
        NETWORK, _network_args(config), config, data.pixel_size_m, data.data_hash, metrics
    )
    return write_training_folder(out_dir, model, manifest, result)
