"""``python -m pipeline.convert LOGS... OUT`` and the one-line refusals shared with the DVC
stage."""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from pipeline.atomic import write_json_atomic
from pipeline.convert.batch import convert_logs
from pipeline.convert.report import ConvertError, ConvertReport, ConvertWarning
from pipeline.geometry import NETWORK_PIXEL_SIZE_M
from pipeline.messages import (
    LogFormatError,
)

REFUSALS = (LogFormatError, ConvertError, OSError)
"""What a command line reports in one line instead of a traceback: invalid input, missing or
unwritable files."""


def run_command(
    prog: str,
    inputs: Sequence[Path],
    out_path: Path,
    report_path: Path | None,
    progress: bool = True,
    **options,
) -> ConvertReport:
    """:func:`convert_logs` (``options`` are its keyword arguments) for a command line named
    ``prog``: prints the report, and its warnings one to a line, writes the report as JSON to
    ``report_path`` (atomically; nowhere without one), and exits with status 1 and a one-line
    message for a :data:`REFUSALS` error."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvertWarning)
            report = convert_logs(inputs, out_path, progress=progress, **options)
        print("\n".join(report.lines()))
        for warning in caught:
            print(f"warning: {warning.message}", file=sys.stderr)
        if report_path is not None:
            write_json_atomic(report_path, asdict(report))
    except REFUSALS as error:
        raise SystemExit(f"{prog}: error: {error}") from None
    return report


_EPILOG = """
examples:
  python -m pipeline.convert data/raw/r0 data/tuples/r0.parquet
  python -m pipeline.convert lab/*.mcap lab.parquet --report lab.json --skip-bad

Logs are MCAP files of the format in docs/log_format.md; a folder is searched recursively for
*.mcap and *.mcap.partial (an unfinished log; its complete chunks are read). Nothing is
written but OUT (and --report): both atomically, and only when the conversion succeeded.
Exit status 1 with a one-line message when a log is not valid, or two logs hold the same
shard (task, round, seed and shard index of their "run" metadata: a copy).
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m pipeline.convert",
        description="Convert MCAP logs of a robot cell into one tuple dataset (Parquet, one "
        "row per complete action: images before and after, action, reward).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("logs", nargs="+", type=Path, metavar="LOGS", help="log files or folders")
    parser.add_argument("out", type=Path, metavar="OUT", help="the tuple file to write (.parquet)")
    parser.add_argument(
        "--pixel-size-m",
        type=float,
        default=NETWORK_PIXEL_SIZE_M,
        help="pixel size of the stored images in metres (default: %(default)s, the network's)",
    )
    parser.add_argument("--report", type=Path, help="also write the report as JSON to this file")
    parser.add_argument(
        "--skip-bad",
        action="store_true",
        help="leave out the files that are not valid logs (listed in the report) instead of "
        "stopping at the first",
    )
    parser.add_argument(
        "--skip-duplicates",
        action="store_true",
        help="convert one log of each shard (the first complete one in file order), leave out "
        "and list its copies, instead of refusing them",
    )
    parser.add_argument(
        "--force", action="store_true", help="overwrite OUT and the report if they exist"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.convert LOGS... OUT`` (see ``--help``)."""
    parser = _parser()
    args = parser.parse_args(argv)
    outputs = [args.out] if args.report is None else [args.out, args.report]
    for path in outputs:
        if path.is_dir():
            parser.error(f"{path} is a folder; name the file to write")
        if path.exists() and not args.force:
            parser.error(f"{path} exists; pass --force to overwrite it")
    if not args.pixel_size_m > 0:
        parser.error(f"--pixel-size-m must be positive, got {args.pixel_size_m}")
    run_command(
        "convert",
        args.logs,
        args.out,
        args.report,
        progress=not args.quiet,
        pixel_size_m=args.pixel_size_m,
        skip_bad=args.skip_bad,
        skip_duplicates=args.skip_duplicates,
    )
