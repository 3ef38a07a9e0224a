"""The object sets' samplers."""

import numpy as np

from sim_collect.objects import OBJECT_SETS, sample_block, sample_objects


def test_blocks_are_wooden_cubes_and_cylinders_of_the_shifting_experiments():
    rng = np.random.default_rng(0)
    blocks = [sample_block(rng) for _ in range(200)]
    assert OBJECT_SETS["blocks"] is sample_block
    assert {b.shape for b in blocks} == {"cube", "cylinder"}
    for block in blocks:
        assert block.object_set == "blocks"
        (part,) = block.parts
        if block.shape == "cube":
            assert part.kind == "box"
            assert len(set(part.size)) == 1
            assert 0.03 <= 2 * part.size[0] <= 0.055
        else:
            assert part.kind == "cylinder"
            radius, half_height = part.size
            assert 0.015 <= radius <= 0.0275
            assert 0.03 <= 2 * half_height <= 0.06
        assert block.bounding_radius_m >= max(part.size)
    again = sample_objects("blocks", 5, np.random.default_rng(1))
    assert again == sample_objects("blocks", 5, np.random.default_rng(1))
