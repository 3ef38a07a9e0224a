"""Exporting a trained folder: planar (with its int8 graph), semantic and pick-and-place."""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

from pipeline.artifacts import (
    INT8_ONNX_FILE,
    ONNX_FILE,
    PLACE_ONNX_FILES,
    ModelManifest,
    load_manifest,
    load_torch_model,
    save_artifact,
)
from pipeline.export.graphs import (
    CALIBRATION_SCENES,
    EMBEDDING_NAME,
    INPUT_NAME,
    MERGE_PARITY_ROWS,
    OBJECT_PARITY_BATCHES,
    PARITY_SHAPES,
    PARITY_TOLERANCE,
    PLACE_NETWORK,
    PLACE_PARITY_TOLERANCE,
    TEST_SCENES,
    ExportError,
    export_object_onnx,
    export_onnx,
    export_place_onnx,
    export_semantic_onnx,
    load_place_model,
    object_parity,
    onnx_copier,
    onnx_parity,
    place_parity,
    semantic_parity,
    verified_onnx,
)
from pipeline.networks import ObjectNet, SemanticGraspFCN
from pipeline.object_image import OBJECT_FOLDER, OBJECT_IMAGE_PX, SEMANTIC_NETWORK
from pipeline.quantize import (
    QuantizationReport,
    Scene,
    logged_scenes,
    quantize_folder,
    split_scenes,
)


def export_model(
    train_folder: Path,
    out_folder: Path,
    tolerance: float | None = None,
    calibration: Path | None = None,
    calibration_scenes: int = CALIBRATION_SCENES,
    test_scenes: int = TEST_SCENES,
) -> ModelManifest:
    """Load the trained folder, verify its ONNX export and write the deployable folder.

    A semantic grasping folder is exported with its object network (:func:`export_semantic`),
    a pick-and-place folder into its three graphs (:func:`export_place`). Raises
    :class:`ExportError` (and writes nothing) if ONNX Runtime differs from PyTorch by more
    than ``tolerance`` (``None``: :data:`PARITY_TOLERANCE`, for pick-and-place
    :data:`PLACE_PARITY_TOLERANCE`). With ``calibration`` (a tuples file) a grasp or
    grasp/shift FCN also gets ``model_int8.onnx``, calibrated on ``calibration_scenes``
    logged scenes of it and kept if it agrees with fp32 on ``test_scenes`` others (fewer if
    the file has fewer rows; :mod:`pipeline.quantize`; the manifest's metrics say which).
    ``out_folder`` is written once, at the end. Returns the written manifest.
    """
    network = load_manifest(train_folder).network
    if calibration is not None and network == PLACE_NETWORK:
        raise ExportError(f"int8 calibration is for the grasp FCNs, not {network!r}")
    scenes = None
    if calibration is not None:
        targets = network == SEMANTIC_NETWORK  # the grasps that imaged their object
        scenes = logged_scenes(calibration, calibration_scenes + test_scenes, targets)
        split_scenes(scenes, calibration_scenes)  # refuse too few scenes before any work
    if network == PLACE_NETWORK:
        return export_place(
            train_folder, out_folder, PLACE_PARITY_TOLERANCE if tolerance is None else tolerance
        )
    tolerance = PARITY_TOLERANCE if tolerance is None else tolerance
    if network == SEMANTIC_NETWORK:
        return export_semantic(train_folder, out_folder, tolerance, scenes, calibration_scenes)
    model, manifest = load_torch_model(train_folder)
    in_channels = len(manifest.input_channels)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / ONNX_FILE
        parity = verified_onnx(
            lambda path: export_onnx(model, path, in_channels),
            lambda path: onnx_parity(model, path, in_channels),
            onnx_path,
            tolerance,
            manifest.network,
        )
        metrics = {
            **manifest.metrics,
            "onnx_parity_max_abs_diff": parity,
            "onnx_parity_input_shapes": [[b, in_channels, h, w] for b, h, w in PARITY_SHAPES],
        }
        if calibration is None:
            return save_artifact(
                out_folder,
                model,
                replace(manifest, metrics=metrics),
                onnx_writer=onnx_copier(onnx_path),
            )
        fp32_folder, int8_path = Path(tmp) / "fp32", Path(tmp) / INT8_ONNX_FILE
        save_artifact(
            fp32_folder,
            model,
            replace(manifest, metrics=metrics),
            onnx_writer=onnx_copier(onnx_path),
        )
        report = quantize_folder(fp32_folder, scenes, int8_path, calibration_scenes)
        metrics |= _int8_metrics(report)
        graphs = {INT8_ONNX_FILE: onnx_copier(int8_path)} if report.kept else {}
        return save_artifact(
            out_folder,
            model,
            replace(manifest, metrics=metrics),
            onnx_writer=onnx_copier(onnx_path),
            graphs=graphs,
        )


def _int8_metrics(report: QuantizationReport) -> dict:
    """The manifest metrics of an int8 calibration (:func:`pipeline.quantize.quantize_folder`)."""
    return {
        "int8_kept": report.kept,
        "int8_decision_agreement": report.agreement,
        "int8_calibration_scenes": report.calibration_scenes,
        "int8_test_scenes": report.test_scenes,
        "int8_max_reward_difference": report.max_reward_difference,
    }


def export_semantic(
    train_folder: Path,
    out_folder: Path,
    tolerance: float = PARITY_TOLERANCE,
    calibration: list[Scene] | None = None,
    calibration_scenes: int = CALIBRATION_SCENES,
) -> ModelManifest:
    """Export a semantic grasping folder and its ``object/`` folder, both verified.

    Writes ``out_folder`` (manipulation network) and ``out_folder / "object"`` (object
    network), each with weights, ``model.onnx`` and its manifest with the measured parity;
    with ``calibration`` (logged scenes with targets) the manipulation network also gets
    ``model_int8.onnx`` where it agrees with fp32 (``calibration_scenes`` of them calibrate;
    :mod:`pipeline.quantize`), the object network stays fp32. Assembled beside ``out_folder``
    and renamed into place. Returns the manipulation manifest.
    """
    model, manifest = load_torch_model(train_folder)
    object_net, object_manifest = load_torch_model(Path(train_folder) / OBJECT_FOLDER)
    if manifest.network != SEMANTIC_NETWORK or not isinstance(model, SemanticGraspFCN):
        raise ExportError(f"{train_folder} is not a semantic grasping model ({manifest.network!r})")
    if not isinstance(object_net, ObjectNet):
        raise ExportError(f"{train_folder}/{OBJECT_FOLDER} is not an object network")
    if object_net.embedding_dim != model.embedding_dim:
        raise ExportError(
            f"the object network gives {object_net.embedding_dim}-d embeddings, the "
            f"manipulation network takes {model.embedding_dim}"
        )
    out_folder = Path(out_folder)
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path, object_onnx = Path(tmp) / ONNX_FILE, Path(tmp) / f"object_{ONNX_FILE}"
        parity = verified_onnx(
            lambda path: export_semantic_onnx(model, path),
            lambda path: semantic_parity(model, path),
            onnx_path,
            tolerance,
            manifest.network,
        )
        parity_object = verified_onnx(
            lambda path: export_object_onnx(object_net, path),
            lambda path: object_parity(object_net, path),
            object_onnx,
            tolerance,
            object_manifest.network,
        )
        c, e = model.in_channels, model.embedding_dim
        metrics = {
            **manifest.metrics,
            "onnx_parity_max_abs_diff": parity,
            "onnx_parity_input_shapes": [
                {INPUT_NAME: [b, c, h, w], EMBEDDING_NAME: [eb, e]}
                for b, h, w in PARITY_SHAPES
                for eb in sorted({b, 1})
            ],
        }
        object_metrics = {
            **object_manifest.metrics,
            "onnx_parity_max_abs_diff": parity_object,
            "onnx_parity_input_shapes": [
                [b, 3, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX] for b in OBJECT_PARITY_BATCHES
            ],
        }
        staging = out_folder.with_name(f".{out_folder.name}.export")
        written = save_artifact(
            staging, model, replace(manifest, metrics=metrics), onnx_writer=onnx_copier(onnx_path)
        )
        save_artifact(
            staging / OBJECT_FOLDER,
            object_net,
            replace(object_manifest, metrics=object_metrics),
            onnx_writer=onnx_copier(object_onnx),
        )
        if calibration is not None:
            int8_path = Path(tmp) / INT8_ONNX_FILE
            try:
                report = quantize_folder(staging, calibration, int8_path, calibration_scenes)
            except BaseException:
                shutil.rmtree(staging, ignore_errors=True)  # nothing half-written is left
                raise
            kept_object = shutil.move(staging / OBJECT_FOLDER, Path(tmp) / OBJECT_FOLDER)
            written = save_artifact(
                staging,
                model,
                replace(manifest, metrics=metrics | _int8_metrics(report)),
                onnx_writer=onnx_copier(onnx_path),
                graphs={INT8_ONNX_FILE: onnx_copier(int8_path)} if report.kept else {},
            )
            shutil.move(kept_object, staging / OBJECT_FOLDER)
    if out_folder.exists():
        shutil.rmtree(out_folder)
    os.replace(staging, out_folder)
    return written


def export_place(
    train_folder: Path, out_folder: Path, tolerance: float = PLACE_PARITY_TOLERANCE
) -> ModelManifest:
    """Export a pick-and-place folder: weights, manifest and the three verified ONNX graphs.

    The manifest's metrics get ``onnx_parity`` (per graph), ``onnx_parity_max_abs_diff`` (the
    largest) and ``onnx_parity_input_shapes``. Raises :class:`ArtifactError` for another
    network and :class:`ExportError` (writing nothing) if a graph differs from PyTorch by
    more than ``tolerance``. Assembled beside ``out_folder`` and renamed into place.
    """
    model, manifest = load_place_model(train_folder)
    out_folder = Path(out_folder)
    with tempfile.TemporaryDirectory() as tmp:
        export_place_onnx(model, Path(tmp))
        parity = place_parity(model, Path(tmp))
        bad = {k: v for k, v in parity.items() if not v <= tolerance}
        if bad:
            raise ExportError(
                f"{PLACE_NETWORK}: ONNX Runtime differs from PyTorch by {bad} "
                f"(tolerance {tolerance:g})"
            )
        c, e = model.image_channels, model.embedding_dim
        metrics = {
            **manifest.metrics,
            "onnx_parity": parity,
            "onnx_parity_max_abs_diff": max(parity.values()),
            "onnx_parity_input_shapes": {
                "grasp": [[b, c, h, w] for b, h, w in PARITY_SHAPES],
                "place": [[b, 2 * c, h, w] for b, h, w in PARITY_SHAPES],
                "merge": [[n, e] for n in MERGE_PARITY_ROWS],
            },
        }
        staging = out_folder.with_name(f".{out_folder.name}.export")
        graphs = {name: onnx_copier(Path(tmp) / name) for name in PLACE_ONNX_FILES}
        written = save_artifact(staging, model, replace(manifest, metrics=metrics), graphs=graphs)
    if out_folder.exists():
        shutil.rmtree(out_folder)
    os.replace(staging, out_folder)
    return written
