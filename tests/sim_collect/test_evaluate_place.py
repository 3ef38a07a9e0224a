"""Pick-and-place evaluation (section 6.7): placement error from known poses, demonstrations
in the real cell and the template-matching baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import GeomPart, ObjectSpec
from sim_collect.tasks.place.errors import (
    nearest_turn,
    planar_turn,
    resting_face_error,
    rotation_error_deg,
    shape_symmetries,
    translation_error_mm,
)
from sim_collect.tasks.place.policies import PLACE_MARGIN_M
from sim_collect.tasks.place.trials import (
    DEMO_SEPARATION_M,
    GRASP_SCENE,
    INSERTION_SHAPES,
    PLACE_SCENE,
    POCKET_WALL_M,
    EvaluatePlaceConfig,
    PlaceCell,
    demo_poses,
    insertion_objects,
    is_inserted,
    observe_scene,
    oracle_trial,
    template_match_selection,
)
from tests.sim_collect.conftest import box_spec


def _spec(kind: str, size: tuple[float, ...]) -> ObjectSpec:
    return ObjectSpec("test", kind, (GeomPart(kind, size),), 500.0, 0.8, (1, 0, 0, 1), 0.05)


def _yaw(degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    return np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])


def _roll(degrees: float) -> np.ndarray:
    a = math.radians(degrees)
    return np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])


def test_translation_error_is_planar_millimetres():
    assert translation_error_mm([0.0, 0.0, 0.0], [0.003, 0.004, 0.5]) == pytest.approx(5.0)


def test_rotation_error_respects_each_shape_s_symmetry():
    cube = _spec("box", (0.02, 0.02, 0.02))
    cuboid = _spec("box", (0.03, 0.02, 0.01))
    cylinder = _spec("cylinder", (0.02, 0.03))
    sphere = _spec("sphere", (0.02,))
    identity = _yaw(0.0)
    assert rotation_error_deg(identity, _yaw(90.0), cube) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(identity, _yaw(100.0), cube) == pytest.approx(10.0, abs=1e-6)
    assert rotation_error_deg(identity, _yaw(90.0), cuboid) == pytest.approx(90.0, abs=1e-6)
    assert rotation_error_deg(identity, _yaw(180.0), cuboid) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(identity, _yaw(170.0), cuboid) == pytest.approx(10.0, abs=1e-6)
    assert rotation_error_deg(identity, _yaw(73.0), cylinder) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(identity, _roll(20.0), cylinder) == pytest.approx(20.0, abs=1e-6)
    assert math.isnan(rotation_error_deg(identity, _yaw(40.0), sphere))
    # A cube lying on another face but turned by 5 degrees is 5 degrees off.
    tipped = _roll(90.0)
    w = _yaw(5.0)
    composed = np.array(
        [
            w[0] * tipped[0] - w[3] * tipped[3],
            w[0] * tipped[1] - w[3] * tipped[2],
            w[0] * tipped[2] + w[3] * tipped[1],
            w[0] * tipped[3] + w[3] * tipped[0],
        ]
    )
    assert rotation_error_deg(identity, composed, cube) == pytest.approx(5.0, abs=1e-6)


def test_a_demonstration_sets_the_object_down_at_its_pose_and_drops_it_into_the_grasp_bin():
    config = CellConfig(object_set="place_blocks", num_objects=2)
    rng = np.random.default_rng(3)
    objects = [box_spec(), box_spec(0.015)]
    bench = PlaceCell.demonstrate(config, objects, [0], rng)
    try:
        cell = bench.cell
        assert cell.scene_of_objects() == [GRASP_SCENE, GRASP_SCENE]
        origin = cell.layout.bin_origin(PLACE_SCENE)
        goal_xy = bench.goal_positions[0][:2] - origin[:2]
        heights = bench.goal.camera.depth_to_z(bench.goal.depth)
        u, v = bench.goal.camera.xy_to_pixel(*goal_xy)
        assert heights[round(v), round(u)] == pytest.approx(
            2 * box_spec().parts[0].size[0], abs=3e-3
        )
        # The demonstrated pose is where the ground truth keeps it: no error before moving it.
        cell.set_down([0], PLACE_SCENE, [(*goal_xy, 0.0)])
        assert bench.errors(0)[0] < 1.0
        # The template-matching baseline finds the demonstrated cube in the grasp bin.
        cell.set_down([0, 1], GRASP_SCENE, [(-0.06, 0.0, 0.4), (0.06, 0.0, 0.0)])
        grasp_obs = observe_scene(cell, GRASP_SCENE)
        x, y = template_match_selection(bench.goal, grasp_obs, tuple(goal_xy))
        assert math.hypot(x + 0.06, y) < 0.01
    finally:
        bench.close()


def test_bad_evaluation_params_raise():
    with pytest.raises(ValueError, match="trials"):
        EvaluatePlaceConfig(trials=0)
    with pytest.raises(ValueError):
        EvaluatePlaceConfig.from_dict({"trails": 3})
    with pytest.raises(ValueError, match="isolated_trials"):
        EvaluatePlaceConfig(isolated_trials=0)


@pytest.mark.parametrize("shape", sorted(INSERTION_SHAPES))
def test_an_object_fits_its_pocket_but_not_beside_it(shape):
    config = CellConfig(object_set="place_blocks", num_objects=2)
    cell = Cell(config, insertion_objects(shape))
    try:
        cell.park_objects([0, 1])
        cell.set_down([1], PLACE_SCENE, [(0.0, 0.0, 0.3)])
        cell.set_down([0], PLACE_SCENE, [(0.0, 0.0, 0.3)])
        rim_z = cell.layout.bin_origin(PLACE_SCENE)[2] + POCKET_WALL_M[1]
        assert is_inserted(cell, rim_z)
        pocket = cell.object_positions()[1]
        # Dropped from above the rim over a wall, 2.7 cm off centre: it rests on the wall.
        adr = cell._object_qpos[0]
        cell.data.qpos[adr : adr + 3] = [pocket[0] + 0.027, pocket[1], rim_z + 0.03]
        cell.data.qpos[adr + 3 : adr + 7] = [np.cos(0.15), 0.0, 0.0, np.sin(0.15)]
        cell.settle()
        assert not is_inserted(cell, rim_z), "an object off the pocket must not count"
        # On the floor beside the pocket it is low enough, but not in the pocket.
        cell.set_down([0], PLACE_SCENE, [(-0.07, 0.0, 0.0)])
        assert not is_inserted(cell, rim_z)
        assert np.allclose(cell.object_positions()[1][:2], pocket[:2], atol=2e-3)
    finally:
        cell.close()


@pytest.mark.parametrize("count", [1, 3])
def test_demonstrated_poses_are_apart_and_inside_the_margin(count):
    cell = Cell(CellConfig(object_set="place_blocks", num_objects=1), [box_spec()])
    try:
        for seed in range(20):
            poses = np.array(demo_poses(count, cell, np.random.default_rng(seed)))
            assert poses.shape == (count, 3)
            assert np.all(np.abs(poses[:, 0]) <= 0.125 - PLACE_MARGIN_M)
            assert np.all(np.abs(poses[:, 1]) <= 0.075 - PLACE_MARGIN_M)
            for i in range(count):
                for j in range(i):
                    assert np.hypot(*(poses[i, :2] - poses[j, :2])) >= DEMO_SEPARATION_M
        with pytest.raises(ValueError, match="cannot demonstrate"):
            demo_poses(9, cell, np.random.default_rng(0), tries=50)
    finally:
        cell.close()


def test_the_resting_face_and_the_yaw_error_up_to_the_symmetries():
    cuboid = _spec("box", (0.03, 0.02, 0.01))
    cube = _spec("box", (0.02, 0.02, 0.02))
    cylinder = _spec("cylinder", (0.02, 0.03))
    upright = _yaw(0.0)
    same, yaw = resting_face_error(upright, _yaw(170.0), cuboid)
    assert same and yaw == pytest.approx(10.0, abs=1e-6)
    same, yaw = resting_face_error(upright, _roll(90.0), cuboid)
    assert same is False and math.isnan(yaw)
    same, yaw = resting_face_error(upright, _roll(90.0), cube)  # any face of a cube is its face
    assert same and yaw == pytest.approx(0.0, abs=1e-6)
    assert resting_face_error(upright, _yaw(60.0), cylinder)[0] is True
    assert resting_face_error(upright, _roll(90.0), cylinder)[0] is False
    same, yaw = resting_face_error(upright, _yaw(30.0), _spec("sphere", (0.02,)))
    assert same is None and math.isnan(yaw)


def _compose(first: np.ndarray, then: np.ndarray) -> np.ndarray:
    """The quaternion of rotation ``then`` after ``first`` (w, x, y, z)."""
    w1, x1, y1, z1 = then
    w2, x2, y2, z2 = first
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _bottle() -> ObjectSpec:
    parts = (
        GeomPart("cylinder", (0.02, 0.05)),
        GeomPart("cylinder", (0.009, 0.015), pos=(0.0, 0.0, 0.065)),
    )
    return ObjectSpec("test", "bottle", parts, 500.0, 0.8, (1, 0, 0, 1), 0.09)


def _ring(n: int = 8) -> ObjectSpec:
    parts = tuple(
        GeomPart(
            "box",
            (0.006, 0.012, 0.008),
            pos=(0.025 * math.cos(2 * math.pi * k / n), 0.025 * math.sin(2 * math.pi * k / n), 0.0),
            quat=tuple(_yaw(360.0 * k / n)),
        )
        for k in range(n)
    )
    return ObjectSpec("test", "ring", parts, 500.0, 0.8, (1, 0, 0, 1), 0.04)


def _l_shape() -> ObjectSpec:
    parts = (
        GeomPart("box", (0.03, 0.01, 0.01)),
        GeomPart("box", (0.01, 0.02, 0.01), pos=(-0.02, -0.03, 0.0)),
    )
    return ObjectSpec("test", "l_shape", parts, 500.0, 0.8, (1, 0, 0, 1), 0.06)


def test_compound_shapes_have_their_symmetries_in_the_errors():
    """Regression: a compound object had no symmetry at all, so an upright bottle's invisible
    turn about its axis counted as a rotation error, and a ring's turn by one segment did."""
    bottle, ring, l_shape = _bottle(), _ring(), _l_shape()
    upright = _yaw(0.0)
    assert len(shape_symmetries(ring)[0]) == 16 and not shape_symmetries(ring)[1]
    assert len(shape_symmetries(l_shape)[0]) == 1
    assert shape_symmetries(bottle)[1]
    assert rotation_error_deg(upright, _yaw(70.0), bottle) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(upright, _roll(180.0), bottle) == pytest.approx(180.0, abs=1e-6)
    assert rotation_error_deg(upright, _yaw(45.0), ring) == pytest.approx(0.0, abs=1e-6)
    assert rotation_error_deg(upright, _yaw(50.0), ring) == pytest.approx(5.0, abs=1e-6)
    assert rotation_error_deg(upright, _yaw(180.0), l_shape) == pytest.approx(180.0, abs=1e-6)
    same, yaw = resting_face_error(upright, _yaw(70.0), bottle)
    assert same and math.isnan(yaw)
    assert resting_face_error(upright, _yaw(50.0), ring) == (True, pytest.approx(5.0, abs=1e-6))


def test_a_lying_cylinder_has_the_yaw_of_its_axis():
    cylinder = _spec("cylinder", (0.015, 0.03))
    lying = _roll(90.0)
    turned = _compose(lying, _yaw(30.0))  # lying, then turned by 30 degrees about the vertical
    same, yaw = resting_face_error(lying, turned, cylinder)
    assert same and yaw == pytest.approx(30.0, abs=1e-4)
    assert rotation_error_deg(lying, turned, cylinder) == pytest.approx(30.0, abs=1e-4)
    assert planar_turn(lying, turned, cylinder) == pytest.approx(math.radians(-30.0), abs=1e-6)
    # Upright it has no yaw: any turn about its axis is the same pose.
    same, yaw = resting_face_error(_yaw(0.0), _yaw(30.0), cylinder)
    assert same and math.isnan(yaw)
    assert planar_turn(_yaw(0.0), _yaw(30.0), cylinder) == 0.0
    assert planar_turn(_yaw(0.0), lying, cylinder) is None  # another face: no turn reaches it


def test_the_planar_turn_is_the_smallest_over_the_symmetries():
    cuboid = _spec("box", (0.03, 0.02, 0.01))
    assert planar_turn(_yaw(10.0), _yaw(-150.0), cuboid) == pytest.approx(math.radians(-20.0))
    assert planar_turn(_yaw(10.0), _yaw(-150.0), _l_shape()) == pytest.approx(math.radians(160.0))
    assert planar_turn(_yaw(0.0), _roll(90.0), cuboid) is None
    # Held on another face, the best turn brings it nearest (a lean of 30 degrees remains).
    leaning = _compose(_roll(30.0), _yaw(-40.0))
    assert nearest_turn(_yaw(0.0), leaning, cuboid) == pytest.approx(math.radians(40.0), abs=0.02)


CUBOID = _spec("box", (0.024, 0.017, 0.011))


def test_a_demonstration_rests_each_target_on_the_face_it_lies_on_in_the_grasp_bin():
    """The goal must be reachable by a planar pick-and-place: demonstrated upright, most
    cuboids and cylinders dropped into the grasp bin lay on another face, 90 degrees off
    even for the ground truth's own pick-and-place."""
    config = CellConfig(object_set="place_blocks", num_objects=2)
    tilted = 0
    for seed in range(3):
        bench = PlaceCell.demonstrate(
            config, [CUBOID, box_spec(0.015)], [0], np.random.default_rng(seed)
        )
        try:
            cell = bench.cell
            assert cell.scene_of_objects() == [GRASP_SCENE, GRASP_SCENE]
            now = cell.object_quaternions()[0]
            assert resting_face_error(bench.goal_quaternions[0], now, CUBOID)[0] is True
            tilted += not resting_face_error(_yaw(0.0), now, CUBOID)[0]
            # The goal image shows the object where the ground truth keeps it.
            goal_xy = bench.goal_positions[0][:2] - cell.layout.bin_origin(PLACE_SCENE)[:2]
            heights = bench.goal.camera.depth_to_z(bench.goal.depth)
            u, v = bench.goal.camera.xy_to_pixel(*goal_xy)
            assert heights[round(v), round(u)] > 0.015
        finally:
            bench.close()
    assert tilted >= 1, "every cuboid landed upright: the seeds test nothing"


def test_the_oracle_sets_the_demonstrated_object_down_at_its_pose():
    """The ceiling of the cell: the ground truth's grasp and place through the same
    primitives put a cuboid lying on its side in clutter within a millimetre and a degree."""
    config = CellConfig(object_set="place_blocks", num_objects=3)
    rng = np.random.default_rng(0)
    bench = PlaceCell.demonstrate(config, [CUBOID, box_spec(0.015), box_spec(0.02)], [0], rng)
    try:
        assert not resting_face_error(_yaw(0.0), bench.cell.object_quaternions()[0], CUBOID)[0]
        trial = oracle_trial(bench, np.random.default_rng(0), 3)
        assert trial.placed
        assert trial.translation_error_mm < 1.0
        assert trial.rotation_error_deg < 1.0
        assert trial.same_face
        assert bench.cell.scene_of_objects()[0] == PLACE_SCENE
    finally:
        bench.close()


def test_the_oracle_runs_by_default():
    assert EvaluatePlaceConfig().oracle is True
    assert EvaluatePlaceConfig.from_dict({"oracle": False}).oracle is False
