"""Convert: real MCAP logs of the simulated cell -> tuple Parquet, statistics, the stage CLI."""

import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from mcap.writer import Writer
from mcap_protobuf.schema import register_schema as register_protobuf_schema

from pipeline import messages as msg
from pipeline.convert import ConvertWarning, convert_logs
from pipeline.geometry import NETWORK_PIXEL_SIZE_M, Pose
from pipeline.resample import resample_color, resample_depth
from pipeline.schema import (
    TUPLE_SCHEMA,
    decode_color_png,
    decode_depth_png,
    read_metadata,
    read_tuples,
)
from pipeline.stats import dataset_statistics
from pipeline.stats import main as stats_main
from pipeline.tasks.grasp.labels import GraspLabelConfig, grasp_labels
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, other_bin, run_shard
from sim_collect.primitives import grasp
from stages.convert import main as stage_main
from tests.pipeline.test_convert_object_image import action as lab_action

ATTEMPTS = 6
OTHER_ATTEMPTS = 3


@pytest.fixture(scope="module")
def raw(tmp_path_factory) -> Path:
    """A directory with one tiny complete log: 6 attempts, 3 objects, colour on."""
    raw = tmp_path_factory.mktemp("raw")
    run_shard(
        CellConfig(num_objects=3),
        ShardSpec(index=0, attempts=ATTEMPTS, seed=1, path=raw / "a.mcap"),
    )
    return raw


@pytest.fixture(scope="module")
def other(tmp_path_factory) -> Path:
    """Another shard of the same run as ``raw``'s log (shard index 1): 3 attempts."""
    path = tmp_path_factory.mktemp("other") / "shard-0001.mcap"
    run_shard(
        CellConfig(num_objects=3),
        ShardSpec(index=1, attempts=OTHER_ATTEMPTS, seed=1, path=path),
    )
    return path


@pytest.fixture(scope="module")
def log(raw) -> msg.LogReadResult:
    return msg.read_log(raw / "a.mcap")


@pytest.fixture(scope="module")
def tuples(raw, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tuples") / "tuples.parquet"
    convert_logs([raw], out, progress=False)
    return out


def on_topic(log: msg.LogReadResult, topic: str) -> list[msg.LogMessage]:
    return [m for m in log.messages if m.topic == topic]


def test_one_row_per_complete_action_with_a_valid_schema(tuples, log, raw):
    results = {m.data["action_id"]: m.data for m in on_topic(log, msg.RESULT_TOPIC)}
    complete = [a for a, r in results.items() if "unstable" not in r["flags"]]
    table = read_tuples(tuples)
    assert table.schema.remove_metadata() == TUPLE_SCHEMA
    assert table.num_rows == len(complete) == ATTEMPTS
    meta = read_metadata(tuples)
    assert meta["source_files"] == [f"{raw.name}/a.mcap"]
    assert meta["pixel_size_m"] == NETWORK_PIXEL_SIZE_M
    assert meta["convert"]["rows"] == ATTEMPTS


def test_images_are_at_the_network_pixel_size_and_close_to_the_source(tuples, log):
    rows = read_tuples(tuples).to_pylist()
    depth_by_time = {m.log_time_ns: m.data for m in on_topic(log, msg.depth_topic("bin_a"))}
    actions = on_topic(log, msg.ACTION_TOPIC)
    for row, action in zip(rows, actions, strict=True):
        assert (row["image_width"], row["image_height"]) == (96, 64)
        assert row["pixel_size_m"] == NETWORK_PIXEL_SIZE_M
        assert row["camera_height_m"] == pytest.approx(0.40)
        depth = decode_depth_png(row["depth_before"])
        assert depth.shape == (64, 96) and depth.dtype == np.float32
        source = depth_by_time[action.data["image_time_ns"]]
        blocks = source.reshape(64, 2, 96, 2).mean(axis=(1, 3))  # (64, 96) 2x2 means
        np.testing.assert_allclose(depth, blocks, atol=1e-4)
        assert np.median(depth) == pytest.approx(0.40, abs=2e-3)  # mostly the bin floor
        color = decode_color_png(row["color_before"])
        assert color.shape == (64, 96, 3) and color.dtype == np.uint8
        assert decode_depth_png(row["depth_after"]).shape == (64, 96)


def test_action_and_result_columns_equal_the_log(tuples, log):
    rows = read_tuples(tuples).to_pylist()
    actions = on_topic(log, msg.ACTION_TOPIC)
    results = {m.data["action_id"]: m.data for m in on_topic(log, msg.RESULT_TOPIC)}
    for row, action in zip(rows, actions, strict=True):
        a, r = action.data, results[action.data["action_id"]]
        assert row["action_id"] == a["action_id"]
        assert {k: row[f"pose_{k}"] for k in "xyzabc"} == a["pose"]
        for name in ("primitive", "primitive_index", "rotation_index", "gripper_width_m"):
            assert row[name] == a[name]
        for name in ("reward", "grasp_success", "collision", "duration_s", "flags"):
            assert row[name] == r[name]
        assert row["log_time_ns"] == action.log_time_ns
        assert (row["seed"], row["round"], row["object_set"]) == (1, 0, "primitives")


def test_episodes_are_global_and_frames_count_within_them(raw, other, tmp_path):
    inputs = tmp_path / "raw"
    (inputs / "sub").mkdir(parents=True)
    shutil.copy(raw / "a.mcap", inputs / "a.mcap")
    shutil.copy(other, inputs / "sub" / msg.partial_path(Path("b.mcap")))
    out = tmp_path / "t.parquet"
    report = convert_logs([inputs], out, progress=False)
    assert report.files == 2 and report.rows == ATTEMPTS + OTHER_ATTEMPTS
    frame = pl.read_parquet(out).drop("^.*_(before|after)$")
    assert frame["index"].to_list() == list(range(ATTEMPTS + OTHER_ATTEMPTS))
    assert frame["source_file"].unique(maintain_order=True).to_list() == [
        "raw/a.mcap",
        "raw/sub/b.mcap.partial",
    ]
    first, second = frame.partition_by("source_file", maintain_order=True)
    assert set(first["episode_index"]).isdisjoint(second["episode_index"])
    assert second["episode_index"].min() == first["episode_index"].max() + 1
    for episode in frame.partition_by("episode_index"):
        assert episode["frame_index"].to_list() == list(range(episode.height))
        # LeRobot's bookkeeping: seconds since the episode's first action, done on its last row
        start = episode["log_time_ns"][0]
        assert episode["timestamp"].to_list() == [(t - start) / 1e9 for t in episode["log_time_ns"]]
        assert episode["timestamp"][0] == 0.0 and episode["timestamp"].is_sorted()
        assert episode["next.done"].to_list() == [False] * (episode.height - 1) + [True]


def test_logs_of_several_round_directories_keep_distinct_names_and_episodes(raw, other, tmp_path):
    for round_dir, log in (("r0", raw / "a.mcap"), ("r1", other)):
        (tmp_path / round_dir).mkdir()
        shutil.copy(log, tmp_path / round_dir / "shard-0000.mcap")
    out = tmp_path / "t.parquet"
    convert_logs([tmp_path / "r0", tmp_path / "r1"], out, progress=False)
    frame = pl.read_parquet(out).drop("^.*_(before|after)$")
    r0, r1 = frame.partition_by("source_file", maintain_order=True)
    assert r0["source_file"][0] == "r0/shard-0000.mcap"
    assert r1["source_file"][0] == "r1/shard-0000.mcap"
    assert set(r0["episode_index"]).isdisjoint(r1["episode_index"])


def test_logs_of_the_same_name_are_refused(raw, tmp_path):
    (tmp_path / "x").mkdir()
    shutil.copy(raw / "a.mcap", tmp_path / "x" / "a.mcap")
    with pytest.raises(ValueError, match="share the names"):
        convert_logs([raw / "a.mcap", tmp_path / "x" / "a.mcap"], tmp_path / "t.parquet")


def test_truncated_log_converts_with_a_warning_and_fewer_rows(raw, tmp_path):
    data = (raw / "a.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = convert_logs([cut], tmp_path / "t.parquet", progress=False)
    messages = [str(w.message) for w in caught if w.category is ConvertWarning]
    assert any(w.category is msg.TruncatedLogWarning for w in caught)
    assert any("1 of 1 logs truncated (cut.mcap)" in m for m in messages)
    assert any(f"{report.skipped_incomplete} without a result or images" in m for m in messages)
    assert report.truncated_files == 1
    assert 0 < report.rows < ATTEMPTS
    assert read_tuples(tmp_path / "t.parquet").num_rows == report.rows


def test_a_foreign_file_is_rejected_naming_it(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(msg.LogFormatError, match=r"x\.mcap"):
        convert_logs([tmp_path], tmp_path / "t.parquet", progress=False)
    assert not (tmp_path / "t.parquet").exists()


def test_no_logs_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="no logs"):
        convert_logs([tmp_path], tmp_path / "t.parquet", progress=False)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        convert_logs([tmp_path / "missing"], tmp_path / "t.parquet", progress=False)


def write_foreign_camera_log(path: Path, camera: str) -> None:
    """A log whose bin_a camera is perspective, stated by a ``camera.Projection`` message
    (``camera="projection"``) or only by the calibration's distortion model, with one action."""
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile=msg.FORMAT_NAME)
        writer.add_metadata(
            msg.FORMAT_METADATA, {"name": msg.FORMAT_NAME, "version": msg.FORMAT_VERSION}
        )
        writer.add_metadata("run", {"seed": "0", "object_set": "lab"})
        if camera == "projection":
            schema = writer.register_schema(msg.PROJECTION_SCHEMA["title"], "jsonschema", b"{}")
            channel = writer.register_channel(msg.projection_topic("bin_a"), "json", schema)
            projection = {"projection": "perspective", "width_px": 8, "height_px": 8}
            writer.add_message(channel, 0, json.dumps(projection).encode(), 0)
        else:
            schema = register_protobuf_schema(writer, CameraCalibration)
            channel = writer.register_channel(msg.calibration_topic("bin_a"), "protobuf", schema)
            calibration = CameraCalibration(width=8, height=8, distortion_model="plumb_bob")
            writer.add_message(channel, 0, calibration.SerializeToString(), 0)
        schema = writer.register_schema(msg.ACTION_SCHEMA["title"], "jsonschema", b"{}")
        channel = writer.register_channel(msg.ACTION_TOPIC, "json", schema)
        writer.add_message(channel, 1, json.dumps(lab_action(0, 0)).encode(), 1)
        writer.finish()


@pytest.mark.parametrize("camera", ["projection", "calibration"])
def test_a_perspective_camera_is_rejected_naming_the_file(tmp_path, camera):
    path = tmp_path / "perspective.mcap"
    write_foreign_camera_log(path, camera)
    with pytest.raises(ValueError, match=r"perspective\.mcap.*re-projection .* not supported"):
        convert_logs([path], tmp_path / "t.parquet", progress=False)


def test_polars_one_liner_and_statistics(tuples, capsys):
    frame = pl.read_parquet(tuples).drop("^.*_(before|after)$")
    assert frame.height == ATTEMPTS and "depth_before" not in frame.columns
    stats = dataset_statistics(tuples)
    assert stats["rows"] == ATTEMPTS and stats["episodes"] == frame["episode_index"].n_unique()
    assert sum(p["rows"] for p in stats["primitives"].values()) == ATTEMPTS
    assert set(stats["primitives"]) == set(frame["primitive"])
    assert stats["rounds"][0]["success_rate"] == frame["grasp_success"].mean()
    assert stats["collision_rate"] == frame["collision"].mean()
    stats_main([str(tuples)])
    printed = capsys.readouterr().out
    assert "per primitive" in printed and "collision rate" in printed
    for primitive, counts in stats["primitives"].items():
        assert f"{primitive}" in printed and str(counts["rows"]) in printed


def test_stage_runs_end_to_end_and_writes_the_report(raw, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(f"convert:\n  pixel_size_m: {NETWORK_PIXEL_SIZE_M}\n")
    out, report = tmp_path / "tuples" / "tuples.parquet", tmp_path / "metrics" / "convert.json"
    argv = ["--params", params, "--raw", raw, "--out", out, "--report", report, "--quiet"]
    done = subprocess.run(
        [sys.executable, "-m", "stages.convert", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "MB/s" in done.stdout and "actions/s" in done.stdout
    metrics = json.loads(report.read_text())
    assert metrics["rows"] == read_tuples(out).num_rows == ATTEMPTS
    assert metrics["mb_per_s"] > 0 and metrics["actions_per_s"] > 0


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ("convert:\n  pixel_size: 0.003\n", "unknown keys in params 'convert'"),
        ("collect: {}\n", "no 'convert'"),
    ],
)
def test_stage_rejects_bad_params(raw, tmp_path, capsys, params, message):
    path = tmp_path / "params.yaml"
    path.write_text(params)
    argv = ["--params", str(path), "--raw", str(raw), "--out", str(tmp_path / "t.parquet")]
    with pytest.raises(SystemExit) as exit_info:
        stage_main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err


def test_depth_resampling_averages_valid_pixels_only():
    depth = np.array(
        [
            [0.1, 0.2, np.nan, np.nan],
            [0.3, np.nan, np.nan, np.nan],
            [0.4, 0.4, 0.5, 0.7],
            [0.4, 0.4, 0.5, 0.7],
        ],
        np.float32,
    )
    out = resample_depth(depth, (2, 2))
    assert out.dtype == np.float32 and out.shape == (2, 2)
    assert out[0, 0] == pytest.approx(0.2)  # the three valid pixels of the block
    assert np.isnan(out[0, 1])  # no valid pixel
    np.testing.assert_allclose(out[1], [0.4, 0.6], rtol=1e-6)


@pytest.mark.parametrize("factor", [2, 3, 4])
def test_depth_resampling_is_the_block_mean_for_integer_factors(factor):
    rng = np.random.default_rng(factor)
    depth = rng.uniform(0.3, 0.4, (6 * factor, 9 * factor)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = np.nan
    out = resample_depth(depth, (9, 6))
    blocks = depth.reshape(6, factor, 9, factor).transpose(0, 2, 1, 3).reshape(6, 9, -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks
        expected = np.nanmean(blocks, axis=2)
    np.testing.assert_allclose(out, expected, rtol=1e-5)


def test_color_resampling_averages_blocks():
    rgb = np.zeros((2, 4, 3), np.uint8)
    rgb[:, :2] = 200
    out = resample_color(rgb, (2, 1))
    assert out.shape == (1, 2, 3) and out.dtype == np.uint8
    assert out[0, :, 0].tolist() == [200, 0]


def test_warnings_are_not_raised_for_a_clean_log(raw, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = convert_logs([raw / "a.mcap"], tmp_path / "t.parquet", progress=False)
    assert report.skipped_unstable == report.skipped_incomplete == report.truncated_files == 0


def turned_by_half_a_radian(rec, scene, action):
    """A cell that does not do what its action says: it grasps 0.5 rad off the logged yaw."""
    turned = Pose(action.pose.x, action.pose.y, action.pose.z, action.pose.a + 0.5)
    return grasp(rec.cell, scene, turned, action.gripper_width_m, other_bin(scene))


def test_actions_executed_off_their_command_are_flagged_and_never_labelled(raw, tmp_path):
    run_shard(
        CellConfig(num_objects=3),
        ShardSpec(index=0, attempts=4, seed=2, path=tmp_path / "off.mcap"),
        execute=turned_by_half_a_radian,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = convert_logs([tmp_path / "off.mcap", raw / "a.mcap"], tmp_path / "t.parquet")
    assert report.pose_errors == 4 and report.without_executed_pose == 0
    assert any(
        "4 of 10 actions were executed more than 5 mm or 3 deg" in str(w.message) for w in caught
    )
    rows = pl.read_parquet(tmp_path / "t.parquet")
    flagged = rows.filter(pl.col("flags").list.contains(msg.FLAG_POSE_ERROR))
    assert sorted(flagged["source_file"].unique()) == ["off.mcap"]
    turn = (flagged["executed_pose_a"] - flagged["pose_a"] + np.pi / 2) % np.pi - np.pi / 2
    np.testing.assert_allclose(turn, 0.5, atol=0.01)
    labels = grasp_labels(read_tuples(tmp_path / "t.parquet"), GraspLabelConfig())
    assert (
        sorted(labels.column("index").to_pylist())
        == rows.filter(pl.col("source_file") == "a.mcap")["index"].to_list()
    )


def test_the_executed_pose_of_a_clean_log_matches_its_command(tuples):
    rows = pl.read_parquet(tuples)
    assert rows["executed_pose_x"].null_count() == 0
    planar = np.hypot(
        rows["executed_pose_x"] - rows["pose_x"], rows["executed_pose_y"] - rows["pose_y"]
    )
    assert planar.max() < 0.005
    assert not rows["flags"].list.contains(msg.FLAG_POSE_ERROR).any()


def test_the_progress_bar_counts_actions_against_the_logs_summaries(raw, other, tmp_path, capsys):
    inputs = tmp_path / "raw"
    inputs.mkdir()
    shutil.copy(raw / "a.mcap", inputs / "a.mcap")
    shutil.copy(other, inputs / "b.mcap")
    assert msg.message_count(inputs / "b.mcap", msg.ACTION_TOPIC) == OTHER_ATTEMPTS
    convert_logs([inputs], tmp_path / "t.parquet", progress=True)
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    total = ATTEMPTS + OTHER_ATTEMPTS
    assert f"{total}/{total}" in bar and "action" in bar
    cut = inputs / "b.mcap"  # a truncated log has no summary: the bar counts without a total
    cut.write_bytes(other.read_bytes()[: other.stat().st_size // 2])
    assert msg.message_count(cut, msg.ACTION_TOPIC) is None
    with pytest.warns(UserWarning):
        convert_logs([inputs], tmp_path / "u.parquet", progress=True)
    bar = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    assert re.search(r"convert: \d+ ?action \[", bar), bar
