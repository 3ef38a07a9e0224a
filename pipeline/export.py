"""Export: a trained model folder -> the deployable folder with a verified ``model.onnx``.

The ONNX graph has dynamic batch, height and width, so one file serves the 32 x 32 training
window and every inference canvas (eq. 5.3). Before anything is written, ONNX Runtime is
checked against PyTorch on random inputs of two image sizes: the largest absolute difference
of the sigmoid outputs must stay within ``tolerance``; it is stored in the manifest's
metrics (``onnx_parity_max_abs_diff``).

A semantic grasping folder (network ``"semantic_grasp"``, section 5.5.2) exports into two: the
manipulation network, inputs ``"image"`` (B, C, H, W) and ``"embedding"`` (B, E) (or (1, E),
broadcast), output ``"logits"`` (B, 2P, H', W'); and in ``object/`` the object network, input
``"object_image"`` (B, 3, 64, 64), output ``"embedding"`` (B, E), whose parity is the largest
absolute difference of the embeddings. Both are verified before either is written, and the
pair is renamed into place together.

A pick-and-place folder (network ``"pick_and_place"``, thesis sections 6.5 and 6.7) exports
into three graphs beside the weights, for the inference of Fig. 6.7: ``grasp.onnx`` (the grasp
NN, ``"image"`` (B, C, H, W) -> ``"reward_embedding"`` (B, R_g + E, H', W'): the grasp logits,
then z_g), ``place.onnx`` (the place NN, the place-scene and goal images stacked, (B, 2C, H, W)
-> (B, 1 + E, H', W'): the r_p1 logit, then z_p) and ``merge.onnx`` (the merge NN,
``"difference"`` (N, E) = z_g - z_p -> ``"logits"`` (N,) of r_p). Their parity is the largest
absolute difference of the raw outputs (logits and embeddings), each recorded in the manifest.

Every folder written lists the SHA-256 of its ``weights.pt`` and ONNX files in its manifest
(``file_sha256``, :func:`pipeline.artifacts.save_artifact`); loading checks them, and the ONNX
graphs' input and output shapes (:func:`pipeline.inference.backends.check_graph`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from pipeline.artifacts import (
    GRASP_ONNX_FILE,
    INT8_ONNX_FILE,
    MERGE_ONNX_FILE,
    ONNX_FILE,
    PLACE_ONNX_FILE,
    PLACE_ONNX_FILES,
    ArtifactError,
    ModelManifest,
    load_manifest,
    load_torch_model,
    save_artifact,
)
from pipeline.geometry import WINDOW_PX
from pipeline.networks import ObjectNet, PickPlaceNet, SemanticGraspFCN
from pipeline.object_image import OBJECT_FOLDER, OBJECT_IMAGE_PX, SEMANTIC_NETWORK
from pipeline.quantize import (
    QuantizationReport,
    Scene,
    logged_scenes,
    quantize_folder,
    split_scenes,
)

PARITY_TOLERANCE = 1e-5
"""Largest accepted |sigmoid(onnx) - sigmoid(torch)|."""
PARITY_SHAPES = ((2, 40, 56), (1, 126, 126))
"""(batch, height, width) of the random parity inputs: a small crop and a default canvas."""
INPUT_NAME = "image"
OUTPUT_NAME = "logits"
EMBEDDING_NAME = "embedding"
"""Input of the semantic manipulation network and output of the object network."""
OBJECT_INPUT_NAME = "object_image"
OBJECT_PARITY_BATCHES = (3, 1)
"""Batch sizes of the random object images of the object network's parity check."""
PLACE_NETWORK = "pick_and_place"
REWARD_EMBEDDING_NAME = "reward_embedding"
"""Output of the grasp and place graphs: the reward logits, then the embedding."""
DIFFERENCE_NAME = "difference"
"""Input of the merge graph: z_g - z_p."""
PLACE_PARITY_TOLERANCE = 1e-4
"""Largest accepted |ONNX - PyTorch| of the pick-and-place graphs' raw outputs (logits and
embeddings, not squashed by a sigmoid)."""
MERGE_PARITY_ROWS = (1, 7, 400)
"""Row counts N of the random differences of the merge graph's parity check."""
CALIBRATION_SCENES = 32
"""Logged scenes that calibrate an int8 graph (x 20 rotated canvases each)."""
TEST_SCENES = 100
"""Other logged scenes on which the int8 controller's decisions must agree with fp32's."""


class ExportError(RuntimeError):
    """The exported ONNX graph does not reproduce the PyTorch network."""


def _export(
    model: torch.nn.Module,
    examples: tuple[torch.Tensor, ...],
    path: Path,
    input_names: list[str],
    output_name: str,
    dynamic_shapes: tuple[dict, ...],
) -> None:
    """``torch.onnx.export`` of ``model`` (eval mode) on ``examples``, weights in the file."""
    was_training = model.training
    model.eval()
    try:
        with warnings.catch_warnings():
            # torch 2.13's exporter trips over its own pytree deprecation; nothing to act on.
            warnings.filterwarnings("ignore", r"`isinstance\(treespec, LeafSpec\)`", FutureWarning)
            # Inputs that share a batch dimension on purpose (image and embedding).
            warnings.filterwarnings("ignore", r"# The axis name: .* will not be used", UserWarning)
            torch.onnx.export(
                model,
                examples,
                str(path),
                input_names=input_names,
                output_names=[output_name],
                dynamic_shapes=dynamic_shapes,
                dynamo=True,
                external_data=False,
                verbose=False,
            )
    finally:
        model.train(was_training)


def _image_dims(batch: torch.export.Dim) -> dict:
    return {
        0: batch,
        2: torch.export.Dim("height", min=WINDOW_PX),
        3: torch.export.Dim("width", min=WINDOW_PX),
    }


def export_onnx(model: torch.nn.Module, path: Path, in_channels: int | None = None) -> None:
    """Write ``model`` (eval mode) as ONNX: (B, C, H, W) float32 -> (B, P, H', W') logits.

    B, H and W are dynamic (H, W >= 32); ``in_channels`` defaults to ``model.in_channels``.
    The weights are stored inside the one file.
    """
    in_channels = in_channels if in_channels is not None else model.in_channels
    # Batch 2 and an input above the minimum, so that no dimension is specialised to 1 or 32.
    example = torch.zeros(2, in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
    dims = _image_dims(torch.export.Dim("batch"))
    _export(model, (example,), path, [INPUT_NAME], OUTPUT_NAME, (dims,))


def export_semantic_onnx(model: SemanticGraspFCN, path: Path) -> None:
    """Write the manipulation network of semantic grasping as ONNX (section 5.5.2).

    ``"image"`` (B, C, H, W) and ``"embedding"`` (B, E) float32 -> ``"logits"`` (B, 2P, H', W'),
    B, H and W dynamic (H, W >= 32). The embedding shares the image's B; one of batch 1 is
    broadcast to every image (the graph expands it to the output size).
    """
    batch = torch.export.Dim("batch")
    examples = (
        torch.zeros(2, model.in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX),
        torch.zeros(2, model.embedding_dim),
    )
    dims = (_image_dims(batch), {0: batch})
    _export(model, examples, path, [INPUT_NAME, EMBEDDING_NAME], OUTPUT_NAME, dims)


def export_object_onnx(model: ObjectNet, path: Path) -> None:
    """Write the object network as ONNX: ``"object_image"`` (B, 3, 64, 64) float32 RGB in
    [0, 1] -> ``"embedding"`` (B, E), B dynamic."""
    example = torch.zeros(2, model.in_channels, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)
    dims = ({0: torch.export.Dim("batch")},)
    _export(model, (example,), path, [OBJECT_INPUT_NAME], EMBEDDING_NAME, dims)


def export_merge_onnx(model: torch.nn.Module, path: Path, embedding_dim: int) -> None:
    """Write the merge NN as ONNX: ``"difference"`` (N, E) float32 -> ``"logits"`` (N,), N
    dynamic (the controller's N_g x N_p proposal pairs, Fig. 6.7)."""
    example = torch.zeros(2, embedding_dim)
    dims = ({0: torch.export.Dim("rows")},)
    _export(model, (example,), path, [DIFFERENCE_NAME], OUTPUT_NAME, dims)


def export_place_onnx(model: PickPlaceNet, folder: Path) -> None:
    """Write ``grasp.onnx``, ``place.onnx`` and ``merge.onnx`` of ``model`` into ``folder``.

    Grasp and place graphs: ``"image"`` (B, C or 2C, H, W) -> ``"reward_embedding"``
    (B, R + E, H', W'), B, H, W dynamic (H, W >= 32); merge: see :func:`export_merge_onnx`.
    """
    folder = Path(folder)
    batch_dims = (_image_dims(torch.export.Dim("batch")),)
    for net, name in ((model.grasp, GRASP_ONNX_FILE), (model.place, PLACE_ONNX_FILE)):
        example = torch.zeros(2, net.in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
        _export(net, (example,), folder / name, [INPUT_NAME], REWARD_EMBEDDING_NAME, batch_dims)
    export_merge_onnx(model.merge, folder / MERGE_ONNX_FILE, model.embedding_dim)


def place_parity(
    model: PickPlaceNet,
    folder: Path,
    shapes: tuple[tuple[int, int, int], ...] = PARITY_SHAPES,
    seed: int = 0,
) -> dict[str, float]:
    """Largest |ONNX - PyTorch| of the raw outputs of each graph in ``folder`` (keys
    ``"grasp"``, ``"place"``, ``"merge"``) over random images of ``shapes`` and random
    differences of :data:`MERGE_PARITY_ROWS` rows."""
    generator = torch.Generator().manual_seed(seed)
    model.eval()

    def worst(path: Path, net: torch.nn.Module, inputs: list[torch.Tensor], name: str) -> float:
        session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        largest = 0.0
        for x in inputs:
            with torch.no_grad():
                expected = net(x).numpy()
            (out,) = session.run(None, {name: x.numpy()})
            if out.shape != expected.shape:
                raise ExportError(f"{path.name}: ONNX {out.shape} != PyTorch {expected.shape}")
            largest = max(largest, float(np.max(np.abs(out - expected))))
        return largest

    folder = Path(folder)
    result = {}
    for key, net, name in (
        ("grasp", model.grasp, GRASP_ONNX_FILE),
        ("place", model.place, PLACE_ONNX_FILE),
    ):
        images = [torch.rand(b, net.in_channels, h, w, generator=generator) for b, h, w in shapes]
        result[key] = worst(folder / name, net, images, INPUT_NAME)
    differences = [
        torch.randn(n, model.embedding_dim, generator=generator) * 3 for n in MERGE_PARITY_ROWS
    ]
    result["merge"] = worst(folder / MERGE_ONNX_FILE, model.merge, differences, DIFFERENCE_NAME)
    return result


def load_place_model(folder: Path) -> tuple[PickPlaceNet, ModelManifest]:
    """The pick-and-place networks of a (trained or exported) model folder, eval mode, the
    weights loaded with ``weights_only=True``; :class:`ArtifactError` for another network."""
    model, manifest = load_torch_model(folder)
    if manifest.network != PLACE_NETWORK or not isinstance(model, PickPlaceNet):
        raise ArtifactError(f"{folder} is not a pick-and-place model ({manifest.network!r})")
    return model, manifest


def onnx_parity(
    model: torch.nn.Module,
    onnx_path: Path,
    in_channels: int,
    shapes: tuple[tuple[int, int, int], ...] = PARITY_SHAPES,
    seed: int = 0,
) -> float:
    """Largest |sigmoid(ONNX) - sigmoid(PyTorch)| over random inputs of the given shapes."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(seed)
    worst = 0.0
    for batch, height, width in shapes:
        image = torch.rand(batch, in_channels, height, width, generator=generator)
        with torch.no_grad():
            expected = torch.sigmoid(model(image)).numpy()
        (logits,) = session.run([OUTPUT_NAME], {INPUT_NAME: image.numpy()})
        if logits.shape != expected.shape:
            raise ExportError(f"ONNX output {logits.shape} != PyTorch output {expected.shape}")
        worst = max(worst, float(np.max(np.abs(1 / (1 + np.exp(-logits)) - expected))))
    return worst


def semantic_parity(
    model: SemanticGraspFCN,
    onnx_path: Path,
    shapes: tuple[tuple[int, int, int], ...] = PARITY_SHAPES,
    seed: int = 0,
) -> float:
    """Largest |sigmoid(ONNX) - sigmoid(PyTorch)| of the manipulation network over random
    images of the given shapes, each with B random embeddings and with one broadcast."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(seed)
    worst = 0.0
    for batch, height, width in shapes:
        image = torch.rand(batch, model.in_channels, height, width, generator=generator)
        for embedding_batch in sorted({batch, 1}):
            embedding = torch.randn(embedding_batch, model.embedding_dim, generator=generator)
            with torch.no_grad():
                expected = torch.sigmoid(model(image, embedding)).numpy()
            feeds = {INPUT_NAME: image.numpy(), EMBEDDING_NAME: embedding.numpy()}
            (logits,) = session.run([OUTPUT_NAME], feeds)
            if logits.shape != expected.shape:
                raise ExportError(f"ONNX output {logits.shape} != PyTorch output {expected.shape}")
            worst = max(worst, float(np.max(np.abs(1 / (1 + np.exp(-logits)) - expected))))
    return worst


def object_parity(model: ObjectNet, onnx_path: Path, seed: int = 0) -> float:
    """Largest |ONNX - PyTorch| of the object network's embeddings over random images."""
    session = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    generator = torch.Generator().manual_seed(seed)
    worst = 0.0
    for batch in OBJECT_PARITY_BATCHES:
        image = torch.rand(batch, 3, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX, generator=generator)
        with torch.no_grad():
            expected = model(image).numpy()
        (embedding,) = session.run([EMBEDDING_NAME], {OBJECT_INPUT_NAME: image.numpy()})
        if embedding.shape != expected.shape:
            raise ExportError(f"ONNX output {embedding.shape} != PyTorch output {expected.shape}")
        worst = max(worst, float(np.max(np.abs(embedding - expected))))
    return worst


def _verified_onnx(
    write: Callable[[Path], None],
    parity: Callable[[Path], float],
    path: Path,
    tolerance: float,
    what: str,
) -> float:
    """Write ONNX to ``path`` and return its parity; :class:`ExportError` above ``tolerance``."""
    write(path)
    worst = parity(path)
    if not worst <= tolerance:
        raise ExportError(
            f"{what}: ONNX Runtime differs from PyTorch by {worst:.3g} (tolerance {tolerance:g})"
        )
    return worst


def _copy_of(onnx_path: Path) -> Callable[[torch.nn.Module, Path], None]:
    """An ``onnx_writer`` of :func:`save_artifact` that copies the verified file."""

    def copy_verified(_model: torch.nn.Module, path: Path) -> None:
        shutil.copyfile(onnx_path, path)

    return copy_verified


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
        parity = _verified_onnx(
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
                onnx_writer=_copy_of(onnx_path),
            )
        fp32_folder, int8_path = Path(tmp) / "fp32", Path(tmp) / INT8_ONNX_FILE
        save_artifact(
            fp32_folder, model, replace(manifest, metrics=metrics), onnx_writer=_copy_of(onnx_path)
        )
        report = quantize_folder(fp32_folder, scenes, int8_path, calibration_scenes)
        metrics |= _int8_metrics(report)
        graphs = {INT8_ONNX_FILE: _copy_of(int8_path)} if report.kept else {}
        return save_artifact(
            out_folder,
            model,
            replace(manifest, metrics=metrics),
            onnx_writer=_copy_of(onnx_path),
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
        parity = _verified_onnx(
            lambda path: export_semantic_onnx(model, path),
            lambda path: semantic_parity(model, path),
            onnx_path,
            tolerance,
            manifest.network,
        )
        parity_object = _verified_onnx(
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
            staging, model, replace(manifest, metrics=metrics), onnx_writer=_copy_of(onnx_path)
        )
        save_artifact(
            staging / OBJECT_FOLDER,
            object_net,
            replace(object_manifest, metrics=object_metrics),
            onnx_writer=_copy_of(object_onnx),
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
                onnx_writer=_copy_of(onnx_path),
                graphs={INT8_ONNX_FILE: _copy_of(int8_path)} if report.kept else {},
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
        graphs = {name: _copy_of(Path(tmp) / name) for name in PLACE_ONNX_FILES}
        written = save_artifact(staging, model, replace(manifest, metrics=metrics), graphs=graphs)
    if out_folder.exists():
        shutil.rmtree(out_folder)
    os.replace(staging, out_folder)
    return written
