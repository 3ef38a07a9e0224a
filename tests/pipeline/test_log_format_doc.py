"""docs/log_format.md against a fresh log of the real collector.

The document's tables are parsed: every topic (its encoding and schema), every field of each
JSON schema (its type, whether it is optional), every metadata record and key and every
attachment it lists must be what the collector writes, and the other way round, so the
document cannot drift from the files.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader

from pipeline import messages as msg
from sim_collect.collect import shard_path

DOC = Path(__file__).resolve().parents[2] / "docs" / "log_format.md"
JSON_TYPES = {
    "integer": int,
    "number": (int, float),
    "string": str,
    "boolean": bool,
    "object": dict,
    "array": list,
    "null": type(None),
}


@dataclass(frozen=True)
class Table:
    """A Markdown table: the heading above it, its column names and its rows of cells."""

    heading: str
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]


def tables(text: str) -> list[Table]:
    """Every table of a Markdown text (cells split at unescaped ``|``)."""
    found: list[Table] = []
    heading, lines = "", []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            lines.append([c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]])
            continue
        if lines:
            rows = tuple(tuple(row) for row in lines[2:])  # [0] the header, [1] the rule
            found.append(Table(heading, tuple(lines[0]), rows))
            lines = []
        if line.startswith("#"):
            heading = line.lstrip("#").strip()
    return found


def quoted(cell: str) -> list[str]:
    """The `code` spans of a cell."""
    return re.findall(r"`([^`]+)`", cell)


def with_header(first: str) -> list[Table]:
    return [t for t in tables(DOC.read_text(encoding="utf-8")) if t.header[0] == first]


def topic_pattern(topic: str) -> re.Pattern:
    """A documented topic as a pattern: ``<scene>`` stands for any scene name."""
    return re.compile(re.escape(topic).replace("<scene>", "[a-z0-9_]+") + "$")


@pytest.fixture(scope="module")
def log(tiny_log) -> SimpleNamespace:
    """The fresh log as MCAP records: channels by topic (with their schema), JSON payloads and
    raw messages by topic, metadata, attachments' media types."""
    with tiny_log.open("rb") as stream:
        reader = make_reader(stream)
        channels, payloads = {}, {}
        for schema, channel, message in reader.iter_messages():
            channels[channel.topic] = (channel, schema)
            payloads.setdefault(channel.topic, []).append(message)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.media_type for a in reader.iter_attachments()}
    return SimpleNamespace(
        channels=channels, messages=payloads, metadata=metadata, attachments=attachments
    )


def topics_table() -> Table:
    (table,) = [t for t in with_header("topic") if t.heading == "Topics"]
    return table


def test_every_documented_topic_is_written_with_its_encoding_and_schema(log):
    for topic, encoding, _ in topics_table().rows:
        pattern = topic_pattern(quoted(topic)[0])
        written = [t for t in log.channels if pattern.match(t)]
        assert written, f"{pattern.pattern} is documented but not in the log"
        kind, (schema_name, *image_encoding) = encoding.split()[0].lower(), quoted(encoding)
        for t in written:
            channel, schema = log.channels[t]
            assert (channel.message_encoding, schema.name) == (kind, schema_name), t
            assert schema.encoding == {"json": "jsonschema", "protobuf": "protobuf"}[kind], t
            for message in log.messages[t] if image_encoding else []:
                assert [RawImage.FromString(message.data).encoding] == image_encoding, t


def test_every_topic_written_is_documented(log):
    patterns = [topic_pattern(quoted(row[0])[0]) for t in with_header("topic") for row in t.rows]
    for topic in log.channels:
        assert any(p.match(topic) for p in patterns), f"{topic} is not in docs/log_format.md"


def doc_types(cell: str) -> tuple[list[str], list[str] | None, set[str] | None]:
    """``(JSON types, enum values or None, object keys or None)`` of a type cell such as
    ``integer or null, **optional**``, ``object `x y z a b c```, ```start` or `end```."""
    if cell.startswith("`"):
        return ["string"], quoted(cell), None
    keys = next((set(q.split()) for q in quoted(cell) if cell.startswith("object")), None)
    own = re.sub(r"`[^`]*`", "", cell).split(",")[0]
    return [part.split()[0] for part in own.split(" or ")], None, keys


def check_value(value, cell: str, where: str) -> None:
    types, enum, keys = doc_types(cell)
    assert all(t in JSON_TYPES for t in types), f"{where}: unknown type in {cell!r}"
    assert any(
        isinstance(value, JSON_TYPES[t]) and not (isinstance(value, bool) and t != "boolean")
        for t in types
    ), f"{where}: {value!r} is not {cell!r}"
    assert enum is None or value in enum, f"{where}: {value!r} not in {enum}"
    assert keys is None or value is None or set(value) == keys, f"{where}: keys {set(value)}"


def schema_tables() -> list[tuple[str, str, Table]]:
    """``(title, topic, table)`` of every JSON schema the document describes."""
    headings = [(re.match(r"`([\w.]+)` \(`([^`]+)`\)", t.heading), t) for t in with_header("field")]
    return [(*match.groups(), table) for match, table in headings if match]


TITLES = sorted(s["title"] for s in [*msg.JSON_SCHEMAS.values(), msg.PROJECTION_SCHEMA])


def test_the_document_describes_every_json_schema():
    assert sorted(title for title, _, _ in schema_tables()) == TITLES


@pytest.mark.parametrize("title", TITLES)
def test_every_field_of_a_json_schema_is_documented_with_its_type(log, title):
    ((topic, table),) = [(topic, t) for name, topic, t in schema_tables() if name == title]
    fields = {name: row for row in table.rows for name in quoted(row[0])}
    required = {name for name, row in fields.items() if "optional" not in row[1].lower()}
    written = [t for t in log.channels if topic_pattern(topic).match(t)]
    assert written, f"{topic} not in the log"
    for t in written:
        _, schema = log.channels[t]
        stored = json.loads(schema.data)
        assert (schema.name, set(stored["properties"])) == (title, set(fields))
        assert set(stored["required"]) == required, f"{title}: optional fields differ"
        for message in log.messages[t]:
            payload = json.loads(message.data)
            where = f"{t} at {message.log_time} ns"
            assert set(payload) <= set(fields), (
                f"{where}: undocumented {set(payload) - set(fields)}"
            )
            assert required <= set(payload), f"{where}: lacks {required - set(payload)}"
            for name, value in payload.items():
                check_value(value, fields[name][1], f"{where}.{name}")


def test_gripper_state_is_one_sample_per_action_at_its_result_as_documented(log):
    (row,) = [r for r in topics_table().rows if quoted(r[0]) == [msg.GRIPPER_TOPIC]]
    phase = re.search(r"`phase` `(\w+)`", row[2]).group(1)
    gripper = log.messages[msg.GRIPPER_TOPIC]
    results = log.messages[msg.RESULT_TOPIC]
    assert [m.log_time for m in gripper] == [m.log_time for m in results]
    assert {json.loads(m.data)["phase"] for m in gripper} == {phase}


@pytest.mark.parametrize(
    ("topic", "name"),
    [
        (msg.GRIPPER_TOPIC, "phase"),
        (msg.GROUND_TRUTH_TOPIC, "event"),
        (msg.EPISODE_TOPIC, "task"),
        (msg.EPISODE_TOPIC, "reason"),
    ],
)
def test_the_values_a_field_takes_are_named_in_its_row(log, topic, name):
    ((_, _, table),) = [s for s in schema_tables() if s[1] == topic]
    (row,) = [r for r in table.rows if quoted(r[0]) == [name]]
    written = {json.loads(m.data)[name] for m in log.messages[topic]} - {None}
    assert written and all(f"`{value}`" in row[2] for value in written), (written, row[2])


def test_every_metadata_record_and_key_is_documented_and_written(log):
    (table,) = with_header("record")
    documented: dict[str, dict[str, bool]] = {}
    for record, keys, content in table.rows:
        optional = content.lower().startswith("optional")
        documented.setdefault(quoted(record)[0], {}).update(dict.fromkeys(quoted(keys), optional))
    assert set(log.metadata) == set(documented)
    for name, keys in documented.items():
        written = set(log.metadata[name])
        assert written <= set(keys), f"{name}: undocumented keys {written - set(keys)}"
        required = {key for key, optional in keys.items() if not optional}
        assert required <= written, f"{name}: documented keys not written {required - written}"
    fmt = {"name": msg.FORMAT_NAME, "version": msg.FORMAT_VERSION}
    assert log.metadata[msg.FORMAT_METADATA] == fmt
    title = DOC.read_text(encoding="utf-8").splitlines()[0]
    assert title == f"# Log format: `{msg.FORMAT_NAME}` {msg.FORMAT_VERSION}"


def test_every_attachment_is_documented_with_its_media_type(log):
    (table,) = with_header("attachment")
    assert log.attachments == {quoted(row[0])[0]: quoted(row[1])[0] for row in table.rows}


def test_example_shard_names_are_the_collectors():
    examples = re.findall(r"shard\S*?\.mcap", DOC.read_text(encoding="utf-8"))
    assert examples
    for name in examples:
        number = int(re.search(r"\d+", name).group())
        assert name == shard_path(Path(), number).name
