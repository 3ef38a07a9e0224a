"""Inference backends every controller shares: one network call on float32 canvases.

All backends are fed the same float32 canvases (:data:`Backend`); ``"auto"`` (the default,
:func:`resolve_backend`) picks ``"torch-bf16"`` on a CPU with native bf16, else ``"onnx-int8"``
where the folder has ``model_int8.onnx``, else ``"onnx"`` where it has ``model.onnx``, else
``"torch"``:

* ``"onnx"`` -- ONNX Runtime, fp32, the exported ``model.onnx`` (sessions from
  :func:`onnx_session`, also used by the pick-and-place graphs of
  :mod:`pipeline.tasks.place.controller`).
* ``"onnx-int8"`` -- ONNX Runtime on ``model_int8.onnx``: int8 weights and activations,
  calibrated on logged scenes and kept only where its decisions agree with fp32's
  (:mod:`pipeline.quantize`; grasp and grasp/shift FCNs exported with ``--calibration``).
* ``"torch"`` -- the PyTorch network in eval mode, fp32, exactly as trained.
* ``"torch-bf16"`` -- batch norm folded into the convolutions (:func:`fold_batch_norm`),
  weights and activations in bfloat16, channels-last, ``torch.jit`` trace + freeze per input
  shape, run under the oneDNN Graph fuser. ~10-14 ms end to end on 2 cores with
  AVX512-BF16/AMX (fp32: ~50-60 ms); on a CPU without native bf16 it is emulated and about 9x
  slower than fp32 (735 against 82 ms measured on an AVX2-only EPYC). bf16 keeps ~3
  significant digits: rewards differ from fp32 by up to ~1e-2 when the logits spread like a
  trained network's, so Top(1) may pick another of near-equal candidates
  (``benchmarks/controller_latency.py`` prints the difference for a given model).

A semantic grasping model (section 5.5) takes the object embedding as a second input: every
backend passes inputs after the canvases through to the network.
"""

from __future__ import annotations

import copy
import functools
import warnings
from collections.abc import Callable
from pathlib import Path

import onnxruntime as ort
import torch
from torch import nn

from pipeline.artifacts import (
    INT8_ONNX_FILE,
    ONNX_FILE,
    ArtifactError,
    ModelManifest,
    load_torch_model,
    network_arguments,
    read_model_file,
)
from pipeline.cpu import native_bf16
from pipeline.networks import (
    ACTOR_CRITIC_NETWORK,
    ActorCriticFCN,
    SemanticGraspFCN,
    actor_critic_channels,
)
from pipeline.object_image import OBJECT_NETWORK, SEMANTIC_NETWORK

AUTO_BACKEND = "auto"
DEFAULT_BACKEND = AUTO_BACKEND


def onnx_session(
    path: Path, num_threads: int | None, manifest: ModelManifest | None = None
) -> ort.InferenceSession:
    """A CPU ONNX Runtime session on ``path`` with ``num_threads`` intra-op threads (``None``:
    ONNX Runtime's default) and one inter-op thread: how every controller runs a graph.

    With ``manifest`` (that of the folder holding ``path``) the session is built from the bytes
    checked against the manifest's SHA-256 of the file. :class:`ArtifactError` naming the file
    where ONNX Runtime cannot load it."""
    path = Path(path)
    options = ort.SessionOptions()
    options.intra_op_num_threads = num_threads or 0
    options.inter_op_num_threads = 1
    model = str(path) if manifest is None else read_model_file(path.parent, manifest, path.name)
    try:
        return ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime's own classes (InvalidProtobuf, Fail, ...)
        raise ArtifactError(f"{path} is not an ONNX graph ONNX Runtime can load: {error}") from None


Shape = tuple[int | None, ...]
"""Expected sizes of a graph input or output: an int is fixed, None any (batch, image size)."""


def check_graph(
    session: ort.InferenceSession, path: Path, inputs: list[Shape], outputs: list[Shape]
) -> None:
    """Raise :class:`ArtifactError` naming ``path`` unless the graph has exactly ``inputs`` and
    ``outputs``: float32 tensors of these ranks with these fixed sizes (a fixed size may not be
    dynamic in the graph)."""
    for what, given, expected in (
        ("inputs", session.get_inputs(), inputs),
        ("outputs", session.get_outputs(), outputs),
    ):
        if len(given) != len(expected):
            raise ArtifactError(
                f"{path} has {len(given)} {what}, the manifest's network {len(expected)}"
            )
        for arg, shape in zip(given, expected, strict=True):
            sizes = tuple(d if isinstance(d, int) else None for d in arg.shape)
            fits = len(sizes) == len(shape) and all(
                e is None or d == e for d, e in zip(sizes, shape, strict=True)
            )
            if arg.type != "tensor(float)" or not fits:
                wanted = tuple("?" if e is None else e for e in shape)
                raise ArtifactError(
                    f"{path}: {what[:-1]} {arg.name!r} is {arg.type} {tuple(arg.shape)}, the "
                    f"manifest's {' x '.join(map(str, wanted))} float32 "
                    "(network, channels, primitives or embedding size differ)"
                )


def graph_shapes(manifest: ModelManifest) -> tuple[list[Shape], list[Shape]]:
    """The inputs and outputs ``model.onnx`` of ``manifest``'s network has (see
    :mod:`pipeline.export`): (B, C, H, W) image [and (B, E) embedding] -> (B, P, H', W')
    logits, for the object NN (B, 3, S, S) -> (B, E), for the actor-critic (B, C, H, W) ->
    its packed actions and logits (B, N_a (3 + 2P), H', W')."""
    args = network_arguments(manifest.network, manifest.network_args)
    c, p = len(manifest.input_channels), len(manifest.primitives)
    if manifest.network == OBJECT_NETWORK:
        size = manifest.window_px
        return [(None, c, size, size)], [(None, args["embedding_dim"])]
    image, logits = (None, c, None, None), (None, p, None, None)
    if manifest.network == SEMANTIC_NETWORK:
        return [image, (None, args["embedding_dim"])], [logits]
    if manifest.network in ("grasp", "grasp_shift"):
        return [image], [logits]
    if manifest.network == ACTOR_CRITIC_NETWORK:
        packed = actor_critic_channels(args["num_hypotheses"], args["num_primitives"])
        return [image], [(None, packed, None, None)]
    raise ArtifactError(f"the {manifest.network!r} network has no {ONNX_FILE}")


class ConcatOutputs(nn.Module):
    """Runs each branch on the same input and concatenates their outputs along channels."""

    def __init__(self, branches: list[nn.Module]) -> None:
        super().__init__()
        self.branches = nn.ModuleList(branches)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return torch.cat([branch(image) for branch in self.branches], dim=1)


def fold_batch_norm(model: nn.Module) -> nn.Module:
    """A network in eval mode -> an equivalent one with each BatchNorm folded into its conv.

    BN(conv(x)) = conv'(x) with w' = w * g / sqrt(v + eps), b' = (b - m) * g / sqrt(v + eps) + beta.
    Dropout is the identity at inference and is dropped. A :class:`~pipeline.networks.GraspFCN`
    becomes a Sequential; a network of branches (:class:`~pipeline.networks.GraspShiftFCN`) is
    folded branch by branch; in a :class:`~pipeline.networks.SemanticGraspFCN` the grasp trunk
    is folded and the 1 x 1 object head (no batch norm) kept, so the result still takes
    (image, embedding); in an :class:`~pipeline.networks.ActorCriticFCN` the shared base is
    folded and the actor and critic heads (no batch norm) kept.
    """
    if hasattr(model, "branches"):
        return ConcatOutputs([fold_batch_norm(b) for b in model.branches]).eval()
    if isinstance(model, SemanticGraspFCN):
        folded = copy.deepcopy(model)
        folded.grasp.features = fold_batch_norm(model.grasp)[:-1]  # without the grasp head
        return folded.eval().requires_grad_(False)
    if isinstance(model, ActorCriticFCN):
        folded = copy.deepcopy(model)
        folded.base = nn.Sequential(*_folded_layers(model.base))
        return folded.eval().requires_grad_(False)
    layers = [*_folded_layers(model.features), model.head]
    return nn.Sequential(*layers).eval().requires_grad_(False)


def _folded_layers(sequence: nn.Sequential) -> list[nn.Module]:
    """The layers of ``sequence`` with each Conv2d + BatchNorm2d pair as one Conv2d."""
    layers: list[nn.Module] = []
    modules = list(sequence)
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
    return layers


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
                    # No trace check: it re-traces and re-runs the network (a first semantic
                    # decision 10.5 s against 3.5 s, emulated bf16 on 2 AVX2 cores); the
                    # backends' parity tests hold the traced graph to the eager one instead.
                    traced = torch.jit.trace(self.module, args, check_trace=False)
                    self._traced[shape] = torch.jit.freeze(traced)
            return self._traced[shape](*args).float()


class OnnxBackend:
    """ONNX Runtime on one graph of a model folder: fp32 ``model.onnx`` or the int8
    ``model_int8.onnx`` (:mod:`pipeline.quantize`), its hash and input/output shapes checked
    against the manifest (:meth:`from_folder`)."""

    def __init__(self, session: ort.InferenceSession) -> None:
        self.session = session
        self.input_names = [i.name for i in session.get_inputs()]

    @classmethod
    def from_folder(
        cls,
        folder: Path,
        manifest: ModelManifest,
        num_threads: int | None,
        file: str = ONNX_FILE,
    ) -> OnnxBackend:
        path = Path(folder) / file
        if not path.is_file():
            raise ArtifactError(
                f"{folder} has no {file}: export it first (stages/export.py"
                + (", with --calibration" if file == INT8_ONNX_FILE else "")
                + "), or use another backend"
            )
        session = onnx_session(path, num_threads, manifest)
        check_graph(session, path, *graph_shapes(manifest))
        return cls(session)

    def __call__(self, canvases: torch.Tensor, *inputs: torch.Tensor) -> torch.Tensor:
        arrays = [x.numpy() for x in (canvases, *inputs)]
        (logits,) = self.session.run(None, dict(zip(self.input_names, arrays, strict=True)))
        return torch.from_numpy(logits)


Backend = Callable[..., torch.Tensor]
"""(B, C, H, W) float32 canvases (then any further network inputs, e.g. a (B, E) embedding)
-> (B, P, H', W') float32 logits."""

BACKENDS: dict[str, Callable[[Path, ModelManifest, int | None], Backend]] = {
    "onnx": OnnxBackend.from_folder,
    "onnx-int8": functools.partial(OnnxBackend.from_folder, file=INT8_ONNX_FILE),
    "torch": TorchBackend,
    "torch-bf16": TorchBf16Backend,
}
"""Backend name (``backend=``) -> constructor taking (folder, manifest, num_threads)."""
BACKEND_CHOICES = (AUTO_BACKEND, *BACKENDS)
"""What ``backend=`` accepts: a name of :data:`BACKENDS` or ``"auto"``."""


def resolve_backend(backend: str, folder: Path) -> str:
    """The backend name ``backend`` stands for on this machine for the model in ``folder``.

    ``"auto"``: ``"torch-bf16"`` with native bf16, else ``"onnx-int8"`` if ``folder`` has
    ``model_int8.onnx`` (written only where it agrees with fp32), else ``"onnx"`` if it has
    ``model.onnx`` (fastest in fp32), else ``"torch"``. Any other name is checked and returned.
    """
    if backend == AUTO_BACKEND:
        if native_bf16():
            return "torch-bf16"
        for name, file in (("onnx-int8", INT8_ONNX_FILE), ("onnx", ONNX_FILE)):
            if (Path(folder) / file).is_file():
                return name
        return "torch"
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKEND_CHOICES)}")
    return backend
