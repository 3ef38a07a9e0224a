"""Hindsight NCE samples (thesis section 6.4) on hand-made pick-and-place episodes, the label
file contract and the stage CLI."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

from pipeline.labels import label_metadata
from pipeline.schema import TUPLE_SCHEMA, encode_depth_png, write_tuples
from pipeline.tasks.place.labels import (
    HINDSIGHT_LABEL_SCHEMA,
    KINDS,
    MIN_JIGGLE_M,
    MIN_JIGGLE_RAD,
    HindsightLabelConfig,
    HindsightLabelWarning,
    hindsight_samples,
    label_hindsight,
    read_hindsight_labels,
)
from stages import label_hindsight as stage
from tests.pipeline.test_labels_grasp import tuple_row, tuple_table

ROOT = Path(__file__).resolve().parents[2]
GOAL_DEPTH = encode_depth_png(np.full((8, 8), 0.33, np.float32))


def grasp(index: int, success: bool = True, **values) -> dict:
    """A grasp_1 row in bin_a (default), successful by default."""
    defaults = {"primitive": "grasp_1", "primitive_index": 1, "grasp_success": success}
    return tuple_row(index, **(defaults | values))


def place(index: int, grasp_index: int | None, **values) -> dict:
    """A place row in bin_b (default) that set down the object of ``grasp_index``."""
    defaults = {
        "primitive": "place",
        "primitive_index": 0,
        "scene": "bin_b",
        "grasp_index": grasp_index,
        "pose_x": 0.01 * index,
        "pose_y": -0.005 * index,
        "pose_a": 0.1 * index,
        "reward": 0.0,
    }
    return tuple_row(index, **(defaults | values))


def _cases() -> pa.Table:
    """Two episodes of pick-and-place; eligible places 1, 3, 9, 11, 13, 15, 17, 21.

    Episode 0 picks from bin_a into bin_b (places 1-11, place 5's grasp failed, place 7 is
    unstable), then swaps bins: grasp 12 from bin_b, place 13 into bin_a, grasp 14 from bin_a,
    place 15 into bin_b. Episode 1 places 17-25 into bin_b: 19 has no result image, 23's grasp
    is unstable, 25 has no grasp. Goal images on places 1, 5 and 9.
    """
    rows = []
    for i in range(0, 12, 2):
        rows.append(grasp(i, success=i != 4))
        goal = GOAL_DEPTH if i + 1 in (1, 5, 9) else None
        flags = ["unstable"] if i + 1 == 7 else []
        rows.append(place(i + 1, i, goal_depth=goal, flags=flags))
    rows += [
        grasp(12, scene="bin_b"),
        place(13, 12, scene="bin_a"),
        grasp(14),
        place(15, 14),
    ]
    for i in range(16, 26, 2):
        flags = ["unstable"] if i == 22 else []
        rows.append(grasp(i, episode_index=1, flags=flags))
        depth_after = None if i + 1 == 19 else rows[0]["depth_after"]
        grasp_index = None if i + 1 == 25 else i
        rows.append(place(i + 1, grasp_index, episode_index=1, depth_after=depth_after))
    return tuple_table(rows)


ELIGIBLE = [1, 3, 9, 11, 13, 15, 17, 21]
EPISODE = {1: 0, 3: 0, 9: 0, 11: 0, 13: 0, 15: 0, 17: 1, 21: 1}


def _rows(labels: pa.Table, kind: str) -> list[dict]:
    return [r for r in labels.to_pylist() if r["kind"] == kind]


def _labels(**options) -> pa.Table:
    return hindsight_samples(_cases(), HindsightLabelConfig(**options))


def test_counts_per_kind_and_schema() -> None:
    labels = _labels()
    assert labels.schema.equals(HINDSIGHT_LABEL_SCHEMA)
    counts = {kind: len(_rows(labels, kind)) for kind in KINDS}
    assert counts == {
        "hindsight": 8,
        "further_hindsight": 4,
        "foresight_identical": 8,
        "foresight_reversed": 8,
        "augmented_hindsight": 16,
        "goal": 2,
        "other_hindsight": 8,
    }
    assert labels["sample_index"].to_pylist() == list(range(54))
    assert labels["label"].to_pylist().count(1.0) == 12
    assert labels["label"].to_pylist().count(0.0) == 42


def test_hindsight_is_the_measured_pair_of_each_eligible_place() -> None:
    rows = _rows(_labels(), "hindsight")
    assert [r["place_index"] for r in rows] == ELIGIBLE
    for r in rows:
        i = r["place_index"]
        assert r["label"] == 1.0
        assert r["grasp_index"] == i - 1
        assert (r["before_index"], r["before_column"]) == (i, "depth_before")
        assert (r["after_index"], r["after_column"]) == (i, "depth_after")
        assert (r["jiggle_x_m"], r["jiggle_y_m"], r["jiggle_a_rad"]) == (0.0, 0.0, 0.0)
        assert r["episode_index"] == EPISODE[i]


def test_further_hindsight_takes_later_places_into_the_same_bin() -> None:
    rows = _rows(_labels(), "further_hindsight")
    # 1 -> 3 (5, 7 ineligible), 3 -> 9 (3 steps), 9 -> 11; 11 -/-> 15 (bins swapped between),
    # 15 -/-> 17 (other episode), 17 -> 21 (19 has no result), 21 -/-> 23 (unstable grasp)
    assert [(r["before_index"], r["after_index"]) for r in rows] == [
        (1, 3),
        (3, 9),
        (9, 11),
        (17, 21),
    ]
    for r in rows:
        assert r["label"] == 1.0
        assert r["place_index"] == r["before_index"]
        assert r["grasp_index"] == r["place_index"] - 1
        assert (r["before_column"], r["after_column"]) == ("depth_before", "depth_after")
        assert r["after_index"] > r["before_index"]


def test_further_hindsight_steps_bound_the_distance() -> None:
    def pairs(steps: int) -> list[tuple[int, int]]:
        rows = _rows(_labels(further_hindsight_steps=steps), "further_hindsight")
        return [(r["before_index"], r["after_index"]) for r in rows]

    assert pairs(0) == []
    assert pairs(1) == [(1, 3), (9, 11)]
    assert pairs(2) == [(1, 3), (9, 11), (17, 21)]  # 3 -> 9 is the third place after 3
    assert pairs(5) == [(1, 3), (1, 9), (1, 11), (3, 9), (3, 11), (9, 11), (17, 21)]
    assert pairs(50) == pairs(5)


def test_another_action_in_the_place_bin_ends_the_run() -> None:
    def further(between: list[dict]) -> list[tuple[int, int]]:
        """Further pairs of places 1 and 9 into bin_b with the rows 2..7 ``between``."""
        rows = [grasp(0), place(1, 0), *between, grasp(8), place(9, 8)]
        labels = hindsight_samples(tuple_table(rows), HindsightLabelConfig())
        return [(r["before_index"], r["after_index"]) for r in _rows(labels, "further_hindsight")]

    assert further([]) == [(1, 9)]
    assert further([tuple_row(2, primitive="shift_x", scene="bin_a")]) == [(1, 9)]
    assert further([tuple_row(2, primitive="shift_x", scene="bin_b")]) == []
    assert further([grasp(2, success=False, scene="bin_b")]) == []
    # a pick-and-place within bin_a in between neither counts as a step nor ends the run
    assert further([grasp(2), place(3, 2, scene="bin_a")]) == [(1, 9)]
    assert further([grasp(2), place(3, 2, scene="bin_a"), grasp(4), place(5, 4)]) == [
        (1, 5),
        (1, 9),
        (5, 9),
    ]
    # places into two bins, picked from a third, never pair
    rows = [grasp(0, scene="bin_c"), place(1, 0, scene="bin_a"), grasp(2, scene="bin_c")]
    labels = hindsight_samples(tuple_table([*rows, place(3, 2)]), HindsightLabelConfig())
    assert _rows(labels, "further_hindsight") == []


def test_negative_foresight() -> None:
    labels = _labels()
    identical = _rows(labels, "foresight_identical")
    assert [r["place_index"] for r in identical] == ELIGIBLE
    for r in identical:
        assert r["label"] == 0.0
        assert r["before_index"] == r["after_index"] == r["place_index"]
        assert r["before_column"] == r["after_column"]
        assert r["before_column"] in ("depth_before", "depth_after")
    columns = {
        r["before_column"]
        for seed in range(4)
        for r in _rows(_labels(seed=seed), "foresight_identical")
    }
    assert columns == {"depth_before", "depth_after"}
    reversed_ = _rows(labels, "foresight_reversed")
    assert [r["place_index"] for r in reversed_] == ELIGIBLE
    for r in reversed_:
        i = r["place_index"]
        assert r["label"] == 0.0 and r["grasp_index"] == i - 1
        assert (r["before_index"], r["before_column"]) == (i, "depth_after")
        assert (r["after_index"], r["after_column"]) == (i, "depth_before")


def test_augmented_hindsight_jiggles_within_bounds_and_past_the_minimum() -> None:
    rows = _rows(_labels(), "augmented_hindsight")
    assert [r["place_index"] for r in rows] == [i for i in ELIGIBLE for _ in range(2)]
    for r in rows:
        i = r["place_index"]
        assert r["label"] == 0.0 and r["grasp_index"] == i - 1
        assert (r["before_index"], r["before_column"]) == (i, "depth_before")
        assert (r["after_index"], r["after_column"]) == (i, "depth_after")
    many = _rows(_labels(augmented_per_place=500), "augmented_hindsight")
    jiggle = np.array([[r["jiggle_x_m"], r["jiggle_y_m"], r["jiggle_a_rad"]] for r in many])
    assert jiggle.shape == (4000, 3)
    assert np.abs(jiggle[:, :2]).max() <= 0.01 and np.abs(jiggle[:, 2]).max() <= 0.35
    moved = np.hypot(jiggle[:, 0], jiggle[:, 1]) >= MIN_JIGGLE_M
    turned = np.abs(jiggle[:, 2]) >= MIN_JIGGLE_RAD
    assert np.all(moved | turned)
    assert np.any(~moved) and np.any(~turned)  # each minimum alone suffices
    assert np.abs(jiggle[:, 0]).max() > 0.009 and np.abs(jiggle[:, 2]).max() > 0.34
    no_turn = _rows(_labels(augmented_per_place=50, jiggle_max_rad=0.0), "augmented_hindsight")
    assert all(r["jiggle_a_rad"] == 0.0 for r in no_turn)
    assert min(math.hypot(r["jiggle_x_m"], r["jiggle_y_m"]) for r in no_turn) >= MIN_JIGGLE_M
    no_move = _rows(_labels(augmented_per_place=50, jiggle_max_m=0.0), "augmented_hindsight")
    assert all(r["jiggle_x_m"] == r["jiggle_y_m"] == 0.0 for r in no_move)
    assert min(abs(r["jiggle_a_rad"]) for r in no_move) >= MIN_JIGGLE_RAD
    assert _rows(_labels(augmented_per_place=0), "augmented_hindsight") == []


def test_coarse_jiggles_follow_the_fine_ones_in_their_wider_box() -> None:
    fine = _labels()
    coarse = _labels(coarse_per_place=300, coarse_jiggle_max_m=0.05, coarse_jiggle_max_rad=1.5)
    rows = _rows(coarse, "augmented_hindsight")
    assert [r["place_index"] for r in rows] == [i for i in ELIGIBLE for _ in range(302)]
    jiggle = np.array([[r["jiggle_x_m"], r["jiggle_y_m"], r["jiggle_a_rad"]] for r in rows])
    per_place = jiggle.reshape(len(ELIGIBLE), 302, 3)
    fine_part, coarse_part = per_place[:, :2].reshape(-1, 3), per_place[:, 2:].reshape(-1, 3)
    assert np.abs(fine_part[:, :2]).max() <= 0.01 and np.abs(fine_part[:, 2]).max() <= 0.35
    assert np.abs(coarse_part[:, :2]).max() <= 0.05 and np.abs(coarse_part[:, 2]).max() <= 1.5
    assert np.abs(coarse_part[:, 0]).max() > 0.045 and np.abs(coarse_part[:, 2]).max() > 1.4
    moved = np.hypot(coarse_part[:, 0], coarse_part[:, 1]) >= MIN_JIGGLE_M
    assert np.all(moved | (np.abs(coarse_part[:, 2]) >= MIN_JIGGLE_RAD))
    # drawn after everything else: without the coarse copies the table is the default one
    augmented = np.cumsum([r["kind"] == "augmented_hindsight" for r in coarse.to_pylist()]) - 1
    keep = [
        r["kind"] != "augmented_hindsight" or augmented[n] % 302 < 2
        for n, r in enumerate(coarse.to_pylist())
    ]
    kept = coarse.filter(pa.array(keep)).drop_columns(["sample_index"])
    assert kept.equals(fine.drop_columns(["sample_index"]))


def test_only_augmented_hindsight_is_jiggled() -> None:
    for r in _labels().to_pylist():
        moved = (r["jiggle_x_m"], r["jiggle_y_m"], r["jiggle_a_rad"]) != (0.0, 0.0, 0.0)
        assert moved == (r["kind"] == "augmented_hindsight")


def test_goal_samples_only_where_a_goal_exists() -> None:
    rows = _rows(_labels(), "goal")
    assert [r["place_index"] for r in rows] == [1, 9]  # place 5 has a goal, but failed
    for r in rows:
        i = r["place_index"]
        assert r["label"] == 0.0 and r["grasp_index"] == i - 1
        assert (r["before_index"], r["before_column"]) == (i, "depth_before")
        assert (r["after_index"], r["after_column"]) == (i, "goal_depth")


def test_other_hindsight_pairs_a_grasp_with_other_places() -> None:
    rows = _rows(_labels(), "other_hindsight")
    assert [r["grasp_index"] for r in rows] == [i - 1 for i in ELIGIBLE]
    for r in rows:
        anchor = r["grasp_index"] + 1
        j = r["place_index"]
        assert j != anchor and j in ELIGIBLE
        assert r["label"] == 0.0
        assert (r["before_index"], r["before_column"]) == (j, "depth_before")
        assert (r["after_index"], r["after_column"]) == (j, "depth_after")
        assert r["episode_index"] == EPISODE[anchor]
    every = _rows(_labels(other_per_place=7), "other_hindsight")
    for i in ELIGIBLE:
        others = [r["place_index"] for r in every if r["grasp_index"] == i - 1]
        assert sorted(others) == sorted(set(ELIGIBLE) - {i})


def test_other_hindsight_is_capped_at_the_other_places() -> None:
    with pytest.warns(HindsightLabelWarning, match="only 7 other eligible places"):
        rows = _rows(_labels(other_per_place=9), "other_hindsight")
    assert len(rows) == 8 * 7
    single = tuple_table([grasp(0), place(1, 0)])
    with pytest.warns(HindsightLabelWarning):
        labels = hindsight_samples(single, HindsightLabelConfig())
    assert [r["kind"] for r in labels.to_pylist()] == [
        "hindsight",
        "foresight_identical",
        "foresight_reversed",
        "augmented_hindsight",
        "augmented_hindsight",
    ]


def test_ineligible_rows_never_appear() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        labels = _labels(other_per_place=7, further_hindsight_steps=10)
    used = set()
    for column in ("place_index", "before_index", "after_index"):
        used |= set(labels[column].to_pylist())
    assert used == set(ELIGIBLE)  # not 5 (failed grasp), 7, 23 (unstable), 19, 25, grasps
    grasps = set(labels["grasp_index"].to_pylist())
    assert grasps == {i - 1 for i in ELIGIBLE}


def test_rows_follow_the_places_then_the_kinds() -> None:
    labels = _labels()
    first = [r["kind"] for r in labels.to_pylist()[:8]]
    assert first == [
        "hindsight",
        "further_hindsight",
        "foresight_identical",
        "foresight_reversed",
        "augmented_hindsight",
        "augmented_hindsight",
        "goal",
        "other_hindsight",
    ]
    anchors = [
        r["grasp_index"] + 1 if r["kind"] == "other_hindsight" else r["place_index"]
        for r in labels.to_pylist()
    ]
    assert anchors == sorted(anchors)


def test_deterministic_under_the_seed() -> None:
    a = _labels(seed=3)
    assert a.equals(_labels(seed=3))
    assert a["jiggle_x_m"].to_pylist() != _labels(seed=4)["jiggle_x_m"].to_pylist()
    # neither the row order nor the column order of the tuples matters
    shuffled = _cases().take(np.random.default_rng(0).permutation(_cases().num_rows))
    shuffled = shuffled.select(list(reversed(TUPLE_SCHEMA.names)))
    assert hindsight_samples(shuffled, HindsightLabelConfig(seed=3)).equals(a)
    assert hindsight_samples(pl.from_arrow(_cases()), HindsightLabelConfig(seed=3)).equals(a)


def test_errors_on_no_eligible_place_and_bad_grasp_index() -> None:
    no_place = tuple_table([grasp(0), grasp(1)])
    with pytest.raises(ValueError, match="no eligible place row among 0 place rows"):
        hindsight_samples(no_place, HindsightLabelConfig())
    failed = tuple_table([grasp(0, success=False), place(1, 0), place(2, None)])
    with pytest.raises(ValueError, match="no eligible place row among 2 place rows"):
        hindsight_samples(failed, HindsightLabelConfig())
    dangling = tuple_table([grasp(0), place(1, 0), place(3, 7)])
    with pytest.raises(ValueError, match=r"place rows \[3\] have a grasp_index"):
        hindsight_samples(dangling, HindsightLabelConfig())
    onto_place = tuple_table([grasp(0), place(1, 0), place(3, 1)])
    with pytest.raises(ValueError, match="names no grasp row"):
        hindsight_samples(onto_place, HindsightLabelConfig())
    with pytest.raises(ValueError, match="need the tuple columns: goal_depth"):
        hindsight_samples(_cases().drop_columns(["goal_depth"]), HindsightLabelConfig())


def test_label_file_round_trip(tmp_path: Path) -> None:
    tuples = tmp_path / "tuples"
    tuples.mkdir()
    write_tuples(_cases().slice(0, 16), tuples / "a.parquet")
    write_tuples(_cases().slice(16), tuples / "b.parquet")
    out = tmp_path / "labels" / "hindsight.parquet"
    config = HindsightLabelConfig(augmented_per_place=1, seed=5)
    summary = label_hindsight(tuples, out, config)
    assert summary == {
        "tuples": 26,
        "excluded_episode_rows": 0,
        "place_rows": 13,
        "eligible_places": 8,
        "samples": 46,
        "positives": 12,
        "negatives": 34,
        "hindsight": 8,
        "further_hindsight": 4,
        "foresight_identical": 8,
        "foresight_reversed": 8,
        "augmented_hindsight": 8,
        "goal": 2,
        "other_hindsight": 8,
    }
    assert read_hindsight_labels(out).equals(hindsight_samples(_cases(), config))
    info = label_metadata(out)
    assert info["kind"] == "hindsight" and info["version"] == "1.0"
    assert info["options"]["augmented_per_place"] == 1 and info["options"]["seed"] == 5
    assert not list((tmp_path / "labels").glob(".*tmp"))


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"further_hindsight_steps": -1}, "further_hindsight_steps must be an integer >= 0"),
        ({"augmented_per_place": 1.5}, "augmented_per_place must be an integer"),
        ({"other_per_place": True}, "other_per_place must be an integer"),
        ({"seed": -3}, "seed must be an integer"),
        ({"jiggle_max_m": -0.01}, "jiggle_max_m must be a number >= 0"),
        ({"jiggle_max_m": float("nan")}, "jiggle_max_m must be a number"),
        ({"jiggle_max_rad": "0.3"}, "jiggle_max_rad must be a number"),
        ({"jiggle_max_rad": 4.0}, "jiggle_max_rad must be <= pi"),
        ({"jiggle_max_m": 0.0005, "jiggle_max_rad": 0.05}, "jiggles must reach the minimum"),
        ({"coarse_per_place": -1}, "coarse_per_place must be an integer >= 0"),
        ({"coarse_jiggle_max_m": -0.1}, "coarse_jiggle_max_m must be a number >= 0"),
        ({"coarse_jiggle_max_rad": 3.5}, "coarse_jiggle_max_rad must be <= pi"),
        (
            {"coarse_per_place": 1, "coarse_jiggle_max_m": 0.0, "coarse_jiggle_max_rad": 0.0},
            "need coarse_jiggle_max_m >= 0.001",
        ),
    ],
)
def test_bad_config_values_raise(options: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        HindsightLabelConfig(**options)


def test_config_from_dict() -> None:
    config = HindsightLabelConfig.from_dict({"other_per_place": 2, "jiggle_max_m": 0.005})
    assert config == HindsightLabelConfig(other_per_place=2, jiggle_max_m=0.005)
    assert HindsightLabelConfig.from_dict({}) == HindsightLabelConfig(
        further_hindsight_steps=3,
        augmented_per_place=2,
        other_per_place=1,
        jiggle_max_m=0.01,
        jiggle_max_rad=0.35,
        seed=0,
    )
    # without augmented samples the jiggle range does not matter
    assert HindsightLabelConfig(augmented_per_place=0, jiggle_max_m=0.0, jiggle_max_rad=0.0)
    with pytest.raises(ValueError, match="unknown keys in params 'label_hindsight': typo"):
        HindsightLabelConfig.from_dict({"typo": 1})


def test_stage_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    tuples = tmp_path / "tuples.parquet"
    write_tuples(_cases(), tuples)
    params = tmp_path / "params.yaml"
    params.write_text("label_hindsight:\n  further_hindsight_steps: 5\n  other_per_place: 2\n")
    out = tmp_path / "hindsight.parquet"
    stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    printed = capsys.readouterr().out
    assert "eligible_places      8" in printed
    assert "further_hindsight    7" in printed
    assert "other_hindsight      16" in printed
    assert "samples              65" in printed
    assert read_hindsight_labels(out).num_rows == 65

    params.write_text("label_hindsight:\n  typo: 1\n")
    with pytest.raises(SystemExit):
        stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    assert "unknown keys in params 'label_hindsight': typo" in capsys.readouterr().err

    write_tuples(tuple_table([grasp(0), grasp(1)]), tuples)
    params.write_text("label_hindsight: {}\n")
    with pytest.raises(SystemExit):
        stage.main(["--params", str(params), "--tuples", str(tuples), "--out", str(out)])
    assert "no eligible place row" in capsys.readouterr().err


def test_stage_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "stages.label_hindsight", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    assert "section 6.4" in done.stdout and "--tuples" in done.stdout
