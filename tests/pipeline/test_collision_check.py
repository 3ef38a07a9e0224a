"""The model-based collision check of 5.3.3: gripper boxes against the depth image's scene."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.adaptive import fingertip_drop
from pipeline.collision_check import SEARCH_TILTS_RAD, clear_tilt, collides, gripper_boxes
from pipeline.geometry import Pose
from tests.pipeline.depth_scenes import CAMERA, HAND, scene


def test_the_boxes_are_the_fingers_at_the_width_and_the_palm_above():
    fingers_and_palm = gripper_boxes(HAND, 0.05)
    (left, lh), (right, _), (palm, ph) = fingers_and_palm
    assert left[0] == pytest.approx(-(0.025 + HAND.finger_thickness_m / 2))
    assert right[0] == pytest.approx(0.025 + HAND.finger_thickness_m / 2)
    assert left[2] + lh[2] == pytest.approx(HAND.finger_length_m)
    assert palm[2] - ph[2] == pytest.approx(HAND.finger_length_m)


def test_a_finger_inside_a_neighbour_collides_and_a_free_grasp_does_not():
    # An object at the origin, 3 cm wide in x; a neighbour 4 cm high from x = 2.6 cm.
    depth = scene((-0.015, 0.015, -0.02, 0.02, 0.03), (0.026, 0.07, -0.05, 0.05, 0.04))
    pose = Pose(0.0, 0.0, 0.005, 0.0)
    assert collides(depth, CAMERA, pose, 0.05, HAND)  # the right finger sinks into it
    assert not collides(depth, CAMERA, pose, 0.05, HAND, clearance_m=0.05)
    turned = Pose(0.0, 0.0, 0.005, np.pi / 2)  # closing along y: both fingers free
    assert not collides(depth, CAMERA, turned, 0.05, HAND)


def test_a_tilt_away_from_a_wall_clears_it_and_one_towards_it_does_not():
    # A wall 12 cm high from x = 4 cm; an object beside it, grasped closing along y.
    depth = scene((0.04, 0.2, -0.2, 0.2, 0.12), (-0.015, 0.015, -0.01, 0.01, 0.02))
    planar = Pose(0.0, 0.0, 0.005, np.pi / 2)
    assert not collides(depth, CAMERA, planar, 0.03, HAND)
    # Closing along y, b turns the fingers about the closing axis: the palm swings in x.
    towards = [
        collides(depth, CAMERA, Pose(0.0, 0.0, 0.005, np.pi / 2, b, 0.0), 0.03, HAND)
        for b in (-0.5, 0.5)
    ]
    assert sorted(towards) == [False, True]


def test_missing_depth_and_points_outside_the_image_are_free():
    depth = np.full((CAMERA.height_px, CAMERA.width_px), np.nan, np.float32)
    assert not collides(depth, CAMERA, Pose(0.0, 0.0, 0.0), 0.05, HAND)
    assert not collides(scene(), CAMERA, Pose(1.0, 1.0, 0.0), 0.05, HAND)


def test_clear_tilt_finds_the_least_tilt_that_clears_a_wall_beside_the_object():
    # An object 2.5 cm from a wall 15 cm high: the fingers pass, the palm (13 cm long, 10 cm
    # up) reaches over the wall's top.
    depth = scene((0.04, 0.2, -0.2, 0.2, 0.15), (-0.015, 0.015, -0.02, 0.02, 0.03))
    planar = Pose(0.0, 0.0, 0.015, 0.0)
    assert collides(depth, CAMERA, planar, 0.05, HAND)
    tilted = clear_tilt(depth, CAMERA, planar, 0.05, HAND)
    assert tilted is not None and not tilted.is_planar
    assert not collides(depth, CAMERA, tilted, 0.05, HAND)
    assert tilted.rotation_matrix()[0, 2] < 0  # the hand leans away from the wall
    assert (tilted.x, tilted.y, tilted.a) == (planar.x, planar.y, planar.a)
    # The lowest fingertip stays at the planar height: the TCP rises by the tilt's drop.
    assert tilted.z == pytest.approx(0.015 + fingertip_drop(HAND, 0.05, tilted.b, tilted.c))
    # Nothing less tilted clears it.
    least = abs(tilted.b) + abs(tilted.c)
    for b in SEARCH_TILTS_RAD:
        for c in SEARCH_TILTS_RAD:
            if abs(b) + abs(c) < least - 1e-9:
                z = 0.015 + fingertip_drop(HAND, 0.05, b, c)
                assert collides(depth, CAMERA, Pose(0.0, 0.0, z, 0.0, b, c), 0.05, HAND)
    # A free planar grasp stays as it is; an adapted one is measured from its planar height.
    free = Pose(0.0, 0.0, 0.015, np.pi / 2)
    assert clear_tilt(depth, CAMERA, free, 0.05, HAND) == free
    again = clear_tilt(depth, CAMERA, tilted, 0.05, HAND)
    assert again.z == pytest.approx(tilted.z) and (again.b, again.c) == (tilted.b, tilted.c)


def test_clear_tilt_gives_none_where_no_tilt_clears():
    # The object in a slot 2 mm wider than itself on both sides, 12 cm deep.
    depth = scene(
        (0.017, 0.2, -0.2, 0.2, 0.12),
        (-0.2, -0.017, -0.2, 0.2, 0.12),
        (-0.015, 0.015, -0.2, 0.2, 0.03),
    )
    assert clear_tilt(depth, CAMERA, Pose(0.0, 0.0, 0.015, 0.0), 0.05, HAND) is None
