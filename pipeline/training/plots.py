"""Training curves: a CSV for ``dvc plots`` and a PNG that renders offline (Fig. 5.5 style)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from matplotlib.figure import Figure


def write_curves_csv(history: list[dict[str, float]], path: Path) -> None:
    """One row per epoch, one column per metric (header first), written atomically."""
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    os.replace(tmp, path)


GRASP_QUALITY = (
    ("val_accuracy", "accuracy"),
    ("val_precision_top5", "precision, top 5 %"),
    ("val_precision_top20", "precision, top 20 %"),
    ("val_positive_rate", "positive rate"),
)
"""Validation curves of the grasp network: history key, legend label."""


def plot_curves(
    history: list[dict[str, float]],
    path: Path,
    best_epoch: int,
    loss_name: str = "bce",
    loss_title: str = "Loss (eq. 5.2)",
    quality: tuple[tuple[str, str], ...] = GRASP_QUALITY,
) -> None:
    """The loss (train, validation) and validation quality metrics vs. epoch, as a PNG.

    ``loss_name`` is the task's monitored metric (history keys ``train_<name>``,
    ``val_<name>``); ``quality`` lists (history key, label) drawn on a 0-1 scale.
    """
    epochs = [h["epoch"] for h in history]
    figure = Figure(figsize=(9, 3.5), layout="constrained")
    loss, quality_axes = figure.subplots(1, 2)
    loss.plot(epochs, [h[f"train_{loss_name}"] for h in history], label="train (augmented)")
    loss.plot(epochs, [h[f"val_{loss_name}"] for h in history], label="validation")
    loss.set(xlabel="epoch", ylabel=loss_name.upper(), title=loss_title)
    for name, label in quality:
        quality_axes.plot(epochs, [h[name] for h in history], label=label)
    quality_axes.set(xlabel="epoch", ylim=(0, 1.02), title="Validation")
    for axes in (loss, quality_axes):
        axes.axvline(best_epoch, color="grey", linestyle=":", linewidth=1)
        axes.legend(fontsize="small")
        axes.grid(alpha=0.3)
    tmp = path.with_name(f".{path.name}.tmp.png")
    figure.savefig(tmp, dpi=100)
    os.replace(tmp, path)
