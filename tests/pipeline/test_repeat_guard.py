"""The repeat guard: an action that left the depth image unchanged is ruled out nearby."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.controller import GraspController
from pipeline.geometry import BinGeometry
from pipeline.repeat_guard import RepeatGuard, scene_changed
from pipeline.tasks.shift.controller import GRASP, SHIFT, CombinedController
from tests.models import write_combined_model_folder
from tests.pipeline.test_controller import CELL_CAMERA, scene_images

pytestmark = pytest.mark.filterwarnings("ignore:the model was trained for")
BIN = BinGeometry()
PIXEL = CELL_CAMERA.pixel_size_m


def _raised(depth: np.ndarray, side_m: float, by_m: float = 0.005) -> np.ndarray:
    """``depth`` with a square of ``side_m`` in the image centre ``by_m`` nearer the camera."""
    out = depth.copy()
    n = round(side_m / PIXEL)
    v, u = depth.shape[0] // 2, depth.shape[1] // 2
    out[v : v + n, u : u + n] -= by_m
    return out


def test_a_scene_changes_with_more_than_the_area_moved():
    depth, _ = scene_images(CELL_CAMERA, seed=1)
    assert not scene_changed(depth, depth.copy(), CELL_CAMERA)
    assert not scene_changed(depth, _raised(depth, 0.01), CELL_CAMERA)  # 1 cm² < 2 cm²
    assert scene_changed(depth, _raised(depth, 0.02), CELL_CAMERA)  # 4 cm²
    assert not scene_changed(depth, _raised(depth, 0.02, by_m=0.002), CELL_CAMERA)  # < 3 mm
    holes = depth.copy()
    holes[:20, :20] = np.nan  # 9.8 cm² of depth lost
    assert scene_changed(depth, holes, CELL_CAMERA)
    assert not scene_changed(holes, holes.copy(), CELL_CAMERA)  # NaN against NaN is no change
    assert scene_changed(depth, depth[:, 1:], CELL_CAMERA)


def test_an_unchanged_action_is_ruled_out_until_the_scene_changes():
    depth, _ = scene_images(CELL_CAMERA, seed=1)
    guard = RepeatGuard(radius_m=0.025)
    x, y = np.meshgrid(np.linspace(-0.1, 0.1, 21), np.linspace(-0.05, 0.05, 11))
    x, y = np.stack([x, x]), np.stack([y, y])  # two rotations, (2, 11, 21), 1 cm apart
    kinds = [GRASP, GRASP, SHIFT]
    guard.observe(depth, CELL_CAMERA)
    assert guard.excluded(x, y, kinds) is None
    guard.acted(GRASP, 0.0, 0.0)
    guard.observe(depth.copy(), CELL_CAMERA)  # the grasp changed nothing
    excluded = guard.excluded(x, y, kinds)
    assert excluded.shape == (2, 3, 11, 21)
    near = np.hypot(x, y) <= 0.025
    assert near.sum() == 2 * 21  # a disc of radius 2.5 cm on a 1 cm grid, in both rotations
    for k in (0, 1):
        np.testing.assert_array_equal(excluded[:, k], near)
    assert not excluded[:, 2].any()  # shifts there are still allowed

    guard.acted(SHIFT, 0.1, 0.05)
    guard.observe(depth.copy(), CELL_CAMERA)  # nor did the shift
    assert [a.kind for a in guard.ruled_out] == [GRASP, SHIFT]
    assert guard.excluded(x, y, kinds)[:, 2].sum() == 2 * 8  # a corner's quarter disc

    guard.observe(depth.copy(), CELL_CAMERA)  # no action in between ("empty") adds nothing
    assert len(guard.ruled_out) == 2
    guard.acted(GRASP, 0.05, 0.0)
    guard.observe(_raised(depth, 0.03), CELL_CAMERA)  # the scene changed: every ban lifts
    assert guard.ruled_out == [] and guard.excluded(x, y, kinds) is None
    with pytest.raises(ValueError, match="radius_m"):
        RepeatGuard(radius_m=0.0)


@pytest.fixture(scope="module")
def combined(tmp_path_factory) -> GraspController:
    folder = tmp_path_factory.mktemp("combined") / "model"
    write_combined_model_folder(folder)
    return GraspController.from_folder(folder, backend="torch")


def test_the_controller_does_not_repeat_a_grasp_on_an_unchanged_bin(combined):
    depth, color = scene_images(CELL_CAMERA, seed=2)
    controller = CombinedController(combined, 0.0, 1.0)  # always grasp
    guard = RepeatGuard()

    def best_grasp():
        step = controller.step(
            depth, color, CELL_CAMERA, BIN, np.random.default_rng(0), guard=guard
        )
        assert step.action == GRASP
        return step

    first = best_grasp()
    second = best_grasp()  # the same image: the first grasp changed nothing
    assert (
        np.hypot(
            second.decision.pose.x - first.decision.pose.x,
            second.decision.pose.y - first.decision.pose.y,
        )
        > guard.radius_m
    )
    assert second.max_grasp <= first.max_grasp
    assert second.inference.excluded is not None
    unguarded = controller.step(depth, color, CELL_CAMERA, BIN, np.random.default_rng(0))
    assert unguarded.decision.pose == first.decision.pose  # Fig. 5.29 alone repeats it
