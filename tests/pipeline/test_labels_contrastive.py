"""Contrastive labels (eq. 5.12) on hand-made tuples, the label file contract and the stage CLI."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.labels import LabelSchemaError
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M
from pipeline.schema import encode_color_png, encode_depth_png, write_tuples
from pipeline.tasks.grasp.labels import read_grasp_labels
from pipeline.tasks.semantic.labels import (
    CONTRASTIVE_LABEL_SCHEMA,
    NEGATIVE,
    POSITIVE,
    ContrastiveLabelConfig,
    ContrastiveLabelWarning,
    contrastive_labels,
    contrastive_summary,
    label_contrastive,
    read_contrastive_labels,
    write_contrastive_labels,
)
from stages import label_contrastive as stage
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

ROOT = Path(__file__).resolve().parents[2]


OBJECT_COLOR = encode_color_png(np.full((OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, 3), 90, np.uint8))
OBJECT_DEPTH = encode_depth_png(np.full((OBJECT_IMAGE_PX, OBJECT_IMAGE_PX), 0.3, np.float32))


def with_object(index: int, **values) -> dict:
    """Tuple ``index``: a successful grasp with an object image; ``values`` override."""
    defaults = {
        "grasp_success": True,
        "object_depth": OBJECT_DEPTH,
        "object_color": OBJECT_COLOR,
        "object_pixel_size_m": OBJECT_PIXEL_SIZE_M,
    }
    return tuple_row(index, **(defaults | values))


def _cases():
    """8 grasps with object images (indices 0-2, 5, 7-10), and rows that must be left out."""
    return tuple_table(
        [
            with_object(0, primitive_index=1),
            with_object(1, episode_index=1),
            with_object(2, episode_index=1, primitive_index=3, primitive="grasp_3"),
            tuple_row(3, grasp_success=True),  # success without an object image
            tuple_row(4, episode_index=2),  # failure
            with_object(5, episode_index=2),
            with_object(6, flags=["unstable"], episode_index=2),
            with_object(7, episode_index=3, flags=["objects_reset"]),
            with_object(8, episode_index=3),
            with_object(9, episode_index=3),
            with_object(10, episode_index=4),
            tuple_row(11, primitive="shift_x", primitive_index=0),
        ]
    )


GRASPS = [0, 1, 2, 5, 7, 8, 9, 10]


def test_positives_pair_a_grasp_with_its_own_object_image_negatives_never() -> None:
    labels = contrastive_labels(_cases(), ContrastiveLabelConfig())
    assert labels.schema.equals(CONTRASTIVE_LABEL_SCHEMA)
    rows = labels.to_pylist()
    positives = [r for r in rows if r["sample"] == POSITIVE]
    negatives = [r for r in rows if r["sample"] == NEGATIVE]
    assert sorted(r["index"] for r in positives) == GRASPS
    assert all(r["object_index"] == r["index"] and r["reward"] == 1.0 for r in positives)
    assert all(r["object_index"] != r["index"] and r["reward"] == 0.0 for r in negatives)
    assert {r["object_index"] for r in negatives} <= set(GRASPS)
    assert len(rows) == len(GRASPS) * 4


def test_each_positive_has_distinct_negatives_and_keeps_its_own_columns() -> None:
    labels = contrastive_labels(_cases(), ContrastiveLabelConfig(negatives_per_positive=5))
    by_grasp: dict[int, list[dict]] = {}
    for row in labels.to_pylist():
        by_grasp.setdefault(row["index"], []).append(row)
    assert list(by_grasp) == GRASPS  # in index order, each positive first
    for pairs in by_grasp.values():
        assert [p["sample"] for p in pairs] == [POSITIVE] + [NEGATIVE] * 5
        objects = [p["object_index"] for p in pairs[1:]]
        assert len(set(objects)) == 5  # drawn without replacement
    assert {p["primitive_index"] for p in by_grasp[2]} == {3}
    assert {p["episode_index"] for p in by_grasp[2]} == {1}
    assert {p["episode_index"] for p in by_grasp[10]} == {4}


def test_negatives_are_drawn_uniformly_among_the_other_grasps() -> None:
    tuples = tuple_table([with_object(i) for i in range(5)])
    counts = np.zeros((5, 5))
    for seed in range(400):
        config = ContrastiveLabelConfig(negatives_per_positive=2, seed=seed)
        for row in contrastive_labels(tuples, config).to_pylist():
            if row["sample"] == NEGATIVE:
                counts[row["index"], row["object_index"]] += 1
    assert np.all(np.diag(counts) == 0)
    off_diagonal = counts[~np.eye(5, dtype=bool)]
    np.testing.assert_allclose(off_diagonal, 400 * 2 / 4, rtol=0.15)


def test_deterministic_for_a_seed_and_different_for_another() -> None:
    first = contrastive_labels(_cases(), ContrastiveLabelConfig(seed=3))
    assert first.equals(contrastive_labels(_cases(), ContrastiveLabelConfig(seed=3)))
    assert not first.equals(contrastive_labels(_cases(), ContrastiveLabelConfig(seed=4)))


def test_negatives_are_capped_at_the_other_grasps_with_a_warning() -> None:
    tuples = tuple_table([with_object(0), with_object(1), with_object(2)])
    with pytest.warns(ContrastiveLabelWarning, match="only 2 other grasps"):
        labels = contrastive_labels(tuples, ContrastiveLabelConfig(negatives_per_positive=5))
    assert contrastive_summary(labels) == {"pairs": 9, "positives": 3, "negatives": 6}


def test_no_negatives_needs_only_one_grasp() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        labels = contrastive_labels(
            tuple_table([with_object(4)]), ContrastiveLabelConfig(negatives_per_positive=0)
        )
    assert labels.to_pylist() == [
        {
            "index": 4,
            "object_index": 4,
            "episode_index": 0,
            "primitive_index": 0,
            "reward": 1.0,
            "sample": POSITIVE,
        }
    ]


def test_errors_without_enough_grasps_with_object_images() -> None:
    without = tuple_table([tuple_row(0, grasp_success=True), with_object(1, grasp_success=False)])
    with pytest.raises(ValueError, match="no successful grasp with an object image"):
        contrastive_labels(without, ContrastiveLabelConfig())
    with pytest.raises(ValueError, match="need at least 2 grasps with object images, got 1"):
        contrastive_labels(tuple_table([with_object(0)]), ContrastiveLabelConfig())


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"negatives": 3}, "unknown keys in params 'label_contrastive': negatives"),
        ({"negatives_per_positive": -1}, "negatives_per_positive must be an integer >= 0"),
        ({"negatives_per_positive": 2.5}, "negatives_per_positive must be an integer, got 2.5"),
        ({"negatives_per_positive": True}, "negatives_per_positive must be an integer, got True"),
        ({"seed": "1"}, "seed must be an integer, got '1'"),
    ],
)
def test_config_fails_loudly(values: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ContrastiveLabelConfig.from_dict(values)


def test_config_defaults() -> None:
    assert ContrastiveLabelConfig.from_dict({}) == ContrastiveLabelConfig(3, 0)


def test_label_file_round_trip_without_images(tmp_path: Path) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(_cases(), tuples)
    config = ContrastiveLabelConfig(negatives_per_positive=2, seed=1)
    labels = label_contrastive(tuples, config)
    assert labels.equals(contrastive_labels(_cases(), config))
    out = tmp_path / "labels" / "contrastive.parquet"
    write_contrastive_labels(labels, out, config)
    assert read_contrastive_labels(out).equals(labels)
    assert not list(out.parent.glob(".*tmp"))
    assert pq.read_schema(out).names == CONTRASTIVE_LABEL_SCHEMA.names
    with pytest.raises(LabelSchemaError, match="holds 'contrastive' labels"):
        read_grasp_labels(out)
    with pytest.raises(FileNotFoundError, match="no tuple dataset"):
        label_contrastive(tmp_path / "missing.parquet", config)


def test_stage_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(_cases(), tuples)
    params = tmp_path / "params.yaml"
    params.write_text("label_contrastive:\n  negatives_per_positive: 2\n  seed: 7\n")
    out = tmp_path / "contrastive.parquet"
    stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    printed = capsys.readouterr().out
    assert "pairs              24" in printed
    assert "positives          8" in printed and "negatives          16" in printed
    assert read_contrastive_labels(out).num_rows == 24

    params.write_text("label_contrastive:\n  negatives_per_positive: 2\n  typo: 1\n")
    with pytest.raises(SystemExit):
        stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    assert "unknown keys in params 'label_contrastive': typo" in capsys.readouterr().err

    params.write_text("label_contrastive: {}\n")
    with pytest.raises(SystemExit):
        stage.main(["--params", str(params), "--tuples", str(tmp_path / "none"), "--out", str(out)])
    assert "no tuple dataset" in capsys.readouterr().err


def test_stage_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "stages.label_contrastive", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert "eq. 5.12" in done.stdout and "--tuples" in done.stdout
