"""DVC stage ``export_place``: a trained pick-and-place folder -> the deployable folder.

Reads ``--model`` (weights + manifest, as ``train_place`` writes them), exports the grasp,
place and merge NNs as ``grasp.onnx``, ``place.onnx`` and ``merge.onnx`` (dynamic batch and
image size; dynamic rows for the merge NN), checks each against PyTorch on random inputs and
writes weights, the three graphs and the manifest (with the measured parity) to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError
from pipeline.export import ExportError, export_place


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, required=True, help="trained model folder to read")
    parser.add_argument("--out", type=Path, required=True, help="deployable model folder to write")
    args = parser.parse_args(argv)
    try:
        manifest = export_place(args.model, args.out)
    except (ArtifactError, ExportError) as error:
        parser.exit(2, f"error: {error}\n")
    print(f"model_id                 {manifest.model_id}")
    for graph, diff in manifest.metrics["onnx_parity"].items():
        print(f"{graph + ' parity (max |diff|)':<24} {diff:.2e}")
    print(f"written to               {args.out}")


if __name__ == "__main__":
    main()
