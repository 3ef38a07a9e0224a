"""Shift training (section 5.4.1): masked MSE, metrics, the pi flip, a tiny combined run."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from pipeline.artifacts import ONNX_FILE, load_manifest, load_torch_model
from pipeline.controller import GraspController
from pipeline.export import export_model
from pipeline.geometry import SHIFT_DIRECTIONS, rot_z, shift_offset_local
from pipeline.networks import GraspShiftFCN
from pipeline.schema import write_tuples
from pipeline.tasks.shift.labels import label_shift
from pipeline.tasks.shift.training import SHIFT_TASK, masked_mse, train_shift
from pipeline.training.config import TrainShiftConfig
from pipeline.training.dataset import ActionWindows, oversampled_order
from pipeline.training.loop import changed_count
from pipeline.training.metrics import shift_metrics
from stages import train_shift as stage
from tests.models import write_model_folder
from tests.pipeline.test_labels_grasp import tuple_table
from tests.pipeline.test_labels_shift import CONFIG, _images, _shift_row

pytestmark = pytest.mark.filterwarnings("ignore:the model was trained for")
SHIFTS = 24
PER_EPISODE = 4
TINY = TrainShiftConfig(
    epochs=2,
    patience=2,
    seed=1,
    num_threads=2,
    validation_fraction=0.3,
    bin_size_m=(0.16, 0.12, 0.09),
)


def test_masked_mse_uses_only_the_executed_shift() -> None:
    logits = torch.tensor([[0.0, 5.0, -5.0, 2.0], [3.0, 0.0, 1.0, 1.0]])
    primitive = torch.tensor([0, 1])
    reward = torch.tensor([0.5, 1.0])
    assert masked_mse(logits, primitive, reward).item() == pytest.approx(0.5 * 0.5**2)
    logits[0, 1:] = 100.0  # other outputs change nothing
    assert masked_mse(logits, primitive, reward).item() == pytest.approx(0.125)


def test_shift_metrics_on_known_values() -> None:
    reward = np.array([0.5, 0.9, 0.2, 0.52])
    rho = np.array([0.5, 0.7, 0.4, 0.6])
    metrics = shift_metrics(np.log(rho / (1 - rho)), reward)
    error = rho - reward
    assert metrics["mse"] == pytest.approx(np.mean(error**2))
    assert metrics["mae_probability"] == pytest.approx(2 * np.mean(np.abs(error)))
    assert metrics["mse_constant"] == pytest.approx(np.var(reward))
    assert metrics["direction_accuracy"] == 1.0  # 0.9 and 0.2 changed; both on the right side
    assert metrics["top_decile_reward"] == 0.9  # the highest rho (0.7) had r_s 0.9
    with pytest.raises(ValueError):
        shift_metrics(np.zeros(2), np.zeros(3))


def test_a_window_turned_by_pi_shows_the_opposite_shift() -> None:
    for k, direction in enumerate(SHIFT_DIRECTIONS):
        a = 0.4
        push = rot_z(a) @ [*shift_offset_local(direction), 0.0]
        flipped = SHIFT_DIRECTIONS[SHIFT_TASK.flip_primitive[k]]
        turned = rot_z(a + math.pi) @ [*shift_offset_local(flipped), 0.0]
        np.testing.assert_allclose(push, turned, atol=1e-12)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("shift_data")
    write_model_folder(folder / "grasp", seed=2)
    rng = np.random.default_rng(0)
    rows = []
    for i in range(SHIFTS):
        x, y = rng.uniform(-0.05, 0.05), rng.uniform(-0.03, 0.03)
        before = _images((x, y))
        after = _images((x + rng.uniform(-0.03, 0.03), y))
        pose = (x - 0.03, y, float(rng.uniform(-1.4, 1.4)))
        rows.append(_shift_row(i, before, after, pose, i % 4, episode_index=i // PER_EPISODE))
    write_tuples(tuple_table(rows), folder / "tuples.parquet")
    label_shift(folder / "tuples.parquet", folder / "grasp", folder / "shift.parquet", CONFIG)
    return {
        "tuples": folder / "tuples.parquet",
        "labels": folder / "shift.parquet",
        "grasp": folder / "grasp",
    }


def test_tiny_run_combines_the_grasp_model_with_the_shift_network(dataset, tmp_path) -> None:
    summary = train_shift(
        dataset["tuples"], dataset["labels"], dataset["grasp"], tmp_path / "model", TINY
    )
    combined, manifest = load_torch_model(tmp_path / "model")
    grasp, grasp_manifest = load_torch_model(dataset["grasp"])
    assert isinstance(combined, GraspShiftFCN) and manifest.network == "grasp_shift"
    kinds = [p.kind for p in manifest.primitives]
    assert kinds == ["grasp"] * 4 + ["shift"] * 4
    assert [p.shift_direction for p in manifest.primitives[4:]] == list(SHIFT_DIRECTIONS)
    assert manifest.metrics["grasp_model_id"] == grasp_manifest.model_id
    assert manifest.bin_size_m == TINY.bin_size_m
    image = torch.rand(2, 4, 40, 56)
    with torch.no_grad():
        out = combined(image)
        np.testing.assert_array_equal(out[:, :4].numpy(), grasp(image).numpy())
        np.testing.assert_array_equal(out[:, 4:].numpy(), combined.shift(image).numpy())
    assert summary["num_train"] + summary["num_val"] == SHIFTS
    assert 0 <= summary["val_mse"] <= 1
    history = (tmp_path / "model" / "curves.csv").read_text().splitlines()
    assert history[0].startswith("epoch,train_mse") and len(history) == 1 + summary["epochs_run"]
    assert json.loads((tmp_path / "model" / "metrics.json").read_text())["model_id"]

    exported = export_model(tmp_path / "model", tmp_path / "deploy")
    assert (tmp_path / "deploy" / ONNX_FILE).is_file()
    assert exported.metrics["onnx_parity_max_abs_diff"] < 1e-5
    for backend in ("onnx", "torch-bf16"):
        assert GraspController.from_folder(tmp_path / "deploy", backend=backend).has_shift


@pytest.mark.parametrize("init_from_grasp", [True, False])
def test_the_shift_convolutions_start_from_the_grasp_network(
    dataset, tmp_path, init_from_grasp
) -> None:
    config = replace(TINY, epochs=1, learning_rate=1e-12, init_from_grasp=init_from_grasp)
    train_shift(dataset["tuples"], dataset["labels"], dataset["grasp"], tmp_path / "m", config)
    combined, _ = load_torch_model(tmp_path / "m")
    grasp, _ = load_torch_model(dataset["grasp"])
    kernels = [(name, w) for name, w in combined.shift.features.named_parameters() if w.ndim == 4]
    assert kernels
    grasp_weights = dict(grasp.features.named_parameters())
    same = [torch.allclose(w, grasp_weights[name], atol=1e-6) for name, w in kernels]
    assert all(same) if init_from_grasp else not any(same)


def test_inputs_must_match_the_grasp_model(dataset, tmp_path, capsys) -> None:
    depth_only = TrainShiftConfig(**{**TINY.__dict__, "channels": "depth"})
    with pytest.raises(ValueError, match="both branches share"):
        train_shift(
            dataset["tuples"], dataset["labels"], dataset["grasp"], tmp_path / "m", depth_only
        )
    with pytest.raises(ValueError, match="balance"):
        TrainShiftConfig(balance="oversample")
    with pytest.raises(ValueError, match="train_shift"):
        TrainShiftConfig.from_dict({"epochs": 0})
    params = tmp_path / "params.yaml"
    params.write_text("train_shift:\n  epochs: 1\n  bin_size_m: [0.16, 0.12, 0.09]\n")
    with pytest.raises(SystemExit):
        stage.main(
            [
                "--params",
                str(params),
                "--tuples",
                str(dataset["tuples"]),
                "--labels",
                str(dataset["tuples"]),  # not a label file
                "--grasp-model",
                str(dataset["grasp"]),
                "--out",
                str(tmp_path / "cli"),
            ]
        )
    assert "label" in capsys.readouterr().err
    assert not (tmp_path / "cli").exists()
    assert load_manifest(dataset["grasp"]).network == "grasp"


def test_changed_balance_repeats_the_shifts_that_changed_something() -> None:
    reward = torch.tensor([0.5] * 18 + [0.7, 0.2])
    data = ActionWindows(
        windows=torch.zeros(20, 4, 32, 32),
        primitive_index=torch.zeros(20, dtype=torch.int64),
        reward=reward,
        episode_index=np.zeros(20, np.int64),
        margin_px=0,
        pixel_size_m=0.003125,
        data_hash="x",
    )
    assert changed_count(data) == 2
    changed = (np.abs(reward.numpy() - 0.5) > 0.02).astype(np.float32)
    order = oversampled_order(changed, np.random.default_rng(0))
    assert np.isin([18, 19], order).all()
    assert np.mean(changed[order]) == pytest.approx(0.5)
