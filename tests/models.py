"""Model folders for tests: untrained networks with complete manifests (grasp, grasp+shift)."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from pipeline.artifacts import WEIGHTS_FILE, ModelManifest, PrimitiveInfo, save_artifact
from pipeline.export import export_onnx
from pipeline.geometry import (
    GRASP_WIDTHS_M,
    NETWORK_PIXEL_SIZE_M,
    SHIFT_BIN_INNER_M,
    SHIFT_DIRECTIONS,
)
from pipeline.networks import GraspFCN
from pipeline.training.config import TrainShiftConfig
from pipeline.training.shift import combine, combined_manifest
from pipeline.windows import CHANNELS_RGBD


def grasp_manifest(in_channels: int = 4) -> ModelManifest:
    """A complete manifest of the planar grasp network (section 5.1.2) for tests."""
    return ModelManifest(
        network="grasp",
        network_args={"in_channels": in_channels, "num_primitives": len(GRASP_WIDTHS_M)},
        input_channels=CHANNELS_RGBD[:in_channels],
        pixel_size_m=NETWORK_PIXEL_SIZE_M,
        height_scale_m=0.1,
        window_px=32,
        stride=2,
        num_rotations=20,
        rotation_limit_rad=1.484,
        primitives=tuple(
            PrimitiveInfo(f"grasp_{i}", "grasp", w) for i, w in enumerate(GRASP_WIDTHS_M)
        ),
        bin_size_m=(0.25, 0.15, 0.09),
        training_data_hash="test",
        code_revision="test",
    )


def untrained_network(
    in_channels: int = 4, seed: int = 0, num_primitives: int = len(GRASP_WIDTHS_M)
) -> GraspFCN:
    """A fresh GraspFCN in eval mode whose batch norms have non-trivial running statistics."""
    torch.manual_seed(seed)
    model = GraspFCN(in_channels=in_channels, num_primitives=num_primitives)
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, nn.BatchNorm2d):
                module.running_mean.uniform_(-0.3, 0.3)
                module.running_var.uniform_(0.3, 2.0)
                module.weight.uniform_(0.5, 2.0)
                module.bias.uniform_(-0.2, 0.2)
    return model.eval()


def write_model_folder(
    folder: Path, in_channels: int = 4, seed: int = 0, onnx: bool = False
) -> ModelManifest:
    """An untrained model folder as ``train_grasp`` writes it (``onnx``: as export writes it)."""
    model = untrained_network(in_channels, seed)
    return save_artifact(
        folder, model, grasp_manifest(in_channels), onnx_writer=export_onnx if onnx else None
    )


def write_combined_model_folder(
    folder: Path, in_channels: int = 4, seed: int = 0, onnx: bool = False
) -> ModelManifest:
    """An untrained grasp+shift folder as ``train_shift`` writes it (``onnx``: as exported)."""
    grasp = untrained_network(in_channels, seed)
    shift = untrained_network(in_channels, seed + 1, num_primitives=len(SHIFT_DIRECTIONS))
    manifest = combined_manifest(
        grasp_manifest(in_channels),
        TrainShiftConfig(bin_size_m=SHIFT_BIN_INNER_M),
        NETWORK_PIXEL_SIZE_M,
        "test",
        {},
    )
    return save_artifact(
        folder, combine(grasp, shift), manifest, onnx_writer=export_onnx if onnx else None
    )


class _TouchOnLoad:
    """Unpickling this creates ``path``: stands in for a weights file that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def poison_weights(folder: Path, marker: Path) -> None:
    torch.save({"head.weight": _TouchOnLoad(marker)}, folder / WEIGHTS_FILE)
