"""Grasping with shifting: the state machine of Fig. 5.29 and the exploration of 5.4.1."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.controller import ControllerError, GraspController
from pipeline.geometry import SHIFT_HEIGHT_M, BinGeometry
from pipeline.tasks.shift.controller import (
    DECREASE,
    EMPTY,
    GRASP,
    INCREASE,
    SHIFT,
    CombinedController,
    ShiftExploration,
    combined_action,
)
from tests.models import write_combined_model_folder, write_model_folder
from tests.pipeline.test_controller import CELL_CAMERA, scene_images

pytestmark = pytest.mark.filterwarnings("ignore:the model was trained for")
BIN = BinGeometry()


@pytest.mark.parametrize(
    ("max_grasp", "max_shift", "expected"),
    [
        (0.9, 0.9, GRASP),
        (0.76, 0.1, GRASP),
        (0.75, 0.9, SHIFT),  # not above psi_g
        (0.3, 0.61, SHIFT),
        (0.3, 0.6, EMPTY),  # not above rho_s
        (0.0, 0.0, EMPTY),
    ],
)
def test_fig_5_29_on_fixed_inputs(max_grasp, max_shift, expected) -> None:
    assert combined_action(max_grasp, max_shift, 0.75, 0.6) == expected


def test_exploration_raises_below_low_and_lowers_from_high() -> None:
    exploration = ShiftExploration(0.2, 0.8)
    modes = [exploration.update(p) for p in (0.5, 0.1, 0.5, 0.79, 0.8, 0.5, 0.2, 0.19, 0.5)]
    assert modes == [INCREASE] * 4 + [DECREASE] * 3 + [INCREASE] * 2
    assert ShiftExploration(mode=DECREASE).invert
    with pytest.raises(ValueError):
        ShiftExploration(0.8, 0.2)


@pytest.fixture(scope="module")
def combined(tmp_path_factory) -> GraspController:
    folder = tmp_path_factory.mktemp("combined") / "model"
    write_combined_model_folder(folder)
    return GraspController.from_folder(folder, backend="torch")


@pytest.fixture(scope="module")
def images():
    return scene_images(CELL_CAMERA, seed=2)


def test_the_state_machine_follows_the_thresholds(combined, images) -> None:
    depth, color = images
    rng = np.random.default_rng(0)
    always_grasp = CombinedController(combined, 0.0, 1.0).step(depth, color, CELL_CAMERA, BIN, rng)
    assert always_grasp.action == GRASP and always_grasp.decision.kind == GRASP
    assert always_grasp.decision.estimated_reward == pytest.approx(always_grasp.max_grasp)
    only_shift = CombinedController(combined, 1.0, 0.0).step(depth, color, CELL_CAMERA, BIN, rng)
    decision = only_shift.decision
    assert only_shift.action == SHIFT and decision.kind == SHIFT
    assert decision.primitive.startswith("shift_") and decision.gripper_width_m == 0.0
    assert decision.pose.z == SHIFT_HEIGHT_M
    assert decision.estimated_reward == pytest.approx(only_shift.max_shift)
    empty = CombinedController(combined, 1.0, 1.0).step(depth, color, CELL_CAMERA, BIN, rng)
    assert empty.action == EMPTY and empty.decision is None
    assert empty.timings_ms["total"] > 0


def test_max_reward_and_inverted_selection_are_over_one_kind(combined, images) -> None:
    depth, color = images
    inference = combined.infer(depth, color, CELL_CAMERA, BIN)
    shifts = combined.primitive_indices("shift")
    valid = inference.valid[:, shifts]
    values = inference.rewards[:, shifts][valid]
    assert combined.max_reward(inference, "shift") == pytest.approx(values.max())
    rng = np.random.default_rng(0)
    lowest = combined.select(inference, "top:1", rng, depth, CELL_CAMERA, kind="shift", invert=True)
    assert lowest.estimated_reward == pytest.approx(values.min())
    assert lowest.primitive_index in shifts


def test_max_heatmap_is_the_best_shift_over_rotations(combined, images) -> None:
    depth, color = images
    inference = combined.infer(depth, color, CELL_CAMERA, BIN)
    best = combined.heatmap(inference, "shift", reduce="max")
    mean = combined.heatmap(inference, "shift")
    inside = mean > 0
    assert best.shape == mean.shape
    assert np.all(best[inside] >= mean[inside] - 1e-5)
    assert best.max() <= combined.max_reward(inference, "shift") + 1e-5
    with pytest.raises(ValueError, match="reduce"):
        combined.heatmap(inference, reduce="median")


def test_a_grasp_only_model_or_a_bad_threshold_is_rejected(combined, tmp_path) -> None:
    write_model_folder(tmp_path / "grasp")
    controller = GraspController.from_folder(tmp_path / "grasp", backend="torch")
    assert not controller.has_shift
    with pytest.raises(ControllerError, match="shift primitives"):
        CombinedController(controller)
    with pytest.raises(ValueError, match="grasp_threshold"):
        CombinedController(combined, grasp_threshold=1.5)
