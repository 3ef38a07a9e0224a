"""Export: ONNX parity with PyTorch at two image sizes, the manifest, and no unpickling."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from pipeline.artifacts import (
    MANIFEST_FILE,
    ONNX_FILE,
    WEIGHTS_FILE,
    ArtifactError,
    ModelManifest,
    load_manifest,
    load_torch_model,
)
from pipeline.export import PARITY_TOLERANCE, onnx_parity
from pipeline.export import export_model as export_model_folder
from stages import export as export_stage
from tests.models import poison_weights, rehash, untrained_network, write_model_folder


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
    folder = tmp_path / "model"
    write_model_folder(folder)
    marker = tmp_path / "code_ran"
    poison_weights(folder, marker)
    with pytest.raises(ArtifactError, match=r"weights\.pt is not the file its manifest describes"):
        load_torch_model(folder)
    rehash(folder)  # the manifest edited to match the poisoned file
    for load in (load_torch_model, lambda f: export_model_folder(f, tmp_path / "out")):
        with pytest.raises(ArtifactError, match=r"weights\.pt is refused") as error:
            load(folder)
        assert "weights_only" not in str(error.value)
    assert not marker.exists() and not (tmp_path / "out").exists()


def test_the_export_lists_the_hash_of_each_file_it_writes(exported):
    _, folder, manifest = exported
    assert manifest.file_sha256 == {
        name: hashlib.sha256((folder / name).read_bytes()).hexdigest()
        for name in (WEIGHTS_FILE, ONNX_FILE)
    }


def test_stage_reports_a_missing_folder(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        export_stage.main(["--model", str(tmp_path / "none"), "--out", str(tmp_path / "out")])
    assert exit_info.value.code == 2
    assert "no model folder" in capsys.readouterr().err
