"""The exclusion list: its file, and the labellers and label stage leaving its episodes out."""

from __future__ import annotations

import json
from datetime import UTC, datetime
from pathlib import Path

import polars as pl
import pytest
import yaml

import stages.label_grasp as label_grasp_stage
from pipeline.exclusions import (
    ExclusionError,
    Exclusions,
    drop_excluded,
    excluded_episode,
    read_exclusions,
    write_exclusions,
)
from pipeline.schema import write_tuples
from pipeline.tasks.grasp.labels import GraspLabelConfig, label_grasp, read_grasp_labels
from pipeline.tasks.place.labels import HindsightLabelConfig, label_hindsight, read_hindsight_labels
from pipeline.tasks.semantic.labels import ContrastiveLabelConfig, label_contrastive
from tests.pipeline.test_labels_contrastive import _cases as object_cases
from tests.pipeline.test_labels_grasp import _cases as grasp_cases
from tests.pipeline.test_labels_hindsight import _cases as place_cases


def _episode(table, episode: int, reason: str = "bad"):
    rows = pl.from_arrow(table).filter(pl.col("episode_index") == episode)
    return excluded_episode(rows, reason, now=datetime(2026, 12, 22, tzinfo=UTC))


def test_round_trip_add_remove_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "exclusions.json"
    assert read_exclusions(path) == Exclusions() == read_exclusions(None)
    episode = _episode(grasp_cases(), 1)
    assert episode.action_ids == (2, 3, 4) and episode.excluded_at.startswith("2026-12-22")
    exclusions = Exclusions().with_episode(episode).with_episode(episode)  # marked twice: once
    write_exclusions(path, exclusions)
    assert read_exclusions(path) == exclusions and len(exclusions.episodes) == 1
    assert exclusions.contains("shard_000.mcap", 3) and not exclusions.contains("shard_000.mcap", 5)
    assert exclusions.without_episode("shard_000.mcap", (4, 3, 2)) == Exclusions()


@pytest.mark.parametrize(
    "text",
    ["{", '{"version": 2, "episodes": []}', '{"version": 1}', '{"version": 1, "episodes": [{}]}'],
)
def test_a_bad_file_is_refused_with_its_path(tmp_path: Path, text: str) -> None:
    path = tmp_path / "exclusions.json"
    path.write_text(text)
    with pytest.raises(ExclusionError, match="exclusion file"):
        read_exclusions(path)


def test_an_episode_needs_rows_of_one_episode() -> None:
    frame = pl.from_arrow(grasp_cases())
    with pytest.raises(ExclusionError, match="one episode"):
        excluded_episode(frame)
    with pytest.raises(ExclusionError, match="no actions"):
        excluded_episode(frame.clear())


def test_drop_excluded_keeps_the_order_of_the_rest() -> None:
    table = grasp_cases()
    kept = drop_excluded(table, Exclusions((_episode(table, 1),)))
    assert kept["index"].to_pylist() == [0, 1, 5, 6]
    with pytest.raises(ExclusionError, match="key columns"):
        drop_excluded(table.drop_columns(["action_id"]), Exclusions())


def test_grasp_labels_and_the_stage_leave_excluded_episodes_out(tmp_path: Path) -> None:
    tuples, out = tmp_path / "tuples.parquet", tmp_path / "labels.parquet"
    write_tuples(grasp_cases(), tuples)
    exclusions = Exclusions((_episode(grasp_cases(), 0),))
    summary = label_grasp(tuples, out, GraspLabelConfig(), exclusions)
    assert summary["excluded_episode_rows"] == 2
    assert read_grasp_labels(out)["index"].to_pylist() == [2, 3, 6]

    path = tmp_path / "exclusions.json"
    write_exclusions(path, exclusions)
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"label_grasp": {"collision_as_failure": False}}))
    argv = ["--params", str(params), "--tuples", str(tuples), "--out", str(out)]
    label_grasp_stage.main([*argv, "--exclusions", str(path)])
    assert read_grasp_labels(out)["index"].to_pylist() == [2, 3, 6]
    path.write_text(json.dumps({"version": 1, "episodes": "all"}))
    with pytest.raises(SystemExit):
        label_grasp_stage.main([*argv, "--exclusions", str(path)])


def test_hindsight_labels_leave_excluded_episodes_out(tmp_path: Path) -> None:
    tuples, out = tmp_path / "tuples.parquet", tmp_path / "hindsight.parquet"
    write_tuples(place_cases(), tuples)
    exclusions = Exclusions((_episode(place_cases(), 1),))
    summary = label_hindsight(tuples, out, HindsightLabelConfig(), exclusions)
    assert summary["excluded_episode_rows"] == 10 and summary["eligible_places"] == 6
    labels = read_hindsight_labels(out)
    assert max(labels["place_index"].to_pylist()) < 16  # episode 1 is rows 16-25


def test_contrastive_pairs_leave_excluded_episodes_out(tmp_path: Path) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(object_cases(), tuples)
    exclusions = Exclusions((_episode(object_cases(), 3),))  # grasps 7-9
    config = ContrastiveLabelConfig(negatives_per_positive=1)
    pairs = label_contrastive(tuples, config, exclusions)
    assert set(pairs["index"].to_pylist()) == {0, 1, 2, 5, 10}
    assert not {7, 8, 9} & set(pairs["object_index"].to_pylist())
