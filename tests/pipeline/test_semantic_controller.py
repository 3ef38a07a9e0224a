"""The semantic controller: eq. 5.11, heatmap = windowed network, embedding cache, backends."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.artifacts import WEIGHTS_FILE, ArtifactError, load_torch_model
from pipeline.controller import GraspController, Inference
from pipeline.inference.backends import fold_batch_norm
from pipeline.inference.plan import ControllerError
from pipeline.object_image import object_network_input
from pipeline.tasks.semantic.controller import (
    OBJECT_FOLDER,
    TABLE_5_12_PHASES,
    ObjectEmbedder,
    SemanticController,
    table_5_12_timings,
)
from pipeline.windows import crop_windows
from tests.models import edit_manifest, write_model_folder, write_semantic_model_folder
from tests.pipeline.test_controller import (
    BIN,
    CELL_CAMERA,
    NETWORK_CAMERA,
    network_image,
    scene_images,
)

P = 4
"""Grasp primitives of the test model (and as many object primitives)."""


def object_image(seed: int) -> np.ndarray:
    """(64, 64, 3) uint8: a coloured block on a grey table."""
    rng = np.random.default_rng(seed)
    image = np.full((64, 64, 3), 120, np.uint8)
    top, left = rng.integers(8, 30, 2)
    size = rng.integers(12, 26)
    image[top : top + size, left : left + size] = rng.integers(0, 255, 3)
    return image


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("models")
    write_semantic_model_folder(root / "semantic", onnx=True)
    write_model_folder(root / "grasp")
    return {"semantic": root / "semantic", "grasp": root / "grasp"}


@pytest.fixture(scope="module")
def controller(folders) -> SemanticController:
    controller = SemanticController.from_folder(folders["semantic"], backend="torch")
    controller.set_target(object_image(0))
    return controller


@pytest.fixture(scope="module")
def images() -> tuple[np.ndarray, np.ndarray]:
    return scene_images(CELL_CAMERA)


@pytest.fixture(scope="module")
def inference(controller, images) -> Inference:
    return controller.infer(*images, CELL_CAMERA, BIN)


def test_rewards_hold_grasp_then_object_channels(controller, inference):
    assert inference.rewards.shape == (20, 2 * P, 48, 48)
    assert inference.rewards.dtype == np.float32
    assert inference.rewards.min() >= 0 and inference.rewards.max() <= 1
    kinds = [p.kind for p in controller.manifest.primitives]
    assert kinds == ["grasp"] * P + ["object"] * P
    # an object primitive is valid where its grasp of the same width is
    np.testing.assert_array_equal(inference.valid[:, :P], inference.valid[:, P:])


def test_combination_is_the_weighted_geometric_mean(controller, inference):
    rng = np.random.default_rng(0)
    rewards = rng.uniform(0.01, 1.0, inference.rewards.shape).astype(np.float32)
    raw = Inference(rewards, inference.plan, {"total": 1.0})
    r_g, r_o = rewards[:, :P], rewards[:, P:]
    planar = controller.combined(raw, 0.0)
    np.testing.assert_array_equal(planar.rewards[:, :P], r_g)
    np.testing.assert_allclose(controller.combined(raw, 1.0).rewards[:, :P], r_o, rtol=1e-6)
    half = controller.combined(raw, 0.5)
    np.testing.assert_allclose(half.rewards[:, :P], np.sqrt(r_g * r_o), rtol=1e-5)
    np.testing.assert_array_equal(half.rewards[:, P:], r_o)  # object channels unchanged
    np.testing.assert_allclose(
        controller.combined(raw, 0.25).rewards[:, :P], r_g**0.75 * r_o**0.25, rtol=1e-5
    )
    assert half.timings_ms["total"] == pytest.approx(1.0 + half.timings_ms["combine"])
    assert np.all(raw.rewards == rewards)  # the input is not modified
    with pytest.raises(ValueError, match=r"object_weight must be in \[0, 1\]"):
        controller.combined(raw, 1.5)


def test_selection_follows_the_object_weight(controller, images, inference):
    """One grasp sure to succeed on the wrong object, one less sure on the target: w moves
    Top(1) from the first to the second, and the decision reports r."""
    depth, _ = images
    valid = inference.valid[:, 0]
    (r1, i1, j1), (r2, i2, j2) = np.argwhere(valid)[[0, -1]]
    rewards = np.full(inference.rewards.shape, 0.1, np.float32)
    rewards[r1, 0, i1, j1], rewards[r1, P, i1, j1] = 0.99, 0.05
    rewards[r2, 0, i2, j2], rewards[r2, P, i2, j2] = 0.6, 0.95
    raw = Inference(rewards, inference.plan, {"total": 0.0})
    picks = {}
    for w in (0.0, 0.5, 1.0):
        decision = controller.select(
            controller.combined(raw, w), "top:1", np.random.default_rng(0), depth, CELL_CAMERA
        )
        assert decision.kind == "grasp" and decision.primitive_index == 0
        picks[w] = (decision.rotation_index, decision.output_index, decision.estimated_reward)
    assert picks[0.0] == (r1, (i1, j1), pytest.approx(0.99))
    assert picks[0.5] == (r2, (i2, j2), pytest.approx(np.sqrt(0.6 * 0.95)))
    assert picks[1.0] == (r2, (i2, j2), pytest.approx(0.95))


def test_rewards_equal_the_network_on_the_window_with_the_same_embedding(
    folders, controller, images, inference
):
    """The embedding expanded over the heatmap (Fig. 5.32 b) = the windowed computation (a)."""
    depth, color = images
    model = controller.backend.model
    embedder, _ = load_torch_model(folders["semantic"] / OBJECT_FOLDER)
    with torch.no_grad():
        embedding = embedder(torch.from_numpy(object_network_input(object_image(0)))[None])
    np.testing.assert_allclose(controller.embedding, embedding[0].numpy(), atol=1e-6)

    rng = np.random.default_rng(0)
    candidates = np.argwhere(inference.valid.any(axis=1))  # (N, 3) r, i, j
    r, i, j = candidates[rng.choice(len(candidates), 40, replace=False)].T
    poses = np.stack([inference.x[r, i, j], inference.y[r, i, j], inference.angles[r]], axis=1)
    image = network_image(depth, color)
    windows = crop_windows(image.expand(len(poses), -1, -1, -1), NETWORK_CAMERA, poses)
    with torch.no_grad():
        expected = torch.sigmoid(model(windows, embedding.expand(len(poses), -1)))[:, :, 0, 0]
    np.testing.assert_allclose(inference.rewards[r, :, i, j], expected.numpy(), atol=1e-5)
    assert len(set(r)) > 5

    # ... and a whole step reports r_g^(1-w) r_o^w of the window at its decision pose
    w = 0.3
    decision = controller.step(
        depth, color, CELL_CAMERA, BIN, object_image(0), "random", rng, object_weight=w
    )
    pose = np.array([[decision.pose.x, decision.pose.y, decision.pose.a]])
    window = crop_windows(image, NETWORK_CAMERA, pose)
    with torch.no_grad():
        out = torch.sigmoid(model(window, embedding))[0, :, 0, 0].numpy()
    k = decision.primitive_index
    assert decision.estimated_reward == pytest.approx(out[k] ** (1 - w) * out[P + k] ** w, abs=1e-5)


def test_the_embedding_is_computed_once_per_target_image(folders, images):
    controller = SemanticController.from_folder(folders["semantic"], backend="torch")
    calls = []
    network = controller.embedder.backend

    def counted(batch: torch.Tensor) -> torch.Tensor:
        calls.append(tuple(batch.shape))
        return network(batch)

    controller.embedder.backend = counted
    first, second = object_image(0), object_image(1)
    assert controller.set_target(first)["embedding_cached"] == 0.0
    assert calls == [(1, 3, 64, 64)]
    embedding, first_id = controller.embedding.copy(), controller.target_id
    timings = controller.set_target(first.copy())  # same bytes, another array
    assert timings["embedding_cached"] == 1.0 and timings["embedding"] >= 0
    assert len(calls) == 1
    a = controller.infer(*images, CELL_CAMERA, BIN)

    assert controller.set_target(second)["embedding_cached"] == 0.0
    assert len(calls) == 2 and controller.target_id != first_id
    assert not np.allclose(controller.embedding, embedding)
    b = controller.infer(*images, CELL_CAMERA, BIN)
    np.testing.assert_array_equal(a.rewards[:, :P], b.rewards[:, :P])  # r_g ignores the target
    assert not np.allclose(a.rewards[:, P:], b.rewards[:, P:])

    decision = controller.step(*images, CELL_CAMERA, BIN, first, "top:1", np.random.default_rng(0))
    assert len(calls) == 2 and decision.timings_ms["embedding_cached"] == 1.0
    np.testing.assert_array_equal(controller.embedding, embedding)
    assert controller.target_id == first_id


def test_step_timings_group_into_the_phases_of_table_5_12(controller, images):
    decision = controller.step(
        *images, CELL_CAMERA, BIN, object_image(0), "top:1", np.random.default_rng(0)
    )
    timings = decision.timings_ms
    assert {"embedding", "embedding_cached", "combine", "select", "network"} <= set(timings)
    phases = table_5_12_timings(timings)
    assert (
        list(phases)
        == list(TABLE_5_12_PHASES)
        == [
            "embedding",
            "preprocess",
            "network",
            "selection",
            "total",
        ]
    )
    assert phases["selection"] == pytest.approx(
        sum(timings[k] for k in ("combine", "select", "height", "heatmap"))
    )
    parts = sum(v for k, v in phases.items() if k != "total")
    assert 0 < parts <= phases["total"] == timings["total"]
    planar = table_5_12_timings({"preprocess": 1.0, "rotate": 2.0, "select": 3.0, "total": 7.0})
    assert planar == {
        "embedding": 0.0,
        "preprocess": 3.0,
        "network": 0.0,
        "selection": 3.0,
        "total": 7.0,
    }


def test_backends_agree_with_torch(folders, images, inference):
    reference = SemanticController.from_folder(folders["semantic"], backend="torch")
    expected = {}
    for seed in (0, 1):
        reference.set_target(object_image(seed))
        expected[seed] = reference.infer(*images, CELL_CAMERA, BIN).rewards
    valid = inference.valid
    change = np.abs(expected[1] - expected[0])[:, P:][valid[:, P:]]
    assert change.max() > 0.05  # the target matters, so a frozen embedding would show
    for backend, tolerance in {"onnx": 1e-5, "torch-bf16": 1e-2}.items():
        other = SemanticController.from_folder(folders["semantic"], backend=backend)
        for seed in (0, 1):  # the second target runs through the same traced shapes
            other.set_target(object_image(seed))
            rewards = other.infer(*images, CELL_CAMERA, BIN).rewards
            assert np.max(np.abs(rewards - expected[seed])[valid]) <= tolerance, backend
    torch_embedder = ObjectEmbedder.from_folder(folders["semantic"] / OBJECT_FOLDER, "torch")
    onnx_embedder = ObjectEmbedder.from_folder(folders["semantic"] / OBJECT_FOLDER, "onnx")
    np.testing.assert_allclose(
        onnx_embedder.embed(object_image(2)), torch_embedder.embed(object_image(2)), atol=1e-4
    )


def test_folded_batch_norm_keeps_the_embedding_input(folders):
    model, _ = load_torch_model(folders["semantic"])
    image, embedding = torch.rand(2, 4, 40, 50), torch.randn(2, 32)
    with torch.no_grad():
        np.testing.assert_allclose(
            fold_batch_norm(model)(image, embedding), model(image, embedding), atol=1e-5
        )


def test_inputs_it_cannot_act_on_are_rejected(folders, images):
    controller = SemanticController.from_folder(folders["semantic"], backend="torch")
    with pytest.raises(ControllerError, match=r"no target object: call set_target"):
        controller.infer(*images, CELL_CAMERA, BIN)
    for bad in (
        np.zeros((32, 32, 3), np.uint8),
        np.zeros((64, 64, 3), np.float32),
        np.zeros((64, 64), np.uint8),
    ):
        with pytest.raises(ControllerError, match=r"an object image must be \(64, 64, 3\) uint8"):
            controller.set_target(bad)
    assert controller.target_id is None and controller.embedding is None
    controller.set_target(object_image(0))
    inference = controller.infer(*images, CELL_CAMERA, BIN)
    with pytest.raises(ControllerError, match="selects grasps"):
        controller.select(
            inference, "top:1", np.random.default_rng(0), images[0], CELL_CAMERA, kind="object"
        )


def test_folders_it_cannot_run_are_rejected(folders, tmp_path):
    with pytest.raises(ArtifactError, match="semantic grasping needs a 'semantic_grasp' network"):
        SemanticController.from_folder(folders["grasp"], backend="torch")
    with pytest.raises(
        ArtifactError, match=r"use pipeline\.tasks\.semantic\.controller\.SemanticController"
    ):
        GraspController.from_folder(folders["semantic"], backend="torch")
    with pytest.raises(ValueError, match="unknown backend 'tflite'"):
        SemanticController.from_folder(folders["semantic"], backend="tflite")
    with pytest.raises(ArtifactError, match="the object NN must be an 'object_embedding'"):
        ObjectEmbedder.from_folder(folders["grasp"])

    without_object = tmp_path / "without_object"
    shutil.copytree(folders["semantic"], without_object)
    shutil.rmtree(without_object / OBJECT_FOLDER)
    with pytest.raises(ArtifactError, match=r"no model folder at .*object"):
        SemanticController.from_folder(without_object, backend="torch")

    mismatched = tmp_path / "mismatched"
    shutil.copytree(folders["semantic"], mismatched)
    shutil.rmtree(mismatched / OBJECT_FOLDER)
    write_semantic_model_folder(tmp_path / "small", embedding_dim=16)
    shutil.copytree(tmp_path / "small" / OBJECT_FOLDER, mismatched / OBJECT_FOLDER)
    with pytest.raises(ArtifactError, match="gives 16-d embeddings, the manipulation NN takes 32"):
        SemanticController.from_folder(mismatched, backend="torch")


def test_a_garbage_object_nn_file_is_refused_by_every_backend(folders, tmp_path):
    folder = Path(shutil.copytree(folders["semantic"], tmp_path / "semantic"))
    weights = folder / OBJECT_FOLDER / WEIGHTS_FILE
    weights.write_bytes(b"\x00garbage")
    for backend in ("onnx", "torch"):
        with pytest.raises(ArtifactError, match=re.escape(f"{weights} is not the file")):
            SemanticController.from_folder(folder, backend=backend)


def test_the_object_graph_must_give_the_manifest_embedding(folders, tmp_path):
    folder = Path(shutil.copytree(folders["semantic"] / OBJECT_FOLDER, tmp_path / "object"))
    edit_manifest(
        folder, lambda r: {**r, "network_args": {**r["network_args"], "embedding_dim": 16}}
    )
    with pytest.raises(ArtifactError, match=r"model\.onnx: output .* the manifest's \? x 16 "):
        ObjectEmbedder.from_folder(folder, "onnx")
    with pytest.raises(ArtifactError, match=r"weights\.pt does not fit the manifest's"):
        ObjectEmbedder.from_folder(folder, "torch")
