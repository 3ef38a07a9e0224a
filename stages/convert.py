"""DVC stage ``convert``: MCAP logs in ``--raw`` -> the tuple dataset at ``--out``.

Reads the ``convert`` section of the params file (``pipeline.convert.ConvertConfig``), prints
the conversion report and writes it as JSON (DVC metrics) to ``--report`` (nowhere without
it). Outside DVC, ``python -m pipeline.convert`` converts logs without a params file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.convert import ConvertConfig, run_command
from stages.params import load_section


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--params", type=Path, required=True, help="params.yaml to read")
    parser.add_argument(
        "--raw", type=Path, nargs="+", required=True, help="MCAP logs or directories of them"
    )
    parser.add_argument("--out", type=Path, required=True, help="tuple Parquet file to write")
    parser.add_argument(
        "--report", type=Path, help="where to write the conversion report as DVC metrics"
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    try:
        config = ConvertConfig.from_dict(load_section(args.params, "convert"))
    except (FileNotFoundError, KeyError, ValueError) as error:
        parser.error(str(error.args[0]))
    run_command(
        "stages.convert",
        args.raw,
        args.out,
        args.report,
        progress=not args.quiet,
        pixel_size_m=config.pixel_size_m,
    )


if __name__ == "__main__":
    main()
