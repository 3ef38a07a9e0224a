"""Geometry invariants over many seeds: pixel <-> pose round trips, rotations, pose convention."""

import math

import numpy as np
import pytest

from pipeline.geometry import (
    NUM_ROTATIONS,
    ROTATION_LIMIT_RAD,
    BinGeometry,
    OrthographicCamera,
    Pose,
    angle_to_rotation_index,
    rotation_angles,
    rotation_index_to_angle,
)
from pipeline.grasp_height import FLOOR_CLEARANCE_M, action_height

CAMERA = OrthographicCamera(192, 128, 0.0015625, 0.40)


@pytest.mark.parametrize("seed", range(10))
def test_pixel_pose_pixel_round_trip(seed):
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(0, 191, 50), rng.uniform(0, 127, 50)
    x, y = CAMERA.pixel_to_xy(u, v)
    u2, v2 = CAMERA.xy_to_pixel(x, y)
    np.testing.assert_allclose(u2, u, atol=1e-9)
    np.testing.assert_allclose(v2, v, atol=1e-9)


def test_image_right_is_plus_x_and_up_is_plus_y():
    x0, y0 = CAMERA.pixel_to_xy(95.5, 63.5)
    assert (x0, y0) == (0.0, 0.0)
    x1, _ = CAMERA.pixel_to_xy(96.5, 63.5)
    _, y1 = CAMERA.pixel_to_xy(95.5, 62.5)
    assert x1 == pytest.approx(CAMERA.pixel_size_m) and y1 == pytest.approx(CAMERA.pixel_size_m)


def test_depth_height_round_trip_and_resize():
    np.testing.assert_allclose(CAMERA.depth_to_z(CAMERA.z_to_depth(0.037)), 0.037)
    coarse = CAMERA.resized(0.003125)
    assert (coarse.width_px, coarse.height_px) == (96, 64)
    np.testing.assert_allclose(coarse.pixel_to_xy(0, 0), CAMERA.pixel_to_xy(0.5, 0.5))


def test_rotation_indices_and_angles():
    angles = rotation_angles()
    assert len(angles) == NUM_ROTATIONS
    assert angles[0] == -ROTATION_LIMIT_RAD and angles[-1] == ROTATION_LIMIT_RAD
    for i in range(NUM_ROTATIONS):
        a = rotation_index_to_angle(i)
        assert angle_to_rotation_index(a) == i
        assert angle_to_rotation_index(a + math.pi) == i  # jaws are symmetric under pi
    with pytest.raises(ValueError):
        rotation_index_to_angle(NUM_ROTATIONS)


def test_pose_convention_extrinsic_alpha_then_intrinsic_beta_gamma():
    pose = Pose(0.1, 0.0, 0.0, a=math.pi / 2, b=math.pi / 2)
    r = pose.rotation_matrix()
    # after a = 90 deg about z, the local x axis points along world +y; b then turns about it
    np.testing.assert_allclose(r[:, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(r[:, 2], [1, 0, 0], atol=1e-12)
    moved = Pose(0, 0, 0, a=math.pi / 2).translated_local(dx=0.03)
    assert (moved.x, moved.y) == pytest.approx((0.0, 0.03))
    assert Pose.from_dict(pose.to_dict()) == pose


def test_bin_mask_and_containment():
    mask = BinGeometry().pixel_mask(CAMERA, margin_m=0.0)
    assert mask.sum() == pytest.approx(160 * 96, abs=2 * (160 + 96))
    assert BinGeometry().contains_xy(0.12, 0.07) and not BinGeometry().contains_xy(0.13, 0.0)


def test_action_height_reads_the_depth_image():
    depth = np.full((128, 192), 0.40, np.float32)  # empty floor
    assert action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.05) == FLOOR_CLEARANCE_M
    u0, v0 = (round(c) for c in CAMERA.xy_to_pixel(0.0, 0.0))
    depth[v0 - 12 : v0 + 13, u0 - 12 : u0 + 13] = 0.36  # a 4 cm tall, 4 cm wide box
    assert action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.07) == pytest.approx(0.015, abs=1e-4)
    # the default rule is the thesis' centre patch: 2.5 cm below the box top
    assert action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.025) == pytest.approx(0.015, abs=1e-4)
    with pytest.raises(ValueError, match="does not match"):
        action_height(depth[:10], CAMERA, 0.0, 0.0, 0.0, 0.05)


def test_the_centre_height_rule_ignores_what_lies_under_the_finger_pads():
    depth = np.full((128, 192), 0.40, np.float32)
    u0, v0 = (round(c) for c in CAMERA.xy_to_pixel(0.0, 0.0))
    depth[v0 - 12 : v0 + 13, u0 - 12 : u0 + 13] = 0.36  # a 4 cm box under a narrow grasp
    assert action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.025, rule="centre") == pytest.approx(
        0.015, abs=1e-4
    )
    assert action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.025, rule="jaw_side") == pytest.approx(
        0.04, abs=1e-4
    )
    with pytest.raises(ValueError, match="unknown height rule"):
        action_height(depth, CAMERA, 0.0, 0.0, 0.0, 0.025, rule="top")
