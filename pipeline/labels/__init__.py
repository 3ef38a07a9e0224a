"""Label tables in ``data/labels/``: Parquet files that reference tuple rows by ``index``.

A label never copies images; training joins it with the tuples on ``index``. Each kind of
label (grasp, shift, contrastive, hindsight) has its own module with its schema constant; all
of them are written and read through :func:`write_labels` / :func:`read_labels`, which
validate the columns and store the kind, its version and the labelling options in the Parquet
key/value metadata.

Episodes marked bad in the dataset viewer (:mod:`pipeline.exclusions`) are left out of every
label: each labeller reads its tuples through :func:`read_label_tuples`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.exclusions import KEY_COLUMNS, Exclusions, drop_excluded
from pipeline.messages import EXCLUDED_FLAGS
from pipeline.schema import read_tuples

LABEL_METADATA_KEY = b"primitive_manipulation_labels"

ACTION_LABEL_FIELDS = (
    pa.field("index", pa.int64(), nullable=False),
    pa.field("episode_index", pa.int64(), nullable=False),
    pa.field("round", pa.int64(), nullable=False),
    pa.field("primitive_index", pa.int32(), nullable=False),
    pa.field("reward", pa.float64(), nullable=False),
)
"""The first columns of a label with one reward per executed action (grasp, shift): the
tuple row ``index``, its episode and round, the action's primitive and its reward."""


def flagged(flags: tuple[str, ...] = EXCLUDED_FLAGS, column: str = "flags") -> pl.Expr:
    """Polars expression: the row's ``column`` (list of strings) holds one of ``flags``; by
    default the flags no label learns from (unstable physics, a pose error)."""
    return pl.any_horizontal(*(pl.col(column).list.contains(flag) for flag in flags))


class LabelSchemaError(ValueError):
    """A label table or file that does not follow its schema."""


def validate_labels(table: pa.Table, schema: pa.Schema, kind: str) -> pa.Table:
    """``table`` cast to ``schema`` (column order too); raises on missing, extra or null columns."""
    missing = [f.name for f in schema if f.name not in table.column_names]
    if missing:
        raise LabelSchemaError(f"{kind} labels lack columns: {', '.join(missing)}")
    extra = [n for n in table.column_names if n not in schema.names]
    if extra:
        raise LabelSchemaError(f"{kind} labels have unknown columns: {', '.join(extra)}")
    for f in schema:
        if not f.nullable and table.column(f.name).null_count:
            raise LabelSchemaError(f"{kind} label column {f.name!r} has nulls")
    try:
        return table.select(schema.names).cast(schema)
    except (pa.ArrowInvalid, pa.ArrowTypeError, ValueError) as error:
        raise LabelSchemaError(f"{kind} labels do not match the schema: {error}") from error


def write_labels(
    table: pa.Table, path: Path, schema: pa.Schema, kind: str, version: str, options: dict
) -> None:
    """Validate and write atomically (temporary file, then rename), with kind and options."""
    table = validate_labels(table, schema, kind)
    info = {"kind": kind, "version": version, "options": options}
    table = table.replace_schema_metadata({LABEL_METADATA_KEY: json.dumps(info, sort_keys=True)})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)


def label_metadata(path: Path) -> dict:
    """Kind, version and labelling options stored with a label file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no label file at {path}")
    meta = pq.read_schema(path).metadata or {}
    if LABEL_METADATA_KEY not in meta:
        raise LabelSchemaError(f"{path} is not a label file (no label metadata)")
    return json.loads(meta[LABEL_METADATA_KEY])


def read_labels(path: Path, schema: pa.Schema, kind: str, version: str) -> pa.Table:
    """Read a label file of ``kind``; checks the kind, the major version and the columns."""
    info = label_metadata(path)
    if info.get("kind") != kind:
        raise LabelSchemaError(f"{path} holds {info.get('kind')!r} labels, expected {kind!r}")
    if str(info.get("version", "")).split(".")[0] != version.split(".")[0]:
        raise LabelSchemaError(f"{path} has {kind} label version {info.get('version')}")
    return validate_labels(pq.read_table(path), schema, kind)


def read_label_tuples(
    path: Path, columns: list[str], exclusions: Exclusions | None = None
) -> tuple[pa.Table, int]:
    """``columns`` of the tuples at ``path`` without the rows of excluded episodes, and the
    number of rows left out."""
    keys = [c for c in KEY_COLUMNS if c not in columns]
    table = read_tuples(path, columns=[*columns, *keys])
    kept = drop_excluded(table, exclusions or Exclusions())
    return kept.select(columns), table.num_rows - kept.num_rows
