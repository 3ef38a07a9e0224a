"""Training the planar grasp network (thesis sections 5.1.2 and 5.1.3) into a model folder.

:func:`train_grasp` joins the grasp labels (eq. 5.1) with the tuples, crops the window at
every action pose, splits by episode, trains :class:`~pipeline.networks.GraspFCN` on the
masked BCE of eq. 5.2 with Adam, L2 regularisation, oversampling to a mean reward of 0.5 and
the gripper's pi symmetry as augmentation, stops early on the validation BCE, and writes:

* the model folder of :mod:`pipeline.artifacts` (``weights.pt``, ``manifest.json``; the
  export stage adds ``model.onnx``),
* ``metrics.json`` (metrics of the kept epoch, plus the training throughput),
* ``curves.csv`` and ``curves.png`` (per-epoch metrics).

The folder is assembled next to ``out_dir`` and renamed into place.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import ModelManifest, PrimitiveInfo, save_artifact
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
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import INPUT_CHANNELS, load_grasp_windows, validation_mask
from pipeline.training.loop import FitResult, fit
from pipeline.training.plots import plot_curves, write_curves_csv
from pipeline.windows import HEIGHT_SCALE_M

NETWORK = "grasp"
METRICS_FILE = "metrics.json"
CURVES_CSV = "curves.csv"
CURVES_PNG = "curves.png"


@contextlib.contextmanager
def _torch_threads(num_threads: int) -> Iterator[None]:
    previous = torch.get_num_threads()
    if num_threads:
        torch.set_num_threads(num_threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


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


def _final_metrics(result: FitResult, split: dict[str, int]) -> dict:
    best = {k: v for k, v in result.best.items() if k != "epoch"}
    return {
        "best_epoch": result.best_epoch,
        "epochs_run": len(result.history),
        **best,
        **split,
    }


def _write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True))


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
    is_val = validation_mask(data.episode_index, config.validation_fraction, config.seed)
    if is_val.all() or not is_val.any():
        side = "validation" if not is_val.any() else "training"
        raise ValueError(
            f"the episode split leaves no {side} data ({len(np.unique(data.episode_index))} "
            f"episodes, validation_fraction {config.validation_fraction}): collect more "
            "episodes or change the fraction or the seed"
        )
    train, val = data.subset(~is_val), data.subset(is_val)
    split = {
        "num_train": len(train),
        "num_val": len(val),
        "train_episodes": len(np.unique(train.episode_index)),
        "val_episodes": len(np.unique(val.episode_index)),
    }
    rng = np.random.default_rng([config.seed, 1])
    with torch.random.fork_rng(devices=[]), _torch_threads(config.num_threads):
        torch.manual_seed(config.seed)
        model = GraspFCN(**_network_args(config))
        result = fit(model, train, val, config, rng)
    metrics = _final_metrics(result, split)
    manifest = _manifest(config, data.pixel_size_m, data.data_hash, metrics)

    staging = out_dir.with_name(f".{out_dir.name}.staging")
    manifest = save_artifact(staging, model, manifest)
    summary = {
        **metrics,
        "model_id": manifest.model_id,
        "train_seconds": result.train_seconds,
        "train_windows_per_s": result.windows_per_s,
    }
    _write_json(staging / METRICS_FILE, summary)
    write_curves_csv(result.history, staging / CURVES_CSV)
    plot_curves(result.history, staging / CURVES_PNG, result.best_epoch)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    os.replace(staging, out_dir)
    return summary
