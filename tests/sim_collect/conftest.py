"""Tiny cells for the simulator's tests: one object placed by hand."""

import mujoco
import numpy as np
import pytest

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import GeomPart, ObjectSpec

BOX_HALF_M = 0.02


def box_spec(half: float = BOX_HALF_M) -> ObjectSpec:
    return ObjectSpec(
        object_set="test",
        shape="cube",
        parts=(GeomPart("box", (half, half, half)),),
        density_kg_m3=500.0,
        friction=0.8,
        rgba=(0.9, 0.1, 0.1, 1.0),
        bounding_radius_m=half * 3**0.5,
    )


def place_object(cell: Cell, index: int, scene: str, xy=(0.0, 0.0), yaw: float = 0.0) -> None:
    """Put an object at rest on the floor of a bin (bin-frame xy) and let it settle."""
    origin = cell.layout.bin_origin(scene)
    half = cell.objects[index].parts[0].size[2]
    adr = cell._object_qpos[index]
    cell.data.qpos[adr : adr + 7] = [
        origin[0] + xy[0],
        origin[1] + xy[1],
        origin[2] + half + 1e-4,
        np.cos(yaw / 2),
        0,
        0,
        np.sin(yaw / 2),
    ]
    mujoco.mj_forward(cell.model, cell.data)
    cell.settle()


@pytest.fixture
def box_cell() -> Cell:
    cell = Cell(CellConfig(num_objects=1), [box_spec()])
    place_object(cell, 0, "bin_a")
    yield cell
    cell.close()
