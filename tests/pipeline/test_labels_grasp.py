"""Grasp labels (eq. 5.1) on hand-made tuples, the label file contract and the stage CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipeline.geometry import GRASP_WIDTHS_M, NETWORK_PIXEL_SIZE_M
from pipeline.labels import LabelSchemaError
from pipeline.schema import TUPLE_SCHEMA, encode_depth_png, write_tuples
from pipeline.tasks.grasp.labels import (
    GRASP_LABEL_SCHEMA,
    GraspLabelConfig,
    grasp_labels,
    label_grasp,
    read_grasp_labels,
    write_grasp_labels,
)
from stages import label_grasp as stage

CAMERA_HEIGHT_M = 0.35
FLAT_DEPTH = encode_depth_png(np.full((8, 8), CAMERA_HEIGHT_M, np.float32))


def tuple_row(index: int, **values) -> dict:
    """A complete tuple row (every column of TUPLE_SCHEMA); ``values`` override the defaults.

    The default is a failed grasp with primitive 0 on a flat 8 x 8 depth image.
    """
    primitive_index = values.get("primitive_index", 0)
    row = {
        "index": index,
        "episode_index": 0,
        "frame_index": index,
        "timestamp": float(index),
        "source_file": "shard_000.mcap",
        "action_id": index,
        "seed": 0,
        "round": 0,
        "scene": "bin_a",
        "object_set": "primitives",
        "policy": "random",
        "model_id": None,
        "primitive": f"grasp_{primitive_index}",
        "primitive_index": primitive_index,
        "pose_x": 0.0,
        "pose_y": 0.0,
        "pose_z": 0.01,
        "pose_a": 0.0,
        "pose_b": 0.0,
        "pose_c": 0.0,
        "rotation_index": 0,
        "gripper_width_m": GRASP_WIDTHS_M[primitive_index],
        "estimated_reward": None,
        "reward": 0.0,
        "grasp_success": False,
        "collision": False,
        "final_gripper_width_m": 0.0,
        "duration_s": 5.0,
        "flags": [],
        "pixel_size_m": NETWORK_PIXEL_SIZE_M,
        "camera_height_m": CAMERA_HEIGHT_M,
        "image_width": 8,
        "image_height": 8,
        "depth_before": FLAT_DEPTH,
        "color_before": None,
        "depth_after": FLAT_DEPTH,
        "color_after": None,
    }
    row.update(values)
    if row["grasp_success"] and "reward" not in values:
        row["reward"] = 1.0
    return row


def tuple_table(rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=TUPLE_SCHEMA)


def _cases() -> pa.Table:
    return tuple_table(
        [
            tuple_row(0, grasp_success=True, primitive_index=2),
            tuple_row(1),
            tuple_row(2, grasp_success=True, collision=True, episode_index=1),
            tuple_row(3, collision=True, episode_index=1),
            tuple_row(4, primitive="shift_x", primitive_index=0, episode_index=1),
            tuple_row(5, grasp_success=True, flags=["unstable"], episode_index=2, round=1),
            tuple_row(6, grasp_success=True, flags=["objects_reset"], episode_index=2, round=1),
        ]
    )


def _rewards(labels: pa.Table) -> dict[int, float]:
    return dict(zip(labels["index"].to_pylist(), labels["reward"].to_pylist(), strict=True))


def test_success_failure_and_collisions_as_failures() -> None:
    labels = grasp_labels(_cases(), GraspLabelConfig(collision_as_failure=True))
    assert labels.schema.equals(GRASP_LABEL_SCHEMA)
    assert _rewards(labels) == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 6: 1.0}
    assert labels["primitive_index"].to_pylist() == [2, 0, 0, 0, 0]
    assert labels["episode_index"].to_pylist() == [0, 0, 1, 1, 2]
    assert labels["round"].to_pylist() == [0, 0, 0, 0, 1]


def test_collisions_count_as_outcome_without_the_option() -> None:
    labels = grasp_labels(_cases(), GraspLabelConfig(collision_as_failure=False))
    assert _rewards(labels) == {0: 1.0, 1: 0.0, 2: 1.0, 3: 0.0, 6: 1.0}


def test_non_grasp_and_unstable_rows_are_excluded() -> None:
    indices = grasp_labels(_cases(), GraspLabelConfig())["index"].to_pylist()
    assert 4 not in indices  # shift_x
    assert 5 not in indices  # flagged unstable
    assert 6 in indices  # other flags do not exclude


def test_label_file_round_trip_and_summary(tmp_path: Path) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(_cases(), tuples)
    out = tmp_path / "labels" / "grasp.parquet"
    summary = label_grasp(tuples, out, GraspLabelConfig(collision_as_failure=True))
    assert summary["labels"] == 5
    assert summary["excluded_flagged"] == 1
    assert summary["successes"] == 2
    assert summary["collisions"] == 2
    labels = read_grasp_labels(out)
    assert _rewards(labels) == {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 6: 1.0}
    assert not list(out.parent.glob(".*tmp"))
    assert "depth_before" not in pq.read_schema(out).names


def test_read_rejects_other_files(tmp_path: Path) -> None:
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"index": [1]}), plain)
    with pytest.raises(LabelSchemaError, match="not a label file"):
        read_grasp_labels(plain)
    bad = pa.table({"index": [1], "reward": [1.0]})
    with pytest.raises(LabelSchemaError, match="lack columns"):
        write_grasp_labels(bad, tmp_path / "bad.parquet", GraspLabelConfig())
    nulls = grasp_labels(_cases(), GraspLabelConfig()).set_column(
        4, "reward", pa.array([None, 0.0, 0.0, 0.0, 1.0], pa.float64())
    )
    with pytest.raises(LabelSchemaError, match="nulls"):
        write_grasp_labels(nulls, tmp_path / "nulls.parquet", GraspLabelConfig())


def test_stage_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(_cases(), tuples)
    params = tmp_path / "params.yaml"
    params.write_text("label_grasp:\n  collision_as_failure: false\n")
    out = tmp_path / "grasp.parquet"
    stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    assert _rewards(read_grasp_labels(out))[2] == 1.0
    assert "labels" in capsys.readouterr().out

    params.write_text("label_grasp:\n  collision_as_failure: true\n  typo: 1\n")
    with pytest.raises(SystemExit):
        stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    assert "unknown keys in params 'label_grasp': typo" in capsys.readouterr().err
