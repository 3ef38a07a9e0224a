"""DVC stage ``export``: a trained model folder -> the deployable folder with ``model.onnx``.

Reads ``--model`` (weights + manifest, as written by a training stage), exports ONNX with
dynamic batch and image size, checks ONNX Runtime against PyTorch at two image sizes and
writes weights, ``model.onnx`` and the manifest (with the measured parity) to ``--out``. A
semantic grasping model (``train_semantic``) is written with its object network in
``--out``/object, verified the same way.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError, load_manifest
from pipeline.export import ExportError, export_model
from pipeline.object_image import OBJECT_FOLDER, SEMANTIC_NETWORK


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, required=True, help="trained model folder to read")
    parser.add_argument("--out", type=Path, required=True, help="deployable model folder to write")
    args = parser.parse_args(argv)
    try:
        manifest = export_model(args.model, args.out)
    except (ArtifactError, ExportError) as error:
        parser.exit(2, f"error: {error}\n")
    print(f"model_id                 {manifest.model_id}")
    print(f"onnx parity (max |diff|) {manifest.metrics['onnx_parity_max_abs_diff']:.2e}")
    if manifest.network == SEMANTIC_NETWORK:
        embedder = load_manifest(args.out / OBJECT_FOLDER)
        print(f"object model_id          {embedder.model_id}")
        print(f"object parity            {embedder.metrics['onnx_parity_max_abs_diff']:.2e}")
    print(f"written to               {args.out}")


if __name__ == "__main__":
    main()
