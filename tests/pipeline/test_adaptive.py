"""The lateral controller of 6-DoF grasping (thesis 5.2.2) and its collision interval (5.2.3),
on height maps whose answer is known: planes, ramps and walls."""

import math
from dataclasses import replace

import numpy as np
import pytest

from pipeline.adaptive import (
    GripperModel,
    LateralAdapter,
    LateralConfig,
    fingertip_drop,
    height_window,
    lateral_angles,
)
from pipeline.geometry import OrthographicCamera, Pose

CAMERA = OrthographicCamera(width_px=400, height_px=400, pixel_size_m=0.0015, height_m=1.0)
"""A 0.6 m square view: no image edge within the gripper's reach of the centre."""


def heights_of(surface) -> np.ndarray:
    """(H, W) heights of ``surface(x, y)`` at the pixel centres of CAMERA."""
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    x, y = CAMERA.pixel_to_xy(u, v)
    return surface(x, y).astype(np.float32)


def finger_axis(b: float, c: float, a: float = 0.0) -> np.ndarray:
    return Pose(0.0, 0.0, 0.0, a, b, c).rotation_matrix()[:, 2]


def test_a_flat_floor_keeps_the_grasp_planar_and_every_tilt_free():
    angles = lateral_angles(heights_of(lambda x, y: 0 * x), CAMERA, 0.0, 0.0, 0.02, 0.7, 0.05)
    assert abs(angles.b) < 1e-6 and abs(angles.c) < 1e-6
    limit = LateralConfig().max_tilt_rad
    assert angles.b_free == pytest.approx((-limit, limit), abs=0.021)
    assert angles.c_free == pytest.approx((-limit, limit), abs=0.021)


THESIS_GAMMA = LateralConfig(gamma_weight=1.0)
"""5.2.2's controller with its gamma (the default keeps c planar)."""


@pytest.mark.parametrize("a", [0.0, 0.6, -1.2, math.pi / 2])
def test_on_a_sloped_plane_b_leans_up_the_slope_and_gamma_follows_the_normal(a):
    slope = np.array([0.15, -0.25])  # ds/dx, ds/dy in the bin frame
    heights = heights_of(lambda x, y: slope[0] * x + slope[1] * y)
    cos, sin = math.cos(a), math.sin(a)
    along, across = slope @ [cos, sin], slope @ [-sin, cos]
    angles = lateral_angles(heights, CAMERA, 0.0, 0.0, 0.03, a, 0.05)
    # b with the sign of 5.2.2 as printed: tan b = -ds/dv; c planar by default.
    assert angles.b_model == pytest.approx(math.atan(-across), abs=0.01)
    assert angles.c_model == 0.0 and angles.c == 0.0
    # The finger axis leans towards the rising side across the jaws.
    axis = finger_axis(angles.b, 0.0, a)
    assert axis[:2] @ np.array([-sin, cos]) * across > 0
    gamma = lateral_angles(heights, CAMERA, 0.0, 0.0, 0.03, a, 0.05, config=THESIS_GAMMA)
    assert gamma.c_model == pytest.approx(math.atan(-along), abs=0.01)
    assert gamma.b_model == pytest.approx(angles.b_model)


def test_steep_slopes_are_cropped_to_the_maximum_tilt():
    angles = lateral_angles(heights_of(lambda x, y: 1.5 * y), CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05)
    assert angles.b_model == pytest.approx(math.atan(-1.5), abs=0.01)
    assert angles.b >= -LateralConfig().max_tilt_rad - 1e-9


def wall_at_v(offset_m: float, height_m: float = 0.2):
    """A wall across the bin at y = offset (yaw 0: the gripper's v is the bin's y)."""
    return lambda x, y: np.where(y > offset_m, height_m, 0.0)


def test_a_wall_beside_the_jaws_blocks_the_tilt_towards_it_and_leaves_the_other_free():
    # The palm (5 cm across, 10 cm up the fingers) would swing into a wall 4 cm to the side.
    angles = lateral_angles(heights_of(wall_at_v(0.04)), CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05)
    limit = LateralConfig().max_tilt_rad
    # b < 0 leans the finger axis towards +y, the wall: blocked soon; b > 0 stays free.
    assert -0.2 < angles.b_free[0] < 0.0, angles
    assert angles.b_free[1] == pytest.approx(limit, abs=0.021), angles
    assert angles.c_free == pytest.approx((-limit, limit), abs=0.021)


def test_a_tilt_is_clipped_into_its_free_interval():
    # A slope rising towards +y asks for b < 0 (leaning towards +y), next to a wall at +y.
    def surface(x, y):
        return np.where(y > 0.045, 0.2, 0.4 * y)

    angles = lateral_angles(heights_of(surface), CAMERA, 0.0, 0.0, 0.03, 0.0, 0.05)
    assert angles.b_model < -0.3
    assert angles.b == pytest.approx(angles.b_free[0])
    assert angles.b > angles.b_model


def test_a_palm_that_already_touches_keeps_the_planar_grasp():
    # A wall 1 cm beside the TCP reaches into the planar palm: no interval, both stay 0.
    angles = lateral_angles(heights_of(wall_at_v(0.01)), CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05)
    assert angles.b_free == (0.0, 0.0) and angles.b == 0.0


def test_a_ridge_under_the_jaws_keeps_c_planar_and_a_lone_flank_turns_c_towards_its_normal():
    ridge = lateral_angles(
        heights_of(lambda x, y: 0.05 - 0.5 * np.abs(x)),
        CAMERA,
        0.0,
        0.0,
        0.04,
        0.0,
        0.05,
        config=THESIS_GAMMA,
    )
    assert abs(ridge.c) < 0.02, ridge
    # A flank falling towards +x (slope -0.6) and flat beyond: the mean normal leans to +x.
    flank_heights = heights_of(lambda x, y: np.clip(-0.6 * x, -0.01, 0.03))
    flank = lateral_angles(flank_heights, CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05, config=THESIS_GAMMA)
    assert flank.c > 0.05, flank
    half = replace(THESIS_GAMMA, gamma_weight=0.5)
    weighted = lateral_angles(flank_heights, CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05, config=half)
    assert weighted.c_model == pytest.approx(0.5 * flank.c_model)
    assert lateral_angles(flank_heights, CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05).c == 0.0


def test_the_window_is_sampled_in_the_gripper_frame():
    heights = heights_of(lambda x, y: x)  # rises along the bin's x
    window = height_window(heights, CAMERA, 0.0, 0.0, math.pi / 2, (0.03, 0.03))
    rows, cols = window.heights.shape
    assert window.heights.shape == (len(window.v), len(window.u))
    # At yaw pi/2 the closing direction u is the bin's +y and v is the bin's -x.
    assert window.heights[rows // 2, -1] == pytest.approx(0.0, abs=1e-4)
    assert window.heights[-1, cols // 2] == pytest.approx(-0.03, abs=window.step_m)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="max_tilt_rad"):
        LateralConfig(max_tilt_rad=2.0)
    with pytest.raises(ValueError, match="gamma_weight"):
        LateralConfig(gamma_weight=1.5)
    with pytest.raises(ValueError, match="finger_length_m"):
        GripperModel(finger_length_m=0.0)


def test_a_tilted_hand_rises_so_that_its_lowest_fingertip_stays_at_the_planar_height():
    gripper = GripperModel()
    assert fingertip_drop(gripper, 0.05, 0.0, 0.0) == 0.0
    # Turned about the pads' width by c, the outer corner of a pad dips by its x times sin c.
    outer = 0.05 / 2 + gripper.finger_thickness_m
    assert fingertip_drop(gripper, 0.05, 0.0, 0.4) == pytest.approx(outer * math.sin(0.4))
    assert fingertip_drop(gripper, 0.05, 0.3, 0.0) == pytest.approx(
        gripper.finger_width_m / 2 * math.sin(0.3)
    )
    floor = heights_of(lambda x, y: 0.1 * x)  # a ramp: c != 0
    adapter = LateralAdapter(gripper, THESIS_GAMMA)
    depth = CAMERA.z_to_depth(floor).astype(np.float32)
    pose, angles = adapter.adapt(depth, CAMERA, Pose(0.0, 0.0, 0.02, 0.0), 0.05)
    assert angles.c != 0.0
    assert pose.z == pytest.approx(0.02 + fingertip_drop(gripper, 0.05, angles.b, angles.c))
    assert (pose.b, pose.c) == (angles.b, angles.c)


def test_a_neighbour_beside_the_fingers_blocks_the_tilt_that_would_sweep_them_into_it():
    # A 3 cm high block 1.8 cm beside the jaws (the pads are 1 cm wide each side of the TCP):
    # far below the palm, but tilted towards it by more than ~0.3 rad the fingers hit it.
    def block(x, y):
        return np.where((y > 0.018) & (y < 0.05), 0.05, 0.0)

    angles = lateral_angles(heights_of(block), CAMERA, 0.0, 0.0, 0.02, 0.0, 0.05)
    limit = LateralConfig().max_tilt_rad
    assert -0.4 < angles.b_free[0] < -0.1, angles
    assert angles.b_free[1] == pytest.approx(limit, abs=0.021), angles
