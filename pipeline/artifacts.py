"""The model artifact: a folder ``data/models/<net>/`` that describes and runs itself.

Contents: ``weights.pt`` (a PyTorch ``state_dict``, loaded with ``weights_only=True`` so a
file from elsewhere cannot run code), ``model.onnx`` (variable image size; a pick-and-place
folder has :data:`PLACE_ONNX_FILES` instead) and ``manifest.json`` (:class:`ModelManifest`).
The controller loads only this folder. A folder is written to a temporary sibling and
renamed, so a crash never leaves half a model.

Loading checks the folder before anything runs, and raises :class:`ArtifactError` naming the
file (and the field): the manifest is read strictly (:func:`pipeline.config.load_config`:
every field present, typed, no unknown field; ranges and cross-field checks in
``__post_init__``), and the SHA-256 of ``weights.pt`` and of every ONNX file must be the one
the manifest lists (``file_sha256``, written by :func:`save_artifact`), whichever backend will
run. A folder written before the hashes existed (format 1.0) must be exported again.
"""

from __future__ import annotations

import hashlib
import inspect
import io
import json
import math
import os
import pickle
import re
import shutil
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch

from pipeline.config import load_config
from pipeline.geometry import SHIFT_DIRECTIONS
from pipeline.networks import NETWORKS
from pipeline.windows import CHANNELS_RGBD

FORMAT_NAME = "primitive-manipulation-model"
FORMAT_VERSION = "1.1"
"""1.1: ``file_sha256`` (the folder's files are hashed); 1.0 folders must be exported again."""
WEIGHTS_FILE = "weights.pt"
ONNX_FILE = "model.onnx"
INT8_ONNX_FILE = "model_int8.onnx"
"""The int8 twin of ``model.onnx`` (:mod:`pipeline.quantize`), in folders exported with
calibration scenes where it agrees with fp32."""
GRASP_ONNX_FILE = "grasp.onnx"
"""Pick-and-place (``network`` "pick_and_place") has three ONNX graphs instead of
``model.onnx``. This one: (B, C, H, W) grasp-scene image -> (B, P + E, H', W'): grasp logits,
then z_g."""
PLACE_ONNX_FILE = "place.onnx"
"""(B, 2C, H, W) place image and goal image -> (B, 1 + E, H', W'): r_p1 logit, then z_p."""
MERGE_ONNX_FILE = "merge.onnx"
"""(N, E) embedding differences z_g - z_p -> (N,) r_p logits."""
PLACE_ONNX_FILES = (GRASP_ONNX_FILE, PLACE_ONNX_FILE, MERGE_ONNX_FILE)
ONNX_FILES = (ONNX_FILE, INT8_ONNX_FILE, *PLACE_ONNX_FILES)
MODEL_FILES = (WEIGHTS_FILE, *ONNX_FILES)
"""The files of a model folder a backend may load: each is hashed in the manifest."""
MANIFEST_FILE = "manifest.json"
PRIMITIVE_KINDS = ("grasp", "shift", "object")
"""``"object"``: the object reward of semantic grasping (section 5.5), one per grasp width."""
_SHA256 = re.compile(r"[0-9a-f]{64}")
_MODEL_ID = re.compile(r"[0-9a-f]{16}")


class ArtifactError(ValueError):
    """A model folder that is missing, incomplete, altered or of another format."""


def _positive(value: float) -> bool:
    return math.isfinite(value) and value > 0


@dataclass(frozen=True)
class PrimitiveInfo:
    """One output channel of a network: primitive name, kind and its parameters."""

    name: str
    kind: str
    """One of :data:`PRIMITIVE_KINDS`."""
    gripper_width_m: float | None = None
    """Pre-shaped width of a grasp (or object) primitive; None for a shift."""
    shift_direction: str | None = None
    """Direction of a shift primitive in the gripper frame (``SHIFT_DIRECTIONS``); None
    otherwise."""

    def __post_init__(self) -> None:
        where = f"primitive {self.name!r}"
        if not self.name:
            raise ArtifactError("a primitive's name must not be empty")
        if self.kind not in PRIMITIVE_KINDS:
            raise ArtifactError(
                f"{where}: kind must be one of {PRIMITIVE_KINDS}, got {self.kind!r}"
            )
        if self.kind == "shift":
            if self.shift_direction not in SHIFT_DIRECTIONS:
                raise ArtifactError(
                    f"{where}: shift_direction must be one of {SHIFT_DIRECTIONS}, got "
                    f"{self.shift_direction!r}"
                )
            if self.gripper_width_m is not None:
                raise ArtifactError(f"{where}: a shift has no gripper_width_m")
            return
        if self.gripper_width_m is None or not 0 < self.gripper_width_m < 1:
            raise ArtifactError(
                f"{where}: gripper_width_m must be in (0, 1) m, got {self.gripper_width_m!r}"
            )
        if self.shift_direction is not None:
            raise ArtifactError(f"{where}: a {self.kind} primitive has no shift_direction")


def network_arguments(network: str, network_args: Mapping) -> dict:
    """Every constructor argument of ``NETWORKS[network]``: ``network_args`` and the defaults.

    :class:`ArtifactError` for an unknown network, an argument the class does not take, or a
    value that is not an integer >= 1 (every network argument is a count or a size).
    """
    if network not in NETWORKS:
        raise ArtifactError(f"network must be one of {', '.join(NETWORKS)}, got {network!r}")
    signature = inspect.signature(NETWORKS[network])
    unknown = sorted(set(network_args) - set(signature.parameters))
    if unknown:
        raise ArtifactError(
            f"network_args: {network!r} takes no {', '.join(unknown)} (it takes "
            f"{', '.join(signature.parameters)})"
        )
    for name, value in network_args.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ArtifactError(f"network_args.{name} must be an integer >= 1, got {value!r}")
    bound = signature.bind(**network_args)
    bound.apply_defaults()
    return dict(bound.arguments)


def _network_io(network: str, args: dict) -> tuple[int, int]:
    """(input channels per image, output channels listed as primitives) of a network."""
    if network == "pick_and_place":
        return args["image_channels"], args["num_grasp_primitives"]
    if network == "grasp_shift":
        return args["in_channels"], args["num_grasp_primitives"] + args["num_shift_primitives"]
    if network == "semantic_grasp":
        return args["in_channels"], 2 * args["num_primitives"]
    if network == "object_embedding":
        return args["in_channels"], 0
    return args["in_channels"], args["num_primitives"]


@dataclass(frozen=True)
class ModelManifest:
    """What a controller needs to run a model, and what it was built from."""

    network: str
    """Key of :data:`pipeline.networks.NETWORKS`."""
    network_args: dict
    """Constructor arguments of the network class (integers >= 1)."""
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
    """Hash of the weights (:func:`weights_hash`), set by :func:`save_artifact`."""
    file_sha256: dict = field(default_factory=dict)
    """File name (of :data:`MODEL_FILES`) -> SHA-256 (hex) of every model file in the folder,
    set by :func:`save_artifact` and checked by :func:`load_manifest`."""
    format: str = FORMAT_NAME
    format_version: str = FORMAT_VERSION

    def __post_init__(self) -> None:
        args = network_arguments(self.network, self.network_args)
        channels = self.input_channels
        if (
            not channels
            or len(set(channels)) != len(channels)
            or set(channels) - set(CHANNELS_RGBD)
        ):
            raise ArtifactError(
                f"input_channels must be distinct names of {CHANNELS_RGBD}, got {channels!r}"
            )
        for name in ("pixel_size_m", "height_scale_m"):
            value = getattr(self, name)
            if not (_positive(value) and value < 1):
                raise ArtifactError(f"{name} must be in (0, 1) m, got {value!r}")
        for name in ("window_px", "stride", "num_rotations"):
            if getattr(self, name) < 1:
                raise ArtifactError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not 0 <= self.rotation_limit_rad <= math.pi:
            raise ArtifactError(
                f"rotation_limit_rad must be in [0, pi], got {self.rotation_limit_rad!r}"
            )
        if not all(_positive(v) and v < 10 for v in self.bin_size_m):
            raise ArtifactError(
                f"bin_size_m must be three sizes in (0, 10) m, got {self.bin_size_m}"
            )
        names = [p.name for p in self.primitives]
        if len(set(names)) != len(names):
            raise ArtifactError(f"primitives: names must be distinct, got {names}")
        in_channels, outputs = _network_io(self.network, args)
        if in_channels != len(channels):
            raise ArtifactError(
                f"network_args: the {self.network!r} network takes {in_channels} channels, "
                f"input_channels names {len(channels)}"
            )
        if outputs != len(self.primitives):
            raise ArtifactError(
                f"primitives: the {self.network!r} network has {outputs} outputs, "
                f"{len(self.primitives)} primitives are listed"
            )
        if self.model_id and not _MODEL_ID.fullmatch(self.model_id):
            raise ArtifactError(f"model_id must be 16 hex digits, got {self.model_id!r}")
        for name, digest in self.file_sha256.items():
            if name not in MODEL_FILES:
                raise ArtifactError(f"file_sha256: {name!r} is not a model file {MODEL_FILES}")
            if not (isinstance(digest, str) and _SHA256.fullmatch(digest)):
                raise ArtifactError(f"file_sha256.{name} must be 64 hex digits, got {digest!r}")
        if self.file_sha256 and WEIGHTS_FILE not in self.file_sha256:
            raise ArtifactError(f"file_sha256 must list {WEIGHTS_FILE}")
        if self.format != FORMAT_NAME:
            raise ArtifactError(f"format must be {FORMAT_NAME!r}, got {self.format!r}")

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str, source: str = "manifest") -> ModelManifest:
        """The manifest of the JSON ``text``; :class:`ArtifactError` naming ``source`` (the
        file) and the field for anything but a complete manifest of this format."""
        try:
            raw = json.loads(text)
        except ValueError as error:
            raise ArtifactError(f"{source} is not valid JSON (truncated?): {error}") from None
        if not isinstance(raw, dict):
            raise ArtifactError(f"{source} must hold a JSON object, got {type(raw).__name__}")
        if raw.get("format") != FORMAT_NAME:
            raise ArtifactError(
                f"{source} is not a {FORMAT_NAME} manifest (format={raw.get('format')!r})"
            )
        version = raw.get("format_version")
        if not isinstance(version, str) or version.split(".")[0] != FORMAT_VERSION.split(".")[0]:
            raise ArtifactError(f"{source}: unsupported model format version {version!r}")
        if "file_sha256" not in raw:
            raise ArtifactError(
                f"{source} (format {version}) lists no file hashes: it was written before "
                f"format {FORMAT_VERSION}; re-export the model (stages/export.py, or "
                "stages/export_place.py; a trained folder: train it again)"
            )
        try:
            return load_config(cls, raw, source, kind="manifest", numbers_from_strings=False)
        except ArtifactError as error:  # a range or cross-field check
            raise ArtifactError(f"{source}: {error}") from None
        except ValueError as error:  # a missing, unknown or mistyped field, already named
            raise ArtifactError(str(error)) from None


def weights_hash(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 (first 16 hex digits) over the weights' names and bytes."""
    digest = hashlib.sha256()
    for name in sorted(state_dict):
        digest.update(name.encode())
        digest.update(state_dict[name].detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()[:16]


def build_network(manifest: ModelManifest) -> torch.nn.Module:
    return NETWORKS[manifest.network](**manifest.network_args)


def sha256_of(path: Path) -> str:
    """SHA-256 (hex) of the file at ``path``."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def save_artifact(
    folder: Path,
    model: torch.nn.Module,
    manifest: ModelManifest,
    onnx_writer: Callable[[torch.nn.Module, Path], None] | None = None,
    graphs: Mapping[str, Callable[[torch.nn.Module, Path], None]] | None = None,
) -> ModelManifest:
    """Write weights, ONNX and the manifest (with ``model_id`` and ``file_sha256``).

    ``onnx_writer(model, path)`` writes ``model.onnx``; ``graphs`` maps other ONNX file names
    (:data:`ONNX_FILES`) to such writers. The folder is assembled next to ``folder`` and
    renamed into place. Returns the manifest written.
    """
    folder = Path(folder)
    writers = dict(graphs or {})
    if onnx_writer is not None:
        writers[ONNX_FILE] = onnx_writer
    unknown = sorted(set(writers) - set(ONNX_FILES))
    if unknown:
        raise ValueError(f"not ONNX files of a model folder: {unknown} (known: {ONNX_FILES})")
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    tmp = folder.with_name(f".{folder.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    torch.save(state, tmp / WEIGHTS_FILE)
    for name, write in writers.items():
        write(model, tmp / name)
    hashes = {name: sha256_of(tmp / name) for name in (WEIGHTS_FILE, *writers)}
    manifest = replace(
        manifest, model_id=weights_hash(state), file_sha256=hashes, format_version=FORMAT_VERSION
    )
    (tmp / MANIFEST_FILE).write_text(manifest.to_json())
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)
    return manifest


def _check_files(folder: Path, manifest: ModelManifest) -> None:
    """Raise :class:`ArtifactError` unless every model file in ``folder`` is listed in the
    manifest with its SHA-256, and every listed file is there with that hash."""
    listed = manifest.file_sha256
    unlisted = [name for name in MODEL_FILES if name not in listed and (folder / name).exists()]
    if unlisted:
        raise ArtifactError(
            f"{folder / unlisted[0]} is not listed in {folder / MANIFEST_FILE} (file_sha256): "
            "a file added after export; re-export the model"
        )
    for name in listed:
        read_model_file(folder, manifest, name)


def read_model_file(folder: Path, manifest: ModelManifest, name: str) -> bytes:
    """The bytes of the model file ``name`` of ``folder``, checked against the SHA-256 that
    ``manifest`` lists; :class:`ArtifactError` naming the file otherwise."""
    path = Path(folder) / name
    if name not in manifest.file_sha256:
        raise ArtifactError(f"{path}: {folder / MANIFEST_FILE} lists no hash of {name}")
    if not path.is_file():
        raise ArtifactError(f"{folder} has no {name}, which its manifest lists")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != manifest.file_sha256[name]:
        raise ArtifactError(
            f"{path} is not the file its manifest describes (SHA-256 differs from "
            f"file_sha256.{name}): corrupt, or from another model; re-export the model"
        )
    return data


def load_manifest(folder: Path) -> ModelManifest:
    """The checked manifest of the model folder ``folder``: strictly typed and ranged, and
    every model file (:data:`MODEL_FILES`) there with the SHA-256 it lists. Raises
    :class:`ArtifactError` naming the file (and the field) otherwise."""
    folder = Path(folder)
    path = folder / MANIFEST_FILE
    if not folder.is_dir():
        raise ArtifactError(f"no model folder at {folder}")
    if not path.is_file():
        raise ArtifactError(f"{folder} has no {MANIFEST_FILE}: not a model folder")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ArtifactError(f"{path} is not a text file: {error}") from None
    manifest = ModelManifest.from_json(text, str(path))
    _check_files(folder, manifest)
    return manifest


def _state_dict(path: Path, data: bytes) -> dict[str, torch.Tensor]:
    """The ``state_dict`` in ``data`` (the bytes of ``path``), loaded without unpickling
    code; :class:`ArtifactError` for anything else (PyTorch's advice to load it unsafely is
    not passed on)."""
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise ArtifactError(
            f"{path} is refused: it is not a file of tensors only (a state_dict saved with "
            "torch.save), and loading it could run code from the file; re-export the model "
            "from a trusted training folder"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as error:
        reason = str(error).split(". ")[0] or type(error).__name__
        raise ArtifactError(f"{path} is not a PyTorch weights file ({reason})") from None
    if not (
        isinstance(state, dict)
        and all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items())
    ):
        raise ArtifactError(f"{path} does not hold a state_dict (names -> tensors)")
    return state


def load_torch_model(folder: Path) -> tuple[torch.nn.Module, ModelManifest]:
    """The network in eval mode with its weights (loaded without unpickling code), checked
    against the manifest: the file's SHA-256, the network's parameters and ``model_id``."""
    folder = Path(folder)
    manifest = load_manifest(folder)
    path = folder / WEIGHTS_FILE
    state = _state_dict(path, read_model_file(folder, manifest, WEIGHTS_FILE))
    model = build_network(manifest)
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise ArtifactError(
            f"{path} does not fit the manifest's {manifest.network!r} network "
            f"{manifest.network_args}: {error}"
        ) from None
    if weights_hash(state) != manifest.model_id:
        raise ArtifactError(f"{path}: the weights' hash is not the manifest's model_id")
    model.eval()
    return model, manifest
