"""int8 graphs: calibrated on logged scenes of the real collector, kept only where the int8
controller's decisions agree with fp32's, hashed like every model file, picked by "auto" on a
CPU without native bf16."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline import quantize
from pipeline.artifacts import INT8_ONNX_FILE, ArtifactError, load_manifest, sha256_of
from pipeline.controller import GraspController
from pipeline.convert import convert_logs
from pipeline.cpu import native_bf16
from pipeline.export import export_model
from pipeline.geometry import BinGeometry
from pipeline.quantize import decision_agreement, logged_scenes, quantize_folder
from pipeline.schema import write_tuples
from pipeline.tasks.semantic.controller import SemanticController
from stages import export as export_stage
from tests.models import edit_manifest, write_model_folder, write_semantic_model_folder
from tests.pipeline.conftest import TINY_LOG_ATTEMPTS
from tests.pipeline.test_train_semantic import _tuples as semantic_tuples


@pytest.fixture(scope="module")
def tuples(tiny_log, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("tuples") / "t.parquet"
    convert_logs([tiny_log], path, progress=False)
    return path


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("int8") / "train"
    write_model_folder(folder)
    return folder


@pytest.fixture(scope="module")
def kept(trained, tuples, tmp_path_factory) -> Path:
    """An export whose int8 graph is kept (the threshold lowered: the network is untrained)."""
    out = tmp_path_factory.mktemp("int8") / "model"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(quantize, "MIN_AGREEMENT", 0.0)
        export_model(trained, out, calibration=tuples, calibration_scenes=2, test_scenes=2)
    return out


def test_logged_scenes_are_the_tuples_images_spread_over_the_rows(tuples):
    scenes = logged_scenes(tuples, 100)
    assert len(scenes) == TINY_LOG_ATTEMPTS  # all rows when fewer than asked
    assert len(logged_scenes(tuples, 2)) == 2
    for scene in scenes:
        assert scene.depth.ndim == 2 and np.isfinite(scene.depth).all()
        assert scene.color is not None and scene.color.shape == (*scene.depth.shape, 3)


def test_logged_scenes_read_one_row_group_at_a_time_and_pick_the_same_rows(tuples, tmp_path):
    split = tmp_path / "split.parquet"
    table = pq.read_table(tuples)
    pq.write_table(table, split, row_group_size=1)
    assert pq.ParquetFile(split).num_row_groups == TINY_LOG_ATTEMPTS
    for count in (2, 3, 100):
        a, b = logged_scenes(tuples, count), logged_scenes(split, count)
        assert len(a) == len(b) == min(count, TINY_LOG_ATTEMPTS)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x.depth, y.depth)
            assert x.camera == y.camera


def test_an_agreeing_graph_is_written_hashed_and_measured(kept):
    manifest = load_manifest(kept)
    assert manifest.file_sha256[INT8_ONNX_FILE] == sha256_of(kept / INT8_ONNX_FILE)
    metrics = manifest.metrics
    assert metrics["int8_kept"] is True
    assert metrics["int8_calibration_scenes"] == metrics["int8_test_scenes"] == 2
    assert 0.0 <= metrics["int8_decision_agreement"] <= 1.0
    assert 0.0 <= metrics["int8_max_reward_difference"] < 0.5


def test_the_int8_backend_runs_close_to_fp32_and_auto_prefers_it(kept, tuples):
    fp32 = GraspController.from_folder(kept, backend="onnx")
    int8 = GraspController.from_folder(kept, backend="onnx-int8")
    scene = logged_scenes(tuples, 1)[0]
    geometry = BinGeometry(*fp32.manifest.bin_size_m)
    a, b = (c.infer(scene.depth, scene.color, scene.camera, geometry) for c in (fp32, int8))
    assert a.rewards.shape == b.rewards.shape
    assert 0 < np.abs(a.rewards - b.rewards)[a.valid].max() < 0.5  # int8, not the fp32 graph
    expected = "torch-bf16" if native_bf16() else "onnx-int8"
    assert GraspController.from_folder(kept).backend_name == expected


def test_a_graph_below_the_agreement_is_not_kept(trained, tuples, tmp_path, monkeypatch):
    monkeypatch.setattr(quantize, "MIN_AGREEMENT", 1.01)
    out = tmp_path / "model"
    export_model(trained, out, calibration=tuples, calibration_scenes=2, test_scenes=2)
    assert not (out / INT8_ONNX_FILE).exists()
    manifest = load_manifest(out)
    assert manifest.metrics["int8_kept"] is False and INT8_ONNX_FILE not in manifest.file_sha256
    expected = "torch-bf16" if native_bf16() else "onnx"
    assert GraspController.from_folder(out).backend_name == expected
    with pytest.raises(ArtifactError, match=r"has no model_int8\.onnx.*--calibration"):
        GraspController.from_folder(out, backend="onnx-int8")


def test_a_swapped_int8_graph_is_refused(kept, tmp_path):
    folder = Path(shutil.copytree(kept, tmp_path / "model"))
    (folder / INT8_ONNX_FILE).write_bytes((folder / "model.onnx").read_bytes())
    with pytest.raises(ArtifactError, match="is not the file"):
        GraspController.from_folder(folder, backend="onnx-int8")


def test_agreement_counts_a_decision_within_the_reward_tolerance(kept, tuples):
    controller = GraspController.from_folder(kept, backend="onnx")
    scene = logged_scenes(tuples, 1)[0]
    reference = controller.infer(
        scene.depth, scene.color, scene.camera, BinGeometry(*controller.manifest.bin_size_m)
    )
    assert decision_agreement([reference], [reference]) == 1.0
    rewards = np.where(reference.valid, reference.rewards, -np.inf)
    best = np.unravel_index(int(np.argmax(rewards)), rewards.shape)
    for drop, agrees in ((0.5 * quantize.AGREEMENT_REWARD_TOLERANCE, 1.0), (0.1, 0.0)):
        # the candidate prefers another valid action whose reference reward is `drop` lower
        other = np.argwhere(reference.valid & (rewards < rewards[best]))[0]
        changed = reference.rewards.copy()
        changed[tuple(other)] = reference.rewards[best] - drop
        ref = replace(reference, rewards=changed)
        candidate = reference.rewards.copy()
        candidate[tuple(other)] = 2.0
        got = decision_agreement([ref], [replace(reference, rewards=candidate)])
        assert got == agrees


def test_too_few_scenes_and_semantic_folders_without_targets_are_refused(trained, tuples, tmp_path):
    for count in (0, 2):  # none calibrating; only 1 left to check
        with pytest.raises(ValueError, match="at least 1 calibrating and 2 checking"):
            quantize_folder(trained, logged_scenes(tuples, 3), tmp_path / "x.onnx", count)
    write_semantic_model_folder(tmp_path / "semantic")  # these tuples image no object
    with pytest.raises(ValueError, match="no grasps with an object image"):
        export_model(tmp_path / "semantic", tmp_path / "out", calibration=tuples)
    assert not (tmp_path / "out").exists()


def test_the_stage_prints_the_agreement_and_refuses_a_missing(trained, tuples, tmp_path, capsys):
    export_stage.main(
        [
            "--model",
            str(trained),
            "--out",
            str(tmp_path / "m"),
            "--calibration",
            str(tuples),
            "--calibration-scenes",
            "1",
        ]
    )
    assert f"on {TINY_LOG_ATTEMPTS - 1} logged scenes" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:  # every row calibrating: none left to check
        export_stage.main(
            [
                "--model",
                str(trained),
                "--out",
                str(tmp_path / "k"),
                "--calibration",
                str(tuples),
                "--calibration-scenes",
                str(TINY_LOG_ATTEMPTS),
            ]
        )
    assert exit_info.value.code == 2 and "2 checking" in capsys.readouterr().err
    assert not (tmp_path / "k").exists()
    with pytest.raises(SystemExit) as exit_info:
        export_stage.main(
            ["--model", str(trained), "--out", str(tmp_path / "n"), "--calibration", "nope.parquet"]
        )
    assert exit_info.value.code == 2
    assert "--calibration nope.parquet is not a file" in capsys.readouterr().err


def test_a_semantic_fcn_is_calibrated_on_the_grasps_that_imaged_their_object(tmp_path):
    """The second input, the target's embedding, is calibrated and checked too: the bin before
    each grasp with its own object image as the target, decisions on eq. 5.11's reward."""
    tuples = tmp_path / "semantic.parquet"
    write_tuples(semantic_tuples(0), tuples)
    with_object = pq.read_table(tuples, columns=["object_color"]).column(0).is_valid()
    scenes = logged_scenes(tuples, 100, targets=True)
    assert len(scenes) == sum(with_object.to_pylist()) >= 6
    assert all(s.target is not None and s.target.ndim == 3 for s in scenes)
    write_semantic_model_folder(tmp_path / "train")
    # the synthetic images show 0.15 x 0.15 m: a bin that fits them
    edit_manifest(tmp_path / "train", lambda raw: raw | {"bin_size_m": [0.14, 0.14, 0.09]})
    out = tmp_path / "model"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(quantize, "MIN_AGREEMENT", 0.0)  # untrained: keep it to test it
        # the embeddings are scaled up 20x (tests/models.py): parity within 1e-4, not 1e-5
        export_model(tmp_path / "train", out, 1e-4, calibration=tuples, calibration_scenes=3)
    metrics = load_manifest(out).metrics
    assert metrics["int8_kept"] is True and metrics["int8_test_scenes"] == len(scenes) - 3
    assert (out / "object" / "model.onnx").is_file()  # the object NN stays, in fp32
    assert not (out / "object" / INT8_ONNX_FILE).exists()
    fp32 = SemanticController.from_folder(out, backend="onnx")
    int8 = SemanticController.from_folder(out)  # auto
    assert int8.backend_name == ("torch-bf16" if native_bf16() else "onnx-int8")
    scene = scenes[0]
    geometry = BinGeometry(*fp32.manifest.bin_size_m)
    for controller in (fp32, int8):
        controller.set_target(scene.target)
    a, b = (c.infer(scene.depth, scene.color, scene.camera, geometry) for c in (fp32, int8))
    if not native_bf16():
        assert 0 < np.abs(a.rewards - b.rewards)[a.valid].max() < 0.5
