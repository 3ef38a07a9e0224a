"""Export: a trained model folder -> the deployable folder with a verified ``model.onnx``.

The ONNX graph has dynamic batch, height and width, so one file serves the 32 x 32 training
window and every inference canvas (eq. 5.3). Before anything is written, ONNX Runtime is
checked against PyTorch on random inputs of two image sizes: the largest absolute difference
of the sigmoid outputs must stay within ``tolerance``; it is stored in the manifest's
metrics (``onnx_parity_max_abs_diff``).
"""

from __future__ import annotations

import shutil
import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from pipeline.artifacts import ONNX_FILE, ModelManifest, load_torch_model, save_artifact
from pipeline.geometry import WINDOW_PX

PARITY_TOLERANCE = 1e-5
"""Largest accepted |sigmoid(onnx) - sigmoid(torch)|."""
PARITY_SHAPES = ((2, 40, 56), (1, 126, 126))
"""(batch, height, width) of the random parity inputs: a small crop and a default canvas."""
INPUT_NAME = "image"
OUTPUT_NAME = "logits"


class ExportError(RuntimeError):
    """The exported ONNX graph does not reproduce the PyTorch network."""


def export_onnx(model: torch.nn.Module, path: Path, in_channels: int | None = None) -> None:
    """Write ``model`` (eval mode) as ONNX: (B, C, H, W) float32 -> (B, P, H', W') logits.

    B, H and W are dynamic (H, W >= 32); ``in_channels`` defaults to ``model.in_channels``.
    The weights are stored inside the one file.
    """
    in_channels = in_channels if in_channels is not None else model.in_channels
    was_training = model.training
    model.eval()
    # Batch 2 and an input above the minimum, so that no dimension is specialised to 1 or 32.
    example = torch.zeros(2, in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
    dims = {
        0: torch.export.Dim("batch"),
        2: torch.export.Dim("height", min=WINDOW_PX),
        3: torch.export.Dim("width", min=WINDOW_PX),
    }
    try:
        with warnings.catch_warnings():
            # torch 2.13's exporter trips over its own pytree deprecation; nothing to act on.
            warnings.filterwarnings("ignore", r"`isinstance\(treespec, LeafSpec\)`", FutureWarning)
            torch.onnx.export(
                model,
                (example,),
                str(path),
                input_names=[INPUT_NAME],
                output_names=[OUTPUT_NAME],
                dynamic_shapes={INPUT_NAME: dims},
                dynamo=True,
                external_data=False,
                verbose=False,
            )
    finally:
        model.train(was_training)


def onnx_parity(
    model: torch.nn.Module,
    onnx_path: Path,
    in_channels: int,
    shapes: tuple[tuple[int, int, int], ...] = PARITY_SHAPES,
    seed: int = 0,
) -> float:
    """Largest |sigmoid(ONNX) - sigmoid(PyTorch)| over random inputs of the given shapes."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(seed)
    worst = 0.0
    for batch, height, width in shapes:
        image = torch.rand(batch, in_channels, height, width, generator=generator)
        with torch.no_grad():
            expected = torch.sigmoid(model(image)).numpy()
        (logits,) = session.run([OUTPUT_NAME], {INPUT_NAME: image.numpy()})
        if logits.shape != expected.shape:
            raise ExportError(f"ONNX output {logits.shape} != PyTorch output {expected.shape}")
        worst = max(worst, float(np.max(np.abs(1 / (1 + np.exp(-logits)) - expected))))
    return worst


def export_model(
    train_folder: Path, out_folder: Path, tolerance: float = PARITY_TOLERANCE
) -> ModelManifest:
    """Load the trained folder, verify its ONNX export and write the deployable folder.

    Raises :class:`ExportError` (and writes nothing) if ONNX Runtime differs from PyTorch by
    more than ``tolerance``. Returns the written manifest.
    """
    model, manifest = load_torch_model(train_folder)
    in_channels = len(manifest.input_channels)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / ONNX_FILE
        export_onnx(model, onnx_path, in_channels)
        parity = onnx_parity(model, onnx_path, in_channels)
        if not parity <= tolerance:
            raise ExportError(
                f"ONNX Runtime differs from PyTorch by {parity:.3g} (tolerance {tolerance:g})"
            )
        metrics = {
            **manifest.metrics,
            "onnx_parity_max_abs_diff": parity,
            "onnx_parity_input_shapes": [[b, in_channels, h, w] for b, h, w in PARITY_SHAPES],
        }

        def copy_verified(_model: torch.nn.Module, path: Path) -> None:
            shutil.copyfile(onnx_path, path)

        return save_artifact(
            out_folder, model, replace(manifest, metrics=metrics), onnx_writer=copy_verified
        )
