"""Semantic grasping training (section 5.5): eq. 5.13, the object image augmentation, a tiny
run writing both model folders, their ONNX export and the errors on bad inputs.

The tiny run trains on synthetic bins: one coloured box per bin, a grasp at the box (success
when it fits the primitive's width) or on the empty floor (failure); every success carries an
object image, the box of its colour on a grey table.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch

from pipeline.artifacts import (
    MANIFEST_FILE,
    ONNX_FILE,
    WEIGHTS_FILE,
    ArtifactError,
    load_manifest,
    load_torch_model,
)
from pipeline.export import EMBEDDING_NAME, OBJECT_INPUT_NAME, PARITY_TOLERANCE
from pipeline.geometry import GRASP_WIDTHS_M, NETWORK_PIXEL_SIZE_M, OrthographicCamera
from pipeline.networks import GraspFCN, ObjectNet, SemanticGraspFCN
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M
from pipeline.schema import encode_color_png, encode_depth_png, read_tuples, write_tuples
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp
from pipeline.tasks.semantic.labels import (
    ContrastiveLabelConfig,
    contrastive_labels,
    write_contrastive_labels,
)
from pipeline.tasks.semantic.object_pretraining import (
    augment_object_images,
    contrastive_loss,
    pair_metrics,
    warp_object_images,
)
from pipeline.tasks.semantic.training import (
    _semantic_optimizer,
    retrieval_accuracy,
    semantic_network,
    train_semantic,
)
from pipeline.training.config import TrainSemanticConfig
from stages import export as export_stage
from stages import train_semantic as stage
from tests.models import write_combined_model_folder, write_model_folder
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

CAMERA = OrthographicCamera(
    width_px=48, height_px=48, pixel_size_m=NETWORK_PIXEL_SIZE_M, height_m=0.35
)
BOX_M = (0.02, 0.04, 0.04)
"""Short side, long side and height of the synthetic box."""
COLORS = ((200, 40, 30), (30, 60, 200), (40, 170, 60), (220, 200, 40))
TABLE = 120
NUM_ACTIONS = 48
ACTIONS_PER_EPISODE = 8
TINY = TrainSemanticConfig(
    epochs=2,
    pretrain_epochs=2,
    patience=2,
    batch_size=16,
    seed=1,
    num_threads=1,
    validation_fraction=0.3,
    embedding_dim=8,
)
"""Seed 1 and fraction 0.3 hold out episodes 3 and 4 of 0-5. One thread: with two, the object
network's many small (depthwise) convolutions slow down tenfold on busy shared cores."""


def _object_image(color: tuple[int, int, int], rng: np.random.Generator) -> np.ndarray:
    """(64, 64, 3) uint8: the box of ``color`` seen from above, somewhere on the table."""
    image = np.full((OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3), TABLE, np.uint8)
    h, w = rng.integers(10, 16), rng.integers(18, 28)
    r, c = rng.integers(16, 48 - h), rng.integers(12, 52 - w)
    image[r : r + h, c : c + w] = color
    return image


def _tuples(seed: int, object_images: bool = True) -> pa.Table:
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    px, py = CAMERA.pixel_to_xy(u, v)
    rows = []
    for i in range(NUM_ACTIONS):
        bx, by = rng.uniform(-0.02, 0.02, size=2)
        theta = rng.uniform(-math.pi, math.pi)
        color = COLORS[int(rng.integers(len(COLORS)))]
        along = (px - bx) * math.cos(theta) + (py - by) * math.sin(theta)
        across = -(px - bx) * math.sin(theta) + (py - by) * math.cos(theta)
        inside = (np.abs(along) <= BOX_M[0] / 2) & (np.abs(across) <= BOX_M[1] / 2)
        depth = np.where(inside, CAMERA.height_m - BOX_M[2], CAMERA.height_m).astype(np.float32)
        bin_color = np.full((*depth.shape, 3), 90, np.uint8)
        bin_color[inside] = color
        primitive = int(rng.integers(len(GRASP_WIDTHS_M)))
        a = rng.uniform(-1.48, 1.48)
        if rng.random() < 0.7:
            x, y = bx, by
            phi = a - theta
            extent = BOX_M[0] * abs(math.cos(phi)) + BOX_M[1] * abs(math.sin(phi))
            success = extent < GRASP_WIDTHS_M[primitive] - 0.003
        else:
            x, y, success = bx + 0.04, by, False
        objects = {}
        if success and object_images:
            objects = {
                "object_color": encode_color_png(_object_image(color, rng)),
                "object_depth": encode_depth_png(np.full((64, 64), 0.3, np.float32)),
                "object_pixel_size_m": OBJECT_PIXEL_SIZE_M,
            }
        png = encode_depth_png(depth)
        rows.append(
            tuple_row(
                i,
                episode_index=i // ACTIONS_PER_EPISODE,
                primitive_index=primitive,
                pose_x=x,
                pose_y=y,
                pose_a=a,
                grasp_success=success,
                image_width=CAMERA.width_px,
                image_height=CAMERA.height_px,
                camera_height_m=CAMERA.height_m,
                depth_before=png,
                color_before=encode_color_png(bin_color),
                depth_after=png,
                **objects,
            )
        )
    return tuple_table(rows)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("semantic_data")
    paths = {
        "tuples": folder / "tuples.parquet",
        "grasp_labels": folder / "grasp.parquet",
        "contrastive_labels": folder / "contrastive.parquet",
        "grasp_model": folder / "grasp",
    }
    write_tuples(_tuples(0), paths["tuples"])
    label_grasp(paths["tuples"], paths["grasp_labels"], GraspLabelConfig())
    config = ContrastiveLabelConfig(negatives_per_positive=2)
    pairs = contrastive_labels(read_tuples(paths["tuples"]), config)
    write_contrastive_labels(pairs, paths["contrastive_labels"], config)
    write_model_folder(paths["grasp_model"], seed=2)
    return paths


def _train(dataset: dict[str, Path], out: Path, config: TrainSemanticConfig = TINY, **paths):
    paths = {**dataset, **paths}
    return train_semantic(
        paths["tuples"],
        paths["grasp_labels"],
        paths["contrastive_labels"],
        paths["grasp_model"],
        out,
        config,
    )


@pytest.fixture(scope="module")
def trained(dataset, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("semantic_model") / "semantic"
    return out, _train(dataset, out)


def test_contrastive_loss_is_eq_5_13_on_known_distances() -> None:
    x1 = torch.zeros(4, 2)
    x2 = torch.tensor([[0.3, 0.4], [0.3, 0.4], [3.0, 4.0], [0.0, 0.0]])  # d = 0.5, 0.5, 5, 0
    y = torch.tensor([1.0, 0.0, 0.0, 0.0])
    each = [contrastive_loss(x1[i : i + 1], x2[i : i + 1], y[i : i + 1], 1.0) for i in range(4)]
    expected = [0.5**2 / 2, (1.0 - 0.5) ** 2 / 2, 0.0, 1.0**2 / 2]
    assert [e.item() for e in each] == pytest.approx(expected)
    assert contrastive_loss(x1, x2, y, 1.0).item() == pytest.approx(np.mean(expected))
    assert contrastive_loss(x1[:1], x2[:1], y[:1], margin=3.0).item() == pytest.approx(0.125)
    same = torch.zeros(2, 3, requires_grad=True)  # equal embeddings: a finite gradient
    contrastive_loss(same, torch.zeros(2, 3), torch.tensor([1.0, 0.0]), 1.0).backward()
    assert torch.isfinite(same.grad).all()
    with pytest.raises(ValueError, match="embeddings"):
        contrastive_loss(x1, x2[:3], y, 1.0)
    metrics = pair_metrics(x1[:2], x2[[3, 0]], x2[[0, 2]], margin=1.0)  # d+ = 0, 0.5; d- = 0.5, 5
    assert metrics["contrastive"] == pytest.approx((0 + 0.125 + 0.125 + 0) / 4)
    assert metrics["positive_distance"] == pytest.approx(0.25)
    assert metrics["negative_distance"] == pytest.approx(2.75)
    assert metrics["pair_accuracy"] == pytest.approx(3 / 4)  # d+ = 0.5 is not below m / 2


def test_warp_mirrors_turns_and_shifts_pixel_exactly() -> None:
    images = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(0))
    zero, no = torch.zeros(2), torch.zeros(2, dtype=torch.bool)
    still = torch.zeros(2, 2)
    torch.testing.assert_close(warp_object_images(images, zero, no, still), images)
    mirrored = warp_object_images(images, zero, ~no, still)
    torch.testing.assert_close(mirrored, images.flip(-1))
    turned = warp_object_images(images, torch.full((2,), math.pi / 2), no, still)
    torch.testing.assert_close(turned, images.rot90(-1, dims=(-2, -1)))  # clockwise on screen
    shifted = warp_object_images(images, zero, no, torch.tensor([[8.0, 0.0], [0.0, -4.0]]))
    torch.testing.assert_close(shifted[0, :, :, 8:], images[0, :, :, :-8])
    torch.testing.assert_close(shifted[0, :, :, :8], images[0, :, :, :1].expand(-1, -1, 8))
    torch.testing.assert_close(shifted[1, :, :-4], images[1, :, 4:])
    with pytest.raises(ValueError, match="shifts"):
        warp_object_images(images, zero, no, torch.zeros(2, 3))


def test_augmentation_keeps_shape_and_range_and_draws_turns_and_mirrors() -> None:
    chiral = torch.full((1, 3, 64, 64), 0.2)
    chiral[..., 20:44, 28:36] = 0.9  # an "L": no turn maps it onto its mirror image
    chiral[..., 36:44, 36:48] = 0.6
    images = chiral.expand(48, -1, -1, -1)
    out = augment_object_images(images, torch.Generator().manual_seed(3), max_shift_px=0)
    assert out.shape == images.shape and out.dtype == images.dtype
    assert out.min() >= 0.2 - 1e-6 and out.max() <= 0.9 + 1e-6
    assert (out[:, :, 0, 0] == 0.2).all()  # the border repeats the table around the object
    again = augment_object_images(images, torch.Generator().manual_seed(3), max_shift_px=0)
    torch.testing.assert_close(out, again)
    # Which turn and mirror made each output: the closest of 2 x 72 known warps.
    angles = torch.arange(72) * (2 * math.pi / 72)
    candidates = torch.cat(
        [
            warp_object_images(chiral.expand(72, -1, -1, -1), angles, mirror, torch.zeros(72, 2))
            for mirror in (torch.zeros(72, dtype=torch.bool), torch.ones(72, dtype=torch.bool))
        ]
    )  # (144, 3, 64, 64)
    distance = torch.cdist(out.flatten(1), candidates.flatten(1))  # (48, 144)
    best = distance.argmin(1)
    mirrored, angle_bin = best >= 72, best % 72
    assert 10 < int(mirrored.sum()) < 38
    assert len(set((angle_bin // 18).tolist())) == 4  # turns in every quadrant
    shifted = augment_object_images(images, torch.Generator().manual_seed(3))
    assert not torch.allclose(shifted, out)


def test_retrieval_accuracy_ranks_each_positive_against_its_windows_negatives() -> None:
    index = np.array([0, 0, 0, 1, 1, 2, 3, 3])
    reward = np.array([1, 0, 0, 1, 0, 0, 1, 1], dtype=float)
    logits = np.array([2.0, 1.0, -1.0, 0.0, 0.5, 9.0, 1.0, 1.0])
    accuracy, chance = retrieval_accuracy(index, reward, logits)
    assert accuracy == pytest.approx(0.5)  # window 0 right, window 1 wrong, 3 has no negative
    assert chance == pytest.approx((1 / 3 + 1 / 2) / 2)
    assert retrieval_accuracy(index[6:], reward[6:], logits[6:]) == (0.0, 0.0)


def test_tiny_run_writes_the_manipulation_and_object_model_folders(dataset, trained) -> None:
    out, summary = trained
    model, manifest = load_torch_model(out)
    embedder, object_manifest = load_torch_model(out / "object")
    grasp_manifest = load_manifest(dataset["grasp_model"])
    assert isinstance(model, SemanticGraspFCN) and isinstance(embedder, ObjectNet)
    assert manifest.network == "semantic_grasp"
    assert manifest.network_args == {"in_channels": 4, "num_primitives": 4, "embedding_dim": 8}
    assert [p.kind for p in manifest.primitives] == ["grasp"] * 4 + ["object"] * 4
    assert [p.name for p in manifest.primitives[4:]] == [
        f"object_{p.name}" for p in grasp_manifest.primitives
    ]
    widths = [p.gripper_width_m for p in manifest.primitives]
    assert widths == [p.gripper_width_m for p in grasp_manifest.primitives] * 2
    assert manifest.training["grasp_model_id"] == grasp_manifest.model_id
    assert manifest.training["object_model_id"] == object_manifest.model_id != ""
    assert object_manifest.network == "object_embedding"
    assert object_manifest.network_args == {"in_channels": 3, "embedding_dim": 8}
    assert object_manifest.input_channels == ("red", "green", "blue")
    assert object_manifest.pixel_size_m == OBJECT_PIXEL_SIZE_M
    assert object_manifest.window_px == OBJECT_IMAGE_PX and object_manifest.primitives == ()

    pairs = pq.read_table(dataset["contrastive_labels"]).num_rows
    used = summary["num_train_pairs"] + summary["num_val_pairs"] + summary["num_pairs_left_out"]
    assert used == pairs and summary["num_val_grasps"] > 0
    for key in ("val_grasp_accuracy", "val_object_accuracy", "val_retrieval_accuracy"):
        assert 0.0 <= summary[key] <= 1.0
    assert summary["val_retrieval_chance"] == pytest.approx(1 / 3)
    assert summary["val_loss"] == pytest.approx(
        summary["val_grasp_bce"] + TINY.object_weight * summary["val_object_bce"]
    )
    assert summary["pretrain_model_id"] == object_manifest.model_id
    assert 0.0 <= summary["pretrain_val_pair_accuracy"] <= 1.0
    for folder, first in ((out, "epoch,train_loss"), (out / "object", "epoch,train_contrastive")):
        curves = (folder / "curves.csv").read_text().splitlines()
        assert curves[0].startswith(first) and (folder / "curves.png").is_file()
        assert json.loads((folder / "metrics.json").read_text())["model_id"]
    assert not list(out.parent.glob(".*"))

    image, embedding = torch.rand(2, 4, 40, 56), torch.randn(2, 8)
    grasp, _ = load_torch_model(dataset["grasp_model"])
    with torch.no_grad():
        logits = model(image, embedding)
        assert logits.shape == (2, 8, 5, 13)
        torch.testing.assert_close(logits[:, :4], model(image, torch.zeros(1, 8))[:, :4])
        assert not torch.equal(logits[:, :4], grasp(image))  # the grasp branch was trained on


def test_the_same_seed_gives_the_same_models(dataset, trained, tmp_path) -> None:
    out, summary = trained
    again = _train(dataset, tmp_path / "again")
    assert again["model_id"] == summary["model_id"]
    assert again["pretrain_model_id"] == summary["pretrain_model_id"]
    assert (
        load_manifest(tmp_path / "again").training_data_hash
        == load_manifest(out).training_data_hash
    )


def test_export_writes_both_verified_onnx_files(trained, tmp_path) -> None:
    out, _ = trained
    deploy = tmp_path / "models" / "semantic"
    export_stage.main(["--model", str(out), "--out", str(deploy)])
    assert {p.name for p in deploy.iterdir()} == {WEIGHTS_FILE, ONNX_FILE, MANIFEST_FILE, "object"}
    assert {p.name for p in (deploy / "object").iterdir()} == {
        WEIGHTS_FILE,
        ONNX_FILE,
        MANIFEST_FILE,
    }
    model, manifest = load_torch_model(deploy)
    embedder, object_manifest = load_torch_model(deploy / "object")
    assert manifest.model_id == load_manifest(out).model_id
    assert manifest.metrics["onnx_parity_max_abs_diff"] <= PARITY_TOLERANCE
    assert object_manifest.metrics["onnx_parity_max_abs_diff"] <= PARITY_TOLERANCE

    generator = torch.Generator().manual_seed(5)
    session = ort.InferenceSession(str(deploy / ONNX_FILE), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["image", EMBEDDING_NAME]
    for shape, embedding_batch in (((3, 4, 32, 32), 3), ((2, 4, 70, 94), 1)):
        image = torch.rand(*shape, generator=generator)
        embedding = torch.randn(embedding_batch, 8, generator=generator)
        with torch.no_grad():
            expected = torch.sigmoid(model(image, embedding)).numpy()
        (logits,) = session.run(
            ["logits"], {"image": image.numpy(), "embedding": embedding.numpy()}
        )
        assert (
            logits.shape == expected.shape == (shape[0], 8, *[(s - 32) // 2 + 1 for s in shape[2:]])
        )
        assert np.max(np.abs(1 / (1 + np.exp(-logits)) - expected)) <= PARITY_TOLERANCE

    session = ort.InferenceSession(
        str(deploy / "object" / ONNX_FILE), providers=["CPUExecutionProvider"]
    )
    images = torch.rand(5, 3, 64, 64, generator=generator)
    with torch.no_grad():
        expected = embedder(images).numpy()
    (embedding,) = session.run([EMBEDDING_NAME], {OBJECT_INPUT_NAME: images.numpy()})
    assert embedding.shape == (5, 8)
    assert np.max(np.abs(embedding - expected)) <= PARITY_TOLERANCE


def test_a_grasp_model_of_another_network_or_input_is_refused(dataset, tmp_path) -> None:
    write_combined_model_folder(tmp_path / "combined")
    with pytest.raises(ArtifactError, match="not a grasp model"):
        _train(dataset, tmp_path / "m", grasp_model=tmp_path / "combined")
    with pytest.raises(ValueError, match="train_semantic channels 'depth'"):
        _train(dataset, tmp_path / "m", replace(TINY, channels="depth"))
    assert not (tmp_path / "m").exists()


def test_missing_object_images_are_errors(dataset, tmp_path) -> None:
    write_tuples(_tuples(0, object_images=False), tmp_path / "plain.parquet")
    with pytest.raises(ValueError, match="has an object image"):
        _train(dataset, tmp_path / "m", tuples=tmp_path / "plain.parquet")
    labels = pq.read_table(dataset["contrastive_labels"])
    grasps = pq.read_table(dataset["grasp_labels"])
    no_image = grasps.filter(pc.equal(grasps["reward"], 0.0))["index"][0].as_py()
    wrong = labels.set_column(1, "object_index", pa.array([no_image] * labels.num_rows, pa.int64()))
    config = ContrastiveLabelConfig(negatives_per_positive=2)
    write_contrastive_labels(wrong, tmp_path / "wrong.parquet", config)
    with pytest.raises(ValueError, match=f"object_index e.g. \\[{no_image}\\]"):
        _train(dataset, tmp_path / "m", contrastive_labels=tmp_path / "wrong.parquet")
    assert not (tmp_path / "m").exists()


def test_config_and_stage_errors(dataset, tmp_path, capsys) -> None:
    with pytest.raises(ValueError, match="balance"):
        TrainSemanticConfig(balance="changed")
    with pytest.raises(ValueError, match="margin"):
        TrainSemanticConfig(margin=0.0)
    with pytest.raises(ValueError, match="head_learning_rate"):
        TrainSemanticConfig(head_learning_rate=0.0)
    with pytest.raises(ValueError, match="monitor"):
        TrainSemanticConfig(monitor="grasp_bce")
    with pytest.raises(ValueError, match="train_semantic"):
        TrainSemanticConfig.from_dict({"object_weigth": 1.0})
    params = tmp_path / "params.yaml"
    params.write_text("train_semantic:\n  epochs: 1\n  pretrain_epochs: 1\n")
    with pytest.raises(SystemExit):
        stage.main(
            [
                "--params",
                str(params),
                "--tuples",
                str(dataset["tuples"]),
                "--grasp-labels",
                str(dataset["grasp_labels"]),
                "--contrastive-labels",
                str(dataset["grasp_labels"]),  # not contrastive labels
                "--grasp-model",
                str(dataset["grasp_model"]),
                "--out",
                str(tmp_path / "cli"),
            ]
        )
    assert "'grasp' labels, expected 'contrastive'" in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()


def test_the_object_head_can_take_its_own_step_size() -> None:
    model = semantic_network(GraspFCN(4, 4), 8)
    same = _semantic_optimizer(model, TINY)
    assert {g["lr"] for g in same.param_groups} == {TINY.learning_rate}
    split = _semantic_optimizer(model, replace(TINY, head_learning_rate=1e-2, weight_decay=0.1))
    by_lr: dict[float, set[int]] = {}
    for group in split.param_groups:
        by_lr.setdefault(group["lr"], set()).update(id(q) for q in group["params"])
        # weight decay on the kernels only, as in grasp training
        assert {q.ndim > 1 for q in group["params"]} == {group["weight_decay"] == 0.1}
    assert by_lr == {
        TINY.learning_rate: {id(q) for q in model.grasp.parameters()},
        1e-2: {id(q) for q in model.object_head.parameters()},
    }
    assert sum(len(g["params"]) for g in split.param_groups) == len(list(model.parameters()))


def test_early_stopping_can_watch_the_object_bce_alone(dataset, tmp_path) -> None:
    config = replace(TINY, epochs=3, patience=3, monitor="object_bce")
    metrics = _train(dataset, tmp_path / "semantic", config)
    with (tmp_path / "semantic" / "curves.csv").open() as f:
        history = list(csv.DictReader(f))
    best = min(history, key=lambda row: float(row["val_object_bce"]))
    assert metrics["best_epoch"] == int(best["epoch"])
    assert metrics["val_object_bce"] == pytest.approx(float(best["val_object_bce"]))


def test_bf16_steps_train_both_heads(dataset, trained, tmp_path) -> None:
    """``precision: bf16`` reaches the manipulation network's steps; the object network's
    contrastive pretraining stays fp32 (its distances are compared against a margin)."""
    _, summary = trained
    bf16 = _train(dataset, tmp_path / "bf16", replace(TINY, precision="bf16"))
    assert bf16["model_id"] != summary["model_id"]
    assert (
        np.isfinite(bf16["val_loss"]) and bf16["pretrain_model_id"] == summary["pretrain_model_id"]
    )
    assert load_manifest(tmp_path / "bf16").training["precision"] == "bf16"
