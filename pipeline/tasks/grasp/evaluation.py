"""Planar grasping, evaluated: the records the closed-loop trials write and the scores of
models on logged data (thesis sections 5.1.3-5.1.4); :mod:`pipeline.tasks.grasp.report` draws and
writes them."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import load_torch_model
from pipeline.geometry import BIN_MARGIN_M, GRASP_WIDTHS_M, BinGeometry, OrthographicCamera
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.training.dataset import load_grasp_windows, validation_mask
from pipeline.training.loop import executed_logits
from pipeline.training.metrics import grasp_metrics
from pipeline.windows import canvas_size_px, output_poses, rotated_canvases


@dataclass(frozen=True)
class HeatmapSample:
    """One observation and the controller's rewards for the Fig. 5.2-style figure."""

    title: str
    depth: np.ndarray
    """(H, W) float32 metres."""
    camera: OrthographicCamera
    rewards: np.ndarray
    """(R, P, H', W') grasp probabilities."""
    x: np.ndarray
    """(R, H', W') bin-frame metres of each output."""
    y: np.ndarray
    chosen_xy: tuple[float, float]
    mask: np.ndarray | None = None
    """(R, H', W') outputs that count (inside the bin); None: all."""
    output_spacing_m: float = 0.00625
    """Distance between neighbouring outputs (network stride x its pixel size)."""
    color: np.ndarray | None = None
    """(H, W, 3) uint8 RGB of the same view, if rendered."""


def percentile_summary(values: Sequence[float]) -> dict:
    if not values:
        return {"median": float("nan"), "p95": float("nan"), "count": 0}
    arr = np.asarray(values, dtype=float)
    return {
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "count": int(arr.size),
    }


def max_reward_vs_resolution(
    model: torch.nn.Module,
    images: Sequence[torch.Tensor],
    camera: OrthographicCamera,
    bin_geometry: BinGeometry,
    rotation_limit_rad: float,
    rotation_counts: Sequence[int] = (1, 2, 5, 10, 20, 40),
    output_steps: Sequence[int] = (1, 2, 3, 4, 6, 8),
    margin_m: float = BIN_MARGIN_M,
) -> dict:
    """Fig. 5.7: mean over images of the maximum grasp reward in the bin.

    Rotational resolution: ``rotation_counts`` angles over +-limit (one angle: 0). Translational
    resolution: keep every k-th output in both directions (k in ``output_steps``) at 20
    rotations; the spacing is 2 px * k.
    """
    side = canvas_size_px(bin_geometry, camera.pixel_size_m)

    def rewards(image: torch.Tensor, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            logits = model(rotated_canvases(image, camera, angles, side))
        x, y = output_poses(camera, angles, side)
        mask = bin_geometry.contains_xy(x, y, margin_m)
        return torch.sigmoid(logits).amax(dim=1).numpy(), mask

    def angles_for(count: int) -> np.ndarray:
        return (
            np.zeros(1)
            if count == 1
            else np.linspace(-rotation_limit_rad, rotation_limit_rad, count)
        )

    by_rotations = []
    for count in rotation_counts:
        maxima = []
        for image in images:
            r, mask = rewards(image, angles_for(count))
            maxima.append(float(r[mask].max()))
        by_rotations.append(float(np.mean(maxima)))
    by_step = []
    for step in output_steps:
        maxima = []
        for image in images:
            r, mask = rewards(image, angles_for(20))
            sub, sub_mask = r[:, ::step, ::step], mask[:, ::step, ::step]
            maxima.append(float(sub[sub_mask].max()))
        by_step.append(float(np.mean(maxima)))
    return {
        "rotation_counts": list(rotation_counts),
        "rotation_resolution_deg": [
            float(np.degrees(2 * rotation_limit_rad / max(c - 1, 1))) if c > 1 else 180.0
            for c in rotation_counts
        ],
        "max_reward_by_rotations": by_rotations,
        "output_steps": list(output_steps),
        "translation_resolution_mm": [2 * camera.pixel_size_m * 1e3 * k for k in output_steps],
        "max_reward_by_translation": by_step,
    }


def score_on_final_validation(train_folders: Sequence[Path], tuples: Path, labels: Path) -> list:
    """Every round's model on the validation episodes of the final dataset (Fig. 5.5).

    The thesis validates each training-set size "on the evaluation set of the final dataset";
    the split is by a seeded hash of the episode, so an episode validated here was never in
    any round's training data. Returns one :func:`grasp_metrics` dict per folder.
    """
    _, final = load_torch_model(train_folders[-1])
    config = final.training
    data = load_grasp_windows(
        tuples, read_grasp_labels(labels), config["channels"], 0, GRASP_WIDTHS_M
    )
    validation = data.subset(
        validation_mask(data.episode_index, config["validation_fraction"], config["seed"])
    )
    scores = []
    for folder in train_folders:
        model, _ = load_torch_model(folder)
        with torch.no_grad():
            logits = executed_logits(model, validation)
        scores.append(grasp_metrics(logits, validation.reward.numpy()))
    return scores
