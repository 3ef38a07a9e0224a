"""Grasp training: masked BCE (eq. 5.2), episode split, balancing, augmentation, a tiny run.

The tiny run trains on synthetic bins: one box drawn into a depth and colour image, a grasp
pose either at the box (success when the box's extent along the closing direction fits the
primitive's width) or on the empty floor (failure).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import torch

from pipeline.artifacts import load_torch_model
from pipeline.cpu import native_bf16
from pipeline.geometry import GRASP_WIDTHS_M, NETWORK_PIXEL_SIZE_M, OrthographicCamera
from pipeline.schema import encode_color_png, encode_depth_png, write_tuples
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp, read_grasp_labels
from pipeline.tasks.grasp.training import train_grasp
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import (
    augment,
    concat_windows,
    load_grasp_windows,
    oversampled_order,
    validation_mask,
)
from pipeline.training.loop import executed_logits, make_lr_scheduler, make_optimizer, masked_bce
from pipeline.training.metrics import grasp_metrics, precision_at_top
from pipeline.windows import crop_windows, network_input
from stages import train_grasp as stage
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

CAMERA = OrthographicCamera(
    width_px=48, height_px=48, pixel_size_m=NETWORK_PIXEL_SIZE_M, height_m=0.35
)
BOX_M = (0.018, 0.045, 0.04)
"""Short side, long side and height of the synthetic box."""
NUM_ACTIONS = 320
ACTIONS_PER_EPISODE = 8


def _box_images(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """Depth (H, W) metres, colour (H, W, 3) and the box's (x, y, angle of its short side)."""
    x, y = rng.uniform(-0.02, 0.02, size=2)
    theta = rng.uniform(-math.pi, math.pi)
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    px, py = CAMERA.pixel_to_xy(u, v)
    along = (px - x) * math.cos(theta) + (py - y) * math.sin(theta)
    across = -(px - x) * math.sin(theta) + (py - y) * math.cos(theta)
    inside = (np.abs(along) <= BOX_M[0] / 2) & (np.abs(across) <= BOX_M[1] / 2)
    depth = np.where(inside, CAMERA.height_m - BOX_M[2], CAMERA.height_m).astype(np.float32)
    color = np.full((*depth.shape, 3), 90, np.uint8)
    color[inside] = (200, 40, 30)
    return depth, color, (x, y, theta)


def _synthetic_tuples(seed: int, first_index: int = 0) -> pa.Table:
    """NUM_ACTIONS rows numbered from ``first_index`` (a multiple of ACTIONS_PER_EPISODE)."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(NUM_ACTIONS):
        depth, color, (bx, by, theta) = _box_images(rng)
        primitive = int(rng.integers(len(GRASP_WIDTHS_M)))
        a = rng.uniform(-1.48, 1.48)
        if rng.random() < 0.6:
            x, y = bx + rng.normal(0, 0.001), by + rng.normal(0, 0.001)
            phi = a - theta
            extent = BOX_M[0] * abs(math.cos(phi)) + BOX_M[1] * abs(math.sin(phi))
            success = extent < GRASP_WIDTHS_M[primitive] - 0.003
        else:
            direction = rng.uniform(-math.pi, math.pi)
            x, y = bx + 0.04 * math.cos(direction), by + 0.04 * math.sin(direction)
            success = False
        png = encode_depth_png(depth)
        rows.append(
            tuple_row(
                first_index + i,
                episode_index=(first_index + i) // ACTIONS_PER_EPISODE,
                primitive_index=primitive,
                pose_x=x,
                pose_y=y,
                pose_a=a,
                grasp_success=success,
                image_width=CAMERA.width_px,
                image_height=CAMERA.height_px,
                camera_height_m=CAMERA.height_m,
                depth_before=png,
                color_before=encode_color_png(color),
                depth_after=png,
            )
        )
    return tuple_table(rows)


def _labelled(folder: Path, table: pa.Table) -> tuple[Path, Path]:
    """``table`` written to ``folder`` with its grasp labels: (tuples, labels)."""
    tuples, labels = folder / "tuples.parquet", folder / "grasp.parquet"
    write_tuples(table, tuples)
    label_grasp(tuples, labels, GraspLabelConfig())
    return tuples, labels


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return _labelled(tmp_path_factory.mktemp("grasp_data"), _synthetic_tuples(0))


@pytest.fixture(scope="module")
def second_dataset(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Other bins with the same tuple and episode numbers as ``dataset``'s."""
    return _labelled(tmp_path_factory.mktemp("grasp_data_2"), _synthetic_tuples(1))


TINY = TrainGraspConfig(epochs=6, patience=6, seed=3, num_threads=2, learning_rate=3e-3)


def test_masked_bce_uses_only_the_executed_primitive() -> None:
    rng = np.random.default_rng(0)
    logits = torch.tensor(rng.normal(size=(6, 4)), requires_grad=True)
    primitive = torch.tensor([0, 3, 1, 1, 2, 0])
    reward = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0, 1.0], dtype=torch.float64)
    loss = masked_bce(logits, primitive, reward)
    loss.backward()
    executed = torch.zeros(6, 4, dtype=torch.bool)
    executed[torch.arange(6), primitive] = True
    assert torch.all(logits.grad[~executed] == 0)
    p = torch.sigmoid(logits.detach())
    expected = (p - reward[:, None])[executed] / 6  # d BCE / d z = sigmoid(z) - r
    assert torch.allclose(logits.grad[executed], expected)
    # Eq. 5.2 summed over the primitives with the Kronecker delta, times |M| (dropped there).
    delta = executed.double()
    r = reward[:, None]
    eq_5_2 = -(delta * (r * torch.log(p) + (1 - r) * torch.log(1 - p))).sum(1)
    assert torch.isclose(loss, eq_5_2.mean())


def test_split_by_episode_is_disjoint_and_seeded() -> None:
    episodes = np.repeat(np.arange(500), 7)
    mask = validation_mask(episodes, 0.2, seed=5)
    assert not set(episodes[mask]) & set(episodes[~mask])
    assert 0.15 < len(set(episodes[mask])) / 500 < 0.25
    assert np.array_equal(mask, validation_mask(episodes, 0.2, seed=5))
    assert not np.array_equal(mask, validation_mask(episodes, 0.2, seed=6))
    shuffled = np.random.default_rng(0).permutation(episodes)
    assert set(shuffled[validation_mask(shuffled, 0.2, seed=5)]) == set(episodes[mask])


@pytest.mark.parametrize("positive_rate", [0.03, 0.3, 0.8])
def test_oversampling_balances_to_one_half(positive_rate: float) -> None:
    rng = np.random.default_rng(1)
    reward = (rng.random(1000) < positive_rate).astype(np.float32)
    order = oversampled_order(reward, rng)
    assert abs(reward[order].mean() - 0.5) < 1e-3
    assert set(order) == set(range(1000))  # every window at least once
    assert not np.array_equal(order, oversampled_order(reward, rng))  # reshuffled per epoch


def test_window_rotated_by_pi_is_the_window_at_alpha_plus_pi() -> None:
    depth, color, (x, y, theta) = _box_images(np.random.default_rng(2))
    image = torch.from_numpy(network_input(depth, color, CAMERA))[None]
    poses = np.array([[x, y, theta], [x, y, theta + math.pi]])
    windows = crop_windows(image.expand(2, -1, -1, -1), CAMERA, poses)
    assert torch.allclose(windows[0].flip(-2, -1), windows[1], atol=1e-5)


def test_augment_jitters_within_the_margin_and_rotates_by_pi() -> None:
    windows = torch.arange(3 * 2 * 36 * 36, dtype=torch.float32).reshape(3, 2, 36, 36)
    out, flipped = augment(windows, margin_px=2, rng=np.random.default_rng(0), height_noise_m=0.0)
    assert out.shape == (3, 2, 32, 32) and flipped.shape == (3,)
    for window, result, flip in zip(windows, out, flipped, strict=True):
        crops = [window[:, i : i + 32, j : j + 32] for i in range(5) for j in range(5)]
        candidates = [c.flip(-2, -1) if flip else c for c in crops]
        assert any(torch.equal(result, c) for c in candidates)
    noisy, _ = augment(windows, 0, np.random.default_rng(0), height_noise_m=0.01)
    clean, _ = augment(windows, 0, np.random.default_rng(0), 0.0)
    assert not torch.equal(noisy[:, 0], clean[:, 0])


def test_metrics_on_a_known_ranking() -> None:
    logits = np.array([3.0, 2.0, 1.0, -1.0, -2.0, -3.0, -4.0, -5.0, -6.0, -7.0])
    reward = np.array([1, 0, 1, 0, 0, 1, 0, 0, 0, 0], dtype=float)
    metrics = grasp_metrics(logits, reward)
    assert metrics["accuracy"] == pytest.approx(0.8)  # 2 of the 3 above 0, 6 of the 7 below
    assert metrics["precision_top5"] == 1.0  # top 1 of 10
    assert metrics["precision_top20"] == 0.5  # top 2 of 10
    assert metrics["positive_rate"] == pytest.approx(0.3)
    assert precision_at_top(logits, reward, 0.3) == pytest.approx(2 / 3)
    expected = -np.mean(
        reward * np.log(1 / (1 + np.exp(-logits)))
        + (1 - reward) * np.log(1 - 1 / (1 + np.exp(-logits)))
    )
    assert metrics["bce"] == pytest.approx(expected)


def test_tiny_training_run_writes_a_loadable_model(
    dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    tuples, labels = dataset
    out = tmp_path / "grasp"
    summary = train_grasp([(tuples, labels)], out, TINY)
    with (out / "curves.csv").open() as f:
        history = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    assert len(history) == summary["epochs_run"]
    assert history[-1]["train_bce"] < history[0]["train_bce"]
    assert all(abs(h["train_positive_rate"] - 0.5) < 0.02 for h in history)
    val_bce = [h["val_bce"] for h in history]
    assert summary["best_epoch"] == 1 + int(np.argmin(val_bce))
    assert (out / "curves.png").stat().st_size > 1000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["model_id"] == summary["model_id"]
    assert metrics["num_train"] + metrics["num_val"] == NUM_ACTIONS
    model, manifest = load_torch_model(out)
    assert manifest.model_id == summary["model_id"]
    assert manifest.network == "grasp"
    assert manifest.input_channels == ("height", "red", "green", "blue")
    assert [p.gripper_width_m for p in manifest.primitives] == list(GRASP_WIDTHS_M)
    assert manifest.pixel_size_m == NETWORK_PIXEL_SIZE_M
    assert manifest.training["seed"] == TINY.seed
    assert manifest.metrics["val_bce"] == metrics["val_bce"]
    assert len(manifest.training_data_hash) == 16
    with torch.no_grad():
        assert model(torch.zeros(1, 4, 64, 64)).shape == (1, 4, 17, 17)
    assert not list(tmp_path.glob(".*"))
    # The saved weights are those of the best epoch: they reproduce its validation BCE.
    data = load_grasp_windows(tuples, read_grasp_labels(labels), "rgbd", 0, GRASP_WIDTHS_M)
    val = data.subset(validation_mask(data.episode_index, TINY.validation_fraction, TINY.seed))
    bce = grasp_metrics(executed_logits(model, val), val.reward.numpy())["bce"]
    assert bce == pytest.approx(metrics["val_bce"], rel=1e-4)


def test_same_seed_same_weights(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    tuples, labels = dataset
    config = replace(TINY, epochs=2, channels="depth")
    first = train_grasp([(tuples, labels)], tmp_path / "a", config)
    second = train_grasp([(tuples, labels)], tmp_path / "b", config)
    assert first["model_id"] == second["model_id"]
    other = replace(config, seed=config.seed + 1)
    assert train_grasp([(tuples, labels)], tmp_path / "c", other)["model_id"] != first["model_id"]


def test_the_cosine_schedule_anneals_every_step_size_to_zero_over_the_epochs(
    dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    model = torch.nn.Sequential(torch.nn.Conv2d(1, 2, 3), torch.nn.BatchNorm2d(2))
    config = replace(TINY, epochs=4, learning_rate=1e-3, lr_schedule="cosine")
    optimizer = make_optimizer(model, config)
    scheduler = make_lr_scheduler(optimizer, config)
    rates = []
    for _ in range(config.epochs):
        optimizer.step()
        scheduler.step()
        rates.append([group["lr"] for group in optimizer.param_groups])
    assert rates[1] == pytest.approx([5e-4, 5e-4])  # cos(pi / 2): half way
    assert rates[-1] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert make_lr_scheduler(optimizer, replace(config, lr_schedule="constant")) is None
    with pytest.raises(ValueError, match="lr_schedule must be one of"):
        replace(config, lr_schedule="step")
    tuples, labels = dataset
    summary = train_grasp([(tuples, labels)], tmp_path / "cosine", replace(config, epochs=2))
    assert summary["epochs_run"] == 2


def test_bf16_training_learns_like_fp32_and_the_manifest_says_which_ran(
    dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    tuples, labels = dataset
    config = replace(TINY, epochs=1, patience=1, channels="depth")
    fp32 = train_grasp([(tuples, labels)], tmp_path / "fp32", config)
    bf16 = train_grasp([(tuples, labels)], tmp_path / "bf16", replace(config, precision="bf16"))
    assert bf16["model_id"] != fp32["model_id"]  # the steps ran in another arithmetic
    assert bf16["val_bce"] == pytest.approx(fp32["val_bce"], abs=0.1)
    _, manifest = load_torch_model(tmp_path / "bf16")
    assert manifest.training["precision"] == "bf16"
    auto = train_grasp([(tuples, labels)], tmp_path / "auto", replace(config, precision="auto"))
    _, manifest = load_torch_model(tmp_path / "auto")
    assert manifest.training["precision"] == ("bf16" if native_bf16() else "fp32")
    assert auto["model_id"] == (bf16 if native_bf16() else fp32)["model_id"]
    with pytest.raises(ValueError, match="precision must be one of"):
        replace(config, precision="fp16")


def test_bad_inputs_fail_clearly(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    rows = [tuple_row(i, episode_index=i, grasp_success=i % 2 == 0) for i in range(10)]
    few = tmp_path / "few.parquet"
    write_tuples(tuple_table(rows), few)

    def labels_of(table: pa.Table) -> Path:
        path = tmp_path / f"labels_{table.num_rows}.parquet"
        write_tuples(table, tmp_path / "t.parquet")
        label_grasp(tmp_path / "t.parquet", path, GraspLabelConfig())
        return path

    only_failures = labels_of(tuple_table([tuple_row(i) for i in range(4)]))
    with pytest.raises(ValueError, match="reward 0: training needs both"):
        train_grasp([(few, only_failures)], tmp_path / "m", TINY)
    no_grasps = labels_of(tuple_table([tuple_row(0, primitive="shift_x")]))
    with pytest.raises(ValueError, match="no grasp labels"):
        train_grasp([(few, no_grasps)], tmp_path / "m", TINY)
    with pytest.raises(ValueError, match="labelled indices are not in"):
        train_grasp([(few, dataset[1])], tmp_path / "m", TINY)
    with pytest.raises(ValueError, match="no colour image"):
        train_grasp([(few, labels_of(tuple_table(rows)))], tmp_path / "m", TINY)
    one_episode = labels_of(tuple_table([tuple_row(i, grasp_success=i < 2) for i in range(5)]))
    depth_only = replace(TINY, channels="depth")
    with pytest.raises(ValueError, match="split leaves no"):
        train_grasp([(few, one_episode)], tmp_path / "m", depth_only)
    with pytest.raises(ValueError, match="unknown keys in params 'train_grasp': epoch"):
        TrainGraspConfig.from_dict({"epoch": 3})
    assert not (tmp_path / "m").exists()


def test_two_datasets_are_one_with_the_second_ones_episodes_renumbered(
    dataset: tuple[Path, Path], second_dataset: tuple[Path, Path], tmp_path: Path
) -> None:
    def windows(tuples: Path, labels: Path):
        return load_grasp_windows(tuples, read_grasp_labels(labels), "depth", 2, GRASP_WIDTHS_M)

    first, second = windows(*dataset), windows(*second_dataset)
    assert concat_windows([first]) is first
    both = concat_windows([first, second])
    assert len(both) == 2 * NUM_ACTIONS
    episodes = NUM_ACTIONS // ACTIONS_PER_EPISODE
    assert np.array_equal(both.episode_index[:NUM_ACTIONS], first.episode_index)
    assert np.array_equal(both.episode_index[NUM_ACTIONS:], second.episode_index + episodes)
    # The same windows as one file of both datasets, the second's rows numbered after the first's.
    joined = _labelled(
        tmp_path, pa.concat_tables([_synthetic_tuples(0), _synthetic_tuples(1, NUM_ACTIONS)])
    )
    one_file = windows(*joined)
    assert torch.equal(one_file.windows, both.windows)
    assert torch.equal(one_file.reward, both.reward)
    assert torch.equal(one_file.primitive_index, both.primitive_index)
    assert np.array_equal(one_file.episode_index, both.episode_index)
    assert both.data_hash not in (first.data_hash, second.data_hash)
    assert concat_windows([second, first]).data_hash != both.data_hash
    with pytest.raises(ValueError, match="mix pixel_size_m"):
        concat_windows([first, replace(second, pixel_size_m=0.004)])
    with pytest.raises(ValueError, match="no datasets"):
        concat_windows([])

    config = replace(TINY, epochs=1, patience=1, channels="depth")
    two = train_grasp([dataset, second_dataset], tmp_path / "two", config)
    assert two["num_train"] + two["num_val"] == 2 * NUM_ACTIONS
    assert two["train_episodes"] + two["val_episodes"] == 2 * episodes
    one = train_grasp([dataset], tmp_path / "one", config)
    assert load_torch_model(tmp_path / "two")[1].training_data_hash == both.data_hash
    assert load_torch_model(tmp_path / "one")[1].training_data_hash == first.data_hash
    assert two["model_id"] != one["model_id"]


def test_stage_cli(dataset: tuple[Path, Path], tmp_path: Path) -> None:
    tuples, labels = dataset
    params = tmp_path / "params.yaml"
    params.write_text(
        "train_grasp:\n  epochs: 1\n  learning_rate: 1e-3\n  channels: depth\n"
        "train_grasp_r1:\n  epochs: 1\n  seed: 7\n  channels: depth\n"
        "  bin_size_m: [0.3, 0.2, 0.1]\n"
    )
    out = tmp_path / "model"
    args = ["--params", str(params), "--tuples", str(tuples), "--labels", str(labels), "--out"]
    stage.main([*args, str(out)])
    assert load_torch_model(out)[1].training["learning_rate"] == 1e-3
    stage.main([*args, str(out), "--section", "train_grasp_r1"])
    manifest = load_torch_model(out)[1]
    assert manifest.bin_size_m == (0.3, 0.2, 0.1) and manifest.training["seed"] == 7
    stage.main([*args, str(out), "--tuples", str(tuples), "--labels", str(labels)])
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["num_train"] + metrics["num_val"] == 2 * NUM_ACTIONS  # the pair twice
    with pytest.raises(SystemExit):
        stage.main([*args, str(tmp_path / "m"), "--tuples", str(tuples)])
    assert not (tmp_path / "m").exists()
