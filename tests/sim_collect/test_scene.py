"""The scene's physics: what a real bin does to what lies in it."""

import mujoco
import numpy as np

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import GeomPart, ObjectSpec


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
