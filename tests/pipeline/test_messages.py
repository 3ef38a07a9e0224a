"""The log format: round trips, crash safety, truncation, determinism and validation."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from mcap.reader import make_reader
from mcap.records import DataEnd
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from mcap_protobuf.schema import register_schema

from pipeline import messages as m
from pipeline.geometry import OrthographicCamera

CAMERA = OrthographicCamera(width_px=48, height_px=32, pixel_size_m=0.005, height_m=0.35)
SCENE = "bin_a"
FRAME = "camera_bin_a"
DOCS = Path(__file__).resolve().parents[2] / "docs" / "log_format.md"


def _pose() -> dict:
    return {"x": 0.01, "y": -0.02, "z": 0.03, "a": 0.5, "b": 0.0, "c": 0.0}


def _payloads() -> dict[str, dict]:
    """One valid payload per JSON topic."""
    return {
        m.EPISODE_TOPIC: {
            "episode_index": 0,
            "task": "pick",
            "scene": SCENE,
            "event": "start",
            "goal_image_time_ns": None,
            "reason": None,
        },
        m.ACTION_TOPIC: {
            "action_id": 7,
            "episode_index": 0,
            "scene": SCENE,
            "primitive": "grasp_1",
            "primitive_index": 1,
            "pose": _pose(),
            "pixel": {"u": 12.0, "v": 20.5},
            "rotation_index": 3,
            "gripper_width_m": 0.05,
            "policy": "top5",
            "estimated_reward": 0.8,
            "model_id": None,
            "image_time_ns": 1_000,
        },
        m.RESULT_TOPIC: {
            "action_id": 7,
            "reward": 1.0,
            "grasp_success": True,
            "collision": False,
            "final_gripper_width_m": 0.021,
            "durations_s": {"approach": 0.8, "close": 0.4},
            "duration_s": 1.2,
            "image_time_ns": None,
            "flags": [],
        },
        m.GRIPPER_TOPIC: {"width_m": 0.05, "force_n": 3.5, "pose": _pose(), "phase": "approach"},
        m.GROUND_TRUTH_TOPIC: {
            "event": "before",
            "action_id": 7,
            "held_object_ids": [2],
            "objects": [
                {
                    "id": 2,
                    "name": "cube_2",
                    "object_set": "primitives",
                    "shape": "box",
                    "object_class": "",
                    "scene": SCENE,
                    "position": [0.1, 0.2, 0.03],
                    "quaternion": [1.0, 0.0, 0.0, 0.0],
                }
            ],
        },
    }


def _depth(seed: int) -> np.ndarray:
    depth = np.random.default_rng(seed).uniform(0.2, 0.4, (CAMERA.height_px, CAMERA.width_px))
    depth = depth.astype(np.float32)
    depth[0, :3] = np.nan
    return depth


def _color(seed: int) -> np.ndarray:
    shape = (CAMERA.height_px, CAMERA.width_px, 3)
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def _write_every_kind(path: Path, **writer_args) -> None:
    """A log with one message of every kind, at distinct log times."""
    with m.LogWriter(
        path,
        metadata={"run": {"seed": "3", "mcap": "1.6.0"}},
        attachments=[("scene.xml", "application/xml", b"<mujoco/>")],
        **writer_args,
    ) as writer:
        writer.write_calibration(SCENE, 0, CAMERA, FRAME)
        writer.write_transforms(1, [("world", SCENE, (0.0, -0.2, 0.0), (1.0, 0.0, 0.0, 0.0))])
        writer.write_depth(SCENE, 1_000, _depth(0), FRAME)
        writer.write_color(SCENE, 1_000, _color(0), FRAME)
        for k, (topic, payload) in enumerate(_payloads().items()):
            writer.write_json(topic, 2_000 + k, payload)


def _write_images(path: Path, count: int, **writer_args) -> None:
    """``count`` depth and colour pairs at distinct, increasing log times."""
    with m.LogWriter(path, metadata={}, **writer_args) as writer:
        for i in range(count):
            writer.write_depth(SCENE, 2 * i, _depth(i), FRAME)
            writer.write_color(SCENE, 2 * i + 1, _color(i), FRAME)


def _same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
    return a == b


def _by_topic(path: Path) -> dict:
    return {message.topic: message for message in m.read_log(path).messages}


def test_every_message_kind_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_every_kind(path)
    result = m.read_log(path)
    got = {message.topic: message for message in result.messages}
    assert not result.truncated and result.skipped_bytes_hint is None
    assert result.metadata == {
        "format": {"name": m.FORMAT_NAME, "version": m.FORMAT_VERSION},
        "run": {"seed": "3", "mcap": "1.6.0"},
    }
    assert result.attachments == {"scene.xml": b"<mujoco/>"}
    assert _same(got[m.depth_topic(SCENE)].data, _depth(0))
    assert _same(got[m.color_topic(SCENE)].data, _color(0))
    assert got[m.projection_topic(SCENE)].data == CAMERA
    assert got[m.TF_TOPIC].data == [
        {
            "parent_frame_id": "world",
            "child_frame_id": SCENE,
            "translation": (0.0, -0.2, 0.0),
            "rotation": (1.0, 0.0, 0.0, 0.0),
        }
    ]
    for topic, payload in _payloads().items():
        assert got[topic].data == payload
    assert [message.log_time_ns for message in result.messages] == sorted(
        message.log_time_ns for message in result.messages
    )


def test_calibration_states_orthographic_pixels_per_metre(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_every_kind(path)
    calibration = _by_topic(path)[m.calibration_topic(SCENE)].data
    scale, cx, cy = 1 / CAMERA.pixel_size_m, (CAMERA.width_px - 1) / 2, (CAMERA.height_px - 1) / 2
    assert calibration["distortion_model"] == "orthographic"
    assert calibration["frame_id"] == FRAME
    assert (calibration["width"], calibration["height"]) == (CAMERA.width_px, CAMERA.height_px)
    assert calibration["K"] == pytest.approx([scale, 0, cx, 0, scale, cy, 0, 0, 1])
    assert calibration["P"] == pytest.approx([scale, 0, 0, cx, 0, scale, 0, cy, 0, 0, 0, 1])


def test_iter_log_streams_the_same_messages(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_every_kind(path)
    streamed = list(m.iter_log(path))
    read = m.read_log(path).messages
    assert [(s.topic, s.log_time_ns) for s in streamed] == [(r.topic, r.log_time_ns) for r in read]
    assert all(_same(s.data, r.data) for s, r in zip(streamed, read, strict=True))


def test_topics_filter(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_every_kind(path)
    topics = {m.ACTION_TOPIC, m.depth_topic(SCENE)}
    assert {message.topic for message in m.read_log(path, topics).messages} == topics
    assert {message.topic for message in m.iter_log(path, topics)} == topics


def test_messages_come_in_log_time_order(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    gripper = _payloads()[m.GRIPPER_TOPIC]
    with m.LogWriter(path, metadata={}, chunk_size=64) as writer:
        for t_ns in (30, 10, 20):
            writer.write_json(m.GRIPPER_TOPIC, t_ns, gripper)
    assert [message.log_time_ns for message in m.read_log(path).messages] == [10, 20, 30]
    assert [message.log_time_ns for message in m.iter_log(path)] == [10, 20, 30]


def test_file_is_mcap_with_foxglove_schemas_zstd_and_crcs(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_every_kind(path)
    with path.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == m.FORMAT_NAME
        summary = reader.get_summary()
    schemas = {s.id: s for s in summary.schemas.values()}
    channels = {c.topic: c for c in summary.channels.values()}
    expected = {
        m.depth_topic(SCENE): ("protobuf", "foxglove.RawImage", "protobuf"),
        m.color_topic(SCENE): ("protobuf", "foxglove.RawImage", "protobuf"),
        m.calibration_topic(SCENE): ("protobuf", "foxglove.CameraCalibration", "protobuf"),
        m.TF_TOPIC: ("protobuf", "foxglove.FrameTransforms", "protobuf"),
        m.projection_topic(SCENE): ("json", "camera.Projection", "jsonschema"),
    } | {topic: ("json", s["title"], "jsonschema") for topic, s in m.JSON_SCHEMAS.items()}
    got = {
        topic: (c.message_encoding, schemas[c.schema_id].name, schemas[c.schema_id].encoding)
        for topic, c in channels.items()
    }
    assert got == expected
    assert all(chunk.compression == "zstd" for chunk in summary.chunk_indexes)
    data_end = next(r for r in StreamReader(str(path)).records if isinstance(r, DataEnd))
    assert data_end.data_section_crc != 0


def test_json_schemas_are_titled_with_every_field_but_the_later_additions_required() -> None:
    titles = {topic: schema["title"] for topic, schema in m.JSON_SCHEMAS.items()}
    assert titles == {
        m.ACTION_TOPIC: "cell.Action",
        m.RESULT_TOPIC: "cell.Result",
        m.EPISODE_TOPIC: "cell.Episode",
        m.GRIPPER_TOPIC: "cell.GripperState",
        m.GROUND_TRUTH_TOPIC: "sim.GroundTruth",
    }
    assert "SIMULATION-ONLY" in m.GROUND_TRUTH_SCHEMA["description"]
    for schema in [*m.JSON_SCHEMAS.values(), m.PROJECTION_SCHEMA]:
        # Logs written before semantic grasping (1.1) and pick-and-place (1.2) lack these.
        optional = {
            id(m.RESULT_SCHEMA): {"object_image_time_ns", "executed_pose"},
            id(m.ACTION_SCHEMA): {"grasp_action_id", "goal_image_time_ns"},
        }.get(id(schema), set())
        assert schema["required"] == [p for p in schema["properties"] if p not in optional]


def test_docs_list_every_schema_field() -> None:
    docs = DOCS.read_text(encoding="utf-8")
    for schema in [*m.JSON_SCHEMAS.values(), m.PROJECTION_SCHEMA]:
        assert schema["title"] in docs
        for name in schema["properties"]:
            assert re.search(rf"`{name}`", docs), f"{schema['title']}.{name} undocumented"


def test_file_appears_only_after_close(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with m.LogWriter(path, metadata={}) as writer:
        writer.write_depth(SCENE, 0, _depth(0), FRAME)
        assert m.partial_path(path).exists() and not path.exists()
    assert path.exists() and not m.partial_path(path).exists()


def test_exception_leaves_partial_file_readable(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with (
        pytest.raises(RuntimeError, match="cell crashed"),
        m.LogWriter(path, metadata={}, chunk_size=1024) as writer,
    ):
        for i in range(5):
            writer.write_depth(SCENE, i, _depth(i), FRAME)
        raise RuntimeError("cell crashed")
    assert not path.exists()
    with pytest.warns(m.TruncatedLogWarning):
        result = m.read_log(m.partial_path(path))
    assert result.truncated and len(result.messages) == 5


def test_chunks_reach_the_os_while_writing(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    gripper = _payloads()[m.GRIPPER_TOPIC]
    with m.LogWriter(path, metadata={}, chunk_size=64) as writer:
        for i in range(3):
            writer.write_json(m.GRIPPER_TOPIC, i, gripper)
        with pytest.warns(m.TruncatedLogWarning, match="kept 3 messages"):
            result = m.read_log(m.partial_path(path))
        assert [message.log_time_ns for message in result.messages] == [0, 1, 2]


def test_flush_every_s_ends_chunks_by_log_time(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    gripper = _payloads()[m.GRIPPER_TOPIC]
    with m.LogWriter(path, metadata={}, flush_every_s=1.0) as writer:
        for i in range(10):
            writer.write_json(m.GRIPPER_TOPIC, i * 500_000_000, gripper)
    with path.open("rb") as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) == 5


def test_same_calls_give_identical_bytes(tmp_path: Path) -> None:
    first, second = tmp_path / "first.mcap", tmp_path / "second.mcap"
    _write_every_kind(first)
    _write_every_kind(second)
    assert first.read_bytes() == second.read_bytes()


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.9])
def test_truncated_file_keeps_its_complete_chunks(tmp_path: Path, fraction: float) -> None:
    path, cut = tmp_path / "log.mcap", tmp_path / "cut.mcap"
    _write_images(path, 20, chunk_size=8 * 1024)
    originals = m.read_log(path).messages
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.warns(m.TruncatedLogWarning, match="truncated"):
        result = m.read_log(cut)
    kept = result.messages
    assert result.truncated and 0 < result.skipped_bytes_hint < len(data)
    assert 0 < len(kept) < len(originals)
    for got, original in zip(kept, originals[: len(kept)], strict=True):
        assert (got.topic, got.log_time_ns) == (original.topic, original.log_time_ns)
        assert _same(got.data, original.data)
    with pytest.warns(m.TruncatedLogWarning):
        assert len(list(m.iter_log(cut))) == len(kept)


def test_file_cut_in_the_summary_keeps_every_message(tmp_path: Path) -> None:
    path, cut = tmp_path / "log.mcap", tmp_path / "cut.mcap"
    _write_images(path, 3)
    cut.write_bytes(path.read_bytes()[:-30])
    with pytest.warns(m.TruncatedLogWarning):
        result = m.read_log(cut)
    assert result.truncated and len(result.messages) == 6


@pytest.mark.parametrize("fraction", [0.3, 0.7])
def test_corrupt_byte_raises_format_error(tmp_path: Path, fraction: float) -> None:
    path = tmp_path / "corrupt.mcap"
    _write_images(path, 20, chunk_size=8 * 1024)
    data = bytearray(path.read_bytes())
    data[int(len(data) * fraction)] ^= 0xFF
    path.write_bytes(data)
    with pytest.raises(m.LogFormatError, match="corrupt"):
        m.read_log(path)
    with pytest.raises(m.LogFormatError, match="corrupt"):
        list(m.iter_log(path))


def _summary_start(path: Path) -> int:
    with path.open("rb") as stream:
        records = list(StreamReader(stream).records)
    return next(r for r in records if type(r).__name__ == "Footer").summary_start


@pytest.mark.parametrize(
    "where",
    ["summary", "footer", "closing magic", "record length"],
)
def test_a_finished_file_damaged_anywhere_raises_format_error(tmp_path: Path, where: str) -> None:
    """Bytes the chunk and data-section CRCs do not cover, and a record whose length runs past
    the end of a file that was finished: corrupt, not truncated, and not accepted in silence."""
    path = tmp_path / "damaged.mcap"
    _write_images(path, 4, chunk_size=8 * 1024)
    data = bytearray(path.read_bytes())
    summary = _summary_start(path)
    at = {
        "summary": summary + 20,
        "footer": len(data) - 8 - 6,
        "closing magic": len(data) - 1,
        "record length": summary - 5,  # DataEnd (13 bytes): its length's highest byte
    }[where]
    data[at] ^= 0x40
    path.write_bytes(data)
    with pytest.raises(m.LogFormatError, match="corrupt"):
        m.read_log(path)


def test_missing_file_raises_file_not_found(tmp_path: Path) -> None:
    path = tmp_path / "nothing.mcap"
    with pytest.raises(FileNotFoundError, match=r"nothing\.mcap"):
        m.read_log(path)
    with pytest.raises(FileNotFoundError, match=r"nothing\.mcap"):
        m.iter_log(path)


@pytest.mark.parametrize(
    "content",
    [b"", b"\x89MCAP", np.random.default_rng(0).bytes(4096)],
    ids=["empty", "short", "random"],
)
def test_non_mcap_file_raises_format_error(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "foreign.mcap"
    path.write_bytes(content)
    with pytest.raises(m.LogFormatError, match=r"foreign\.mcap"):
        m.read_log(path)
    with pytest.raises(m.LogFormatError, match=r"foreign\.mcap"):
        m.iter_log(path)


def _write_plain_mcap(path: Path, profile: str) -> None:
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile=profile)
        schema_id = writer.register_schema("x", "jsonschema", b"{}")
        channel_id = writer.register_channel("/x", "json", schema_id)
        writer.add_message(channel_id, 0, b"{}", 0)
        writer.finish()


def test_other_writers_extra_protobuf_topics_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "other_writer.mcap"
    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile=m.FORMAT_NAME)
        writer.add_metadata("format", {"name": m.FORMAT_NAME, "version": "1.3"})
        channel_id = writer.register_channel("/arm/pose", "protobuf", register_schema(writer, Pose))
        writer.add_message(channel_id, 5, Pose(position=Vector3(x=1.0)).SerializeToString(), 5)
        writer.finish()
    [message] = m.read_log(path).messages
    assert message.topic == "/arm/pose" and message.data.position.x == 1.0


def test_mcap_of_another_profile_raises_format_error(tmp_path: Path) -> None:
    path = tmp_path / "ros.mcap"
    _write_plain_mcap(path, "ros2")
    with pytest.raises(m.LogFormatError, match="ros2"):
        m.read_log(path)
    with pytest.raises(m.LogFormatError, match="ros2"):
        m.iter_log(path)


def test_mcap_without_format_metadata_raises_format_error(tmp_path: Path) -> None:
    path = tmp_path / "unmarked.mcap"
    _write_plain_mcap(path, m.FORMAT_NAME)
    with pytest.raises(m.LogFormatError, match="format metadata"):
        m.read_log(path)
    with pytest.raises(m.LogFormatError, match="format metadata"):
        list(m.iter_log(path))


@pytest.mark.parametrize(
    ("method", "image"),
    [
        ("write_depth", np.zeros((4, 5), np.float64)),
        ("write_depth", np.zeros((4, 5, 1), np.float32)),
        ("write_depth", np.zeros((0, 5), np.float32)),
        ("write_depth", [[0.3]]),
        ("write_color", np.zeros((4, 5, 4), np.uint8)),
        ("write_color", np.zeros((4, 5), np.uint8)),
        ("write_color", np.zeros((4, 5, 3), np.float32)),
    ],
)
def test_bad_image_raises_value_error(tmp_path: Path, method: str, image: object) -> None:
    with (
        m.LogWriter(tmp_path / "log.mcap", metadata={}) as writer,
        pytest.raises(ValueError, match="image must be"),
    ):
        getattr(writer, method)(SCENE, 0, image, FRAME)


@pytest.mark.parametrize(
    ("topic", "change", "error"),
    [
        (m.ACTION_TOPIC, {"pose": None}, "expected object"),
        (m.ACTION_TOPIC, {"action_id": True}, "action_id: expected integer"),
        (m.ACTION_TOPIC, {"pixel": {"u": 1.0}}, r"pixel: missing required keys \['v'\]"),
        (m.RESULT_TOPIC, {"durations_s": {"close": "slow"}}, "durations_s.close"),
        (m.RESULT_TOPIC, {"reward": float("nan")}, "not JSON compliant"),
        (m.EPISODE_TOPIC, {"event": "pause"}, "expected one of"),
        (m.GROUND_TRUTH_TOPIC, {"held_object_ids": [1.5]}, r"held_object_ids\[0\]"),
    ],
)
def test_invalid_payload_raises_value_error(
    tmp_path: Path, topic: str, change: dict, error: str
) -> None:
    payload = _payloads()[topic] | change
    with (
        m.LogWriter(tmp_path / "log.mcap", metadata={}) as writer,
        pytest.raises(ValueError, match=error),
    ):
        writer.write_json(topic, 0, payload)


def test_payload_missing_required_key_raises_value_error(tmp_path: Path) -> None:
    payload = _payloads()[m.RESULT_TOPIC]
    del payload["reward"]
    with (
        m.LogWriter(tmp_path / "log.mcap", metadata={}) as writer,
        pytest.raises(ValueError, match=r"missing required keys \['reward'\]"),
    ):
        writer.write_json(m.RESULT_TOPIC, 0, payload)


def test_unknown_topic_and_bad_time_raise(tmp_path: Path) -> None:
    with m.LogWriter(tmp_path / "log.mcap", metadata={}) as writer:
        with pytest.raises(ValueError, match="no JSON schema"):
            writer.write_json("/cell/other", 0, {})
        with pytest.raises(ValueError, match=">= 0"):
            writer.write_depth(SCENE, -1, _depth(0), FRAME)
        with pytest.raises(TypeError):
            writer.write_json(m.GRIPPER_TOPIC, 1.5, _payloads()[m.GRIPPER_TOPIC])


def test_reserved_or_non_string_metadata_raises(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="reserved"):
        m.LogWriter(tmp_path / "a.mcap", metadata={"format": {"name": "x"}})
    with pytest.raises(ValueError, match="str to str"):
        m.LogWriter(tmp_path / "b.mcap", metadata={"run": {"seed": 3}})
