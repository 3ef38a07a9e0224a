"""The scene's physics: what a real bin does to what lies in it."""

import mujoco
import numpy as np

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import GeomPart, ObjectSpec, sample_convex_hull


def test_a_rolling_sphere_comes_to_rest_on_the_bin_floor():
    sphere = ObjectSpec(
        "test", "sphere", (GeomPart("sphere", (0.02,)),), 500.0, 0.8, (1, 0, 0, 1), 0.02
    )
    cell = Cell(CellConfig(num_objects=1), [sphere])
    origin = cell.layout.bin_origin("bin_a")
    adr, dof = cell._object_qpos[0], cell._object_dof[0]
    cell.data.qpos[adr : adr + 7] = [origin[0] - 0.05, origin[1], origin[2] + 0.0201, 1, 0, 0, 0]
    cell.data.qvel[dof : dof + 6] = [0.05, 0, 0, 0, 0.05 / 0.02, 0]  # rolling at 5 cm/s
    mujoco.mj_forward(cell.model, cell.data)
    cell.wait(3.0)
    assert np.linalg.norm(cell.data.qvel[dof : dof + 3]) < 1e-3
    assert cell.scene_of_objects() == ["bin_a"]
    cell.close()


def test_dropped_hulls_rest_on_the_bin_floor_instead_of_sinking_into_it():
    """With MuJoCo's default contact stiffness (solref 0.02 s) hull 2 of these sank 7.7 mm into
    the 8 mm floor on impact and stayed there, below every grasp (scene.BIN_SOLREF)."""
    for seed in range(12):
        rng = np.random.default_rng(seed)
        cell = Cell(
            CellConfig(object_set="unknown_hulls", num_objects=1), [sample_convex_hull(rng)]
        )
        cell.drop_objects([0], "bin_a", rng)
        assert cell.scene_of_objects() == ["bin_a"], seed
        assert cell.max_penetration_m() < 0.002, seed
        assert cell.object_positions()[0, 2] > cell.layout.bin_origin("bin_a")[2], seed
        cell.close()
