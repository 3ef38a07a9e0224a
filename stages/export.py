"""DVC stage ``export``: a trained model folder -> the deployable folder with ``model.onnx``.

Reads ``--model`` (weights + manifest, as written by a training stage), exports ONNX with
dynamic batch and image size, checks ONNX Runtime against PyTorch at two image sizes and
writes weights, ``model.onnx`` and the manifest (with the measured parity) to ``--out``. A
semantic grasping model (``train_semantic``) is written with its object network in
``--out``/object, verified the same way. With ``--calibration TUPLES`` a grasp, grasp/shift or
semantic grasping FCN also gets ``model_int8.onnx`` for CPUs without native bf16, calibrated on
logged scenes (for semantic grasping: the grasps that imaged their object, with it as the
target) and kept only if the int8 controller's decisions agree with fp32's on >= 98 % of other
scenes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.artifacts import ArtifactError, load_manifest
from pipeline.export import CALIBRATION_SCENES, TEST_SCENES, ExportError, export_model
from pipeline.object_image import OBJECT_FOLDER, SEMANTIC_NETWORK


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--model", type=Path, required=True, help="trained model folder to read")
    parser.add_argument("--out", type=Path, required=True, help="deployable model folder to write")
    parser.add_argument(
        "--calibration",
        type=Path,
        help="tuples file whose logged scenes calibrate and check an int8 graph "
        "(model_int8.onnx; grasp, grasp/shift and semantic FCNs)",
    )
    parser.add_argument(
        "--calibration-scenes",
        type=int,
        default=CALIBRATION_SCENES,
        help=f"logged scenes that calibrate the int8 graph (default {CALIBRATION_SCENES})",
    )
    parser.add_argument(
        "--test-scenes",
        type=int,
        default=TEST_SCENES,
        help=f"other logged scenes its decisions must agree on (default {TEST_SCENES})",
    )
    args = parser.parse_args(argv)
    if args.calibration is not None and not args.calibration.is_file():
        parser.exit(2, f"error: --calibration {args.calibration} is not a file\n")
    try:
        manifest = export_model(
            args.model,
            args.out,
            calibration=args.calibration,
            calibration_scenes=args.calibration_scenes,
            test_scenes=args.test_scenes,
        )
    except (ArtifactError, ExportError, ValueError) as error:
        parser.exit(2, f"error: {error}\n")
    print(f"model_id                 {manifest.model_id}")
    print(f"onnx parity (max |diff|) {manifest.metrics['onnx_parity_max_abs_diff']:.2e}")
    if "int8_kept" in manifest.metrics:
        m = manifest.metrics
        print(
            f"int8 decision agreement  {m['int8_decision_agreement']:.1%} on "
            f"{m['int8_test_scenes']} logged scenes (max reward diff "
            f"{m['int8_max_reward_difference']:.3f}): "
            + ("model_int8.onnx written" if m["int8_kept"] else "below 98 %, not kept")
        )
    if manifest.network == SEMANTIC_NETWORK:
        embedder = load_manifest(args.out / OBJECT_FOLDER)
        print(f"object model_id          {embedder.model_id}")
        print(f"object parity            {embedder.metrics['onnx_parity_max_abs_diff']:.2e}")
    print(f"written to               {args.out}")


if __name__ == "__main__":
    main()
