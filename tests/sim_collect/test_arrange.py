"""Arranging objects against walls, in corners and packed together (Cell.arrange_objects)."""

import numpy as np
import pytest

from pipeline.geometry import rot_z
from sim_collect.arrangement import ARRANGEMENTS
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import GeomPart, ObjectSpec, sample_objects
from tests.sim_collect.conftest import box_spec

TOUCH_M = 0.005
"""An object closer than this to a wall (after settling) touches it."""


def wall_gaps(cell: Cell, index: int, scene: str = "bin_a") -> np.ndarray:
    """Gaps (4,) of an object's box to the inner walls -x, +x, -y, +y of a bin."""
    body = cell._object_bodies[index]
    lo, hi = cell.object_extents(index, cell.data.xmat[body].reshape(3, 3))
    position = cell.data.xpos[body] - cell.layout.bin_origin(scene)
    half_length, half_width = np.array(cell.config.bin_inner_m[:2]) / 2
    box_lo, box_hi = position + lo, position + hi
    return np.array(
        [
            box_lo[0] + half_length,
            half_length - box_hi[0],
            box_lo[1] + half_width,
            half_width - box_hi[1],
        ]
    )


def test_a_cube_arranged_in_a_corner_touches_both_walls():
    cell = Cell(CellConfig(num_objects=1), [box_spec()])
    rng = np.random.default_rng(0)
    for _ in range(3):
        assert cell.arrange_objects([0], "bin_a", rng, weights={"corner": 1.0}) == ["corner"]
        gaps = wall_gaps(cell, 0)
        assert np.all(gaps > -0.001)
        assert min(gaps[:2]) < TOUCH_M and min(gaps[2:]) < TOUCH_M
        assert cell.max_penetration_m() < 0.002
        assert cell.scene_of_objects() == ["bin_a"]
    cell.close()


def test_with_only_wall_weight_every_object_touches_a_wall():
    objects = [box_spec(h) for h in (0.015, 0.02, 0.025, 0.018)]
    cell = Cell(CellConfig(num_objects=len(objects)), objects)
    used = cell.arrange_objects(range(len(objects)), "bin_a", np.random.default_rng(1), {"wall": 1})
    assert used == ["wall"] * len(objects)
    for i in range(len(objects)):
        assert min(wall_gaps(cell, i)) < TOUCH_M
    assert cell.max_penetration_m() < 0.002
    assert cell.instability_count() == 0
    assert cell.scene_of_objects() == ["bin_a"] * len(objects)
    cell.close()


def arranged(seed: int) -> tuple[list[str], np.ndarray, Cell]:
    objects = sample_objects("blocks", 6, np.random.default_rng(seed))
    cell = Cell(CellConfig(num_objects=len(objects)), objects)
    used = cell.arrange_objects(range(len(objects)), "bin_b", np.random.default_rng(seed))
    return used, cell.object_positions(), cell


def test_default_arrangement_is_deterministic_keeps_objects_in_the_bin_without_penetration():
    used, positions, cell = arranged(2)
    assert set(used) <= {*ARRANGEMENTS, "drop"}
    assert cell.scene_of_objects() == ["bin_b"] * len(used)
    assert cell.max_penetration_m() < 0.002
    assert cell.instability_count() == 0
    again, positions_again, other = arranged(2)
    assert again == used
    np.testing.assert_array_equal(positions_again, positions)
    with pytest.raises(ValueError, match="unknown arrangements"):
        cell.arrange_objects([0], "bin_b", np.random.default_rng(0), {"stacked": 1.0})
    cell.close()
    other.close()


def test_object_extents_are_exact_for_turned_cylinders_and_meshes():
    vertices = ((0.03, 0.0, -0.01), (-0.01, 0.02, -0.01), (-0.01, -0.02, -0.01), (0.0, 0.0, 0.02))
    objects = [
        ObjectSpec(
            "t", "cylinder", (GeomPart("cylinder", (0.02, 0.03)),), 500, 0.8, (1,) * 4, 0.04
        ),
        ObjectSpec(
            "t", "hull", (GeomPart("mesh", (), vertices=vertices),), 500, 0.8, (1,) * 4, 0.04
        ),
    ]
    cell = Cell(CellConfig(num_objects=2), objects)
    yaw = 0.7
    lo, hi = cell.object_extents(0, rot_z(yaw))
    np.testing.assert_allclose(lo, [-0.02, -0.02, -0.03], atol=1e-9)
    np.testing.assert_allclose(hi, [0.02, 0.02, 0.03], atol=1e-9)
    turned = np.asarray(vertices) @ rot_z(yaw).T
    lo, hi = cell.object_extents(1, rot_z(yaw))
    np.testing.assert_allclose(lo, turned.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(hi, turned.max(axis=0), atol=1e-6)
    cell.close()
