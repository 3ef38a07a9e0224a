"""Model folders are checked on load: the manifest strictly typed and ranged, the model files'
SHA-256 against the manifest, the weights without unpickling code; errors name file and field."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import pytest

from pipeline.artifacts import (
    MANIFEST_FILE,
    ONNX_FILE,
    WEIGHTS_FILE,
    ArtifactError,
    load_manifest,
    load_torch_model,
)
from tests.models import edit_manifest, poison_weights, rehash, write_model_folder


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("artifacts") / "model"
    write_model_folder(folder, in_channels=1)
    return folder


@pytest.fixture
def folder(written, tmp_path) -> Path:
    """A fresh copy of the written folder, to alter."""
    return Path(shutil.copytree(written, tmp_path / "model"))


def _primitive(raw: dict, **changes) -> dict:
    return {**raw, "primitives": [{**raw["primitives"][0], **changes}, *raw["primitives"][1:]]}


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda r: {k: v for k, v in r.items() if k != "primitives"}, "lacks the key.* primitives"),
        (lambda r: {**r, "colour": True}, "unknown keys in manifest .*: colour"),
        (lambda r: [r], "must hold a JSON object, got list"),
        (lambda r: {**r, "pixel_size_m": "0.003125"}, "pixel_size_m must be a number"),
        (lambda r: {**r, "pixel_size_m": -0.003125}, r"pixel_size_m must be in \(0, 1\) m"),
        (lambda r: {**r, "window_px": 32.0}, "window_px must be an integer"),
        (lambda r: {**r, "num_rotations": 0}, "num_rotations must be >= 1"),
        (lambda r: {**r, "bin_size_m": [0.25, 0.15]}, "bin_size_m must be a list of 3 numbers"),
        (lambda r: {**r, "input_channels": "height"}, "input_channels must be a list"),
        (lambda r: {**r, "network": "fcn"}, "network must be one of grasp, .*got 'fcn'"),
        (lambda r: {**r, "network_args": {"in_channels": 1, "depth": 3}}, "network_args: .*depth"),
        (lambda r: {**r, "network_args": {"in_channels": 4}}, "takes 4 channels"),
        (lambda r: {**r, "primitives": r["primitives"][1:]}, "4 outputs, 3 primitives"),
        (lambda r: {**r, "primitives": [{"name": "a"}]}, r"primitives\[0\]' lacks the key.* kind"),
        (lambda r: _primitive(r, kind="lift"), "kind must be one of"),
        (lambda r: _primitive(r, gripper_width_m=None), "gripper_width_m must be in"),
        (lambda r: {**r, "file_sha256": {"../x": "0" * 64}}, r"file_sha256: '\.\./x'"),
    ],
)
def test_a_bad_manifest_is_refused_naming_file_and_field(folder, edit, message):
    edit_manifest(folder, edit)
    with pytest.raises(ArtifactError, match=message) as error:
        load_manifest(folder)
    assert str(folder / MANIFEST_FILE) in str(error.value)


def test_a_truncated_manifest_names_the_file(folder):
    path = folder / MANIFEST_FILE
    path.write_text(path.read_text()[:300])
    with pytest.raises(ArtifactError, match=re.escape(f"{path} is not valid JSON")):
        load_manifest(folder)


def test_the_files_are_hashed_at_save(written):
    manifest = load_manifest(written)
    assert set(manifest.file_sha256) == {WEIGHTS_FILE}
    digest = hashlib.sha256((written / WEIGHTS_FILE).read_bytes()).hexdigest()
    assert manifest.file_sha256[WEIGHTS_FILE] == digest


def test_a_folder_from_before_the_hashes_asks_for_a_re_export(folder):
    def legacy(raw: dict) -> dict:
        return {**{k: v for k, v in raw.items() if k != "file_sha256"}, "format_version": "1.0"}

    edit_manifest(folder, legacy)
    with pytest.raises(ArtifactError, match=r"lists no file hashes.*re-export the model"):
        load_torch_model(folder)


def test_garbage_swapped_or_unlisted_files_are_refused(folder, tmp_path):
    (folder / WEIGHTS_FILE).write_bytes(b"\x00 not a checkpoint")
    with pytest.raises(ArtifactError, match=re.escape(f"{folder / WEIGHTS_FILE} is not the file")):
        load_manifest(folder)
    write_model_folder(tmp_path / "other", in_channels=1, seed=1)
    shutil.copyfile(tmp_path / "other" / WEIGHTS_FILE, folder / WEIGHTS_FILE)
    with pytest.raises(ArtifactError, match="is not the file its manifest describes"):
        load_torch_model(folder)
    rehash(folder)  # the manifest's hash edited to match: the weights are not its model_id's
    with pytest.raises(ArtifactError, match="weights' hash is not the manifest's model_id"):
        load_torch_model(folder)
    shutil.copyfile(tmp_path / "other" / MANIFEST_FILE, folder / MANIFEST_FILE)
    (folder / ONNX_FILE).write_bytes(b"onnx?")  # added to the folder after it was written
    with pytest.raises(ArtifactError, match=re.escape(f"{folder / ONNX_FILE} is not listed")):
        load_manifest(folder)


def test_weights_that_would_run_code_are_refused_without_unsafe_advice(folder, tmp_path):
    marker = tmp_path / "code_ran"
    poison_weights(folder, marker)
    rehash(folder)
    with pytest.raises(ArtifactError, match=re.escape(f"{folder / WEIGHTS_FILE} is refused")) as e:
        load_torch_model(folder)
    assert "weights_only" not in str(e.value)
    assert not marker.exists()
