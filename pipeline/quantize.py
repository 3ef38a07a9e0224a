"""int8 FCN graphs for CPUs without native bf16, calibrated and checked on logged scenes.

ONNX Runtime's static quantization (QDQ: int8 weights per output channel, uint8 activations,
MinMax ranges) of a model folder's fp32 ``model.onnx`` writes ``model_int8.onnx``, run by the
controllers' ``"onnx-int8"`` backend (:mod:`pipeline.inference.backends`). The activation
ranges come from the canvases the fp32 controller builds for logged scenes (the ``depth_before``
and ``color_before`` images of a tuples file), not from random images.

The guard is the controller's decision, not the logits: on other logged scenes than those that
calibrated, the int8 controller's best action (Top(1) over every valid output) must be the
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

from pipeline.artifacts import ONNX_FILE
from pipeline.controller import GraspController, Inference
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.inference.backends import OnnxBackend, onnx_session
from pipeline.schema import camera_of, decode_color_png, decode_depth_png

AGREEMENT_REWARD_TOLERANCE = 0.02
"""An int8 decision agrees if its fp32 reward is at most this far below the fp32 best."""
MIN_AGREEMENT = 0.98
"""Share of agreeing decisions an int8 graph needs to be kept."""
SCENE_COLUMNS = ["depth_before", "color_before", "pixel_size_m", "camera_height_m"]
SCENE_COLUMNS += ["image_width", "image_height"]


@dataclass(frozen=True)
class Scene:
    """One logged top-down image: depth (H, W) metres, colour (H, W, 3) uint8 or None."""

    depth: np.ndarray
    color: np.ndarray | None
    camera: OrthographicCamera


def _rows(tuples_path: Path, count: int) -> list[dict]:
    """The :data:`SCENE_COLUMNS` of ``count`` rows spread evenly over a tuples file, reading
    only the row groups that hold them (a thesis-scale file holds gigabytes of images)."""
    parquet = pq.ParquetFile(tuples_path)
    total = parquet.metadata.num_rows
    if total == 0:
        raise ValueError(f"{tuples_path} holds no tuples to calibrate on")
    wanted = np.unique(np.linspace(0, total - 1, min(count, total)).astype(int))
    rows, start = [], 0
    for group in range(parquet.num_row_groups):
        size = parquet.metadata.row_group(group).num_rows
        inside = wanted[(wanted >= start) & (wanted < start + size)] - start
        if inside.size:
            table = parquet.read_row_group(group, columns=SCENE_COLUMNS)
            rows += table.take(inside).to_pylist()
        start += size
    return rows


def logged_scenes(tuples_path: Path, count: int) -> list[Scene]:
    """``count`` scenes spread evenly over the rows of a tuples file (all rows if fewer)."""
    scenes = []
    for row in _rows(tuples_path, count):
        color = row["color_before"]
        scenes.append(
            Scene(
                decode_depth_png(row["depth_before"]),
                None if color is None else decode_color_png(color),
                camera_of(row),
            )
        )
    return scenes


class _Canvases(CalibrationDataReader):
    """The calibration reader: one network input at a time."""

    def __init__(self, name: str, canvases: list[np.ndarray]) -> None:
        self._feeds = iter([{name: c} for c in canvases])

    def get_next(self) -> dict | None:
        return next(self._feeds, None)


def _infer(controller: GraspController, scenes: list[Scene]) -> list[Inference]:
    geometry = BinGeometry(*controller.manifest.bin_size_m)
    return [controller.infer(s.depth, s.color, s.camera, geometry) for s in scenes]


def decision_agreement(reference: list[Inference], candidate: list[Inference]) -> float:
    """Share of scenes where ``candidate``'s best valid action is ``reference``'s, or one whose
    reference reward is within :data:`AGREEMENT_REWARD_TOLERANCE` of the reference best."""
    agree = 0
    for ref, other in zip(reference, candidate, strict=True):
        ref_rewards = np.where(ref.valid, ref.rewards, -np.inf)
        chosen = int(np.argmax(np.where(other.valid, other.rewards, -np.inf)))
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
    """Quantize ``folder``'s ``model.onnx`` (a grasp or grasp/shift FCN) into ``out``.

    ``calibration_count`` of ``scenes`` (:func:`split_scenes`) calibrate, the others measure
    the agreement; ``out`` is written only if the graph is kept.
    """
    calibration, test = split_scenes(scenes, calibration_count)
    fp32 = GraspController.from_folder(folder, backend="onnx")
    canvases: list[np.ndarray] = []
    network = fp32.backend

    def recording(batch: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        canvases.append(batch.numpy().copy())
        return network(batch, *inputs)

    fp32.backend = recording
    _infer(fp32, calibration)
    fp32.backend = network
    reference = _infer(fp32, test)
    with tempfile.TemporaryDirectory() as tmp:
        prepared, quantized = Path(tmp) / "prepared.onnx", Path(tmp) / "int8.onnx"
        quant_pre_process(str(Path(folder) / ONNX_FILE), str(prepared))
        quantize_static(
            str(prepared),
            str(quantized),
            _Canvases(network.input_names[0], canvases),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.MinMax,
        )
        int8 = GraspController.from_folder(folder, backend="onnx")
        int8.backend = OnnxBackend(onnx_session(quantized, None))
        candidate = _infer(int8, test)
        agreement = decision_agreement(reference, candidate)
        kept = bool(agreement >= MIN_AGREEMENT)
        if kept:
            out.write_bytes(quantized.read_bytes())
    difference = max(
        float(np.abs(c.rewards - r.rewards)[r.valid].max(initial=0.0))
        for r, c in zip(reference, candidate, strict=True)
    )
    return QuantizationReport(agreement, len(calibration), len(test), difference, kept)
