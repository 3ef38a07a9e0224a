"""The deployable semantic grasping controller (thesis section 5.5, Fig. 5.32 b, Table 5.12).

Semantic grasping takes an object of a target class out of the bin, the class given by one
image of an instance (the object image of :mod:`pipeline.object_image`). It runs two model
folders (:mod:`pipeline.artifacts`): ``<folder>/`` holds the manipulation NN
(:class:`~pipeline.networks.SemanticGraspFCN`, manifest network ``"semantic_grasp"``: P grasp
primitives, then P object primitives ``object_<grasp name>`` of the same widths) and
``<folder>/object/`` the object NN (:class:`~pipeline.networks.ObjectNet`, network
``"object_embedding"``). The simulated cell, the evaluation and a real cell call:

1. :meth:`SemanticController.set_target` -- the object NN maps the target image to an
   embedding z (E,). It runs once per target image: embeddings are cached under a hash of the
   image bytes, so later steps with the same target skip the object image's pre-processing and
   network (section 5.5.3: about 200 ms -> 80 ms per grasp in the thesis, Table 5.12).
2. :meth:`SemanticController.infer` -- :meth:`GraspController.infer` (resampling, rotations,
   bin mask, jaw clearance) with z expanded over every output (Fig. 5.32 b): rewards
   (R, 2P, H', W'), the grasp rewards r_g (eq. 5.1) then the object rewards r_o (eq. 5.12),
   each equal to the network on the 32 x 32 window at that pose.
3. :meth:`SemanticController.combined` -- eq. 5.11, r = r_g^omega r_o^(1 - omega), written
   with w = 1 - omega = omega_o of Fig. 5.35, the weight of the object reward: r = r_g^(1-w)
   r_o^w (w = 0: planar grasping; w = 1: the object reward alone). r replaces r_g in the grasp
   channels, so :meth:`GraspController.select` picks on r and reports it.

:meth:`SemanticController.step` does all three and the selection; :func:`table_5_12_timings`
groups its timings (or a planar decision's) into the phases of Table 5.12.

Backends: those of :mod:`pipeline.controller` (``"torch-bf16"`` folds the grasp trunk's batch
norm and keeps the 1 x 1 object head; the embedding is a traced input, not a constant, so one
trace serves every target). The object NN runs in fp32 PyTorch, or in ONNX Runtime with the
``"onnx"`` backend: it runs once per target, so its speed matters little.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import ArtifactError, ModelManifest, PrimitiveInfo, load_manifest
from pipeline.controller import Decision, GraspController, Inference, _check_manifest, elapsed_ms
from pipeline.geometry import BinGeometry, OrthographicCamera
from pipeline.inference.backends import BACKENDS, DEFAULT_BACKEND, Backend, resolve_backend
from pipeline.inference.plan import MASK_MARGIN_M, ControllerError
from pipeline.object_image import (
    OBJECT_FOLDER,
    OBJECT_IMAGE_PX,
    OBJECT_NETWORK,
    object_network_input,
)
from pipeline.selection import Strategy

OBJECT_CHANNELS = ("red", "green", "blue")
OBJECT_BACKENDS = ("onnx", "torch")
"""Backends of the object NN (fp32 both)."""
DEFAULT_OBJECT_WEIGHT = 0.5
"""w = omega_o of Fig. 5.35; the thesis measured the best selection rate at 0.5."""
EMBEDDING_CACHE_SIZE = 64
"""Target embeddings kept per controller (15 out of 15 needs 15)."""
TABLE_5_12_PHASES = {
    "embedding": ("embedding",),
    "preprocess": ("preprocess", "rotate"),
    "network": ("network", "postprocess"),
    "selection": ("combine", "select", "height", "heatmap"),
    "total": ("total",),
}
"""Phase of Table 5.12 -> the controller timings (ms) it sums; absent timings count as 0."""


def table_5_12_timings(timings_ms: dict[str, float]) -> dict[str, float]:
    """A decision's timings (ms) grouped into the phases of Table 5.12.

    embedding: target image to embedding (a cache lookup when the target is unchanged; 0 for
    planar grasping); preprocess: image resampling, channels and rotations; network: the
    manipulation NN and the sigmoid; selection: eq. 5.11, the policy, the grasp height and
    the heatmap; total: end to end. Rendering is the camera's and is measured by the caller.
    """
    return {
        phase: float(sum(timings_ms.get(key, 0.0) for key in keys))
        for phase, keys in TABLE_5_12_PHASES.items()
    }


def _check_object_manifest(manifest: ModelManifest) -> None:
    if manifest.network != OBJECT_NETWORK:
        raise ArtifactError(
            f"the object NN must be an {OBJECT_NETWORK!r} network, got {manifest.network!r}"
        )
    if tuple(manifest.input_channels) != OBJECT_CHANNELS:
        raise ArtifactError(
            f"the object NN takes {manifest.input_channels}, expected {OBJECT_CHANNELS}"
        )
    if manifest.network_args.get("in_channels", len(OBJECT_CHANNELS)) != len(OBJECT_CHANNELS):
        raise ArtifactError(f"network_args {manifest.network_args} disagree with RGB input")
    if manifest.window_px != OBJECT_IMAGE_PX:
        raise ArtifactError(
            f"the object NN takes {manifest.window_px} px images, the object camera gives "
            f"{OBJECT_IMAGE_PX} px"
        )


class ObjectEmbedder:
    """The object NN of Fig. 5.32: a (64, 64, 3) uint8 RGB object image -> (E,) embedding."""

    def __init__(self, manifest: ModelManifest, backend: Backend, backend_name: str) -> None:
        _check_object_manifest(manifest)
        self.manifest = manifest
        self.backend = backend
        """(B, 3, 64, 64) float32 in [0, 1] -> (B, E) float32."""
        self.backend_name = backend_name

    @classmethod
    def from_folder(
        cls, folder: Path, backend: str = "torch", num_threads: int | None = None
    ) -> ObjectEmbedder:
        """Load an ``"object_embedding"`` model folder; ``backend`` is ``"torch"`` or ``"onnx"``."""
        if backend not in OBJECT_BACKENDS:
            raise ValueError(
                f"unknown object NN backend {backend!r}; known: {', '.join(OBJECT_BACKENDS)}"
            )
        manifest = load_manifest(folder)
        _check_object_manifest(manifest)
        if num_threads is not None:
            torch.set_num_threads(num_threads)
        return cls(manifest, BACKENDS[backend](Path(folder), manifest, num_threads), backend)

    @property
    def embedding_dim(self) -> int:
        return int(self.manifest.network_args["embedding_dim"])

    def embed(self, color: np.ndarray) -> np.ndarray:
        """color: (64, 64, 3) uint8 RGB object image. Returns the (E,) float32 embedding."""
        try:
            image = object_network_input(color)  # (3, 64, 64)
        except ValueError as error:
            raise ControllerError(str(error)) from error
        embedding = self.backend(torch.from_numpy(image)[None])  # (1, E)
        if tuple(embedding.shape) != (1, self.embedding_dim):
            raise ArtifactError(
                f"the object NN returned {tuple(embedding.shape)}, expected "
                f"(1, {self.embedding_dim})"
            )
        return embedding[0].numpy().astype(np.float32)


def _image_key(image: np.ndarray) -> str:
    """SHA-256 of an image's shape, dtype and bytes: the embedding cache key."""
    digest = hashlib.sha256(f"{image.shape}{image.dtype}".encode())
    digest.update(np.ascontiguousarray(image).tobytes())
    return digest.hexdigest()


class SemanticController(GraspController):
    """Semantic grasping with a model folder (section 5.5): :meth:`set_target`, :meth:`infer`,
    :meth:`combined`, then :meth:`select`; or :meth:`step` for all of them."""

    semantic = True

    def __init__(
        self,
        manifest: ModelManifest,
        backend: Backend,
        backend_name: str,
        embedder: ObjectEmbedder,
        mask_margin_m: float = MASK_MARGIN_M,
        cache_size: int = EMBEDDING_CACHE_SIZE,
    ) -> None:
        super().__init__(manifest, backend, backend_name, mask_margin_m)
        p = self.primitive_indices("grasp").size
        grasps, objects = manifest.primitives[:p], manifest.primitives[p:]
        pairs = [PrimitiveInfo(f"object_{g.name}", "object", g.gripper_width_m) for g in grasps]
        if any(g.kind != "grasp" for g in grasps) or list(objects) != pairs:
            raise ArtifactError(
                "a semantic model lists its P grasp primitives, then P object primitives "
                "'object_<grasp name>' of the same widths; got "
                f"{[(q.name, q.kind) for q in manifest.primitives]}"
            )
        if embedder.embedding_dim != manifest.network_args.get("embedding_dim"):
            raise ArtifactError(
                f"the object NN gives {embedder.embedding_dim}-d embeddings, the manipulation "
                f"NN takes {manifest.network_args.get('embedding_dim')}"
            )
        if cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.embedder = embedder
        self.num_grasp_primitives = p
        self.cache_size = cache_size
        self._cache: dict[str, torch.Tensor] = {}
        self._target: str | None = None

    @classmethod
    def from_folder(
        cls,
        folder: Path,
        backend: str = DEFAULT_BACKEND,
        num_threads: int | None = None,
        mask_margin_m: float = MASK_MARGIN_M,
    ) -> SemanticController:
        """Load ``folder`` (manipulation NN, with ``backend``) and ``folder/object`` (object NN:
        ONNX Runtime for ``"onnx"`` and ``"onnx-int8"``, in fp32; else fp32 PyTorch);
        ``num_threads`` as in
        :meth:`GraspController.from_folder`."""
        folder = Path(folder)
        backend = resolve_backend(backend, folder)
        manifest = load_manifest(folder)
        _check_manifest(manifest, semantic=True)  # before looking for the object NN
        embedder = ObjectEmbedder.from_folder(
            folder / OBJECT_FOLDER,
            "onnx" if backend in ("onnx", "onnx-int8") else "torch",
            num_threads,
        )
        network = BACKENDS[backend](folder, manifest, num_threads)
        return cls(manifest, network, backend, embedder, mask_margin_m)

    @property
    def target_id(self) -> str | None:
        """First 16 hex digits of the current target image's hash; None before set_target."""
        return self._target[:16] if self._target is not None else None

    @property
    def embedding(self) -> np.ndarray | None:
        """(E,) float32 embedding of the current target; None before set_target."""
        return None if self._target is None else self._cache[self._target][0].numpy().copy()

    def set_target(self, object_color: np.ndarray) -> dict[str, float]:
        """Make the object in ``object_color`` ((64, 64, 3) uint8 RGB) the target class.

        The object NN runs only for an image not seen before (cached by a hash of its bytes,
        the last ``cache_size`` targets). Returns timings in ms: ``embedding`` (hash, and on a
        miss pre-processing and the object NN) and ``embedding_cached`` (1.0 on a cache hit,
        when no network ran; else 0.0).
        """
        start = time.perf_counter()
        image = np.asarray(object_color)
        key = _image_key(image)
        cached = key in self._cache
        if cached:
            self._cache[key] = self._cache.pop(key)  # most recently used last
        else:
            embedding = torch.from_numpy(self.embedder.embed(image))[None]  # (1, E)
            if len(self._cache) >= self.cache_size:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = embedding
        self._target = key
        return {"embedding": elapsed_ms(start), "embedding_cached": float(cached)}

    def _network(self, canvases: torch.Tensor) -> torch.Tensor:
        """(G, C, h', w') canvases -> (G, 2P, h, w) logits for the target's embedding."""
        embedding = self._cache[self._target].repeat(len(canvases), 1)  # (G, E)
        return self.backend(canvases, embedding)

    def infer(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> Inference:
        """Rewards of every grasp for one image and the current target (see
        :meth:`GraspController.infer` for the images). Returns rewards (R, 2P, H', W'): r_g of
        the P grasp primitives, then r_o of the P object primitives, in [0, 1]."""
        if self._target is None:
            raise ControllerError("no target object: call set_target(object image) first")
        return super().infer(depth, color, camera, bin_geometry)

    def combined(
        self, inference: Inference, object_weight: float = DEFAULT_OBJECT_WEIGHT
    ) -> Inference:
        """Eq. 5.11 with omega = 1 - ``object_weight``: grasp channels r = r_g^(1-w) r_o^w.

        ``object_weight`` w in [0, 1] is omega_o of Fig. 5.35 (0: planar grasping, 1: the
        object reward alone). The object channels keep r_o; timings gain ``combine``.
        """
        if not 0.0 <= object_weight <= 1.0:
            raise ValueError(f"object_weight must be in [0, 1], got {object_weight}")
        p = self.num_grasp_primitives
        if inference.rewards.shape[1] != 2 * p:
            raise ValueError(
                f"expected rewards (R, {2 * p}, H', W') of a semantic inference, got "
                f"{inference.rewards.shape}"
            )
        start = time.perf_counter()
        rewards = inference.rewards.copy()
        r_g, r_o = inference.rewards[:, :p], inference.rewards[:, p:]  # each (R, P, H', W')
        rewards[:, :p] = r_g ** (1.0 - object_weight) * r_o**object_weight
        combine = elapsed_ms(start)
        timings = inference.timings_ms | {
            "combine": combine,
            "total": inference.timings_ms["total"] + combine,
        }
        return Inference(rewards, inference.plan, timings, seen=inference.seen)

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
        """:meth:`GraspController.select` among the grasp channels (on a :meth:`combined`
        inference: the semantic reward r); object channels are rewards, not actions."""
        if kind != "grasp":
            raise ControllerError(
                f"semantic grasping selects grasps (kind='grasp'), not {kind!r}: the object "
                "rewards enter through combined()"
            )
        return super().select(inference, strategy, rng, depth, camera, kind, invert)

    def step(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
        object_color: np.ndarray,
        strategy: Strategy | str,
        rng: np.random.Generator,
        object_weight: float = DEFAULT_OBJECT_WEIGHT,
    ) -> Decision:
        """One semantic grasp: :meth:`set_target`, :meth:`infer`, :meth:`combined`, :meth:`select`.

        Returns the decision with the combined estimated reward r. Its timings (ms) are those
        of :meth:`GraspController.select` plus ``embedding``, ``embedding_cached`` and
        ``combine``, ``total`` end to end; :func:`table_5_12_timings` groups them as Table
        5.12 does.
        """
        start = time.perf_counter()
        target = self.set_target(object_color)
        inference = self.combined(self.infer(depth, color, camera, bin_geometry), object_weight)
        decision = self.select(inference, strategy, rng, depth, camera)
        timings = decision.timings_ms | target | {"total": elapsed_ms(start)}
        return replace(decision, timings_ms=timings)
