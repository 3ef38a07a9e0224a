"""Export: ONNX parity with PyTorch at two image sizes, the manifest, and no unpickling."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch
from torch import nn

from pipeline.artifacts import (
    MANIFEST_FILE,
    ONNX_FILE,
    WEIGHTS_FILE,
    ModelManifest,
    PrimitiveInfo,
    load_manifest,
    load_torch_model,
    save_artifact,
)
from pipeline.export import PARITY_TOLERANCE, export_onnx, onnx_parity
from pipeline.export import export_model as export_model_folder
from pipeline.geometry import GRASP_WIDTHS_M, NETWORK_PIXEL_SIZE_M
from pipeline.networks import GraspFCN
from pipeline.windows import CHANNELS_RGBD
from stages import export as export_stage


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


def untrained_network(in_channels: int = 4, seed: int = 0) -> GraspFCN:
    """A fresh GraspFCN in eval mode whose batch norms have non-trivial running statistics."""
    torch.manual_seed(seed)
    model = GraspFCN(in_channels=in_channels, num_primitives=len(GRASP_WIDTHS_M))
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


class _TouchOnLoad:
    """Unpickling this creates ``path``: stands in for a weights file that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def poison_weights(folder: Path, marker: Path) -> None:
    torch.save({"head.weight": _TouchOnLoad(marker)}, folder / WEIGHTS_FILE)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, Path, ModelManifest]:
    """A trained-style folder and its export through the stage's command line."""
    root = tmp_path_factory.mktemp("export")
    write_model_folder(root / "train")
    export_stage.main(["--model", str(root / "train"), "--out", str(root / "model")])
    return root / "train", root / "model", load_manifest(root / "model")


def test_onnx_matches_torch_at_two_image_sizes(exported):
    _, folder, manifest = exported
    model, _ = load_torch_model(folder)
    session = ort.InferenceSession(str(folder / ONNX_FILE), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(7)
    for shape in [(3, 4, 32, 32), (2, 4, 70, 94)]:
        image = torch.rand(*shape, generator=generator) * 2
        with torch.no_grad():
            expected = torch.sigmoid(model(image)).numpy()
        (logits,) = session.run(None, {session.get_inputs()[0].name: image.numpy()})
        outputs = (shape[0], 4, (shape[2] - 32) // 2 + 1, (shape[3] - 32) // 2 + 1)
        assert logits.shape == expected.shape == outputs
        assert np.max(np.abs(1 / (1 + np.exp(-logits)) - expected)) <= PARITY_TOLERANCE
    assert manifest.metrics["onnx_parity_max_abs_diff"] <= PARITY_TOLERANCE
    assert len(manifest.metrics["onnx_parity_input_shapes"]) == 2


def test_deployable_folder_has_weights_onnx_and_manifest(exported):
    train, folder, manifest = exported
    assert {p.name for p in folder.iterdir()} == {WEIGHTS_FILE, ONNX_FILE, MANIFEST_FILE}
    assert load_manifest(folder) == manifest
    assert manifest.model_id == load_manifest(train).model_id != ""
    raw = json.loads((folder / MANIFEST_FILE).read_text())
    assert (
        raw["metrics"]["onnx_parity_max_abs_diff"] == manifest.metrics["onnx_parity_max_abs_diff"]
    )
    assert not list(folder.parent.glob(".*.tmp"))


def test_parity_check_fails_on_a_graph_of_other_weights(exported):
    _, folder, _ = exported
    other = untrained_network(seed=1)
    assert onnx_parity(other, folder / ONNX_FILE, in_channels=4) > 1e-3


def test_an_impossible_tolerance_raises_and_writes_nothing(exported, tmp_path):
    train, _, _ = exported
    with pytest.raises(RuntimeError, match="differs from PyTorch"):
        export_model_folder(train, tmp_path / "model", tolerance=-1.0)
    assert not (tmp_path / "model").exists()


def test_loading_weights_never_unpickles_code(tmp_path):
    write_model_folder(tmp_path / "model")
    marker = tmp_path / "code_ran"
    poison_weights(tmp_path / "model", marker)
    with pytest.raises(pickle.UnpicklingError):
        load_torch_model(tmp_path / "model")
    with pytest.raises(pickle.UnpicklingError):
        export_model_folder(tmp_path / "model", tmp_path / "out")
    assert not marker.exists()


def test_stage_reports_a_missing_folder(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        export_stage.main(["--model", str(tmp_path / "none"), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "no model folder" in capsys.readouterr().err
