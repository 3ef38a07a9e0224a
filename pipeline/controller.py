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

The engines under it are shared with every controller: the backends (fp32 ONNX, fp32 PyTorch,
bf16 PyTorch; ``"auto"`` by default) in :mod:`pipeline.inference.backends`, the evaluation plan
(which output rectangles of which rotations to compute for a camera and bin) and the checked
network image in :mod:`pipeline.inference.plan`.

A semantic grasping model (section 5.5) takes the object embedding as a second input:
:class:`pipeline.tasks.semantic.controller.SemanticController` supplies it through
:meth:`GraspController._network`. :class:`GraspController` itself refuses such a model.

About 510 lines, on purpose: the controller is one decision's path (infer, heatmap, select,
the pose's height, the lateral adapter and the collision check with its tilt search), which
every task's controller extends; its engines are already their own modules.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from pipeline.adaptive import GripperModel, LateralAdapter
from pipeline.artifacts import ArtifactError, ModelManifest, load_manifest
from pipeline.collision_check import clear_tilt, collides
from pipeline.geometry import (
    SHIFT_DIRECTIONS,
    SHIFT_HEIGHT_M,
    BinGeometry,
    OrthographicCamera,
    Pose,
    rotation_angles,
)
from pipeline.grasp_height import DEFAULT_HEIGHT_RULE, HEIGHT_RULES, action_height
from pipeline.inference.backends import BACKENDS, DEFAULT_BACKEND, Backend, resolve_backend
from pipeline.inference.plan import (
    MASK_MARGIN_M,
    ControllerError,
    EvaluationPlan,
    PlanCache,
    SeenImage,
    check_geometry,
    network_image,
    usable_depth,
)
from pipeline.networks import num_outputs
from pipeline.object_image import SEMANTIC_NETWORK
from pipeline.selection import Strategy, parse_strategy
from pipeline.windows import CHANNELS_RGBD, _sample

MAX_RESELECTIONS = 20
"""The model-based collision check rejects at most this many grasps of one decision, then
takes the next (section 5.3.3: "the next best possible grasp is selected in an iterative
manner")."""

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
    seen: SeenImage | None = None
    """The image and camera :meth:`GraspController.infer` saw; :meth:`GraspController.select`
    refuses others (None: not checked, e.g. rewards built by hand)."""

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

    def excluding(self, decision: Decision) -> Inference:
        """This inference (of its own type) with the action of ``decision`` ruled out."""
        excluded = (
            np.zeros(self.rewards.shape, bool) if self.excluded is None else self.excluded.copy()
        )
        i, j = decision.output_index
        excluded[decision.rotation_index, decision.primitive_index, i, j] = True
        return replace(self, excluded=excluded)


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
    shift's ``SHIFT_HEIGHT_M`` (its guarded approach stops on whatever is in the way); a
    grasp's b, c from the controller's lateral adapter (section 5.2), else 0."""
    pixel: tuple[float, float]
    """(u, v) of (x, y) in the input camera."""
    estimated_reward: float
    heatmap: np.ndarray
    """(H', W') mean reward over rotations and the chosen kind's primitives (Fig. 5.2) on the
    unrotated output grid (``output_poses(camera, [0], side)``), over valid outputs only."""
    timings_ms: dict[str, float]
    """The inference steps, then select, height, lateral (6-DoF only), heatmap and the
    end-to-end total."""


def elapsed_ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3


# --- the controller -----------------------------------------------------------------------


def _check_manifest(manifest: ModelManifest, semantic: bool = False) -> None:
    """Raise unless the controller can run the model; ``semantic``: a semantic grasping model
    (grasp and object primitives, section 5.5) is expected instead of a grasp (+shift) one."""
    if manifest.network == SEMANTIC_NETWORK and not semantic:
        raise ArtifactError(
            f"a {SEMANTIC_NETWORK!r} network needs an object image: use "
            "pipeline.tasks.semantic.controller.SemanticController"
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
    check_geometry(manifest)
    for primitive in manifest.primitives:
        grasp = primitive.kind == "grasp" and primitive.gripper_width_m is not None
        shift = primitive.kind == "shift" and primitive.shift_direction in SHIFT_DIRECTIONS
        target = semantic and primitive.kind == "object" and primitive.gripper_width_m is not None
        if not (grasp or shift or target):
            raise ArtifactError(f"the controller cannot run primitive {primitive}")
    if not any(p.kind == "grasp" for p in manifest.primitives):
        raise ArtifactError("the model has no grasp primitive")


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
        self.lateral: LateralAdapter | None = None
        """On a 6-DoF cell, what completes a grasp's planar pose with its lateral angles
        (section 5.2, :mod:`pipeline.adaptive`); None keeps every grasp planar."""
        self.collision_check: GripperModel | None = None
        """The hand whose finger and palm boxes the model-based check of section 5.3.3 tests
        against the depth image (:mod:`pipeline.collision_check`): a grasp predicted to
        collide is ruled out and the next one selected; None: no check (the default)."""
        self.tilt_search = False
        """With :attr:`collision_check` and :attr:`lateral`: a grasp predicted to collide is
        first tilted to the least lateral angles that clear the scene
        (:func:`pipeline.collision_check.clear_tilt`, not in the thesis), and only ruled out
        if none does."""
        self.tilt_margin: float | None = None
        """With :attr:`collision_check` and :attr:`lateral`: a grasp its completion tilted
        (its planar hand collided) is passed over for the next choice while the choices'
        estimated rewards stay within this margin of the first's, and taken once one falls
        below it or after :data:`MAX_RESELECTIONS` (a planar grasp first where one nearly as
        good clears the scene; not in the thesis). None: take a choice as its completion
        made it (the default)."""
        self.last_reselections = 0
        """How many chosen grasps the last :meth:`select` rejected for a predicted collision."""
        self.angles = rotation_angles(manifest.num_rotations)
        self._plans = PlanCache(manifest, self.angles, mask_margin_m)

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
        widths = tuple(p.gripper_width_m for p in self.manifest.primitives)
        return self._plans.get(camera, bin_geometry, widths)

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
        :func:`pipeline.resample.resample_depth`). Returns rewards (R, P, H', W').
        """
        start = time.perf_counter()
        plan, outputs, timings = self._forward(depth, color, camera, bin_geometry)
        step = time.perf_counter()
        rewards = self._scatter(plan, [torch.sigmoid(o) for o in outputs])
        timings["postprocess"] = elapsed_ms(step)
        timings["total"] = elapsed_ms(start)
        return Inference(rewards, plan, timings, seen=SeenImage.of(depth, camera))

    def _forward(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> tuple[EvaluationPlan, list[torch.Tensor], dict[str, float]]:
        """The plan, the network's raw outputs per rotation group (each (G, K, h, w)) and the
        preprocess, rotate and network timings (ms)."""
        start = time.perf_counter()
        plan = self.plan(camera, bin_geometry)
        source = self.network_image(depth, color, camera, bin_geometry)[None]  # (1, C, H, W)
        timings = {"preprocess": elapsed_ms(start)}

        step = time.perf_counter()
        canvases = [
            _sample(source.expand(len(g.rotations), -1, -1, -1), g.grid) for g in plan.groups
        ]  # each (G, C, (h-1)*2+32, (w-1)*2+32)
        timings["rotate"] = elapsed_ms(step)

        step = time.perf_counter()
        outputs = [self._network(c) for c in canvases]  # each (G, K, h, w)
        timings["network"] = elapsed_ms(step)
        return plan, outputs, timings

    @staticmethod
    def _scatter(plan: EvaluationPlan, outputs: list[torch.Tensor]) -> np.ndarray:
        """Per-group outputs (G, K, h, w) -> (R, K, H', W') float32 on the rotations' output
        grids, 0 outside the evaluated rectangles."""
        n = plan.output_px
        channels = outputs[0].shape[1]
        out = np.zeros((len(plan.angles), channels, n, n), np.float32)
        for group, values in zip(plan.groups, outputs, strict=True):
            h, w = group.shape
            array = values.numpy()
            for k, (r, i, j) in enumerate(
                zip(group.rotations, group.rows, group.cols, strict=True)
            ):
                out[r, :, i : i + h, j : j + w] = array[k]
        return out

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
        plan = self.plan(camera, bin_geometry)
        return network_image(depth, color, camera, plan, self.manifest)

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

        depth and camera are the images given to :meth:`infer` (any pixel size; others are
        refused): a grasp's z is read from them by :func:`pipeline.grasp_height.action_height`
        for the chosen width with the controller's ``height_rule``, at most the bin's rim, and
        with a :attr:`lateral` adapter its ``b, c`` (the adaptive primitive of section 5.2).
        ``invert`` selects on 1 - reward instead (the shift exploration that lowers the grasp
        probability, section 5.4.1); the decision still reports the estimated reward. With a
        :attr:`collision_check`, a grasp whose hand would reach into the depth image is ruled
        out and the next one chosen, at most :data:`MAX_RESELECTIONS` times (section 5.3.3);
        with :attr:`tilt_search` it is first tilted clear, if any tilt clears it; with
        :attr:`tilt_margin` a tilted grasp waits for a planar one nearly as good.
        """
        start = time.perf_counter()
        if inference.seen is not None:
            inference.seen.check(depth, camera)
        strategy = parse_strategy(strategy)
        if self.primitive_indices(kind).size == 0:
            raise ControllerError(f"the model has no {kind} primitive")
        heights = usable_depth(depth, camera) if kind == "grasp" else None
        step = time.perf_counter()
        heatmap = self.heatmap(inference, kind)  # one map: exclusions do not change it
        heatmap_ms = elapsed_ms(step)
        check = self.collision_check is not None and heights is not None
        checking_ms, rejected = 0.0, 0
        first_reward, held = 0.0, None  # with tilt_margin: the first choice's, a tilted grasp
        while True:
            decision = self._choose(inference, strategy, rng, heights, camera, kind, invert)
            if not check:
                break
            first_reward = decision.estimated_reward if rejected == 0 else first_reward
            step = time.perf_counter()
            hit = collides(
                heights, camera, decision.pose, decision.gripper_width_m, self.collision_check
            )
            checking_ms += elapsed_ms(step)
            if hit and self.tilt_search and self.lateral is not None:
                step = time.perf_counter()
                tilted = clear_tilt(
                    heights, camera, decision.pose, decision.gripper_width_m, self.collision_check
                )
                checking_ms += elapsed_ms(step)
                if tilted is not None:
                    decision, hit = replace(decision, pose=tilted), False
            if self.tilt_margin is not None:
                if held is not None and decision.estimated_reward < first_reward - self.tilt_margin:
                    decision, hit = held, False
                elif not hit and (decision.pose.b or decision.pose.c):
                    held = decision if held is None else held
                    hit = True  # passed over while a planar grasp nearly as good may follow
            if not hit or rejected == MAX_RESELECTIONS:
                decision = held if hit and held is not None else decision
                break
            inference = inference.excluding(decision)
            rejected += 1
        self.last_reselections = rejected
        timings = dict(decision.timings_ms)
        timings["heatmap"] = heatmap_ms
        if check:
            timings["collision_check"] = checking_ms
        timings["total"] = inference.timings_ms["total"] + elapsed_ms(start)
        return replace(decision, heatmap=heatmap, timings_ms=timings)

    def _choose(
        self,
        inference: Inference,
        strategy: Strategy,
        rng: np.random.Generator,
        heights: np.ndarray | None,
        camera: OrthographicCamera,
        kind: str,
        invert: bool,
    ) -> Decision:
        """One choice of :meth:`select` without the collision check, its pose completed from
        ``heights`` (the usable depth image, ``None`` for shifts); its heatmap and total are
        :meth:`select`'s to fill in."""
        start = time.perf_counter()
        channels = self.primitive_indices(kind)
        rewards = inference.rewards[:, channels]  # (R, K, H', W')
        valid = inference.valid[:, channels]
        index = strategy.choose(1.0 - rewards if invert else rewards, valid, rng)
        r, k, i, j = (int(v) for v in np.unravel_index(index, rewards.shape))
        p = int(channels[k])
        timings = dict(inference.timings_ms)
        timings["select"] = elapsed_ms(start)

        step = time.perf_counter()
        primitive = self.manifest.primitives[p]
        x, y = float(inference.x[r, i, j]), float(inference.y[r, i, j])
        angle = float(inference.angles[r])
        if primitive.kind == "grasp":
            width = float(primitive.gripper_width_m)
            z = action_height(heights, camera, x, y, angle, width, rule=self.height_rule)
            z = min(z, inference.plan.bin_geometry.depth_m)  # inside the bin, never above it
        else:
            width, z = 0.0, SHIFT_HEIGHT_M
        pose = Pose(x, y, z, angle)
        u, v = camera.xy_to_pixel(x, y)
        timings["height"] = elapsed_ms(step)
        if self.lateral is not None and primitive.kind == "grasp":
            step = time.perf_counter()
            pose, _ = self.lateral.adapt(heights, camera, pose, width)
            timings["lateral"] = elapsed_ms(step)
        return Decision(
            primitive_index=p,
            primitive=primitive.name,
            kind=primitive.kind,
            gripper_width_m=width,
            rotation_index=r,
            output_index=(i, j),
            pose=pose,
            pixel=(float(u), float(v)),
            estimated_reward=float(rewards[r, k, i, j]),
            heatmap=np.empty((0, 0), np.float32),
            timings_ms=timings,
        )

    def warm_up(self, camera: OrthographicCamera, bin_geometry: BinGeometry, runs: int = 3) -> None:
        """Build the plan and let the backend trace and optimise for its shapes (a flat scene)."""
        depth = np.full((camera.height_px, camera.width_px), camera.height_m, np.float32)
        color = np.zeros((*depth.shape, 3), np.uint8) if self.needs_color else None
        for _ in range(runs):
            self.infer(depth, color, camera, bin_geometry)
