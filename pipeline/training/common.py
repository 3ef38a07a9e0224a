"""What every training stage shares: the episode split, CPU threads, the manifest of a planar
model, the output folder, and loading the exported grasp model that the shift and semantic
networks build on.

The output folder of a training stage holds the model folder of :mod:`pipeline.artifacts`
(``weights.pt``, ``manifest.json``; the export stage adds ``model.onnx``), ``metrics.json``
(the kept epoch's metrics and the training throughput), ``curves.csv`` and ``curves.png``
(per-epoch metrics). It is assembled next to its destination and renamed into place.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import (
    ArtifactError,
    ModelManifest,
    PrimitiveInfo,
    load_torch_model,
    save_artifact,
)
from pipeline.geometry import (
    GRASP_WIDTHS_M,
    NUM_ROTATIONS,
    ROTATION_LIMIT_RAD,
    WINDOW_PX,
    grasp_primitive_name,
)
from pipeline.networks import STRIDE, GraspFCN
from pipeline.provenance import code_revision
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import INPUT_CHANNELS, ActionWindows, validation_mask
from pipeline.training.loop import FitResult
from pipeline.training.plots import plot_curves, write_curves_csv
from pipeline.windows import HEIGHT_SCALE_M

METRICS_FILE = "metrics.json"
CURVES_CSV = "curves.csv"
CURVES_PNG = "curves.png"


def grasp_primitives() -> tuple[PrimitiveInfo, ...]:
    """A grasp network's output channels: one grasp primitive per pre-shaped width (5.1.1)."""
    return tuple(
        PrimitiveInfo(grasp_primitive_name(i), "grasp", width)
        for i, width in enumerate(GRASP_WIDTHS_M)
    )


def planar_manifest(
    network: str,
    network_args: dict,
    config: TrainGraspConfig,
    pixel_size_m: float,
    data_hash: str,
    metrics: dict,
) -> ModelManifest:
    """The manifest of a planar model trained here on grasp outputs: the controllers'
    geometry (window, stride, rotations of section 5.1.2), the grasp primitives, the input
    channels of ``config.channels``, and what it was trained from (``config`` is the
    training's dataclass config, with ``channels`` and ``bin_size_m``; a ``precision`` of
    ``"auto"`` is written as the one this machine used)."""
    training = asdict(config)
    if training.get("precision") == "auto":
        training["precision"] = "bf16" if config.uses_bf16 else "fp32"
    return ModelManifest(
        network=network,
        network_args=network_args,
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
        training=training,
    )


@contextlib.contextmanager
def torch_threads(num_threads: int) -> Iterator[None]:
    """PyTorch uses ``num_threads`` CPU threads inside the block (0: leave as is)."""
    previous = torch.get_num_threads()
    if num_threads:
        torch.set_num_threads(num_threads)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def split_by_episode(
    data: ActionWindows, config: TrainGraspConfig
) -> tuple[ActionWindows, ActionWindows, dict[str, int]]:
    """Training and validation windows (whole episodes on one side) and their counts.

    Raises ``ValueError`` when either side would be empty.
    """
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
    return train, val, split


def final_metrics(result: FitResult, split: dict[str, int]) -> dict:
    """The kept epoch's metrics with the epoch counts and the split sizes."""
    best = {k: v for k, v in result.best.items() if k != "epoch"}
    return {"best_epoch": result.best_epoch, "epochs_run": len(result.history), **best, **split}


def write_training_folder(
    out_dir: Path,
    model: torch.nn.Module,
    manifest: ModelManifest,
    result: FitResult,
    plot_options: dict | None = None,
    extra: Callable[[Path], None] | None = None,
) -> dict:
    """Write the model folder with its metrics and curves; returns the summary written.

    ``plot_options`` are keyword arguments of :func:`pipeline.training.plots.plot_curves`;
    ``extra(folder)`` writes further files into the folder before it replaces ``out_dir``.
    """
    out_dir = Path(out_dir)
    staging = out_dir.with_name(f".{out_dir.name}.staging")
    manifest = save_artifact(staging, model, manifest)
    summary = {
        **manifest.metrics,
        "model_id": manifest.model_id,
        "train_seconds": result.train_seconds,
        "train_windows_per_s": result.windows_per_s,
    }
    (staging / METRICS_FILE).write_text(json.dumps(summary, indent=2, sort_keys=True))
    write_curves_csv(result.history, staging / CURVES_CSV)
    plot_curves(result.history, staging / CURVES_PNG, result.best_epoch, **(plot_options or {}))
    if extra is not None:
        extra(staging)
    if out_dir.exists():
        shutil.rmtree(out_dir)
    os.replace(staging, out_dir)
    return summary


def load_grasp_model(folder: Path, config: TrainGraspConfig) -> tuple[GraspFCN, ModelManifest]:
    """The exported grasp model a combined network starts from or is put together with.

    Raises :class:`ArtifactError` for another network and ``ValueError`` when its input
    channels differ from ``config.channels`` (both branches see one input).
    """
    model, manifest = load_torch_model(folder)
    if manifest.network != "grasp" or not isinstance(model, GraspFCN):
        raise ArtifactError(f"{folder} is not a grasp model (network {manifest.network!r})")
    if tuple(manifest.input_channels) != INPUT_CHANNELS[config.channels]:
        raise ValueError(
            f"the grasp model takes {manifest.input_channels}, {config.SECTION} channels "
            f"{config.channels!r} give {INPUT_CHANNELS[config.channels]}: both branches share "
            "one input"
        )
    return model, manifest
