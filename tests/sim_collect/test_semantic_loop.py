"""Semantic grasping in the cell (section 5.5.3): object classes, the object table's camera,
and the grasp that sets the object down, images it, grasps it again and files it."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline import messages as msg
from pipeline.geometry import Pose
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_SCENE
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.loop import ShardRecorder, ShardSpec
from sim_collect.objects import OBJECT_SETS, SEMANTIC_CLASSES, SIZE_VARIATION, sample_of_class
from sim_collect.policies import Action
from sim_collect.tasks import runner
from sim_collect.tasks.semantic.loop import (
    FLAG_REGRASP_FAILED,
    SEMANTIC_SCENES,
    TASK,
    run_semantic_shard,
    semantic_grasp,
)
from tests.sim_collect.conftest import box_spec, place_object


@pytest.mark.parametrize("object_set", sorted(SEMANTIC_CLASSES))
def test_every_semantic_set_samples_its_classes_with_shared_shape_and_colour(object_set):
    rng = np.random.default_rng(0)
    objects = [OBJECT_SETS[object_set](rng) for _ in range(200)]
    assert {o.object_class for o in objects} == set(SEMANTIC_CLASSES[object_set])
    for name, cls in SEMANTIC_CLASSES[object_set].items():
        instances = [o for o in objects if o.object_class == name]
        for o in instances:
            scale = np.array(o.parts[0].size) / np.array(cls.parts[0].size)
            assert np.allclose(scale, scale[0])
            assert 1 - SIZE_VARIATION <= scale[0] <= 1 + SIZE_VARIATION
            assert np.abs(np.array(o.rgba[:3]) - cls.rgb).max() <= 0.03 + 1e-9


def test_colored_cubes_differ_only_in_colour():
    classes = SEMANTIC_CLASSES["colored_cubes"].values()
    assert len({c.parts for c in classes}) == 1
    assert len({c.rgb for c in classes}) == len(classes)


def test_an_unknown_class_is_refused():
    with pytest.raises(ValueError, match="no class"):
        sample_of_class("semantic", "green_pyramid", np.random.default_rng(0))


def test_an_object_set_down_on_the_table_is_centred_in_the_object_image():
    rng = np.random.default_rng(1)
    cube = sample_of_class("semantic", "red_cube", rng)
    cell = Cell(CellConfig(num_objects=1), [cube])
    cell.set_down_on_table(0, rng)
    depth, color = cell.render(OBJECT_SCENE)
    cell.close()
    assert depth.shape == (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)
    assert color.shape == (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3)
    heights = cell.object_camera.depth_to_z(depth)
    on_object = heights > 0.02
    edge = cube.parts[0].size[0] * 2
    area = on_object.sum() * cell.object_camera.pixel_size_m**2
    assert area == pytest.approx(edge**2, rel=0.3)
    rows, cols = np.nonzero(on_object)
    assert abs(rows.mean() - (OBJECT_IMAGE_PX - 1) / 2) < 3
    assert abs(cols.mean() - (OBJECT_IMAGE_PX - 1) / 2) < 3
    red = color[on_object].mean(axis=0)
    assert red[0] > red[1] + 50 and red[0] > red[2] + 50
    assert heights.max() == pytest.approx(edge, abs=0.004)


def test_an_object_falling_above_a_bin_counts_as_in_it(box_cell):
    place_object(box_cell, 0, "bin_b")
    adr = box_cell._object_qpos[0]
    box_cell.data.qpos[adr + 2] += 0.3
    assert box_cell.scene_of_objects() == ["bin_b"]


def _grasp_at_the_box(cell: Cell) -> Action:
    return Action("grasp_w0", 0, Pose(0.0, 0.0, 0.015, 0.3), (0.0, 0.0), 0, 0.07, "test")


def test_a_successful_grasp_is_set_down_imaged_grasped_again_and_filed(box_cell, tmp_path):
    with msg.LogWriter(tmp_path / "log.mcap", metadata={}, attachments=[]) as log:
        rec = ShardRecorder(log, box_cell, box_cell.objects, task=TASK, scenes=SEMANTIC_SCENES)
        rec.write_static()
        result = semantic_grasp(rec, "bin_a", _grasp_at_the_box(box_cell))
    assert result.grasp_success and FLAG_REGRASP_FAILED not in result.flags
    assert box_cell.scene_of_objects() == ["bin_b"]
    assert {"place_descend", "regrasp_close", "regrasp_transfer"} <= set(result.durations_s)
    log = msg.read_log(tmp_path / "log.mcap")
    images = [m for m in log.messages if m.topic == msg.color_topic(OBJECT_SCENE)]
    depths = [m for m in log.messages if m.topic == msg.depth_topic(OBJECT_SCENE)]
    assert [m.log_time_ns for m in images] == [result.object_image_time_ns]
    assert len(depths) == 1
    heights = box_cell.object_camera.depth_to_z(depths[0].data)
    assert heights.max() == pytest.approx(2 * box_spec().parts[0].size[0], abs=0.004)
    calibrations = {m.topic for m in log.messages if "calibration" in m.topic}
    assert msg.calibration_topic(OBJECT_SCENE) in calibrations


def test_a_failed_grasp_has_no_object_image(box_cell, tmp_path):
    miss = Action("grasp_w0", 0, Pose(0.08, 0.04, 0.01, 0.0), (0.0, 0.0), 0, 0.05, "test")
    with msg.LogWriter(tmp_path / "log.mcap", metadata={}, attachments=[]) as log:
        rec = ShardRecorder(log, box_cell, box_cell.objects, task=TASK, scenes=SEMANTIC_SCENES)
        result = semantic_grasp(rec, "bin_a", miss)
    assert not result.grasp_success
    assert result.object_image_time_ns is None
    assert box_cell.scene_of_objects() == ["bin_a"]


def test_a_semantic_shard_logs_results_that_point_at_its_object_images(tmp_path):
    config = CellConfig(object_set="semantic", num_objects=3, render_color=True)
    shard = ShardSpec(0, 12, 3, tmp_path / "shard.mcap", task="semantic")
    assert runner("semantic") is run_semantic_shard
    summary = run_semantic_shard(config, shard)
    assert summary.attempts == 12
    log = msg.read_log(tmp_path / "shard.mcap")
    results = [m.data for m in log.messages if m.topic == msg.RESULT_TOPIC]
    image_times = {m.log_time_ns for m in log.messages if m.topic == msg.color_topic(OBJECT_SCENE)}
    pointed = {r["object_image_time_ns"] for r in results if r["object_image_time_ns"] is not None}
    assert pointed == image_times
    assert all(r["grasp_success"] for r in results if r["object_image_time_ns"] is not None)
    episodes = [m.data for m in log.messages if m.topic == msg.EPISODE_TOPIC]
    assert {e["task"] for e in episodes} == {TASK}
    truth = next(m.data for m in log.messages if m.topic == msg.GROUND_TRUTH_TOPIC)
    assert {o["object_class"] for o in truth["objects"]} <= set(SEMANTIC_CLASSES["semantic"])
