"""The deployable grasp controller: images in, a primitive at a pose out (thesis section 5.1).

:class:`GraspController` loads one model folder (:mod:`pipeline.artifacts`) and nothing else:
the manifest plus ``weights.pt`` (``weights_only``) or ``model.onnx``, so a model from
elsewhere cannot run code. The simulated cell, the evaluation and a real cell call the same
two steps:

1. :meth:`GraspController.infer` -- the reward tensor Q of section 5.1.2: the image is
   resampled to the model's pixel size, turned into network channels, rotated once per
   rotation index (20 over +-1.484 rad) and the FCN is evaluated on each rotated canvas,
   giving ``rewards`` (R, P, H', W') = sigmoid of the logits, one per primitive (gripper
   width) at every output pose (eq. 5.3).
2. :meth:`GraspController.select` -- a selection policy sigma of section 3.7 (Top(N),
   Prob(n), eps-greedy; :mod:`pipeline.selection`) over the outputs inside the bin, then the
   height z from the depth image (section 5.1.1) and the heatmap of Fig. 5.2.

Work reduction: the output grid is that of the square canvas of
:func:`pipeline.windows.canvas_size_px` (48 x 48 per rotation for the default bin), but per
rotation only the rectangle of outputs that covers the bin mask is computed (about 60 % of the
network's work for the default bin). Rotations of similar rectangles run as one batch.
Outputs outside the evaluated rectangles are 0 and never valid.

Backends (:data:`BACKENDS`), all fed the same float32 canvases; ``"auto"`` (the default,
:func:`resolve_backend`) picks ``"torch-bf16"`` on a CPU with native bf16, else ``"onnx"``
where the folder has ``model.onnx``, else ``"torch"``:

* ``"onnx"`` -- ONNX Runtime, fp32, the exported ``model.onnx``.
* ``"torch"`` -- the PyTorch network in eval mode, fp32, exactly as trained.
* ``"torch-bf16"`` -- batch norm folded into the convolutions, weights and activations in
  bfloat16, channels-last, ``torch.jit`` trace + freeze per input shape, run under the oneDNN
  Graph fuser (``torch.jit.fuser("fuser3")``). The default: ~10-14 ms end to end on 2 cores
  with AVX512-BF16/AMX (fp32: ~50-60 ms); on a CPU without native bf16 it is emulated and
  about 9x slower than fp32 (735 against 82 ms measured on an AVX2-only EPYC). bf16
  keeps ~3 significant digits: rewards differ from fp32 by up to ~1e-2 when the logits spread
  like a trained network's, so Top(1) may pick another of near-equal candidates
  (``benchmarks/controller_latency.py`` prints the difference for a given model).

A semantic grasping model (section 5.5) takes the object embedding as a second input: every
backend passes inputs after the canvases through to the network, and
:class:`pipeline.semantic.SemanticController` supplies the embedding through
:meth:`GraspController._network`. :class:`GraspController` itself refuses such a model.
"""

from __future__ import annotations

import copy
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort
import torch
from torch import nn

from pipeline.artifacts import (
    ONNX_FILE,
    ArtifactError,
    ModelManifest,
    load_manifest,
    load_torch_model,
)
from pipeline.convert import resample_color, resample_depth
from pipeline.geometry import (
    BIN_MARGIN_M,
    ROTATION_LIMIT_RAD,
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    WINDOW_PX,
    BinGeometry,
    OrthographicCamera,
    Pose,
    rotation_angles,
)
from pipeline.grasp_height import DEFAULT_HEIGHT_RULE, HEIGHT_RULES, action_height, jaws_inside_bin
from pipeline.networks import STRIDE, SemanticGraspFCN, num_outputs, output_size
from pipeline.object_image import SEMANTIC_NETWORK
from pipeline.selection import Strategy, parse_strategy
from pipeline.windows import (
    CHANNELS_RGBD,
    HEIGHT_SCALE_M,
    _sample,
    canvas_size_px,
    network_input,
    output_poses,
    sampling_grid,
)

MASK_MARGIN_M = BIN_MARGIN_M
"""Outputs whose window centre is closer than this to the bin's inner walls are invalid."""
MIN_VALID_DEPTH_FRACTION = 0.5
"""An image with less valid (finite) depth than this is rejected as a camera fault."""
GROUP_SIZE = 4
"""Rotations evaluated in one network call."""
AUTO_BACKEND = "auto"
DEFAULT_BACKEND = AUTO_BACKEND
PLAN_CACHE_SIZE = 8
"""Evaluation plans kept per controller, one per (camera, bin)."""


class ControllerError(ValueError):
    """Inputs the controller cannot act on; the message says what is wrong."""


# --- backends -------------------------------------------------------------------------


class ConcatOutputs(nn.Module):
    """Runs each branch on the same input and concatenates their outputs along channels."""

    def __init__(self, branches: list[nn.Module]) -> None:
        super().__init__()
        self.branches = nn.ModuleList(branches)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return torch.cat([branch(image) for branch in self.branches], dim=1)


def fold_batch_norm(model: nn.Module) -> nn.Module:
    """GraspFCN in eval mode -> an equivalent Sequential with each BatchNorm folded into its conv.

    BN(conv(x)) = conv'(x) with w' = w * g / sqrt(v + eps), b' = (b - m) * g / sqrt(v + eps) + beta.
    Dropout is the identity at inference and is dropped. A network of branches
    (:class:`~pipeline.networks.GraspShiftFCN`) is folded branch by branch; in a
    :class:`~pipeline.networks.SemanticGraspFCN` the grasp trunk is folded and the 1 x 1 object
    head (no batch norm) kept, so the result still takes (image, embedding).
    """
    if hasattr(model, "branches"):
        return ConcatOutputs([fold_batch_norm(b) for b in model.branches]).eval()
    if isinstance(model, SemanticGraspFCN):
        folded = copy.deepcopy(model)
        folded.grasp.features = fold_batch_norm(model.grasp)[:-1]  # without the grasp head
        return folded.eval().requires_grad_(False)
    layers: list[nn.Module] = []
    modules = list(model.features)
    k = 0
    while k < len(modules):
        conv = modules[k]
        bn = modules[k + 1] if k + 1 < len(modules) else None
        if isinstance(conv, nn.Conv2d) and isinstance(bn, nn.BatchNorm2d):
            scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
            bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(scale)
            fused = nn.Conv2d(
                conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, bias=True
            )
            with torch.no_grad():
                fused.weight.copy_(conv.weight * scale[:, None, None, None])
                fused.bias.copy_((bias - bn.running_mean) * scale + bn.bias)
            layers.append(fused)
            k += 2
        else:
            layers.append(modules[k])
            k += 1
    layers.append(model.head)
    return nn.Sequential(*layers).eval().requires_grad_(False)


class TorchBackend:
    """fp32 PyTorch, the network exactly as trained (the reference)."""

    def __init__(self, folder: Path, manifest: ModelManifest, num_threads: int | None) -> None:
        self.model, _ = load_torch_model(folder)

    def __call__(self, canvases: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            return self.model(canvases, *inputs)


class TorchBf16Backend:
    """bfloat16, folded batch norm, channels-last, traced and frozen per shape, oneDNN Graph."""

    def __init__(self, folder: Path, manifest: ModelManifest, num_threads: int | None) -> None:
        model, _ = load_torch_model(folder)
        self.module = fold_batch_norm(model).to(torch.bfloat16)
        self.module = self.module.to(memory_format=torch.channels_last)
        self._traced: dict[tuple[int, ...], torch.jit.ScriptModule] = {}
        # Once, not per call: the fuser context manager logs a deprecation line on every use.
        torch.jit.enable_onednn_fusion(True)

    def __call__(self, canvases: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        batch = canvases.to(torch.bfloat16).contiguous(memory_format=torch.channels_last)
        args = (batch, *(x.to(torch.bfloat16) for x in inputs))
        shape = tuple(tuple(a.shape) for a in args)
        with torch.no_grad():
            if shape not in self._traced:
                with warnings.catch_warnings():
                    # TorchScript is deprecated in torch 2.13, yet it is the way to the oneDNN
                    # Graph fuser without a compile step (torch.compile: ~25 s per shape here).
                    warnings.simplefilter("ignore", DeprecationWarning)
                    # Input checks read shapes; the trace is per shape, so they hold for it.
                    warnings.simplefilter("ignore", torch.jit.TracerWarning)
                    self._traced[shape] = torch.jit.freeze(torch.jit.trace(self.module, args))
            return self._traced[shape](*args).float()


class OnnxBackend:
    """fp32 ONNX Runtime on ``model.onnx``."""

    def __init__(self, folder: Path, manifest: ModelManifest, num_threads: int | None) -> None:
        path = Path(folder) / ONNX_FILE
        if not path.is_file():
            raise ArtifactError(
                f"{folder} has no {ONNX_FILE}: export it first (stages/export.py), or use a "
                "torch backend"
            )
        options = ort.SessionOptions()
        options.intra_op_num_threads = num_threads or 0
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        inputs = self.session.get_inputs()
        expected = 2 if manifest.network == SEMANTIC_NETWORK else 1
        if len(inputs) != expected:
            raise ArtifactError(
                f"{path} takes {len(inputs)} inputs, a {manifest.network!r} network {expected}"
            )
        self.input_names = [i.name for i in inputs]
        model_input = inputs[0]
        if model_input.shape[1] != len(manifest.input_channels):
            raise ArtifactError(
                f"{path} takes {model_input.shape[1]} channels but the manifest names "
                f"{len(manifest.input_channels)}"
            )

    def __call__(self, canvases: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        arrays = [x.numpy() for x in (canvases, *inputs)]
        (logits,) = self.session.run(None, dict(zip(self.input_names, arrays, strict=True)))
        return torch.from_numpy(logits)


Backend = Callable[..., torch.Tensor]
"""(B, C, H, W) float32 canvases (then any further network inputs, e.g. a (B, E) embedding)
-> (B, P, H', W') float32 logits."""

BACKENDS: dict[str, Callable[[Path, ModelManifest, int | None], Backend]] = {
    "onnx": OnnxBackend,
    "torch": TorchBackend,
    "torch-bf16": TorchBf16Backend,
}
"""Backend name (``backend=``) -> constructor taking (folder, manifest, num_threads)."""
BACKEND_CHOICES = (AUTO_BACKEND, *BACKENDS)
"""What ``backend=`` accepts: a name of :data:`BACKENDS` or ``"auto"``."""


def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively: AVX512-BF16 or AMX, as PyTorch's CPU
    feature detection sees them. oneDNN's own bf16 check is not enough: it also says yes on
    plain AVX512, where bf16 is emulated (4 s against 1.3 s for ONNX per decision, measured on
    an AVX512 Xeon without AVX512-BF16)."""
    cpu = torch.cpu
    return any(
        bool(getattr(cpu, check, lambda: False)())
        for check in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    )


def resolve_backend(backend: str, folder: Path) -> str:
    """The backend name ``backend`` stands for on this machine for the model in ``folder``.

    ``"auto"``: ``"torch-bf16"`` with native bf16, else ``"onnx"`` if ``folder`` has
    ``model.onnx`` (fastest in fp32), else ``"torch"``. Any other name is checked and returned.
    """
    if backend == AUTO_BACKEND:
        if native_bf16():
            return "torch-bf16"
        return "onnx" if (Path(folder) / ONNX_FILE).is_file() else "torch"
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKEND_CHOICES)}")
    return backend


# --- what to evaluate for a camera and a bin ----------------------------------------------


@dataclass(frozen=True)
class RotationGroup:
    """Rotations evaluated in one network call, each on its own crop of its canvas."""

    rotations: np.ndarray
    """(G,) rotation indices."""
    rows: np.ndarray
    """(G,) first output row i of each rotation's evaluated rectangle."""
    cols: np.ndarray
    """(G,) first output column j."""
    shape: tuple[int, int]
    """Outputs (h, w) of the rectangle, the same for the whole group."""
    grid: torch.Tensor
    """(G, (h-1)*2+32, (w-1)*2+32, 2) ``grid_sample`` grid of the canvas crops."""


@dataclass(frozen=True)
class EvaluationPlan:
    """Everything about one (camera, bin) that does not depend on the image."""

    camera: OrthographicCamera
    """The camera resampled to the model's pixel size (what the network sees)."""
    resample_factor: int
    """Integer ratio of model to camera pixel size (1: used as is)."""
    angles: np.ndarray
    """(R,) rotation angles alpha, radians."""
    side_px: int
    """Side of the square canvas whose output grid the results live on."""
    x: np.ndarray
    """(R, H', W') bin-frame x of every output, metres."""
    y: np.ndarray
    mask: np.ndarray
    """(R, H', W') bool: window centre inside the bin, ``MASK_MARGIN_M`` from the walls."""
    valid: np.ndarray
    """(R, P, H', W') bool: ``mask`` and, for a grasp primitive, both open jaws inside the
    bin's walls (:func:`pipeline.grasp_height.jaws_inside_bin`); the actions that may be
    selected."""
    groups: tuple[RotationGroup, ...]
    heatmap_grid: torch.Tensor
    """(R, H', W', 2) where each cell of the unrotated output grid lies in rotation r's grid."""

    @property
    def output_px(self) -> int:
        return self.x.shape[-1]


def _crop_px(outputs: int) -> int:
    """Canvas pixels needed for ``outputs`` consecutive outputs (eq. 5.3 inverted)."""
    return (outputs - 1) * STRIDE + WINDOW_PX


def _heatmap_grid(camera: OrthographicCamera, angles: np.ndarray, side_px: int) -> torch.Tensor:
    """Normalised (R, n, n, 2) positions of the unrotated output grid in each rotation's grid.

    Inverts :func:`pipeline.windows.output_poses`: a point (x, y) has canvas offsets
    (dx, dy) = Rot(-alpha) (x, y) and lies at j = (dx / s - 15.5 + c) / 2, i = (c - 15.5 - dy / s)
    / 2 with c the canvas centre and s the pixel size.
    """
    n = output_size(side_px)
    gx, gy = output_poses(camera, np.zeros(1), side_px)  # (1, n, n) each
    cos, sin = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    dx = (cos * gx + sin * gy) / camera.pixel_size_m
    dy = (-sin * gx + cos * gy) / camera.pixel_size_m
    centre, half = (side_px - 1) / 2, (WINDOW_PX - 1) / 2
    j = (dx - half + centre) / STRIDE
    i = (centre - half - dy) / STRIDE
    grid = np.stack([j / (n - 1) * 2 - 1, i / (n - 1) * 2 - 1], axis=-1)
    return torch.from_numpy(grid.astype(np.float32))


def _group(
    members: list[int], boxes: dict[int, tuple[int, int, int, int]], grid: torch.Tensor, n: int
) -> RotationGroup:
    """One batch of rotations: a common (h, w) rectangle centred on each member's mask box.

    boxes: rotation -> (first row, end row, first column, end column) of its mask;
    grid: (R, side, side, 2) sampling grid of the full canvases; n: outputs per side.
    """
    h = max(boxes[r][1] - boxes[r][0] for r in members)
    w = max(boxes[r][3] - boxes[r][2] for r in members)

    def start(first: int, end: int, size: int) -> int:
        return min(max(first - (size - (end - first)) // 2, 0), n - size)

    rows = [start(boxes[r][0], boxes[r][1], h) for r in members]
    cols = [start(boxes[r][2], boxes[r][3], w) for r in members]
    crops = [
        grid[r, STRIDE * i : STRIDE * i + _crop_px(h), STRIDE * j : STRIDE * j + _crop_px(w)]
        for r, i, j in zip(members, rows, cols, strict=True)
    ]
    return RotationGroup(
        rotations=np.array(members),
        rows=np.array(rows),
        cols=np.array(cols),
        shape=(h, w),
        grid=torch.stack(crops).contiguous(),
    )


def evaluation_plan(
    camera: OrthographicCamera,
    bin_geometry: BinGeometry,
    angles: np.ndarray,
    widths_m: tuple[float | None, ...],
    resample_factor: int = 1,
    margin_m: float = MASK_MARGIN_M,
    group_size: int = GROUP_SIZE,
) -> EvaluationPlan:
    """The output grid, the bin mask and the canvas crops to evaluate for one camera and bin.

    ``camera`` is at the network's pixel size; ``widths_m`` has one entry per network output,
    the opening of a grasp primitive or None (a shift: closed fingers). Rotations are grouped
    in order of |alpha| (a centred bin's rectangles are symmetric in alpha); a group's
    rectangle is the largest of its members, each placed over its own bounding box of the mask.
    """
    side = canvas_size_px(bin_geometry, camera.pixel_size_m)
    n = output_size(side)
    x, y = output_poses(camera, angles, side)
    mask = np.asarray(bin_geometry.contains_xy(x, y, margin_m))
    if not mask.any():
        raise ControllerError(
            f"no output pose lies inside the bin {bin_geometry} with a {margin_m} m margin"
        )
    full_grid = sampling_grid(camera, np.zeros((len(angles), 2)), angles, side, side)
    boxes = {}
    for r in range(len(angles)):
        rows, cols = np.flatnonzero(mask[r].any(axis=1)), np.flatnonzero(mask[r].any(axis=0))
        if rows.size:
            boxes[r] = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
    order = [int(r) for r in np.argsort(np.abs(angles), kind="stable") if r in boxes]
    groups = [
        _group(order[k : k + group_size], boxes, full_grid, n)
        for k in range(0, len(order), group_size)
    ]
    a = angles[:, None, None]
    valid = np.stack(
        [mask if w is None else mask & jaws_inside_bin(x, y, a, w, bin_geometry) for w in widths_m],
        axis=1,
    )
    return EvaluationPlan(
        camera=camera,
        resample_factor=resample_factor,
        angles=angles,
        side_px=side,
        x=x,
        y=y,
        mask=mask,
        valid=valid,
        groups=tuple(groups),
        heatmap_grid=_heatmap_grid(camera, angles, side),
    )


# --- results ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Inference:
    """The estimated rewards of every action for one image (section 5.1.2)."""

    rewards: np.ndarray
    """(R, P, H', W') float32 grasp probabilities; 0 outside the evaluated rectangles."""
    plan: EvaluationPlan
    timings_ms: dict[str, float]
    """preprocess, rotate, network, postprocess, total."""
    excluded: np.ndarray | None = None
    """(R, P, H', W') bool: actions ruled out after inference (:mod:`pipeline.repeat_guard`),
    or None."""

    @property
    def x(self) -> np.ndarray:
        """(R, H', W') bin-frame x of each output, metres."""
        return self.plan.x

    @property
    def y(self) -> np.ndarray:
        return self.plan.y

    @property
    def mask(self) -> np.ndarray:
        """(R, H', W') bool: the outputs whose window centre is inside the bin."""
        return self.plan.mask

    @property
    def valid(self) -> np.ndarray:
        """(R, P, H', W') bool: the actions that may be selected (mask and jaw clearance,
        less the excluded ones)."""
        if self.excluded is None:
            return self.plan.valid
        return self.plan.valid & ~self.excluded

    @property
    def angles(self) -> np.ndarray:
        return self.plan.angles


@dataclass(frozen=True)
class Decision:
    """The selected action, with its estimated reward and how long it took."""

    primitive_index: int
    """Output channel of the network (grasp primitives first, then shifts)."""
    primitive: str
    kind: str
    """``"grasp"`` or ``"shift"``."""
    gripper_width_m: float
    """Pre-shaped width of a grasp; 0 for a shift (closed fingers)."""
    rotation_index: int
    output_index: tuple[int, int]
    """(i, j) in the rotation's output grid."""
    pose: Pose
    """(x, y, z, a) in the bin frame; a grasp's z from the depth image (section 5.1.1), a
    shift's ``SHIFT_HEIGHT_M`` (its guarded approach stops on whatever is in the way)."""
    pixel: tuple[float, float]
    """(u, v) of (x, y) in the input camera."""
    estimated_reward: float
    heatmap: np.ndarray
    """(H', W') mean reward over rotations and the chosen kind's primitives (Fig. 5.2) on the
    unrotated output grid (``output_poses(camera, [0], side)``), over valid outputs only."""
    timings_ms: dict[str, float]
    """The inference steps, then select, height, heatmap and the end-to-end total."""


def _ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


# --- the controller -----------------------------------------------------------------------


def _check_manifest(manifest: ModelManifest, semantic: bool = False) -> None:
    """Raise unless the controller can run the model; ``semantic``: a semantic grasping model
    (grasp and object primitives, section 5.5) is expected instead of a grasp (+shift) one."""
    if manifest.network == SEMANTIC_NETWORK and not semantic:
        raise ArtifactError(
            f"a {SEMANTIC_NETWORK!r} network needs an object image: use "
            "pipeline.semantic.SemanticController"
        )
    if semantic and manifest.network != SEMANTIC_NETWORK:
        raise ArtifactError(
            f"semantic grasping needs a {SEMANTIC_NETWORK!r} network, the model is a "
            f"{manifest.network!r} one"
        )
    channels = tuple(manifest.input_channels)
    if channels not in (CHANNELS_RGBD, CHANNELS_RGBD[:1]):
        raise ArtifactError(f"unsupported input channels {channels}; expected {CHANNELS_RGBD}")
    if manifest.network_args.get("in_channels", len(channels)) != len(channels):
        raise ArtifactError(f"network_args {manifest.network_args} disagree with {channels}")
    if num_outputs(manifest.network_args) != len(manifest.primitives):
        raise ArtifactError("the network's outputs disagree with the primitives listed")
    if manifest.window_px != WINDOW_PX or manifest.stride != STRIDE:
        raise ArtifactError(
            f"the controller's geometry is a {WINDOW_PX} px window at stride {STRIDE}, the "
            f"model has {manifest.window_px} px at stride {manifest.stride}"
        )
    if not math.isclose(manifest.rotation_limit_rad, ROTATION_LIMIT_RAD):
        raise ArtifactError(
            f"rotation limit {manifest.rotation_limit_rad} rad differs from {ROTATION_LIMIT_RAD}"
        )
    for primitive in manifest.primitives:
        grasp = primitive.kind == "grasp" and primitive.gripper_width_m is not None
        shift = primitive.kind == "shift" and primitive.shift_direction in SHIFT_DIRECTIONS
        target = semantic and primitive.kind == "object" and primitive.gripper_width_m is not None
        if not (grasp or shift or target):
            raise ArtifactError(f"the controller cannot run primitive {primitive}")
    if not any(p.kind == "grasp" for p in manifest.primitives):
        raise ArtifactError("the model has no grasp primitive")


def _check_images(
    depth: np.ndarray, color: np.ndarray | None, camera: OrthographicCamera, needs_color: bool
) -> None:
    if not isinstance(camera, OrthographicCamera):
        raise ControllerError(f"the camera must be an OrthographicCamera, got {type(camera)}")
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise ControllerError(f"depth must be an (H, W) array, got {np.shape(depth)}")
    if depth.dtype != np.float32:
        raise ControllerError(f"depth must be float32 metres, got {depth.dtype}")
    if depth.shape != (camera.height_px, camera.width_px):
        raise ControllerError(
            f"depth of shape {depth.shape} does not match the camera's "
            f"({camera.height_px}, {camera.width_px})"
        )
    if needs_color and color is None:
        raise ControllerError("the model takes RGB-D input (4 channels) but no colour was given")
    if color is not None and (
        not isinstance(color, np.ndarray)
        or color.shape != (*depth.shape, 3)
        or color.dtype != np.uint8
    ):
        raise ControllerError(
            f"colour must be {(*depth.shape, 3)} uint8, got {np.shape(color)} "
            f"{getattr(color, 'dtype', type(color))}"
        )
    valid = float(np.isfinite(depth).mean())
    if valid == 0:
        raise ControllerError("the depth image has no valid pixel (all NaN or infinite)")
    if valid < MIN_VALID_DEPTH_FRACTION:
        raise ControllerError(
            f"only {valid:.0%} of the depth image is valid (at least "
            f"{MIN_VALID_DEPTH_FRACTION:.0%} needed): is the camera working?"
        )


class GraspController:
    """Planar actions with a model folder: :meth:`infer` then :meth:`select` (section 5.1).

    A grasp model has grasp primitives only; a combined model (section 5.4.2) has grasp and
    shift primitives, and :meth:`select` picks among the primitives of one ``kind``.
    """

    semantic = False
    """Whether the controller runs a semantic grasping model (a subclass feeds the embedding)."""

    def __init__(
        self,
        manifest: ModelManifest,
        backend: Backend,
        backend_name: str,
        mask_margin_m: float = MASK_MARGIN_M,
        height_rule: str = DEFAULT_HEIGHT_RULE,
    ) -> None:
        _check_manifest(manifest, self.semantic)
        if height_rule not in HEIGHT_RULES:
            raise ControllerError(f"unknown height rule {height_rule!r}; known: {HEIGHT_RULES}")
        self.manifest = manifest
        self.backend = backend
        self.backend_name = backend_name
        self.mask_margin_m = mask_margin_m
        self.height_rule = height_rule
        """How a grasp's z is read from the depth image (:data:`HEIGHT_RULES`)."""
        self.angles = rotation_angles(manifest.num_rotations)
        self._plans: dict[tuple[OrthographicCamera, BinGeometry], EvaluationPlan] = {}

    @classmethod
    def from_folder(
        cls,
        folder: Path,
        backend: str = DEFAULT_BACKEND,
        num_threads: int | None = None,
        mask_margin_m: float = MASK_MARGIN_M,
        height_rule: str = DEFAULT_HEIGHT_RULE,
    ) -> GraspController:
        """Load a model folder; ``num_threads`` (if given) sets PyTorch's and ONNX Runtime's;
        ``backend`` is a name of :data:`BACKEND_CHOICES` (``"auto"``: :func:`resolve_backend`);
        ``height_rule`` one of :data:`pipeline.grasp_height.HEIGHT_RULES`."""
        backend = resolve_backend(backend, folder)
        manifest = load_manifest(folder)
        if num_threads is not None:
            torch.set_num_threads(num_threads)
        engine = BACKENDS[backend](Path(folder), manifest, num_threads)
        return cls(manifest, engine, backend, mask_margin_m, height_rule)

    @property
    def needs_color(self) -> bool:
        return len(self.manifest.input_channels) > 1

    def primitive_indices(self, kind: str | None = None) -> np.ndarray:
        """Output channels of the primitives of ``kind`` (``None``: every primitive)."""
        indices = [
            k for k, p in enumerate(self.manifest.primitives) if kind is None or p.kind == kind
        ]
        return np.array(indices, dtype=np.int64)

    @property
    def has_shift(self) -> bool:
        return self.primitive_indices("shift").size > 0

    def max_reward(self, inference: Inference, kind: str | None = None) -> float:
        """Highest estimated reward of ``kind`` over the valid outputs: the maximum grasp
        probability of the bin for ``"grasp"`` (section 5.4.1), 0 without such primitives."""
        channels = self.primitive_indices(kind)
        if channels.size == 0:
            return 0.0
        values = inference.rewards[:, channels]  # (R, K, H', W')
        valid = inference.valid[:, channels]
        return float(values[valid].max()) if valid.any() else 0.0

    def plan(self, camera: OrthographicCamera, bin_geometry: BinGeometry) -> EvaluationPlan:
        """The (cached) evaluation plan for images of ``camera`` looking at ``bin_geometry``."""
        key = (camera, bin_geometry)
        if key not in self._plans:
            trained = self.manifest.bin_size_m
            given = (bin_geometry.length_m, bin_geometry.width_m, bin_geometry.depth_m)
            if not np.allclose(trained, given, atol=1e-4):
                warnings.warn(
                    f"the model was trained for a {trained} m bin, used on a {given} m bin",
                    stacklevel=2,
                )
            factor = self.manifest.pixel_size_m / camera.pixel_size_m
            k = round(factor)
            if k < 1 or not math.isclose(factor, k, rel_tol=1e-6):
                raise ControllerError(
                    f"camera pixel size {camera.pixel_size_m * 1e3:.4g} mm does not match the "
                    f"model's {self.manifest.pixel_size_m * 1e3:.4g} mm and the ratio "
                    f"{factor:.4g} is not an integer >= 1 to downsample by"
                )
            if camera.width_px % k or camera.height_px % k:
                raise ControllerError(
                    f"a {camera.width_px} x {camera.height_px} image cannot be downsampled by "
                    f"{k} exactly"
                )
            network_camera = camera.resized(self.manifest.pixel_size_m) if k > 1 else camera
            if len(self._plans) >= PLAN_CACHE_SIZE:
                self._plans.pop(next(iter(self._plans)))
            widths = tuple(p.gripper_width_m for p in self.manifest.primitives)
            self._plans[key] = evaluation_plan(
                network_camera, bin_geometry, self.angles, widths, k, self.mask_margin_m
            )
        return self._plans[key]

    def infer(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> Inference:
        """Rewards of every action for one top-down image.

        depth: (H, W) float32 metres along the view axis (NaN = missing); color: (H, W, 3)
        uint8 RGB or None (depth-only models); camera: the image's orthographic camera, at the
        model's pixel size or an integer multiple finer (then area-downsampled like the tuples,
        :func:`pipeline.convert.resample_depth`). Returns rewards (R, P, H', W').
        """
        start = time.perf_counter()
        plan = self.plan(camera, bin_geometry)
        source = self.network_image(depth, color, camera, bin_geometry)[None]  # (1, C, H, W)
        timings = {"preprocess": _ms(start)}

        step = time.perf_counter()
        canvases = [
            _sample(source.expand(len(g.rotations), -1, -1, -1), g.grid) for g in plan.groups
        ]  # each (G, C, (h-1)*2+32, (w-1)*2+32)
        timings["rotate"] = _ms(step)

        step = time.perf_counter()
        logits = [self._network(c) for c in canvases]  # each (G, P, h, w)
        timings["network"] = _ms(step)

        step = time.perf_counter()
        n = plan.output_px
        rewards = np.zeros((len(plan.angles), len(self.manifest.primitives), n, n), np.float32)
        for group, group_logits in zip(plan.groups, logits, strict=True):
            h, w = group.shape
            probabilities = torch.sigmoid(group_logits).numpy()
            for k, (r, i, j) in enumerate(
                zip(group.rotations, group.rows, group.cols, strict=True)
            ):
                rewards[r, :, i : i + h, j : j + w] = probabilities[k]
        timings["postprocess"] = _ms(step)
        timings["total"] = _ms(start)
        return Inference(rewards, plan, timings)

    def _network(self, canvases: torch.Tensor) -> torch.Tensor:
        """(G, C, h', w') canvases -> (G, P, h, w) logits; a conditioned controller adds inputs."""
        return self.backend(canvases)

    def network_image(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> torch.Tensor:
        """The checked, resampled (C, H, W) network input of one image (see :meth:`infer`)."""
        _check_images(depth, color, camera, self.needs_color)
        plan = self.plan(camera, bin_geometry)
        color = color if self.needs_color else None
        if plan.resample_factor > 1:
            size = (plan.camera.width_px, plan.camera.height_px)
            depth = resample_depth(depth, size)
            color = resample_color(color, size) if color is not None else None
        image = network_input(depth, color, plan.camera)  # (C, H, W)
        if self.manifest.height_scale_m != HEIGHT_SCALE_M:
            image[0] *= HEIGHT_SCALE_M / self.manifest.height_scale_m
        return torch.from_numpy(image)

    def heatmap(
        self, inference: Inference, kind: str | None = None, reduce: str = "mean"
    ) -> np.ndarray:
        """(H', W') reward on the unrotated output grid over rotations and the primitives of
        ``kind`` (``None``: all): their mean (Fig. 5.2) or, with ``reduce="max"``, their
        maximum (Fig. 5.28). Only valid outputs count; 0 where there is none."""
        if reduce not in ("mean", "max"):
            raise ValueError(f"reduce must be 'mean' or 'max', got {reduce!r}")
        plan = inference.plan
        mask = torch.from_numpy(plan.mask[:, None].astype(np.float32))  # (R, 1, n, n)
        channels = torch.from_numpy(self.primitive_indices(kind))
        rewards = torch.from_numpy(inference.rewards)[:, channels]
        pooled = rewards.mean(dim=1, keepdim=True) if reduce == "mean" else rewards.amax(1, True)
        stacked = torch.cat([pooled * mask, mask], dim=1)  # (R, 2, n, n)
        rotated_back = torch.nn.functional.grid_sample(
            stacked, plan.heatmap_grid, mode="bilinear", padding_mode="zeros", align_corners=True
        )  # (R, 2, n, n)
        if reduce == "max":
            # Each rotation's mean over its valid outputs at the cell, then the maximum.
            covered = rotated_back[:, 1] > 1e-6
            value = rotated_back[:, 0] / rotated_back[:, 1].clamp(min=1e-6)
            return torch.where(covered, value, 0.0).amax(dim=0).numpy()
        total, weight = rotated_back.sum(dim=0).numpy()
        heat = np.zeros_like(total)
        np.divide(total, weight, out=heat, where=weight > 1e-6)
        return heat

    def select(
        self,
        inference: Inference,
        strategy: Strategy | str,
        rng: np.random.Generator,
        depth: np.ndarray,
        camera: OrthographicCamera,
        kind: str = "grasp",
        invert: bool = False,
    ) -> Decision:
        """Choose one valid action of ``kind`` by ``strategy`` (section 3.7), complete its pose.

        depth and camera are the images given to :meth:`infer` (any pixel size): a grasp's z
        is read from them by :func:`pipeline.grasp_height.action_height` for the chosen width
        with the controller's ``height_rule``.
        ``invert`` selects on 1 - reward instead (the shift exploration that lowers the grasp
        probability, section 5.4.1); the decision still reports the estimated reward.
        """
        start = time.perf_counter()
        strategy = parse_strategy(strategy)
        channels = self.primitive_indices(kind)
        if channels.size == 0:
            raise ControllerError(f"the model has no {kind} primitive")
        rewards = inference.rewards[:, channels]  # (R, K, H', W')
        valid = inference.valid[:, channels]
        index = strategy.choose(1.0 - rewards if invert else rewards, valid, rng)
        r, k, i, j = (int(v) for v in np.unravel_index(index, rewards.shape))
        p = int(channels[k])
        timings = dict(inference.timings_ms)
        timings["select"] = _ms(start)

        step = time.perf_counter()
        primitive = self.manifest.primitives[p]
        x, y = float(inference.x[r, i, j]), float(inference.y[r, i, j])
        angle = float(inference.angles[r])
        if primitive.kind == "grasp":
            width = float(primitive.gripper_width_m)
            z = action_height(depth, camera, x, y, angle, width, rule=self.height_rule)
        else:
            width, z = 0.0, SHIFT_HEIGHT_M
        u, v = camera.xy_to_pixel(x, y)
        timings["height"] = _ms(step)

        step = time.perf_counter()
        heatmap = self.heatmap(inference, kind)
        timings["heatmap"] = _ms(step)
        timings["total"] = inference.timings_ms["total"] + _ms(start)
        return Decision(
            primitive_index=p,
            primitive=primitive.name,
            kind=primitive.kind,
            gripper_width_m=width,
            rotation_index=r,
            output_index=(i, j),
            pose=Pose(x, y, z, angle),
            pixel=(float(u), float(v)),
            estimated_reward=float(rewards[r, k, i, j]),
            heatmap=heatmap,
            timings_ms=timings,
        )

    def warm_up(self, camera: OrthographicCamera, bin_geometry: BinGeometry, runs: int = 3) -> None:
        """Build the plan and let the backend trace and optimise for its shapes (a flat scene)."""
        depth = np.full((camera.height_px, camera.width_px), camera.height_m, np.float32)
        color = np.zeros((*depth.shape, 3), np.uint8) if self.needs_color else None
        for _ in range(runs):
            self.infer(depth, color, camera, bin_geometry)
