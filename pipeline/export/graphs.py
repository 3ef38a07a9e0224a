"""The ONNX graphs of every network and their parity with PyTorch: names, writers, checks."""

from __future__ import annotations

import shutil
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch

from pipeline.artifacts import (
    GRASP_ONNX_FILE,
    MERGE_ONNX_FILE,
    PLACE_ONNX_FILE,
    ArtifactError,
    ModelManifest,
    load_torch_model,
)
from pipeline.geometry import WINDOW_PX
from pipeline.networks import ObjectNet, PickPlaceNet, SemanticGraspFCN
from pipeline.object_image import OBJECT_IMAGE_PX

ONNX_OPSET = 20
"""The opset of every exported graph."""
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


IMAGE_AXES = {0: "batch", 2: "height", 3: "width"}
"""The dynamic axes of an image input (B, C, H, W) and of an FCN's output (B, P, H', W')."""
BATCH_AXIS = {0: "batch"}


def _export(
    model: torch.nn.Module,
    examples: tuple[torch.Tensor, ...],
    path: Path,
    inputs: dict[str, dict[int, str]],
    output: tuple[str, dict[int, str]],
) -> None:
    """ONNX of ``model`` (eval mode) traced on ``examples``, weights in the file.

    ``inputs``: ONNX input name -> its dynamic axes, in the order of the forward arguments;
    ``output``: (name, dynamic axes). This is torch's TorchScript exporter (``dynamo=False``),
    deprecated since torch 2.9 but kept on purpose: on an AMD EPYC core it writes the grasp
    FCN in 0.3 s, where the torch.export-based exporter spent 21 s on sympy's reasoning about
    the dynamic H and W, for the same graph speed (``benchmarks/export.py``). A trace records
    one input's control flow; the parity checks (:func:`onnx_parity` and its siblings, at
    two shapes) are what guard every graph against that.
    """
    was_training = model.training
    model.eval()
    name, output_axes = output
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings(
                "ignore", "You are using the legacy TorchScript", DeprecationWarning
            )
            warnings.filterwarnings("ignore", "The feature will be removed", DeprecationWarning)
            # The shape checks in the forward passes: constants of the trace, as intended.
            warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
            torch.onnx.export(
                model,
                examples,
                str(path),
                input_names=list(inputs),
                output_names=[name],
                dynamic_axes={**inputs, name: output_axes},
                dynamo=False,
                opset_version=ONNX_OPSET,
            )
    finally:
        model.train(was_training)


def export_onnx(model: torch.nn.Module, path: Path, in_channels: int | None = None) -> None:
    """Write ``model`` (eval mode) as ONNX: (B, C, H, W) float32 -> (B, P, H', W') logits.

    B, H and W are dynamic (H, W >= 32); ``in_channels`` defaults to ``model.in_channels``.
    The weights are stored inside the one file.
    """
    in_channels = in_channels if in_channels is not None else model.in_channels
    example = torch.zeros(2, in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
    _export(model, (example,), path, {INPUT_NAME: IMAGE_AXES}, (OUTPUT_NAME, IMAGE_AXES))


def export_semantic_onnx(model: SemanticGraspFCN, path: Path) -> None:
    """Write the manipulation network of semantic grasping as ONNX (section 5.5.2).

    ``"image"`` (B, C, H, W) and ``"embedding"`` (B, E) float32 -> ``"logits"`` (B, 2P, H', W'),
    B, H and W dynamic (H, W >= 32). The embedding shares the image's B; one of batch 1 is
    broadcast to every image (the graph expands it to the output size).
    """
    examples = (
        torch.zeros(2, model.in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX),
        torch.zeros(2, model.embedding_dim),
    )
    inputs = {INPUT_NAME: IMAGE_AXES, EMBEDDING_NAME: BATCH_AXIS}
    _export(model, examples, path, inputs, (OUTPUT_NAME, IMAGE_AXES))


def export_object_onnx(model: ObjectNet, path: Path) -> None:
    """Write the object network as ONNX: ``"object_image"`` (B, 3, 64, 64) float32 RGB in
    [0, 1] -> ``"embedding"`` (B, E), B dynamic."""
    example = torch.zeros(2, model.in_channels, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)
    _export(model, (example,), path, {OBJECT_INPUT_NAME: BATCH_AXIS}, (EMBEDDING_NAME, BATCH_AXIS))


def export_merge_onnx(model: torch.nn.Module, path: Path, embedding_dim: int) -> None:
    """Write the merge NN as ONNX: ``"difference"`` (N, E) float32 -> ``"logits"`` (N,), N
    dynamic (the controller's N_g x N_p proposal pairs, Fig. 6.7)."""
    example = torch.zeros(2, embedding_dim)
    rows = {0: "rows"}
    _export(model, (example,), path, {DIFFERENCE_NAME: rows}, (OUTPUT_NAME, rows))


def export_place_onnx(model: PickPlaceNet, folder: Path) -> None:
    """Write ``grasp.onnx``, ``place.onnx`` and ``merge.onnx`` of ``model`` into ``folder``.

    Grasp and place graphs: ``"image"`` (B, C or 2C, H, W) -> ``"reward_embedding"``
    (B, R + E, H', W'), B, H, W dynamic (H, W >= 32); merge: see :func:`export_merge_onnx`.
    """
    folder = Path(folder)
    for net, name in ((model.grasp, GRASP_ONNX_FILE), (model.place, PLACE_ONNX_FILE)):
        example = torch.zeros(2, net.in_channels, 2 * WINDOW_PX, 2 * WINDOW_PX)
        outputs = (REWARD_EMBEDDING_NAME, IMAGE_AXES)
        _export(net, (example,), folder / name, {INPUT_NAME: IMAGE_AXES}, outputs)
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


def verified_onnx(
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


def onnx_copier(onnx_path: Path) -> Callable[[torch.nn.Module, Path], None]:
    """An ``onnx_writer`` of :func:`save_artifact` that copies the verified file."""

    def copy_verified(_model: torch.nn.Module, path: Path) -> None:
        shutil.copyfile(onnx_path, path)

    return copy_verified
