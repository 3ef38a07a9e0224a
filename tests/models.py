"""Model folders for tests: untrained networks with complete manifests (grasp, grasp+shift,
semantic grasping with its object network, the 6-DoF actor-critic)."""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import replace
from pathlib import Path

import torch
from torch import nn

from pipeline.artifacts import (
    MANIFEST_FILE,
    WEIGHTS_FILE,
    ModelManifest,
    PrimitiveInfo,
    save_artifact,
)
from pipeline.export import export_onnx
from pipeline.geometry import (
    GRASP_WIDTHS_M,
    NETWORK_PIXEL_SIZE_M,
    SHIFT_BIN_INNER_M,
    SHIFT_DIRECTIONS,
)
from pipeline.networks import (
    ACTOR_CRITIC_NETWORK,
    EMBEDDING_DIM,
    ActorCriticFCN,
    GraspFCN,
    ObjectNet,
    SemanticGraspFCN,
)
from pipeline.object_image import OBJECT_IMAGE_PX, OBJECT_PIXEL_SIZE_M
from pipeline.training.config import TrainShiftConfig
from pipeline.training.shift import combine, combined_manifest
from pipeline.windows import CHANNELS_RGBD


def grasp_manifest(in_channels: int = 4) -> ModelManifest:
    """A complete manifest of the planar grasp network (section 5.1.2) for tests."""
    return ModelManifest(
        network="grasp",
        network_args={"in_channels": in_channels, "num_primitives": len(GRASP_WIDTHS_M)},
        input_channels=CHANNELS_RGBD[:in_channels],
        pixel_size_m=NETWORK_PIXEL_SIZE_M,
        height_scale_m=0.1,
        window_px=32,
        stride=2,
        num_rotations=20,
        rotation_limit_rad=1.484,
        primitives=tuple(
            PrimitiveInfo(f"grasp_{i}", "grasp", w) for i, w in enumerate(GRASP_WIDTHS_M)
        ),
        bin_size_m=(0.25, 0.15, 0.09),
        training_data_hash="test",
        code_revision="test",
    )


def _with_batch_norm_statistics(model: nn.Module) -> nn.Module:
    """``model`` in eval mode, its batch norms given non-trivial running statistics."""
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, nn.BatchNorm2d):
                module.running_mean.uniform_(-0.3, 0.3)
                module.running_var.uniform_(0.3, 2.0)
                module.weight.uniform_(0.5, 2.0)
                module.bias.uniform_(-0.2, 0.2)
    return model.eval()


def _with_calibrated_batch_norm(model: nn.Module, channels_px: tuple[int, int]) -> nn.Module:
    """``model`` in eval mode, its batch norms holding the statistics of random images, so
    that a deep untrained network (:class:`ObjectNet`) still tells its inputs apart."""
    for module in model.modules():
        if isinstance(module, nn.BatchNorm2d):
            module.momentum = None  # a cumulative average over the calibration batch
    channels, px = channels_px
    model.train()
    with torch.no_grad():
        model(torch.rand(16, channels, px, px))
    return model.eval()


def untrained_network(
    in_channels: int = 4, seed: int = 0, num_primitives: int = len(GRASP_WIDTHS_M)
) -> GraspFCN:
    """A fresh GraspFCN in eval mode whose batch norms have non-trivial running statistics."""
    torch.manual_seed(seed)
    return _with_batch_norm_statistics(
        GraspFCN(in_channels=in_channels, num_primitives=num_primitives)
    )


def write_model_folder(
    folder: Path, in_channels: int = 4, seed: int = 0, onnx: bool = False
) -> ModelManifest:
    """An untrained model folder as ``train_grasp`` writes it (``onnx``: as export writes it)."""
    model = untrained_network(in_channels, seed)
    return save_artifact(
        folder, model, grasp_manifest(in_channels), onnx_writer=export_onnx if onnx else None
    )


def write_actor_critic_folder(
    folder: Path, seed: int = 0, bc_weight: float = 0.0, onnx: bool = False
) -> ModelManifest:
    """An untrained actor-critic folder (section 5.3) as ``train_actor_critic`` writes it, its
    actor trained for ``bc_weight`` (``onnx``: as exported)."""
    torch.manual_seed(seed)
    model = _with_batch_norm_statistics(ActorCriticFCN(in_channels=4))
    base = grasp_manifest()
    manifest = replace(
        base,
        network=ACTOR_CRITIC_NETWORK,
        network_args={**base.network_args, "num_hypotheses": model.num_hypotheses},
        training={"bc_weight": bc_weight},
    )
    return save_artifact(folder, model, manifest, onnx_writer=export_onnx if onnx else None)


def write_combined_model_folder(
    folder: Path, in_channels: int = 4, seed: int = 0, onnx: bool = False
) -> ModelManifest:
    """An untrained grasp+shift folder as ``train_shift`` writes it (``onnx``: as exported)."""
    grasp = untrained_network(in_channels, seed)
    shift = untrained_network(in_channels, seed + 1, num_primitives=len(SHIFT_DIRECTIONS))
    manifest = combined_manifest(
        grasp_manifest(in_channels),
        TrainShiftConfig(bin_size_m=SHIFT_BIN_INNER_M),
        NETWORK_PIXEL_SIZE_M,
        "test",
        {},
    )
    return save_artifact(
        folder, combine(grasp, shift), manifest, onnx_writer=export_onnx if onnx else None
    )


def semantic_manifest(embedding_dim: int = EMBEDDING_DIM) -> ModelManifest:
    """The semantic grasping network's manifest (section 5.5.2): the grasp primitives, then one
    object primitive of the same width per grasp primitive."""
    base = grasp_manifest()
    objects = tuple(
        PrimitiveInfo(f"object_{p.name}", "object", p.gripper_width_m) for p in base.primitives
    )
    return replace(
        base,
        network="semantic_grasp",
        network_args={**base.network_args, "embedding_dim": embedding_dim},
        primitives=base.primitives + objects,
    )


def object_manifest(embedding_dim: int = EMBEDDING_DIM) -> ModelManifest:
    """The object network's manifest: 64 x 64 RGB object images -> embeddings."""
    return replace(
        grasp_manifest(),
        network="object_embedding",
        network_args={"in_channels": 3, "embedding_dim": embedding_dim},
        input_channels=("red", "green", "blue"),
        pixel_size_m=OBJECT_PIXEL_SIZE_M,
        window_px=OBJECT_IMAGE_PX,
        stride=1,
        num_rotations=1,
        rotation_limit_rad=0.0,
        primitives=(),
    )


def _export_onnx(
    model: nn.Module, path: Path, inputs: dict[str, tuple[torch.Tensor, dict]], output: str
) -> None:
    """torch.onnx.export (dynamo) of ``model(*examples)``; ``inputs``: ONNX input name ->
    (example, dynamic dimensions), in the order of the forward arguments."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", r"`isinstance\(treespec, LeafSpec\)`", FutureWarning)
        # inputs that share the batch dimension: the exporter names it once, and says so
        warnings.filterwarnings("ignore", "# The axis name: batch will not be used", UserWarning)
        torch.onnx.export(
            model,
            tuple(example for example, _ in inputs.values()),
            str(path),
            input_names=list(inputs),
            output_names=[output],
            dynamic_shapes=tuple(dims for _, dims in inputs.values()),
            dynamo=True,
            external_data=False,
            verbose=False,
        )


def _export_semantic_onnx(model: SemanticGraspFCN, path: Path) -> None:
    """ "image" (B, C, H, W) and "embedding" (B, E) -> "logits" (B, 2P, H', W')."""
    batch = torch.export.Dim("batch")
    image_dims = {
        0: batch,
        2: torch.export.Dim("height", min=32),
        3: torch.export.Dim("width", min=32),
    }
    inputs = {
        "image": (torch.zeros(2, model.in_channels, 64, 64), image_dims),
        "embedding": (torch.zeros(2, model.embedding_dim), {0: batch}),
    }
    _export_onnx(model, path, inputs, "logits")


def _export_object_onnx(model: ObjectNet, path: Path) -> None:
    """ "object_image" (B, 3, 64, 64) -> "embedding" (B, E)."""
    example = torch.zeros(2, 3, OBJECT_IMAGE_PX, OBJECT_IMAGE_PX)
    _export_onnx(
        model, path, {"object_image": (example, {0: torch.export.Dim("batch")})}, "embedding"
    )


def write_semantic_model_folder(
    folder: Path, seed: int = 0, onnx: bool = False, embedding_dim: int = EMBEDDING_DIM
) -> tuple[ModelManifest, ModelManifest]:
    """An untrained semantic grasping folder with its object network in ``folder/object``.

    Returns the (semantic, object) manifests as written; ``onnx``: with ``model.onnx`` files.
    """
    torch.manual_seed(seed)
    semantic = _with_batch_norm_statistics(SemanticGraspFCN(4, len(GRASP_WIDTHS_M), embedding_dim))
    embedder = _with_calibrated_batch_norm(ObjectNet(3, embedding_dim), (3, OBJECT_IMAGE_PX))
    with torch.no_grad():
        embedder.embed.weight.mul_(20.0)  # embeddings of different images differ by O(1)
    folder = Path(folder)
    written = save_artifact(
        folder,
        semantic,
        semantic_manifest(embedding_dim),
        onnx_writer=_export_semantic_onnx if onnx else None,
    )
    written_object = save_artifact(
        folder / "object",
        embedder,
        object_manifest(embedding_dim),
        onnx_writer=_export_object_onnx if onnx else None,
    )
    return written, written_object


class _TouchOnLoad:
    """Unpickling this creates ``path``: stands in for a weights file that runs code."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.touch, (self.path,))


def poison_weights(folder: Path, marker: Path) -> None:
    torch.save({"head.weight": _TouchOnLoad(marker)}, folder / WEIGHTS_FILE)


def edit_manifest(folder: Path, edit) -> None:
    """Rewrite ``folder``'s manifest.json as ``edit(raw JSON value)`` returns it."""
    path = Path(folder) / MANIFEST_FILE
    path.write_text(json.dumps(edit(json.loads(path.read_text()))))


def rehash(folder: Path) -> None:
    """List the SHA-256 of the files now in ``folder`` in its manifest, as someone who swaps a
    model file and edits the manifest to match would."""

    def hashes(raw: dict) -> dict:
        listed = raw["file_sha256"]
        files = {n: hashlib.sha256((Path(folder) / n).read_bytes()).hexdigest() for n in listed}
        return {**raw, "file_sha256": files}

    edit_manifest(folder, hashes)
