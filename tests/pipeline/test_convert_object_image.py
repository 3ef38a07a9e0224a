"""Convert and the tuple schema: the object image of semantic grasping (thesis 5.5.1).

A tiny log written with :class:`pipeline.messages.LogWriter` holds four grasps: one with an
object image, one whose result predates the field (format 1.0, no ``object_image_time_ns``),
one with a null ``object_image_time_ns`` and one that names an object image missing from the
log. Then tuple files of schema 1.0 (without object columns) still read.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline import messages as msg
from pipeline.convert import ConvertWarning, convert_logs
from pipeline.geometry import NETWORK_PIXEL_SIZE_M, OrthographicCamera
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M, OBJECT_SCENE
from pipeline.schema import (
    EPISODE_COLUMNS,
    EXECUTED_POSE_COLUMNS,
    METADATA_KEY,
    OBJECT_COLUMNS,
    PLACE_COLUMNS,
    TUPLE_SCHEMA,
    TupleSchemaError,
    decode_color_png,
    decode_depth_png,
    read_tuples,
    write_tuples,
)
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

SCENE = "bin_a"
BIN_CAMERA = OrthographicCamera(
    width_px=16, height_px=12, pixel_size_m=NETWORK_PIXEL_SIZE_M / 2, height_m=0.4
)
OBJECT_CAMERA = OrthographicCamera(
    width_px=OBJECT_IMAGE_PX,
    height_px=OBJECT_IMAGE_PX,
    pixel_size_m=OBJECT_PIXEL_SIZE_M,
    height_m=0.3,
)
MISSING_T = 999_999
"""Log time named by a result although no object image was written then."""


def bin_depth() -> np.ndarray:
    return np.full((BIN_CAMERA.height_px, BIN_CAMERA.width_px), 0.4, np.float32)


def bin_color() -> np.ndarray:
    return np.zeros((BIN_CAMERA.height_px, BIN_CAMERA.width_px, 3), np.uint8)


def object_depth(seed: int) -> np.ndarray:
    """(64, 64) float32 metres in 0.1 mm steps (exact in a depth PNG), a few NaN pixels."""
    rng = np.random.default_rng(seed)
    depth = (rng.integers(2500, 3000, (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)) * 1e-4).astype(np.float32)
    depth[0, :5] = np.nan
    return depth


def object_color(seed: int) -> np.ndarray:
    shape = (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3)
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def action(action_id: int, image_t: int) -> dict:
    return {
        "action_id": action_id,
        "episode_index": 0,
        "scene": SCENE,
        "primitive": "grasp_0",
        "primitive_index": 0,
        "pose": {"x": 0.0, "y": 0.0, "z": 0.01, "a": 0.0, "b": 0.0, "c": 0.0},
        "pixel": {"u": 8.0, "v": 6.0},
        "rotation_index": 0,
        "gripper_width_m": 0.05,
        "policy": "random",
        "estimated_reward": None,
        "model_id": None,
        "image_time_ns": image_t,
    }


def result(action_id: int, success: bool, after_t: int, **object_field) -> dict:
    """A grasp's result; ``object_field`` is ``object_image_time_ns=...`` or nothing."""
    return {
        "action_id": action_id,
        "reward": float(success),
        "grasp_success": success,
        "collision": False,
        "final_gripper_width_m": 0.02 if success else 0.0,
        "durations_s": {"approach": 1.0},
        "duration_s": 1.0,
        "image_time_ns": after_t,
        "flags": [],
        **object_field,
    }


def write_log(path: Path, results: list[dict], object_times: list[int]) -> None:
    """One bin image before each result's action and one after the last; object images at
    ``object_times`` (seed = its position); the results in order, 10 us apart."""
    with msg.LogWriter(path, metadata={"run": {"seed": "5", "object_set": "primitives"}}) as log:
        log.write_calibration(SCENE, 0, BIN_CAMERA, "camera_bin_a")
        log.write_calibration(OBJECT_SCENE, 0, OBJECT_CAMERA, "camera_object")
        times = [10_000 * (k + 1) for k in range(len(results) + 1)]
        for t in times:
            log.write_depth(SCENE, t, bin_depth(), "camera_bin_a")
            log.write_color(SCENE, t, bin_color(), "camera_bin_a")
        for seed, t in enumerate(object_times):
            log.write_depth(OBJECT_SCENE, t, object_depth(seed), "camera_object")
            log.write_color(OBJECT_SCENE, t, object_color(seed), "camera_object")
        for r, before_t, after_t in zip(results, times, times[1:], strict=False):
            log.write_json(msg.ACTION_TOPIC, before_t + 1, action(r["action_id"], before_t))
            log.write_json(msg.RESULT_TOPIC, after_t + 2, {**r, "image_time_ns": after_t})


@pytest.fixture(scope="module")
def converted(tmp_path_factory) -> tuple[list[dict], object, list]:
    """``(tuple rows, convert report, warnings)`` of the four-grasp log."""
    root = tmp_path_factory.mktemp("object_image")
    results = [
        result(0, True, 0, object_image_time_ns=15_000),
        result(1, False, 0),  # format 1.0: no object_image_time_ns at all
        result(2, True, 0, object_image_time_ns=None),
        result(3, True, 0, object_image_time_ns=MISSING_T),
    ]
    write_log(root / "a.mcap", results, object_times=[15_000])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = convert_logs([root / "a.mcap"], root / "t.parquet", progress=False)
    return read_tuples(root / "t.parquet").to_pylist(), report, caught


def test_object_columns_decode_back_to_the_logged_images_at_native_resolution(converted):
    rows, _, _ = converted
    first = rows[0]
    depth = decode_depth_png(first["object_depth"])
    assert depth.shape == (OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)
    np.testing.assert_allclose(depth, object_depth(0), atol=1e-6, equal_nan=True)
    np.testing.assert_array_equal(decode_color_png(first["object_color"]), object_color(0))
    assert first["object_pixel_size_m"] == OBJECT_PIXEL_SIZE_M
    assert (first["image_width"], first["image_height"]) == (8, 6)  # bin images resampled


def test_rows_without_an_object_image_have_null_object_columns(converted):
    rows, report, _ = converted
    assert [row["action_id"] for row in rows] == [0, 1, 2, 3]
    for row in rows[1:]:
        assert all(row[name] is None for name in OBJECT_COLUMNS), row["action_id"]
    assert report.rows == 4 and report.skipped_incomplete == 0


def test_a_missing_object_image_is_counted_and_warned(converted):
    _, report, caught = converted
    assert report.missing_object_images == 1
    assert any("no object image     1" in line for line in report.lines())
    messages = [str(w.message) for w in caught if w.category is ConvertWarning]
    assert messages == [
        "convert: 1 results name an object image (/camera/object/*) that is not in their "
        "log: object columns left null"
    ]


def test_a_clean_log_with_object_images_converts_without_warnings(tmp_path):
    results = [result(k, True, 0, object_image_time_ns=15_000 + k) for k in range(2)]
    write_log(tmp_path / "a.mcap", results, object_times=[15_000, 15_001])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = convert_logs([tmp_path], tmp_path / "t.parquet", progress=False)
    assert report.missing_object_images == 0
    rows = read_tuples(tmp_path / "t.parquet").to_pylist()
    for seed, row in enumerate(rows):
        np.testing.assert_array_equal(decode_color_png(row["object_color"]), object_color(seed))


def test_an_object_image_without_its_camera_projection_is_a_clear_error(tmp_path):
    path = tmp_path / "a.mcap"
    with msg.LogWriter(path, metadata={"run": {"seed": "5", "object_set": "primitives"}}) as log:
        log.write_calibration(SCENE, 0, BIN_CAMERA, "camera_bin_a")
        for t in (10, 20):
            log.write_depth(SCENE, t, bin_depth(), "camera_bin_a")
        log.write_depth(OBJECT_SCENE, 15, object_depth(0), "camera_object")
        log.write_color(OBJECT_SCENE, 15, object_color(0), "camera_object")
        log.write_json(msg.ACTION_TOPIC, 11, action(0, 10))
        log.write_json(msg.RESULT_TOPIC, 21, result(0, True, 20, object_image_time_ns=15))
    with pytest.raises(msg.LogFormatError, match=r"no /camera/object/projection before 15 ns"):
        convert_logs([path], tmp_path / "t.parquet", progress=False)


def test_results_validate_the_optional_field():
    schema = msg.RESULT_SCHEMA
    assert "object_image_time_ns" in schema["properties"]
    assert "object_image_time_ns" not in schema["required"]
    for value in (None, 5):
        msg.validate_json(result(0, True, 1, object_image_time_ns=value), schema)
    msg.validate_json(result(0, True, 1), schema)
    with pytest.raises(ValueError, match="object_image_time_ns: expected integer or null"):
        msg.validate_json(result(0, True, 1, object_image_time_ns=1.5), schema)


# --- the tuple schema -----------------------------------------------------------------------


def write_version_1_0(table: pa.Table, path: Path) -> None:
    """``table`` as a tuple file of schema 1.0: no object (1.1), place (1.2), executed pose
    (1.3) or episode (1.4) columns."""
    added = [*OBJECT_COLUMNS, *PLACE_COLUMNS, *EXECUTED_POSE_COLUMNS, *EPISODE_COLUMNS]
    old = table.drop_columns(added)
    info = {"schema_version": "1.0", "units": {}}
    pq.write_table(old.replace_schema_metadata({METADATA_KEY: json.dumps(info)}), path)


def test_tuple_files_of_version_1_0_read_with_null_object_columns(tmp_path):
    table = tuple_table([tuple_row(0), tuple_row(1, grasp_success=True)])
    write_version_1_0(table, tmp_path / "a.parquet")
    write_tuples(tuple_table([tuple_row(2)]), tmp_path / "b.parquet")
    everything = read_tuples(tmp_path)
    assert everything.schema.remove_metadata() == TUPLE_SCHEMA
    assert everything["object_color"].to_pylist() == [None, None, None]
    assert everything["grasp_index"].to_pylist() == [None, None, None]
    assert everything["executed_pose_a"].to_pylist() == [None, None, None]
    assert everything["next.done"].to_pylist()[:2] == [None, None]
    some = read_tuples(tmp_path / "a.parquet", columns=["object_pixel_size_m", "index"])
    assert some.column_names == ["object_pixel_size_m", "index"]
    assert some.to_pylist() == [
        {"object_pixel_size_m": None, "index": 0},
        {"object_pixel_size_m": None, "index": 1},
    ]


def test_other_major_versions_are_refused(tmp_path):
    path = tmp_path / "a.parquet"
    write_version_1_0(tuple_table([tuple_row(0)]), path)
    table = pq.read_table(path)
    info = {"schema_version": "2.0", "units": {}}
    pq.write_table(table.replace_schema_metadata({METADATA_KEY: json.dumps(info)}), path)
    with pytest.raises(TupleSchemaError, match=r"schema version 2\.0"):
        read_tuples(path)


def test_object_columns_must_be_null_together(tmp_path):
    row = tuple_row(0, grasp_success=True, object_color=b"png", object_pixel_size_m=None)
    with pytest.raises(TupleSchemaError, match="must be null together"):
        write_tuples(tuple_table([row]), tmp_path / "t.parquet")
