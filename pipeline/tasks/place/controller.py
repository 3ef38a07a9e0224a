"""The deployable pick-and-place controller (thesis section 6.5, Fig. 6.7; chapter 6).

A pick-and-place model (:class:`~pipeline.networks.PickPlaceNet`, manifest network
``"pick_and_place"``) is three networks: the grasp FCN (grasp-scene image -> grasp logits per
primitive and the grasp embedding z_g at every pose), the place FCN (place-scene image and goal
image stacked on channels -> the pre-estimated place logit r_p1 and the place embedding z_p at
every pose) and the merge NN (z_g - z_p -> the place reward logit r_p). The simulated cell, the
evaluation and a real cell call:

1. :meth:`PickPlaceController.infer` -- Fig. 6.7 steps 1-4: the grasp image is rotated once per
   rotation index, the place and goal images are stacked and rotated identically, and each
   FCN runs on its canvases (the reduced rectangles of :func:`pipeline.inference.plan.
   evaluation_plan`, as in :class:`pipeline.controller.GraspController`), giving psi_g
   (R, P, H', W'), z_g (R, H', W', E), psi_p1 (R, H'', W'') and z_p (R, H'', W'', E).
2. :meth:`PickPlaceController.select` -- steps 5-11: N grasp proposals among the valid grasp
   outputs (every primitive, rotation and position) and N place proposals among the place
   outputs inside the place bin, each drawn without replacement with probability
   p(a) = psi^alpha / sum psi^alpha (alpha = 6, N = 200; section 6.5, applied inside ``select``
   to the rewards, :func:`sample_proposals` takes the weights), the merge NN on all N x N
   embedding differences in one batch, psi_p = sigmoid, and the pick-and-place reward
   r = psi_g * psi_p. ``strategy="top"`` takes argmax r (Top(N) of section 6.5, for
   application), ``"prob"`` draws a pair with probability proportional to r (Prob(N), the
   exploration of section 6.6). ``separated=True`` is the N = 1 baseline of Fig. 6.8: the best
   grasp by psi_g and the best place by psi_p1 chosen independently, r = psi_g * psi_p1 (the
   merge NN runs on that one pair only to report psi_p).

The grasp height z is that of planar grasping (:func:`pipeline.grasp_height.action_height`);
the place height z is the top of the place scene around the place point
(:func:`pipeline.grasp_height.place_height`), from which the cell's guarded approach
descends until contact.

The plans, the checked network images and the ONNX sessions are the shared engines of
:mod:`pipeline.inference`. Backends: ``"torch"`` (fp32 PyTorch, the network exactly as
trained, from ``weights.pt`` loaded with ``weights_only``, or an in-memory network via
:meth:`PickPlaceController.from_model`) and ``"onnx"`` (fp32 ONNX Runtime on the exported folder's
:data:`~pipeline.artifacts.GRASP_ONNX_FILE`, :data:`~pipeline.artifacts.PLACE_ONNX_FILE` and
:data:`~pipeline.artifacts.MERGE_ONNX_FILE`).

One module of about 670 lines, on purpose: :class:`PickPlaceController` is one decision of
Fig. 6.7 (infer, proposals, merge, selection, heights: 330 lines) with its two backends and
checks; the plans, images and ONNX sessions are the shared engines already.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import (
    GRASP_ONNX_FILE,
    MERGE_ONNX_FILE,
    PLACE_ONNX_FILE,
    ArtifactError,
    ModelManifest,
    load_manifest,
    load_torch_model,
)
from pipeline.controller import elapsed_ms
from pipeline.geometry import BinGeometry, OrthographicCamera, Pose, rotation_angles
from pipeline.grasp_height import action_height, place_height
from pipeline.inference.backends import OnnxBackend, check_graph, onnx_session
from pipeline.inference.plan import (
    MASK_MARGIN_M,
    ControllerError,
    EvaluationPlan,
    PlanCache,
    SeenImage,
    check_geometry,
    check_images,
    network_image,
    usable_depth,
)
from pipeline.networks import PLACE_EMBEDDING_DIM, PickPlaceNet
from pipeline.windows import CHANNELS_RGBD, _sample

PLACE_NETWORK = "pick_and_place"
"""Manifest ``network`` of a pick-and-place model."""
BACKEND_NAMES = ("onnx", "torch")
NUM_PROPOSALS = 200
"""N = N_g = N_p proposals of each kind (section 6.5)."""
PROPOSAL_EXPONENT = 6.0
"""alpha of p(a) = psi^alpha / sum psi^alpha (section 6.5: alpha = 6)."""
STRATEGIES = ("top", "prob")


# --- backends -------------------------------------------------------------------------


class TorchPlaceBackend:
    """fp32 PyTorch on a frozen copy of a :class:`PickPlaceNet` in eval mode."""

    def __init__(self, model: PickPlaceNet) -> None:
        self.model = copy.deepcopy(model).eval().requires_grad_(False)

    def grasp(self, canvases: torch.Tensor) -> torch.Tensor:
        """(B, C, h', w') -> (B, P + E, h, w)."""
        with torch.inference_mode():
            return self.model.grasp(canvases)

    def place(self, canvases: torch.Tensor) -> torch.Tensor:
        """(B, 2C, h', w') -> (B, 1 + E, h, w)."""
        with torch.inference_mode():
            return self.model.place(canvases)

    def merge(self, differences: torch.Tensor) -> torch.Tensor:
        """(N, E) -> (N,) logits."""
        with torch.inference_mode():
            return self.model.merge(differences)


class OnnxPlaceBackend:
    """fp32 ONNX Runtime on the three exported graphs of a pick-and-place folder, each one the
    shared engine's :class:`~pipeline.inference.backends.OnnxBackend` checked against the
    manifest: its SHA-256 and its input and output shapes."""

    def __init__(self, folder: Path, manifest: ModelManifest, num_threads: int | None) -> None:
        c = len(manifest.input_channels)
        e = _embedding_dim(manifest)
        p = len(manifest.primitives)
        # file -> (inputs, outputs); None: any size (batch, image height and width)
        expected = {
            GRASP_ONNX_FILE: ([(None, c, None, None)], [(None, p + e, None, None)]),
            PLACE_ONNX_FILE: ([(None, 2 * c, None, None)], [(None, 1 + e, None, None)]),
            MERGE_ONNX_FILE: ([(None, e)], [(None,)]),
        }
        self.graphs: dict[str, OnnxBackend] = {}
        for name, (inputs, outputs) in expected.items():
            path = Path(folder) / name
            if not path.is_file():
                raise ArtifactError(
                    f"{folder} has no {name}: export it first (stages/export_place.py), or use "
                    "the torch backend"
                )
            session = onnx_session(path, num_threads, manifest)
            check_graph(session, path, inputs, outputs)
            self.graphs[name] = OnnxBackend(session)

    def grasp(self, canvases: torch.Tensor) -> torch.Tensor:
        return self.graphs[GRASP_ONNX_FILE](canvases)

    def place(self, canvases: torch.Tensor) -> torch.Tensor:
        return self.graphs[PLACE_ONNX_FILE](canvases)

    def merge(self, differences: torch.Tensor) -> torch.Tensor:
        return self.graphs[MERGE_ONNX_FILE](differences)


# --- checks -----------------------------------------------------------------------------


def _embedding_dim(manifest: ModelManifest) -> int:
    return int(manifest.network_args.get("embedding_dim", PLACE_EMBEDDING_DIM))


def _check_manifest(manifest: ModelManifest) -> None:
    """Raise unless the controller can run the pick-and-place model of ``manifest``."""
    if manifest.network != PLACE_NETWORK:
        raise ArtifactError(
            f"pick-and-place needs a {PLACE_NETWORK!r} network, the model is a "
            f"{manifest.network!r} one"
        )
    channels = tuple(manifest.input_channels)
    if channels not in (CHANNELS_RGBD, CHANNELS_RGBD[:1]):
        raise ArtifactError(
            f"unsupported input channels {channels} per image; expected {CHANNELS_RGBD} or "
            f"{CHANNELS_RGBD[:1]}"
        )
    args = manifest.network_args
    if args.get("image_channels", 1) != len(channels):
        raise ArtifactError(f"network_args {args} disagree with the input channels {channels}")
    if args.get("num_grasp_primitives", 4) != len(manifest.primitives):
        raise ArtifactError(
            f"network_args {args} disagree with the {len(manifest.primitives)} primitives listed"
        )
    for primitive in manifest.primitives:
        if primitive.kind != "grasp" or primitive.gripper_width_m is None:
            raise ArtifactError(f"a pick-and-place model lists grasp primitives, got {primitive}")
    if not manifest.primitives:
        raise ArtifactError("the model has no grasp primitive")
    check_geometry(manifest)


def _check_model(model: PickPlaceNet, manifest: ModelManifest) -> None:
    if not isinstance(model, PickPlaceNet):
        raise ArtifactError(f"expected a PickPlaceNet, got {type(model).__name__}")
    given = (model.image_channels, model.num_grasp_primitives, model.embedding_dim)
    listed = (len(manifest.input_channels), len(manifest.primitives), _embedding_dim(manifest))
    if given != listed:
        raise ArtifactError(
            f"the network takes {given[0]} channels per image, has {given[1]} grasp outputs and "
            f"{given[2]}-d embeddings; the manifest says {listed}"
        )


# --- proposals and heights --------------------------------------------------------------


def sample_proposals(weights: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Draw ``n`` distinct indices of ``weights`` (K,), each draw with probability proportional
    to the weights of the entries not drawn yet (successive sampling without replacement).

    Gumbel top-k: the n largest log(w_k) + G_k, G_k ~ Gumbel(0, 1) i.i.d., in descending order,
    which is the order of the successive draws. Entries of weight 0 are never drawn; with fewer
    than ``n`` positive weights all of them are returned. Exponents such as psi^alpha of section
    6.5 are the caller's (:meth:`PickPlaceController.select` applies them). Returns (min(n,
    #positive),) int64 indices.
    """
    weights = np.asarray(weights, dtype=np.float64)
    if weights.ndim != 1:
        raise ValueError(f"weights must be a (K,) array, got shape {weights.shape}")
    if not np.all(np.isfinite(weights)) or np.any(weights < 0):
        raise ValueError("weights must be finite and non-negative")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"the number of proposals must be an integer >= 1, got {n!r}")
    positive = np.flatnonzero(weights > 0)
    keys = np.log(weights[positive]) + rng.gumbel(size=positive.size)
    k = min(int(n), positive.size)
    top = np.argpartition(-keys, k - 1)[:k] if k < positive.size else np.arange(k)
    return positive[top[np.argsort(-keys[top], kind="stable")]]


# --- results ----------------------------------------------------------------------------


@dataclass(frozen=True)
class PickPlaceInference:
    """Rewards and embeddings of every grasp and place for one set of images (Fig. 6.7, 1-4).

    Outputs outside the evaluated rectangles of a plan are 0 and never valid.
    """

    psi_g: np.ndarray
    """(R, P, H', W') float32 grasp rewards sigmoid(r_g), one per grasp primitive."""
    z_g: np.ndarray
    """(R, H', W', E) float32 grasp embeddings (one per pose, shared by the primitives)."""
    psi_p1: np.ndarray
    """(R, H'', W'') float32 pre-estimated place rewards sigmoid(r_p1)."""
    z_p: np.ndarray
    """(R, H'', W'', E) float32 place embeddings."""
    grasp_plan: EvaluationPlan
    """Output grid of the grasp bin; ``valid`` (R, P, H', W'): the selectable grasps."""
    place_plan: EvaluationPlan
    """Output grid of the place bin; ``mask`` (R, H'', W''): the selectable places."""
    grasp_bin: BinGeometry
    place_bin: BinGeometry
    timings_ms: dict[str, float]
    """preprocess, rotate, grasp_network, place_network, postprocess, total."""
    seen: tuple[SeenImage, SeenImage] | None = None
    """The grasp and place images and cameras :meth:`PickPlaceController.infer` saw;
    :meth:`PickPlaceController.select` refuses others (None: not checked)."""


@dataclass(frozen=True)
class Proposals:
    """The N_g x N_p pairs of Fig. 6.7 steps 5-10."""

    grasp_index: np.ndarray
    """(N_g,) flat indices into ``psi_g`` (R, P, H', W'), in the order drawn."""
    place_index: np.ndarray
    """(N_p,) flat indices into ``psi_p1`` (R, H'', W''), in the order drawn."""
    grasp_xy: np.ndarray
    """(N_g, 2) bin-frame x, y of the grasp proposals, metres (the dots of Fig. 6.6)."""
    place_xy: np.ndarray
    """(N_p, 2) of the place proposals."""
    psi_p: np.ndarray
    """(N_g, N_p) float32 place rewards sigmoid(merge(z_g - z_p)) of every pair."""
    reward: np.ndarray
    """(N_g, N_p) float32 r = psi_g * psi_p."""


@dataclass(frozen=True)
class PickPlaceDecision:
    """The selected grasp and place, their estimated rewards and how long it took."""

    grasp_primitive_index: int
    grasp_primitive: str
    gripper_width_m: float
    grasp_pose: Pose
    """(x, y, z, a) in the grasp bin's frame; z from the grasp depth (section 5.1.1)."""
    grasp_rotation_index: int
    grasp_output_index: tuple[int, int]
    """(i, j) in the rotation's grasp output grid."""
    place_pose: Pose
    """(x, y, z, a) in the place bin's frame; z from :func:`pipeline.grasp_height.place_height`."""
    place_rotation_index: int
    place_output_index: tuple[int, int]
    psi_g: float
    psi_p1: float
    psi_p: float
    """The merge NN's place reward of the chosen pair (with ``separated`` for information
    only: it does not enter the choice or ``reward``)."""
    reward: float
    """r = psi_g * psi_p; with ``separated``, psi_g * psi_p1."""
    strategy: str
    separated: bool
    proposals: Proposals | None
    """The proposals and pair rewards; None with ``separated``."""
    grasp_heatmap: np.ndarray
    """(H', W') psi_g averaged over rotations and primitives on the unrotated output grid
    (Fig. 6.6), inside the grasp bin's mask; 0 elsewhere."""
    place_heatmap: np.ndarray
    """(H'', W'') psi_p1 averaged over rotations, likewise."""
    timings_ms: dict[str, float]
    """The inference steps, then sample, merge, select, height, heatmap and the total."""


def _mean_heatmap(values: np.ndarray, plan: EvaluationPlan) -> np.ndarray:
    """(R, H', W') values -> (H', W') mean over the rotations whose mask covers each cell of
    the unrotated grid (the code path of :meth:`pipeline.controller.GraspController.heatmap`)."""
    mask = torch.from_numpy(plan.mask[:, None].astype(np.float32))  # (R, 1, n, n)
    stacked = torch.cat([torch.from_numpy(values[:, None]) * mask, mask], dim=1)
    rotated_back = torch.nn.functional.grid_sample(
        stacked, plan.heatmap_grid, mode="bilinear", padding_mode="zeros", align_corners=True
    )  # (R, 2, n, n)
    total, weight = rotated_back.sum(dim=0).numpy()
    heat = np.zeros_like(total)
    np.divide(total, weight, out=heat, where=weight > 1e-6)
    return heat


# --- the controller ---------------------------------------------------------------------


class PickPlaceController:
    """Pick-and-place with a model: :meth:`infer` then :meth:`select` (Fig. 6.7)."""

    def __init__(
        self,
        manifest: ModelManifest,
        backend: TorchPlaceBackend | OnnxPlaceBackend,
        backend_name: str,
        mask_margin_m: float = MASK_MARGIN_M,
    ) -> None:
        _check_manifest(manifest)
        self.manifest = manifest
        self.backend = backend
        self.backend_name = backend_name
        self.mask_margin_m = mask_margin_m
        self.angles = rotation_angles(manifest.num_rotations)
        self._plans = PlanCache(manifest, self.angles, mask_margin_m)

    @classmethod
    def from_model(
        cls, model: PickPlaceNet, manifest: ModelManifest, mask_margin_m: float = MASK_MARGIN_M
    ) -> PickPlaceController:
        """An fp32 PyTorch controller on a frozen eval-mode copy of ``model`` (e.g. just
        trained), described by ``manifest``."""
        _check_manifest(manifest)
        _check_model(model, manifest)
        return cls(manifest, TorchPlaceBackend(model), "torch", mask_margin_m)

    @classmethod
    def from_folder(
        cls,
        folder: Path,
        backend: str = "torch",
        num_threads: int | None = None,
        mask_margin_m: float = MASK_MARGIN_M,
    ) -> PickPlaceController:
        """Load a pick-and-place model folder: ``"torch"`` builds the network from the manifest
        and loads ``weights.pt`` (``weights_only``), ``"onnx"`` opens grasp.onnx, place.onnx
        and merge.onnx. ``num_threads`` (if given) sets PyTorch's and ONNX Runtime's."""
        if backend not in BACKEND_NAMES:
            raise ValueError(f"unknown backend {backend!r}; known: {', '.join(BACKEND_NAMES)}")
        manifest = load_manifest(folder)
        _check_manifest(manifest)
        if num_threads is not None:
            torch.set_num_threads(num_threads)
        if backend == "onnx":
            onnx = OnnxPlaceBackend(Path(folder), manifest, num_threads)
            return cls(manifest, onnx, backend, mask_margin_m)
        model, _ = load_torch_model(folder)
        _check_model(model, manifest)
        return cls(manifest, TorchPlaceBackend(model), backend, mask_margin_m)

    @property
    def needs_color(self) -> bool:
        return len(self.manifest.input_channels) > 1

    def plan(
        self, camera: OrthographicCamera, bin_geometry: BinGeometry, grasp: bool
    ) -> EvaluationPlan:
        """The (cached) evaluation plan of a grasp (``valid`` per primitive width) or place
        (``valid`` = ``mask``) scene seen by ``camera`` (:class:`pipeline.inference.plan.
        PlanCache`: at the model's pixel size or an integer multiple finer)."""
        widths = tuple(p.gripper_width_m for p in self.manifest.primitives) if grasp else (None,)
        return self._plans.get(camera, bin_geometry, widths)

    def infer(
        self,
        grasp_depth: np.ndarray,
        grasp_color: np.ndarray | None,
        grasp_camera: OrthographicCamera,
        grasp_bin: BinGeometry,
        place_depth: np.ndarray,
        place_color: np.ndarray | None,
        goal_depth: np.ndarray,
        goal_color: np.ndarray | None,
        place_camera: OrthographicCamera,
        place_bin: BinGeometry,
    ) -> PickPlaceInference:
        """Fig. 6.7 steps 1-4: rewards and embeddings of every grasp and every place.

        Depth images: (H, W) float32 metres along the view axis (NaN = missing); colour: (H, W,
        3) uint8 RGB or None (depth-only models). The goal image is the place scene as it
        should look, taken with ``place_camera`` like the place image. Cameras are at the
        model's pixel size or an integer multiple finer (then area-downsampled).
        """
        start = time.perf_counter()
        grasp_plan = self.plan(grasp_camera, grasp_bin, grasp=True)
        place_plan = self.plan(place_camera, place_bin, grasp=False)
        grasp_image = network_image(
            grasp_depth, grasp_color, grasp_camera, grasp_plan, self.manifest
        )
        place_image = self._place_image(
            place_depth, place_color, goal_depth, goal_color, place_camera, place_plan
        )
        timings = {"preprocess": elapsed_ms(start)}

        step = time.perf_counter()
        canvases = {
            "grasp": _canvases(grasp_image, grasp_plan),
            "place": _canvases(place_image, place_plan),
        }
        timings["rotate"] = elapsed_ms(step)

        step = time.perf_counter()
        grasp_out = [self.backend.grasp(c) for c in canvases["grasp"]]  # (G, P + E, h, w)
        timings["grasp_network"] = elapsed_ms(step)
        step = time.perf_counter()
        place_out = [self.backend.place(c) for c in canvases["place"]]  # (G, 1 + E, h, w)
        timings["place_network"] = elapsed_ms(step)

        step = time.perf_counter()
        psi_g, z_g = _scatter(grasp_plan, grasp_out, len(self.manifest.primitives))
        psi_p1, z_p = _scatter(place_plan, place_out, 1)
        timings["postprocess"] = elapsed_ms(step)
        timings["total"] = elapsed_ms(start)
        seen = (SeenImage.of(grasp_depth, grasp_camera), SeenImage.of(place_depth, place_camera))
        return PickPlaceInference(
            psi_g,
            z_g,
            psi_p1[:, 0],
            z_p,
            grasp_plan,
            place_plan,
            grasp_bin,
            place_bin,
            timings,
            seen,
        )

    def _place_image(
        self,
        place_depth: np.ndarray,
        place_color: np.ndarray | None,
        goal_depth: np.ndarray,
        goal_color: np.ndarray | None,
        camera: OrthographicCamera,
        plan: EvaluationPlan,
    ) -> torch.Tensor:
        """(2C, H, W): the place scene's network image, then the goal's (Fig. 6.7 step 2)."""
        if np.shape(goal_depth) != np.shape(place_depth):
            raise ControllerError(
                f"the goal image {np.shape(goal_depth)} differs in shape from the place image "
                f"{np.shape(place_depth)}: both must come from the place camera"
            )
        return torch.cat(
            [
                network_image(place_depth, place_color, camera, plan, self.manifest),
                network_image(goal_depth, goal_color, camera, plan, self.manifest),
            ]
        )

    def place_maps(
        self,
        place_depth: np.ndarray,
        place_color: np.ndarray | None,
        goal_depth: np.ndarray,
        goal_color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> tuple[np.ndarray, np.ndarray, EvaluationPlan]:
        """The place half of :meth:`infer` alone: (R, H'', W'') psi_p1, (R, H'', W'', E) z_p
        and the place plan (its ``mask`` the selectable places), for a place and a goal image
        as :meth:`infer` takes them."""
        plan = self.plan(camera, bin_geometry, grasp=False)
        image = self._place_image(place_depth, place_color, goal_depth, goal_color, camera, plan)
        outputs = [self.backend.place(c) for c in _canvases(image, plan)]
        psi_p1, z_p = _scatter(plan, outputs, 1)
        return psi_p1[:, 0], z_p, plan

    def merge_logits(self, z_g: np.ndarray, z_p: np.ndarray) -> np.ndarray:
        """(E,) one grasp embedding, (N, E) place embeddings -> (N,) float32 logits r_p of
        the merge NN."""
        differences = np.ascontiguousarray(z_g[None, :] - z_p, dtype=np.float32)
        return self.backend.merge(torch.from_numpy(differences)).numpy()

    def decide(
        self,
        grasp_images: tuple[np.ndarray, np.ndarray | None, OrthographicCamera, BinGeometry],
        place_images: tuple[np.ndarray, np.ndarray | None, OrthographicCamera, BinGeometry],
        goal_images: tuple[np.ndarray, np.ndarray | None],
        rng: np.random.Generator,
        n: int = NUM_PROPOSALS,
        strategy: str = "top",
        separated: bool = False,
    ) -> PickPlaceDecision:
        """:meth:`infer` then :meth:`select` on (depth, colour, camera, bin) of the grasp and
        the place scene and (depth, colour) of the goal image of the place scene."""
        grasp_depth, grasp_color, grasp_camera, grasp_bin = grasp_images
        place_depth, place_color, place_camera, place_bin = place_images
        inference = self.infer(
            grasp_depth,
            grasp_color,
            grasp_camera,
            grasp_bin,
            place_depth,
            place_color,
            *goal_images,
            place_camera,
            place_bin,
        )
        return self.select(
            inference,
            rng,
            n=n,
            strategy=strategy,
            separated=separated,
            grasp_depth=grasp_depth,
            grasp_camera=grasp_camera,
            place_depth=place_depth,
            place_camera=place_camera,
        )

    def heatmaps(self, inference: PickPlaceInference) -> tuple[np.ndarray, np.ndarray]:
        """(H', W') grasp and (H'', W'') place heatmaps of Fig. 6.6: psi_g (mean over the
        primitives) and psi_p1 averaged over rotations on the unrotated output grid
        (``output_poses(plan.camera, [0], plan.side_px)``), inside the bin masks."""
        grasp = _mean_heatmap(inference.psi_g.mean(axis=1), inference.grasp_plan)
        return grasp, _mean_heatmap(inference.psi_p1, inference.place_plan)

    def _merge(self, z_g: np.ndarray, z_p: np.ndarray) -> np.ndarray:
        """(N_g, E), (N_p, E) -> (N_g, N_p) float32 psi_p of every pair, one merge NN batch."""
        differences = (z_g[:, None, :] - z_p[None, :, :]).reshape(-1, z_g.shape[1])
        logits = self.backend.merge(torch.from_numpy(np.ascontiguousarray(differences)))
        return torch.sigmoid(logits).numpy().reshape(len(z_g), len(z_p))

    def select(
        self,
        inference: PickPlaceInference,
        rng: np.random.Generator,
        n: int = NUM_PROPOSALS,
        alpha: float = PROPOSAL_EXPONENT,
        strategy: str = "top",
        separated: bool = False,
        *,
        grasp_depth: np.ndarray,
        grasp_camera: OrthographicCamera,
        place_depth: np.ndarray,
        place_camera: OrthographicCamera,
    ) -> PickPlaceDecision:
        """Fig. 6.7 steps 5-11: choose a grasp and a place, complete their poses.

        ``n`` proposals of each kind are drawn without replacement by psi^``alpha`` (applied
        here to psi_g over every valid grasp and to psi_p1 over the place mask), the merge NN
        rates all n x n pairs, r = psi_g * psi_p; ``strategy`` ``"top"``: argmax r, ``"prob"``:
        a pair drawn with probability proportional to r. ``separated`` (Fig. 6.8, N = 1):
        ``"top"`` takes argmax psi_g and argmax psi_p1, ``"prob"`` one draw of each by
        psi^alpha; r = psi_g * psi_p1; ``n`` is not used. The depth images and cameras are
        those given to :meth:`infer` (any pixel size), for the grasp and place heights.
        """
        start = time.perf_counter()
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ControllerError(f"the number of proposals n must be an integer >= 1, got {n!r}")
        if not (isinstance(alpha, int | float | np.floating) and 0 < alpha < math.inf):
            raise ControllerError(f"the proposal exponent alpha must be > 0, got {alpha!r}")
        if strategy not in STRATEGIES:
            raise ControllerError(f"unknown strategy {strategy!r}; known: {', '.join(STRATEGIES)}")
        if inference.seen is not None:
            inference.seen[0].check(grasp_depth, grasp_camera, "grasp")
            inference.seen[1].check(place_depth, place_camera, "place")
        else:
            check_images(grasp_depth, None, grasp_camera, needs_color=False)
            check_images(place_depth, None, place_camera, needs_color=False)
        grasp_valid = np.flatnonzero(inference.grasp_plan.valid)
        place_valid = np.flatnonzero(inference.place_plan.mask)
        if grasp_valid.size == 0:
            raise ControllerError("no valid grasp: every grasp's open jaws reach over a wall")
        psi_g, psi_p1 = inference.psi_g.ravel(), inference.psi_p1.ravel()
        timings = dict(inference.timings_ms)

        def proposals(values: np.ndarray, valid: np.ndarray, count: int) -> np.ndarray:
            drawn = sample_proposals(values[valid].astype(np.float64) ** alpha, count, rng)
            if drawn.size == 0:
                raise ControllerError("every valid action has an estimated reward of 0")
            return valid[drawn]

        if separated:  # Fig. 6.8's N = 1: the best (or one drawn) of each, independently
            if strategy == "top":
                grasp_index = grasp_valid[[np.argmax(psi_g[grasp_valid])]]
                place_index = place_valid[[np.argmax(psi_p1[place_valid])]]
            else:
                grasp_index = proposals(psi_g, grasp_valid, 1)
                place_index = proposals(psi_p1, place_valid, 1)
        else:
            grasp_index = proposals(psi_g, grasp_valid, n)
            place_index = proposals(psi_p1, place_valid, n)
        timings["sample"] = elapsed_ms(start)

        step = time.perf_counter()
        r_g, _, i_g, j_g = np.unravel_index(grasp_index, inference.psi_g.shape)
        r_p, i_p, j_p = np.unravel_index(place_index, inference.psi_p1.shape)
        pair_psi_p = self._merge(inference.z_g[r_g, i_g, j_g], inference.z_p[r_p, i_p, j_p])
        timings["merge"] = elapsed_ms(step)

        step = time.perf_counter()
        second = psi_p1[place_index][None, :] if separated else pair_psi_p
        pair_reward = psi_g[grasp_index][:, None] * second  # (N_g, N_p)
        if strategy == "top" or separated:
            chosen = int(np.argmax(pair_reward))
        else:
            drawn = sample_proposals(pair_reward.ravel(), 1, rng)
            if drawn.size == 0:
                raise ControllerError("every proposed pick-and-place has a reward of 0")
            chosen = int(drawn[0])
        a, b = np.unravel_index(chosen, pair_reward.shape)
        g, p = int(grasp_index[a]), int(place_index[b])
        grasp_plan, place_plan = inference.grasp_plan, inference.place_plan
        pairs = None
        if not separated:
            pairs = Proposals(
                grasp_index=grasp_index,
                place_index=place_index,
                grasp_xy=np.stack([grasp_plan.x[r_g, i_g, j_g], grasp_plan.y[r_g, i_g, j_g]], 1),
                place_xy=np.stack([place_plan.x[r_p, i_p, j_p], place_plan.y[r_p, i_p, j_p]], 1),
                psi_p=pair_psi_p,
                reward=pair_reward,
            )
        timings["select"] = elapsed_ms(step)

        step = time.perf_counter()
        rg, k, ig, jg = (int(v) for v in np.unravel_index(g, inference.psi_g.shape))
        rp, ip, jp = (int(v) for v in np.unravel_index(p, inference.psi_p1.shape))
        primitive = self.manifest.primitives[k]
        width = float(primitive.gripper_width_m)
        gx, gy = float(grasp_plan.x[rg, ig, jg]), float(grasp_plan.y[rg, ig, jg])
        ga = float(grasp_plan.angles[rg])
        gz = action_height(usable_depth(grasp_depth, grasp_camera), grasp_camera, gx, gy, ga, width)
        grasp_pose = Pose(gx, gy, min(gz, inference.grasp_bin.depth_m), ga)
        px, py = float(place_plan.x[rp, ip, jp]), float(place_plan.y[rp, ip, jp])
        heights = usable_depth(place_depth, place_camera)
        pz = min(
            place_height(heights, place_camera, px, py, inference.place_bin),
            inference.place_bin.depth_m,
        )
        place_pose = Pose(px, py, pz, float(place_plan.angles[rp]))
        timings["height"] = elapsed_ms(step)

        step = time.perf_counter()
        grasp_heatmap, place_heatmap = self.heatmaps(inference)
        timings["heatmap"] = elapsed_ms(step)
        timings["total"] = inference.timings_ms["total"] + elapsed_ms(start)
        return PickPlaceDecision(
            grasp_primitive_index=k,
            grasp_primitive=primitive.name,
            gripper_width_m=width,
            grasp_pose=grasp_pose,
            grasp_rotation_index=rg,
            grasp_output_index=(ig, jg),
            place_pose=place_pose,
            place_rotation_index=rp,
            place_output_index=(ip, jp),
            psi_g=float(psi_g[g]),
            psi_p1=float(psi_p1[p]),
            psi_p=float(pair_psi_p[a, b]),
            reward=float(pair_reward[a, b]),
            strategy=strategy,
            separated=separated,
            proposals=pairs,
            grasp_heatmap=grasp_heatmap,
            place_heatmap=place_heatmap,
            timings_ms=timings,
        )


def _canvases(image: torch.Tensor, plan: EvaluationPlan) -> list[torch.Tensor]:
    """(C, H, W) network image -> per group of the plan its (G, C, (h-1)*2+32, (w-1)*2+32)
    rotated canvases."""
    return [_sample(image[None].expand(len(g.rotations), -1, -1, -1), g.grid) for g in plan.groups]


def _scatter(
    plan: EvaluationPlan, outputs: list[torch.Tensor], num_rewards: int
) -> tuple[np.ndarray, np.ndarray]:
    """Group outputs (G, K + E, h, w) -> sigmoid rewards (R, K, n, n) and embeddings
    (R, n, n, E) on the plan's full output grid (0 outside the evaluated rectangles)."""
    n, r = plan.output_px, len(plan.angles)
    e = outputs[0].shape[1] - num_rewards
    rewards = np.zeros((r, num_rewards, n, n), np.float32)
    embeddings = np.zeros((r, n, n, e), np.float32)
    for group, out in zip(plan.groups, outputs, strict=True):
        h, w = group.shape
        probabilities = torch.sigmoid(out[:, :num_rewards]).numpy()
        z = out[:, num_rewards:].permute(0, 2, 3, 1).numpy()  # (G, h, w, E)
        for k, (rot, i, j) in enumerate(zip(group.rotations, group.rows, group.cols, strict=True)):
            rewards[rot, :, i : i + h, j : j + w] = probabilities[k]
            embeddings[rot, i : i + h, j : j + w] = z[k]
    return rewards, embeddings
