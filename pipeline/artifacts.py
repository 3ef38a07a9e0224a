"""The model artifact: a folder ``data/models/<net>/`` that describes and runs itself.

Contents: ``weights.pt`` (a PyTorch ``state_dict``, loaded with ``weights_only=True`` so a
file from elsewhere cannot run code), ``model.onnx`` (variable image size) and
``manifest.json`` (:class:`ModelManifest`). The controller loads only this folder. A folder
is written to a temporary sibling and renamed, so a crash never leaves half a model.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch

from pipeline.networks import NETWORKS

FORMAT_NAME = "primitive-manipulation-model"
FORMAT_VERSION = "1.0"
WEIGHTS_FILE = "weights.pt"
ONNX_FILE = "model.onnx"
GRASP_ONNX_FILE = "grasp.onnx"
"""Pick-and-place (``network`` "pick_and_place") has three ONNX graphs instead of
``model.onnx``. This one: (B, C, H, W) grasp-scene image -> (B, P + E, H', W'): grasp logits,
then z_g."""
PLACE_ONNX_FILE = "place.onnx"
"""(B, 2C, H, W) place image and goal image -> (B, 1 + E, H', W'): r_p1 logit, then z_p."""
MERGE_ONNX_FILE = "merge.onnx"
"""(N, E) embedding differences z_g - z_p -> (N,) r_p logits."""
MANIFEST_FILE = "manifest.json"


class ArtifactError(ValueError):
    """A model folder that is missing, incomplete or of another format."""


@dataclass(frozen=True)
class PrimitiveInfo:
    """One output channel of a network: primitive name, kind and its parameters."""

    name: str
    kind: str
    """``"grasp"`` or ``"shift"``."""
    gripper_width_m: float | None = None
    """Pre-shaped width of a grasp primitive."""
    shift_direction: str | None = None
    """Direction of a shift primitive in the gripper frame (``SHIFT_DIRECTIONS``)."""


@dataclass(frozen=True)
class ModelManifest:
    """What a controller needs to run a model, and what it was built from."""

    network: str
    """Key of :data:`pipeline.networks.NETWORKS`."""
    network_args: dict
    """Constructor arguments of the network class."""
    input_channels: tuple[str, ...]
    """Names of the input channels, in order (see :mod:`pipeline.windows`)."""
    pixel_size_m: float
    """Pixel size of the network input."""
    height_scale_m: float
    """The height channel is metres above the bin floor divided by this."""
    window_px: int
    stride: int
    num_rotations: int
    rotation_limit_rad: float
    primitives: tuple[PrimitiveInfo, ...]
    bin_size_m: tuple[float, float, float]
    """Inner length, width and depth of the bin the model was trained for."""
    training_data_hash: str
    code_revision: str
    metrics: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    model_id: str = ""
    """Hash of the weights, set by :func:`save_artifact`."""
    format: str = FORMAT_NAME
    format_version: str = FORMAT_VERSION

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> ModelManifest:
        raw = json.loads(text)
        if raw.get("format") != FORMAT_NAME:
            raise ArtifactError(f"not a {FORMAT_NAME} manifest (format={raw.get('format')!r})")
        if str(raw.get("format_version", "")).split(".")[0] != FORMAT_VERSION.split(".")[0]:
            raise ArtifactError(f"unsupported model format version {raw.get('format_version')}")
        raw["primitives"] = tuple(PrimitiveInfo(**p) for p in raw["primitives"])
        raw["input_channels"] = tuple(raw["input_channels"])
        raw["bin_size_m"] = tuple(raw["bin_size_m"])
        try:
            return cls(**raw)
        except TypeError as error:
            raise ArtifactError(f"bad manifest: {error}") from error


def weights_hash(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 (first 16 hex digits) over the weights' names and bytes."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        digest.update(name.encode())
        digest.update(state_dict[name].detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def build_network(manifest: ModelManifest) -> torch.nn.Module:
    if manifest.network not in NETWORKS:
        raise ArtifactError(f"unknown network {manifest.network!r} in manifest")
    return NETWORKS[manifest.network](**manifest.network_args)


def save_artifact(
    folder: Path,
    model: torch.nn.Module,
    manifest: ModelManifest,
    onnx_writer=None,
) -> ModelManifest:
    """Write weights, manifest (with ``model_id``) and, via ``onnx_writer(model, path)``, ONNX.

    The folder is assembled next to ``folder`` and renamed into place.
    """
    folder = Path(folder)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    manifest = replace(manifest, model_id=weights_hash(state))
    tmp = folder.with_name(f".{folder.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    torch.save(state, tmp / WEIGHTS_FILE)
    if onnx_writer is not None:
        onnx_writer(model, tmp / ONNX_FILE)
    (tmp / MANIFEST_FILE).write_text(manifest.to_json())
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return manifest


def load_manifest(folder: Path) -> ModelManifest:
    folder = Path(folder)
    path = folder / MANIFEST_FILE
    if not folder.is_dir():
        raise ArtifactError(f"no model folder at {folder}")
    if not path.is_file():
        raise ArtifactError(f"{folder} has no {MANIFEST_FILE}: not a model folder")
    return ModelManifest.from_json(path.read_text())


def load_torch_model(folder: Path) -> tuple[torch.nn.Module, ModelManifest]:
    """The network in eval mode with its weights (loaded without unpickling code)."""
    manifest = load_manifest(folder)
    path = Path(folder) / WEIGHTS_FILE
    if not path.is_file():
        raise ArtifactError(f"{folder} has no {WEIGHTS_FILE}")
    model = build_network(manifest)
    model.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
    model.eval()
    return model, manifest
