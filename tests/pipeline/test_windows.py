"""The fully convolutional network on rotated canvases equals the network on each window."""

import numpy as np
import pytest
import torch

from pipeline.geometry import BinGeometry, OrthographicCamera, rotation_angles
from pipeline.networks import GraspFCN, output_size, parameter_count
from pipeline.windows import (
    canvas_size_px,
    crop_windows,
    network_input,
    output_poses,
    rotated_canvases,
)

CAMERA = OrthographicCamera(96, 64, 0.003125, 0.40)


def network_with_random_statistics(seed: int) -> GraspFCN:
    torch.manual_seed(seed)
    net = GraspFCN().eval()
    for module in net.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 1.5)
    return net


def test_architecture_matches_fig_5_1():
    net = GraspFCN()
    assert 150_000 < parameter_count(net) < 250_000
    assert not any(isinstance(m, torch.nn.MaxPool2d | torch.nn.AvgPool2d) for m in net.modules())
    assert output_size(32) == 1 and output_size(110) == 40  # eq. 5.3
    assert net.eval()(torch.zeros(1, 4, 110, 110)).shape == (1, 4, 40, 40)


@pytest.mark.parametrize("seed", range(4))
def test_canvas_outputs_equal_windows_at_their_poses(seed):
    rng = np.random.default_rng(seed)
    net = network_with_random_statistics(seed)
    image = torch.from_numpy(rng.random((4, 64, 96)).astype(np.float32))
    angles = rotation_angles()
    side = canvas_size_px(BinGeometry(), CAMERA.pixel_size_m)
    with torch.no_grad():
        full = net(rotated_canvases(image, CAMERA, angles, side))  # (R, P, H', W')
    x, y = output_poses(CAMERA, angles, side)
    n = full.shape[-1]
    r, i, j = rng.integers(0, 20, 16), rng.integers(0, n, 16), rng.integers(0, n, 16)
    poses = np.stack([x[r, i, j], y[r, i, j], angles[r]], axis=1)
    windows = crop_windows(image.expand(16, -1, -1, -1), CAMERA, poses)
    with torch.no_grad():
        single = net(windows)[:, :, 0, 0]
    torch.testing.assert_close(full[r, :, i, j], single, atol=1e-5, rtol=0)


def test_window_x_axis_is_the_closing_direction():
    image = torch.zeros(1, 64, 96)
    image[0, 32, 48:] = 1.0  # a line from the centre towards +x
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.pi / 2]])
    straight, turned = crop_windows(image[None].expand(2, -1, -1, -1), CAMERA, poses)[:, 0]
    # at alpha = 0 the line runs to the window's right (+x = closing direction) ...
    assert straight[15:17, 17:].sum() > 10 * straight[15:17, :15].sum() + 1
    # ... at alpha = +90 deg the bin's +x is the gripper's -y: the rows below the centre
    assert turned[17:, 15:17].sum() > 10 * turned[:15, 15:17].sum() + 1


def test_network_input_channels_and_shape_check():
    depth = np.full((64, 96), 0.38, np.float32)
    depth[0, 0] = np.nan
    color = np.zeros((64, 96, 3), np.uint8)
    x = network_input(depth, color, CAMERA)
    assert x.shape == (4, 64, 96) and x.dtype == np.float32
    assert x[0, 1, 1] == pytest.approx(0.2) and x[0, 0, 0] == 0.0
    with pytest.raises(ValueError, match="does not match the camera"):
        network_input(depth[:10], color, CAMERA)
