"""The shift label (eq. 5.10): the window maximum, the reward, hand-made before/after images.

The grasp model is a real (untrained) network; the expected window maxima are computed
independently of the controller by cropping every grasp window inside the shift window
(``pipeline.windows.crop_windows``) and running the network on it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from pipeline.artifacts import load_torch_model
from pipeline.controller import GraspController
from pipeline.geometry import (
    GRASP_WIDTHS_M,
    NETWORK_PIXEL_SIZE_M,
    SHIFT_DIRECTIONS,
    SHIFT_WINDOW_M,
    BinGeometry,
    OrthographicCamera,
    rotation_angles,
    shift_primitive_name,
)
from pipeline.grasp_height import jaws_inside_bin
from pipeline.labels import LabelSchemaError
from pipeline.schema import (
    decode_color_png,
    decode_depth_png,
    encode_color_png,
    encode_depth_png,
    write_tuples,
)
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.tasks.shift.labels import (
    SHIFT_LABEL_SCHEMA,
    ShiftLabelConfig,
    label_shift,
    read_shift_labels,
    shift_labels,
    shift_reward,
    window_max,
)
from pipeline.windows import canvas_size_px, crop_windows, network_input, output_poses
from tests.models import write_model_folder
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

BIN = BinGeometry(0.16, 0.12, 0.09)
CAMERA = OrthographicCamera(
    width_px=64, height_px=48, pixel_size_m=NETWORK_PIXEL_SIZE_M, height_m=0.4
)
CONFIG = ShiftLabelConfig(bin_inner_m=(0.16, 0.12, 0.09), backend="torch")
CUBE_M = 0.04
pytestmark = pytest.mark.filterwarnings("ignore:the model was trained for")


def test_window_max_takes_only_valid_outputs_inside_the_turned_square() -> None:
    x, y = np.meshgrid(np.linspace(-0.1, 0.1, 21), np.linspace(-0.1, 0.1, 21))
    x, y = x[None], y[None]  # (1, 21, 21)
    rewards = np.zeros((1, 2, 21, 21))
    rewards[0, 1, 10, 16] = 0.9  # (x, y) = (0.06, 0.0): outside an unturned 0.1 window,
    # inside it turned by 45 degrees (0.042 along both of its axes)
    rewards[0, 0, 14, 14] = 0.7  # (0.04, 0.04): inside it, outside it turned (0.057 along)
    rewards[0, 0, 10, 13] = 0.4  # (0.03, 0.0): inside both
    mask = np.ones((1, 21, 21), bool)
    assert window_max(rewards, x, y, mask, (0.0, 0.0), 0.0, 0.1) == pytest.approx(0.7)
    assert window_max(rewards, x, y, mask, (0.0, 0.0), math.pi / 4, 0.1) == pytest.approx(0.9)
    assert window_max(rewards, x, y, mask, (0.03, 0.0), math.pi / 4, 0.02) == pytest.approx(0.4)
    assert window_max(rewards, x, y, mask, (0.0, 0.0), 0.0, 0.14) == pytest.approx(0.9)
    mask[0, 14, 14] = False
    assert window_max(rewards, x, y, mask, (0.0, 0.0), 0.0, 0.1) == pytest.approx(0.4)
    assert window_max(rewards, x, y, np.zeros_like(mask), (0.0, 0.0), 0.0, 0.1) == 0.0


def test_shift_reward_is_eq_5_10() -> None:
    assert shift_reward(0.2, 0.2) == 0.5
    assert shift_reward(0.1, 0.9) == pytest.approx(0.9)
    assert shift_reward(1.0, 0.0) == 0.0
    assert shift_reward(0.3, 0.8) + shift_reward(0.8, 0.3) == pytest.approx(1.0)


def _images(cube_xy: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Depth and colour of the bin with one cube standing at ``cube_xy`` (bin frame)."""
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    x, y = CAMERA.pixel_to_xy(u, v)
    z = np.where(BIN.contains_xy(x, y), 0.0, BIN.depth_m)
    cube = (np.abs(x - cube_xy[0]) < CUBE_M / 2) & (np.abs(y - cube_xy[1]) < CUBE_M / 2)
    z = np.where(cube, CUBE_M, z)
    color = np.full((*z.shape, 3), 180, np.uint8)
    color[cube] = (30, 60, 200)
    return CAMERA.z_to_depth(z).astype(np.float32), color


def _shift_row(index: int, before, after, pose, direction: int, **values) -> dict:
    depth_before, color_before = before
    depth_after, color_after = after
    return tuple_row(
        index,
        primitive=shift_primitive_name(direction),
        primitive_index=direction,
        gripper_width_m=0.0,
        pose_x=pose[0],
        pose_y=pose[1],
        pose_a=pose[2],
        image_width=CAMERA.width_px,
        image_height=CAMERA.height_px,
        camera_height_m=CAMERA.height_m,
        depth_before=encode_depth_png(depth_before),
        color_before=encode_color_png(color_before),
        depth_after=encode_depth_png(depth_after),
        color_after=encode_color_png(color_after),
        **values,
    )


def _brute_force_window_max(model, depth, color, pose) -> float:
    """Max grasp probability over every grasp window whose centre lies in the shift window,
    for the widths whose open jaws fit inside the bin."""
    image = torch.from_numpy(network_input(*_decoded(depth, color)))[None]
    angles = rotation_angles()
    x, y = output_poses(CAMERA, angles, canvas_size_px(BIN, CAMERA.pixel_size_m))
    cos, sin = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = x - pose[0], y - pose[1]
    half = SHIFT_WINDOW_M / 2
    inside = (np.abs(cos * dx + sin * dy) <= half) & (np.abs(-sin * dx + cos * dy) <= half)
    inside &= np.asarray(BIN.contains_xy(x, y, 0.01))
    r, i, j = np.nonzero(inside)
    poses = np.stack([x[r, i, j], y[r, i, j], angles[r]], axis=1)
    windows = crop_windows(image.expand(len(poses), -1, -1, -1), CAMERA, poses, 32)
    with torch.no_grad():
        probabilities = torch.sigmoid(model(windows)).flatten(1).numpy()  # (N, 4)
    jaws = np.stack(
        [jaws_inside_bin(poses[:, 0], poses[:, 1], poses[:, 2], w, BIN) for w in GRASP_WIDTHS_M],
        axis=1,
    )
    return float(probabilities[jaws].max())


def _decoded(depth, color):
    """The images as the tuples store them: depth through the 0.1 mm PNG round trip."""
    return (
        decode_depth_png(encode_depth_png(depth)),
        decode_color_png(encode_color_png(color)),
        CAMERA,
    )


@pytest.fixture(scope="module")
def grasp_model(tmp_path_factory) -> tuple:
    folder = tmp_path_factory.mktemp("grasp")
    write_model_folder(folder / "model", seed=5)
    model, _ = load_torch_model(folder / "model")
    return folder / "model", model


def test_labels_match_the_windowed_grasp_model_on_hand_made_images(grasp_model) -> None:
    folder, model = grasp_model
    corner = _images((-0.055, 0.035))  # against two walls
    centre = _images((-0.025, 0.005))  # pushed 3 cm away from both
    pose = (-0.085 + 0.005, 0.035, 0.0)
    rows = [
        _shift_row(0, corner, centre, pose, 0),
        _shift_row(1, centre, corner, (-0.025, 0.005, 0.7), 2, episode_index=1),
        _shift_row(2, corner, corner, pose, 1, flags=["unstable"]),
        _shift_row(3, corner, corner, pose, 1, flags=["objects_reset"]),
        tuple_row(4),  # a grasp: not labelled
    ]
    controller = GraspController.from_folder(folder, backend="torch")
    labels = shift_labels(tuple_table(rows), controller, CONFIG)
    assert labels.schema.equals(SHIFT_LABEL_SCHEMA)
    assert labels.column("index").to_pylist() == [0, 1]
    assert labels.column("primitive_index").to_pylist() == [0, 2]
    for k, (before, after, p) in enumerate(
        [(corner, centre, pose), (centre, corner, (-0.025, 0.005, 0.7))]
    ):
        expected_before = _brute_force_window_max(model, *before, p)
        expected_after = _brute_force_window_max(model, *after, p)
        row = labels.slice(k, 1).to_pylist()[0]
        assert row["grasp_before"] == pytest.approx(expected_before, abs=1e-5)
        assert row["grasp_after"] == pytest.approx(expected_after, abs=1e-5)
        assert row["reward"] == pytest.approx(0.5 * (expected_after - expected_before + 1))
        assert row["bin_grasp_before"] >= row["grasp_before"] - 1e-6
        assert 0.0 <= row["reward"] <= 1.0


class _CountingController(GraspController):
    """The real controller, counting its inferences."""

    calls = 0

    def infer(self, *args, **kwargs):
        type(self).calls += 1
        return super().infer(*args, **kwargs)


def test_each_distinct_image_is_inferred_once_with_the_same_labels(grasp_model) -> None:
    folder, _ = grasp_model
    corner, centre = _images((-0.055, 0.035)), _images((-0.025, 0.005))
    rows = [  # an episode: each shift's after image is the next one's before image
        _shift_row(0, corner, centre, (-0.08, 0.035, 0.0), 0),
        _shift_row(1, centre, corner, (-0.025, 0.005, 0.7), 2),
        _shift_row(2, corner, corner, (-0.05, 0.03, 1.2), 1),
    ]
    _CountingController.calls = 0
    counting = _CountingController.from_folder(folder, backend="torch")
    labels = shift_labels(tuple_table(rows), counting, CONFIG)
    assert _CountingController.calls == 2
    plain = GraspController.from_folder(folder, backend="torch")
    for k, row in enumerate(rows):
        alone = shift_labels(tuple_table([row]), plain, CONFIG)
        assert labels.slice(k, 1).to_pylist() == alone.to_pylist()


def test_a_shift_that_changes_nothing_gets_one_half(grasp_model) -> None:
    folder, _ = grasp_model
    scene = _images((0.0, 0.0))
    controller = GraspController.from_folder(folder, backend="torch")
    labels = shift_labels(
        tuple_table([_shift_row(0, scene, scene, (0.03, 0.0, 0.2), 3)]), controller, CONFIG
    )
    assert labels.column("reward").to_pylist() == [pytest.approx(0.5)]


def test_a_mislabelled_direction_is_rejected(grasp_model) -> None:
    folder, _ = grasp_model
    scene = _images((0.0, 0.0))
    row = _shift_row(0, scene, scene, (0.0, 0.0, 0.0), 1)
    row["primitive_index"] = 0  # shift_+y with the index of +x
    controller = GraspController.from_folder(folder, backend="torch")
    with pytest.raises(ValueError, match="primitive_index"):
        shift_labels(tuple_table([row]), controller, CONFIG)


def test_a_colour_model_on_tuples_without_colour_says_so(grasp_model) -> None:
    folder, _ = grasp_model
    scene = _images((0.0, 0.0))
    row = _shift_row(0, scene, scene, (0.0, 0.0, 0.0), 1)
    row["color_before"] = row["color_after"] = None
    controller = GraspController.from_folder(folder, backend="torch")
    assert controller.needs_color
    with pytest.raises(ValueError, match="has no colour image"):
        shift_labels(tuple_table([row]), controller, CONFIG)


def test_label_shift_writes_a_label_file_with_its_grasp_model(grasp_model, tmp_path) -> None:
    folder, _ = grasp_model
    corner, centre = _images((-0.055, 0.035)), _images((-0.025, 0.005))
    rows = [
        _shift_row(i, corner, centre, (-0.08, 0.035, 0.0), i % len(SHIFT_DIRECTIONS))
        for i in range(3)
    ]
    tuples = tmp_path / "tuples.parquet"
    write_tuples(tuple_table(rows), tuples)
    summary = label_shift(tuples, folder, tmp_path / "shift.parquet", CONFIG)
    labels = read_shift_labels(tmp_path / "shift.parquet")
    assert summary["labels"] == labels.num_rows == 3
    assert summary["grasp_model_id"] == GraspController.from_folder(folder).manifest.model_id
    with pytest.raises(LabelSchemaError, match="shift"):
        read_grasp_labels(tmp_path / "shift.parquet")


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="window_m"):
        ShiftLabelConfig(window_m=0.0)
    with pytest.raises(ValueError, match="backend"):
        ShiftLabelConfig(backend="gpu")
    with pytest.raises(ValueError, match="unknown keys"):
        ShiftLabelConfig.from_dict({"window": 0.1})
