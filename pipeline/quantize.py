"""int8 FCN graphs for CPUs without native bf16, calibrated and checked on logged scenes.

ONNX Runtime's static quantization (QDQ: int8 weights per output channel, uint8 activations,
MinMax ranges) of a model folder's fp32 ``model.onnx`` writes ``model_int8.onnx``, run by the
controllers' ``"onnx-int8"`` backend (:mod:`pipeline.inference.backends`). The activation
ranges come from the canvases the fp32 controller builds for logged scenes (the ``depth_before``
and ``color_before`` images of a tuples file), not from random images. A semantic grasping
FCN (section 5.5) is calibrated and checked on the logged grasps that imaged their object: the
bin before the grasp with that object as the target (its embedding is the graph's second
input), deciding on the combined reward of eq. 5.11; its object network stays fp32.

The guard is the controller's decision, not the logits: on other logged scenes than those that
calibrated, the int8 controller's best action (Top(1) over every valid action output: every
output of a grasp or grasp/shift FCN, the combined grasp outputs of a semantic one) must be the
fp32 one, or one whose fp32 reward is within :data:`AGREEMENT_REWARD_TOLERANCE` of the fp32
best, in at least :data:`MIN_AGREEMENT` of the decisions; below that, the graph is not kept.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch
from onnxruntime.quantization import (
    CalibrationDataReader,
    CalibrationMethod,
    QuantFormat,
    QuantType,
    quantize_static,
)
from onnxruntime.quantization.shape_inference import quant_pre_process

from pipeline.artifacts import ONNX_FILE, load_manifest
from pipeline.controller import GraspController, Inference
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.inference.backends import OnnxBackend, onnx_session
from pipeline.object_image import SEMANTIC_NETWORK
from pipeline.schema import camera_of, decode_color_png, decode_depth_png
from pipeline.tasks.semantic.controller import SemanticController

AGREEMENT_REWARD_TOLERANCE = 0.02
"""An int8 decision agrees if its fp32 reward is at most this far below the fp32 best."""
MIN_AGREEMENT = 0.98
"""Share of agreeing decisions an int8 graph needs to be kept."""
SCENE_COLUMNS = ["depth_before", "color_before", "pixel_size_m", "camera_height_m"]
SCENE_COLUMNS += ["image_width", "image_height"]


@dataclass(frozen=True)
class Scene:
    """One logged top-down image: depth (H, W) metres, colour (H, W, 3) uint8 or None; for
    semantic grasping the ``target``, the object image (h, w, 3) uint8 of the grasp."""

    depth: np.ndarray
    color: np.ndarray | None
    camera: OrthographicCamera
    target: np.ndarray | None = None


def _rows(tuples_path: Path, count: int, targets: bool) -> list[dict]:
    """The :data:`SCENE_COLUMNS` (and ``object_color``) of ``count`` rows spread evenly over
    a tuples file (over its rows with an object image if ``targets``), reading only the row
    groups that hold them (a thesis-scale file holds gigabytes of images)."""
    parquet = pq.ParquetFile(tuples_path)
    if targets:  # null together with the object images, and cheap to read
        sizes = pq.read_table(tuples_path, columns=["object_pixel_size_m"]).column(0)
        candidates = np.flatnonzero(sizes.is_valid().to_numpy(zero_copy_only=False))
    else:
        candidates = np.arange(parquet.metadata.num_rows)
    if candidates.size == 0:
        what = "grasps with an object image" if targets else "tuples"
        raise ValueError(f"{tuples_path} holds no {what} to calibrate on")
    picks = np.linspace(0, candidates.size - 1, min(count, candidates.size)).astype(int)
    wanted = candidates[np.unique(picks)]
    columns = SCENE_COLUMNS + (["object_color"] if targets else [])
    rows, start = [], 0
    for group in range(parquet.num_row_groups):
        size = parquet.metadata.row_group(group).num_rows
        inside = wanted[(wanted >= start) & (wanted < start + size)] - start
        if inside.size:
            rows += parquet.read_row_group(group, columns=columns).take(inside).to_pylist()
        start += size
    return rows


def logged_scenes(tuples_path: Path, count: int, targets: bool = False) -> list[Scene]:
    """``count`` scenes spread evenly over the rows of a tuples file (all rows if fewer);
    ``targets``: over the grasps that imaged their object, each with it as its target."""
    scenes = []
    for row in _rows(tuples_path, count, targets):
        color = row["color_before"]
        scenes.append(
            Scene(
                decode_depth_png(row["depth_before"]),
                None if color is None else decode_color_png(color),
                camera_of(row),
                decode_color_png(row["object_color"]) if targets else None,
            )
        )
    return scenes


class _Feeds(CalibrationDataReader):
    """The calibration reader: the network's inputs of one call at a time."""

    def __init__(self, names: list[str], feeds: list[tuple[np.ndarray, ...]]) -> None:
        self._feeds = iter([dict(zip(names, feed, strict=True)) for feed in feeds])

    def get_next(self) -> dict | None:
        return next(self._feeds, None)


def _controller(folder: Path) -> GraspController:
    """The fp32 ONNX controller of a grasp, grasp/shift or semantic grasping folder."""
    if load_manifest(folder).network == SEMANTIC_NETWORK:
        return SemanticController.from_folder(folder, backend="onnx")
    return GraspController.from_folder(folder, backend="onnx")


def _infer(controller: GraspController, scenes: list[Scene]) -> list[Inference]:
    """The inference each scene's decision is taken on (the combined eq. 5.11 for semantic)."""
    geometry = BinGeometry(*controller.manifest.bin_size_m)
    inferences = []
    for s in scenes:
        if isinstance(controller, SemanticController):
            controller.set_target(s.target)
            inference = controller.infer(s.depth, s.color, s.camera, geometry)
            inferences.append(controller.combined(inference))
        else:
            inferences.append(controller.infer(s.depth, s.color, s.camera, geometry))
    return inferences


def _action_channels(controller: GraspController) -> np.ndarray | None:
    """The output channels decisions choose among (None: all; semantic: the grasps)."""
    if isinstance(controller, SemanticController):
        return np.arange(controller.num_grasp_primitives)
    return None


def decision_agreement(
    reference: list[Inference], candidate: list[Inference], channels: np.ndarray | None = None
) -> float:
    """Share of scenes where ``candidate``'s best valid action (among ``channels``, None:
    all) is ``reference``'s, or one whose reference reward is within
    :data:`AGREEMENT_REWARD_TOLERANCE` of the reference best."""
    agree = 0
    for ref, other in zip(reference, candidate, strict=True):
        pick = slice(None) if channels is None else channels
        ref_rewards = np.where(ref.valid, ref.rewards, -np.inf)[:, pick]
        chosen = int(np.argmax(np.where(other.valid, other.rewards, -np.inf)[:, pick]))
        agree += bool(ref_rewards.flat[chosen] >= ref_rewards.max() - AGREEMENT_REWARD_TOLERANCE)
    return agree / len(reference)


@dataclass(frozen=True)
class QuantizationReport:
    """What :func:`quantize_folder` measured; ``kept``: agreement reached :data:`MIN_AGREEMENT`."""

    agreement: float
    calibration_scenes: int
    test_scenes: int
    max_reward_difference: float
    """Largest |int8 - fp32| reward over the valid outputs of the test scenes."""
    kept: bool


def split_scenes(scenes: list[Scene], calibration_count: int) -> tuple[list, list]:
    """``calibration_count`` of ``scenes`` spread evenly over them, and the others.

    ValueError unless at least one scene calibrates and two are left to check."""
    if calibration_count < 1 or len(scenes) - calibration_count < 2:
        raise ValueError(
            f"int8 calibration needs at least 1 calibrating and 2 checking logged scenes, got "
            f"{len(scenes)} scenes to calibrate on {calibration_count}"
        )
    picked = set(np.linspace(0, len(scenes) - 1, calibration_count).round().astype(int))
    calibration = [s for i, s in enumerate(scenes) if i in picked]
    return calibration, [s for i, s in enumerate(scenes) if i not in picked]


def quantize_folder(
    folder: Path, scenes: list[Scene], out: Path, calibration_count: int
) -> QuantizationReport:
    """Quantize ``folder``'s ``model.onnx`` (a grasp, grasp/shift or semantic grasping FCN;
    semantic scenes carry targets) into ``out``.

    ``calibration_count`` of ``scenes`` (:func:`split_scenes`) calibrate, the others measure
    the agreement; ``out`` is written only if the graph is kept.
    """
    calibration, test = split_scenes(scenes, calibration_count)
    controller = _controller(folder)  # fp32, then the int8 graph in its place
    feeds: list[tuple[np.ndarray, ...]] = []
    network = controller.backend

    def recording(batch: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        feeds.append(tuple(x.numpy().copy() for x in (batch, *inputs)))
        return network(batch, *inputs)

    controller.backend = recording
    _infer(controller, calibration)
    controller.backend = network
    reference = _infer(controller, test)
    with tempfile.TemporaryDirectory() as tmp:
        prepared, quantized = Path(tmp) / "prepared.onnx", Path(tmp) / "int8.onnx"
        quant_pre_process(str(Path(folder) / ONNX_FILE), str(prepared))
        quantize_static(
            str(prepared),
            str(quantized),
            _Feeds(network.input_names, feeds),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.MinMax,
        )
        controller.backend = OnnxBackend(onnx_session(quantized, None))
        candidate = _infer(controller, test)
        agreement = decision_agreement(reference, candidate, _action_channels(controller))
        kept = bool(agreement >= MIN_AGREEMENT)
        if kept:
            out.write_bytes(quantized.read_bytes())
    difference = max(
        float(np.abs(c.rewards - r.rewards)[r.valid].max(initial=0.0))
        for r, c in zip(reference, candidate, strict=True)
    )
    return QuantizationReport(agreement, len(calibration), len(test), difference, kept)
