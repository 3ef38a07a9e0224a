"""Planar first: a grasp stays planar where its hand clears the scene, tilts only where not."""

from __future__ import annotations

import numpy as np

from pipeline.adaptive import LateralAdapter
from pipeline.collision_check import clear_tilt, collides
from pipeline.geometry import Pose
from pipeline.planar_first import LATERAL_COMPLETIONS, PlanarFirstAdapter
from tests.pipeline.depth_scenes import CAMERA, HAND, scene


def test_a_grasp_whose_hand_clears_the_scene_stays_planar_where_the_controller_tilts_it():
    # A ramp rising across the jaws: 5.2.2's beta tilts the hand; nothing is in its way.
    u, v = np.meshgrid(np.arange(CAMERA.width_px), np.arange(CAMERA.height_px))
    _, y = CAMERA.pixel_to_xy(u, v)
    depth = CAMERA.z_to_depth(np.clip(0.02 + 0.3 * y, 0.0, None)).astype(np.float32)
    pose = Pose(0.0, 0.0, 0.03, 0.0)
    adapted, model = LateralAdapter(HAND).adapt(depth, CAMERA, pose, 0.05)
    assert abs(adapted.b) > 0.1
    completed, angles = PlanarFirstAdapter(HAND).adapt(depth, CAMERA, pose, 0.05)
    assert not collides(depth, CAMERA, pose, 0.05, HAND)
    assert completed == pose and completed.is_planar
    assert (angles.b, angles.c) == (0.0, 0.0)
    assert (angles.b_model, angles.c_model, angles.b_free) == (
        model.b_model,
        model.c_model,
        model.b_free,
    )


def test_a_grasp_at_a_wall_is_tilted_to_the_least_tilt_that_clears_it():
    # An object 2.5 cm from a wall 15 cm high: the planar palm reaches over the wall's top.
    depth = scene((0.04, 0.2, -0.2, 0.2, 0.15), (-0.015, 0.015, -0.02, 0.02, 0.03))
    planar = Pose(0.0, 0.0, 0.015, 0.0)
    assert collides(depth, CAMERA, planar, 0.05, HAND)
    completed, angles = PlanarFirstAdapter(HAND).adapt(depth, CAMERA, planar, 0.05)
    assert completed == clear_tilt(depth, CAMERA, planar, 0.05, HAND)
    assert not completed.is_planar and not collides(depth, CAMERA, completed, 0.05, HAND)
    assert (angles.b, angles.c) == (completed.b, completed.c)


def test_where_no_tilt_clears_the_grasp_is_completed_as_5_2_2_adapts_it():
    # The object in a slot 2 mm wider than itself on both sides, 12 cm deep.
    depth = scene(
        (0.017, 0.2, -0.2, 0.2, 0.12),
        (-0.2, -0.017, -0.2, 0.2, 0.12),
        (-0.015, 0.015, -0.2, 0.2, 0.03),
    )
    pose = Pose(0.0, 0.0, 0.015, 0.0)
    assert clear_tilt(depth, CAMERA, pose, 0.05, HAND) is None
    assert PlanarFirstAdapter(HAND).adapt(depth, CAMERA, pose, 0.05) == LateralAdapter(HAND).adapt(
        depth, CAMERA, pose, 0.05
    )


def test_the_completions_are_named():
    assert {"adapted": LateralAdapter, "planar_first": PlanarFirstAdapter} == LATERAL_COMPLETIONS
