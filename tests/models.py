"""Model folders for tests: untrained networks with complete manifests (grasp, grasp+shift,
semantic grasping with its object network, the 6-DoF actor-critic)."""

from __future__ import annotations

import hashlib
import json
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
from pipeline.export.graphs import export_object_onnx, export_semantic_onnx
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
from pipeline.tasks.shift.training import combine, combined_manifest
from pipeline.training.config import TrainShiftConfig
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
        onnx_writer=export_semantic_onnx if onnx else None,
    )
    written_object = save_artifact(
        folder / "object",
        embedder,
        object_manifest(embedding_dim),
        onnx_writer=export_object_onnx if onnx else None,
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
