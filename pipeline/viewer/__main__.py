"""``python -m pipeline.viewer DATA``: serve the dataset viewer on loopback (see the package)."""

from __future__ import annotations

import argparse
from pathlib import Path

import uvicorn

from pipeline.artifacts import ArtifactError
from pipeline.exclusions import DEFAULT_EXCLUSIONS
from pipeline.inference.backends import BACKEND_CHOICES
from pipeline.viewer.app import create_app
from pipeline.viewer.dataset import ViewerDataset
from pipeline.viewer.heatmaps import ModelHeatmaps


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m pipeline.viewer",
        description="Browse a tuple dataset in the browser: actions or episodes with their "
        "images, executed poses, labels and a model's heatmap; filters, statistics, a live "
        "mode, and marking bad episodes in the exclusion list the labelling stages honour.",
        epilog="example: python -m pipeline.viewer data/tuples/r3.parquet "
        "--labels data/labels/grasp_r3.parquet --model data/models/grasp",
    )
    parser.add_argument("data", type=Path, help="tuple Parquet file, or a folder of them")
    parser.add_argument(
        "--labels", type=Path, nargs="*", default=[], help="label files of these tuples"
    )
    parser.add_argument("--model", type=Path, help="grasp or grasp/shift model folder: heatmaps")
    parser.add_argument("--backend", default="auto", choices=BACKEND_CHOICES)
    parser.add_argument(
        "--exclusions",
        type=Path,
        default=DEFAULT_EXCLUSIONS,
        help=f"exclusion list to read and write (default {DEFAULT_EXCLUSIONS})",
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback)")
    parser.add_argument("--port", type=int, default=8050, help="port (default 8050)")
    args = parser.parse_args(argv)
    try:
        dataset = ViewerDataset(args.data, args.labels, args.exclusions)
        if args.model is not None and not args.model.is_dir():
            raise FileNotFoundError(f"no model folder at {args.model}")
        heatmaps = None if args.model is None else ModelHeatmaps(args.model, args.backend)
    except (FileNotFoundError, ValueError, ArtifactError) as error:
        parser.exit(2, f"error: {error}\n")
    print(f"dataset viewer of {args.data} at http://{args.host}:{args.port}/")
    uvicorn.run(create_app(dataset, heatmaps), host=args.host, port=args.port, log_level="warning")


if __name__ == "__main__":
    main()
