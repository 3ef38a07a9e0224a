"""Convert on input it must refuse or leave out: copies of a shard, files that are not valid
logs (foreign, corrupt, payloads that break their schema), and outputs that must never be
left half-written."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mcap.writer import Writer

from pipeline import messages as msg
from pipeline.convert import ConvertError, ConvertWarning, convert_logs
from pipeline.schema import read_metadata, read_tuples
from tests.pipeline.conftest import TINY_LOG_ATTEMPTS
from tests.pipeline.test_convert_object_image import (
    BIN_CAMERA,
    SCENE,
    action,
    bin_depth,
    result,
)


def convert(inputs: list[Path], out: Path, **options):
    """:func:`convert_logs` without a progress bar, its warnings recorded:
    ``(report, warning messages)``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = convert_logs(inputs, out, progress=False, **options)
    return report, [str(w.message) for w in caught if w.category is ConvertWarning]


def copies(tiny_log: Path, root: Path, names: list[str]) -> list[Path]:
    """``tiny_log`` copied to each of ``names`` under ``root``."""
    paths = [root / name for name in names]
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(tiny_log, path)
    return paths


def test_a_copied_shard_is_refused_naming_both_files(tiny_log, tmp_path):
    copies(tiny_log, tmp_path / "raw", ["shard-0000.mcap", "copy/shard-0000.mcap"])
    with pytest.raises(ConvertError, match=r"same shard as raw/copy/shard-0000\.mcap") as error:
        convert([tmp_path / "raw"], tmp_path / "t.parquet")
    assert "seed 7, shard_index 0" in str(error.value)
    assert not (tmp_path / "t.parquet").exists()


def test_skip_duplicates_converts_each_shard_once_and_lists_the_copies(tiny_log, tmp_path):
    names = [f"copy{k}/shard-0000.mcap" for k in range(3)]
    copies(tiny_log, tmp_path / "raw", names)
    report, warned = convert([tmp_path / "raw"], tmp_path / "t.parquet", skip_duplicates=True)
    first = "raw/copy0/shard-0000.mcap"
    assert report.files == 1 and report.rows == TINY_LOG_ATTEMPTS
    assert report.duplicate_files == {f"raw/{name}": first for name in names[1:]}
    assert read_metadata(tmp_path / "t.parquet")["source_files"] == [first]
    assert any("left out 2 of 3 logs that repeat a shard" in w for w in warned)
    assert any("same shard as raw/copy0" in line for line in report.lines())


def test_skip_duplicates_prefers_a_complete_copy_to_a_truncated_one(tiny_log, tmp_path):
    raw = tmp_path / "raw"
    raw.mkdir()
    data = tiny_log.read_bytes()
    (raw / "a-cut.mcap").write_bytes(data[: len(data) // 2])  # first in file order
    copies(tiny_log, raw, ["b.mcap", "c.mcap"])
    report, _ = convert([raw], tmp_path / "t.parquet", skip_duplicates=True)
    assert report.rows == TINY_LOG_ATTEMPTS and report.truncated_files == 0
    assert report.duplicate_files == {"raw/a-cut.mcap": "raw/b.mcap", "raw/c.mcap": "raw/b.mcap"}
    assert read_metadata(tmp_path / "t.parquet")["source_files"] == ["raw/b.mcap"]


def test_copies_of_a_log_without_a_shard_index_are_found_by_content(tmp_path):
    for name in ("a.mcap", "b.mcap"):
        write_log(tmp_path / "raw" / name, [(10, 20)])
    with pytest.raises(ConvertError, match=r"same shard as raw/a\.mcap \(SHA-256"):
        convert([tmp_path / "raw"], tmp_path / "t.parquet")


def write_log(path: Path, steps: list[tuple[int, int]], bad_image_t: int | None = None) -> None:
    """A hand-written log of grasps in ``bin_a``: one per ``(before, after)`` image time;
    the depth image at ``bad_image_t`` is smaller than its camera says."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with msg.LogWriter(path, metadata={"run": {"seed": "5", "object_set": "lab"}}) as log:
        log.write_calibration(SCENE, 0, BIN_CAMERA, "camera_bin_a")
        for t in sorted({t for step in steps for t in step}):
            depth = bin_depth()[:-1] if t == bad_image_t else bin_depth()
            log.write_depth(SCENE, t, depth, "camera_bin_a")
        for action_id, (before_t, after_t) in enumerate(steps):
            log.write_json(msg.ACTION_TOPIC, before_t + 1, action(action_id, before_t))
            log.write_json(msg.RESULT_TOPIC, after_t + 1, result(action_id, True, after_t))


def test_skip_bad_converts_the_good_logs_and_lists_the_bad(tiny_log, tmp_path):
    raw = tmp_path / "raw"
    copies(tiny_log, raw, ["good.mcap"])
    (raw / "foreign.mcap").write_bytes(b"not a log at all" * 100)
    data = tiny_log.read_bytes()
    (raw / "corrupt.mcap").write_bytes(data[:5000] + bytes([data[5000] ^ 1]) + data[5001:])
    write_log(raw / "half.mcap", [(10, 20), (20, 30)], bad_image_t=30)  # fails on its 2nd row
    with pytest.raises(msg.LogFormatError, match=r"corrupt\.mcap"):
        convert([raw], tmp_path / "t.parquet")
    report, warned = convert([raw], tmp_path / "t.parquet", skip_bad=True)
    assert sorted(report.bad_files) == ["raw/corrupt.mcap", "raw/foreign.mcap", "raw/half.mcap"]
    assert "not an MCAP file" in report.bad_files["raw/foreign.mcap"]
    assert "corrupt" in report.bad_files["raw/corrupt.mcap"]
    assert "its projection says 16x12" in report.bad_files["raw/half.mcap"]
    assert report.files == 1 and report.rows == TINY_LOG_ATTEMPTS
    rows = read_tuples(tmp_path / "t.parquet")
    assert set(rows.column("source_file").to_pylist()) == {"raw/good.mcap"}  # none of half's
    assert rows.column("index").to_pylist() == list(range(TINY_LOG_ATTEMPTS))
    assert any("left out 3 of 4 logs that are not valid logs" in w for w in warned)


def test_skip_bad_with_nothing_good_is_an_error(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"\x00" * 64)
    with pytest.raises(ConvertError, match=r"none of the 1 logs could be converted: .*x\.mcap"):
        convert([tmp_path], tmp_path / "t.parquet", skip_bad=True)
    assert not (tmp_path / "t.parquet").exists()


def write_raw_log(path: Path, run: dict, action_payload: dict, channel: str = "declared") -> None:
    """An MCAP file of this format written without :class:`~pipeline.messages.LogWriter`,
    so nothing checks it: metadata ``run`` and one action, on an undeclared channel if
    ``channel`` says so."""
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile=msg.FORMAT_NAME)
        writer.add_metadata(
            msg.FORMAT_METADATA, {"name": msg.FORMAT_NAME, "version": msg.FORMAT_VERSION}
        )
        writer.add_metadata("run", run)
        schema = writer.register_schema(msg.ACTION_SCHEMA["title"], "jsonschema", b"{}")
        channel_id = writer.register_channel(msg.ACTION_TOPIC, "json", schema)
        if channel != "declared":
            channel_id += 7
        writer.add_message(channel_id, 1, json.dumps(action_payload).encode(), 1)
        writer.finish()


RUN = {"seed": "5", "object_set": "lab"}


@pytest.mark.parametrize(
    ("run", "payload", "channel", "message"),
    [
        (RUN, {**action(0, 0), "scene": None}, "declared", r"action at 1 ns\.scene: expected"),
        (RUN, {"action_id": 0}, "declared", r"missing required keys \['episode_index'"),
        (RUN, [1, 2], "declared", r"/cell/action at 1 ns: expected object"),
        ({**RUN, "seed": "five"}, action(0, 0), "declared", "seed and round must be integers"),
        (RUN, action(0, 0), "undeclared", "message on undeclared channel"),
    ],
    ids=["wrong-type", "missing-field", "not-an-object", "seed-not-integer", "no-channel"],
)
def test_a_log_that_breaks_its_schema_is_a_format_error_naming_file_and_field(
    tmp_path, run, payload, channel, message
):
    path = tmp_path / "hand.mcap"
    write_raw_log(path, run, payload, channel)
    with pytest.raises(msg.LogFormatError, match=rf"hand\.mcap.*{message}"):
        convert([path], tmp_path / "t.parquet")


def test_a_failed_write_leaves_no_file_behind(tiny_log, tmp_path, monkeypatch):
    out = tmp_path / "out" / "t.parquet"
    out.parent.mkdir()
    out.write_bytes(b"the user's old tuples")

    def write_half(table, where, **options):
        Path(where).write_bytes(b"PAR1 half a file")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", write_half)
    with pytest.raises(OSError, match="No space left"):
        convert([tiny_log], out)
    assert [p.name for p in out.parent.iterdir()] == ["t.parquet"]
    assert out.read_bytes() == b"the user's old tuples"
