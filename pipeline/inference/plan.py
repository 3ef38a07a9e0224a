"""What a controller evaluates for one camera and bin, and the checked network image.

Shared by every controller (:mod:`pipeline.controller`, :mod:`pipeline.tasks.semantic.controller`,
:mod:`pipeline.tasks.place.controller`). Work reduction: the output grid is that of the square
canvas of :func:`pipeline.windows.canvas_size_px` (48 x 48 per rotation for the default bin), but
per rotation only the rectangle of outputs that covers the bin mask is computed (about 60 % of the
network's work for the default bin). Rotations of similar rectangles run as one batch
(:class:`RotationGroup`). Outputs outside the evaluated rectangles are 0 and never valid.
:class:`PlanCache` keeps the plans of one model, checks the camera's pixel size against the
model's (an integer multiple finer is area-downsampled, as the tuples are) and warns when the
bin differs from the one the model was trained for.
"""

from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from pipeline.artifacts import ArtifactError, ModelManifest
from pipeline.geometry import (
    BIN_MARGIN_M,
    ROTATION_LIMIT_RAD,
    WINDOW_PX,
    BinGeometry,
    OrthographicCamera,
)
from pipeline.grasp_height import jaws_inside_bin
from pipeline.networks import STRIDE, output_size
from pipeline.resample import resample_color, resample_depth
from pipeline.windows import (
    HEIGHT_SCALE_M,
    canvas_size_px,
    network_input,
    output_poses,
    sampling_grid,
)

MASK_MARGIN_M = BIN_MARGIN_M
"""Outputs whose window centre is closer than this to the bin's inner walls are invalid."""
MIN_VALID_DEPTH_FRACTION = 0.5
"""An image with less usable depth than this (:func:`usable_depth`) is rejected as a camera
fault."""
MAX_BELOW_FLOOR_M = 0.05
"""Depth up to this far beyond the bin floor is usable (noise, a hole); further is out of the
scene: a camera fault or a wrong camera height."""
GROUP_SIZE = 4
"""Rotations evaluated in one network call."""
PLAN_CACHE_SIZE = 8
"""Evaluation plans kept per controller, one per (camera, bin, output widths)."""


class ControllerError(ValueError):
    """Inputs the controller cannot act on; the message says what is wrong."""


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
    bin_geometry: BinGeometry
    """The bin the camera looks at; selected poses stay inside its volume."""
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


def heatmap_grid_xy(shape: tuple[int, ...], pixel_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Bin-frame (x, y) metres, two (n, n) arrays, of the unrotated output grid that the
    controllers' heatmaps (``GraspController.heatmap``, ``PickPlaceDecision.grasp_heatmap`` /
    ``place_heatmap``) live on, for a model of ``pixel_size_m``
    (``output_poses(plan.camera, [0], plan.side_px)``, side from n)."""
    if len(shape) != 2 or shape[0] != shape[1]:
        raise ValueError(f"a heatmap is (n, n) on the square output grid, got {shape}")
    side = (shape[0] - 1) * STRIDE + WINDOW_PX
    x, y = output_poses(OrthographicCamera(side, side, pixel_size_m, 1.0), np.zeros(1), side)
    return x[0], y[0]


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
        bin_geometry=bin_geometry,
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


class PlanCache:
    """The evaluation plans of one model: one per (camera, bin, output widths), the
    :data:`PLAN_CACHE_SIZE` most recent kept."""

    def __init__(self, manifest: ModelManifest, angles: np.ndarray, mask_margin_m: float) -> None:
        self.manifest = manifest
        self.angles = angles
        """(R,) rotation angles, radians."""
        self.mask_margin_m = mask_margin_m
        self._plans: dict[
            tuple[OrthographicCamera, BinGeometry, tuple[float | None, ...]], EvaluationPlan
        ] = {}

    def get(
        self,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
        widths_m: tuple[float | None, ...],
    ) -> EvaluationPlan:
        """The plan for images of ``camera`` (at the model's pixel size or an integer multiple
        finer) looking at ``bin_geometry``, with one output per entry of ``widths_m`` (a grasp
        primitive's opening, or None: no jaw check)."""
        key = (camera, bin_geometry, widths_m)
        if key not in self._plans:
            trained = self.manifest.bin_size_m
            given = (bin_geometry.length_m, bin_geometry.width_m, bin_geometry.depth_m)
            if not np.allclose(trained, given, atol=1e-4):
                warnings.warn(
                    f"the model was trained for a {trained} m bin, used on a {given} m bin",
                    stacklevel=3,
                )
            check_scene(camera, bin_geometry)
            k = self._resample_factor(camera)
            network_camera = camera.resized(self.manifest.pixel_size_m) if k > 1 else camera
            if len(self._plans) >= PLAN_CACHE_SIZE:
                self._plans.pop(next(iter(self._plans)))
            self._plans[key] = evaluation_plan(
                network_camera, bin_geometry, self.angles, widths_m, k, self.mask_margin_m
            )
        return self._plans[key]

    def _resample_factor(self, camera: OrthographicCamera) -> int:
        """The integer ratio of the model's pixel size to ``camera``'s, or ControllerError."""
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
        return k


def check_geometry(manifest: ModelManifest) -> None:
    """Raise :class:`~pipeline.artifacts.ArtifactError` unless the model's window, stride and
    rotation limit are the controllers' (section 5.1.2)."""
    if manifest.window_px != WINDOW_PX or manifest.stride != STRIDE:
        raise ArtifactError(
            f"the controller's geometry is a {WINDOW_PX} px window at stride {STRIDE}, the "
            f"model has {manifest.window_px} px at stride {manifest.stride}"
        )
    if not math.isclose(manifest.rotation_limit_rad, ROTATION_LIMIT_RAD):
        raise ArtifactError(
            f"rotation limit {manifest.rotation_limit_rad} rad differs from {ROTATION_LIMIT_RAD}"
        )


def check_images(
    depth: np.ndarray, color: np.ndarray | None, camera: OrthographicCamera, needs_color: bool
) -> None:
    """Raise :class:`ControllerError` unless ``depth`` (H, W) float32 metres and ``color``
    (H, W, 3) uint8 (or None) fit ``camera`` and the model (``needs_color``)."""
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
    usable = usable_depth_mask(depth, camera)
    fraction = float(usable.mean())
    if fraction < MIN_VALID_DEPTH_FRACTION:
        raise ControllerError(
            f"only {fraction:.0%} of the depth image is usable (at least "
            f"{MIN_VALID_DEPTH_FRACTION:.0%} needed; {_unusable_causes(depth, camera)}): is the "
            "camera working, and is its height right?"
        )


def usable_depth_mask(depth: np.ndarray, camera: OrthographicCamera) -> np.ndarray:
    """(H, W) bool: depth that can be a surface of the scene: finite, positive (0 is what many
    depth cameras send for "no data") and at most :data:`MAX_BELOW_FLOOR_M` beyond the floor
    (``camera.height_m``)."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(depth) & (depth > 0) & (depth <= camera.height_m + MAX_BELOW_FLOOR_M)


def _unusable_causes(depth: np.ndarray, camera: OrthographicCamera) -> str:
    """The share of each kind of unusable depth, e.g. ``"NaN or infinite 10 %, zero 80 %"``."""
    finite = np.isfinite(depth)
    with np.errstate(invalid="ignore"):
        causes = {
            "NaN or infinite": ~finite,
            "zero (no data)": depth == 0,
            "negative": depth < 0,
            f"beyond the floor ({camera.height_m:.3g} m away)": finite
            & (depth > camera.height_m + MAX_BELOW_FLOOR_M),
        }
    return ", ".join(f"{name} {m.mean():.0%}" for name, m in causes.items() if m.any())


def usable_depth(depth: np.ndarray, camera: OrthographicCamera) -> np.ndarray:
    """``depth`` with its unusable pixels (:func:`usable_depth_mask`) as NaN, the missing-depth
    value every reader of depth skips; ``depth`` itself where all are usable."""
    usable = usable_depth_mask(depth, camera)
    return depth if usable.all() else np.where(usable, depth, np.float32(np.nan))


def check_scene(camera: OrthographicCamera, bin_geometry: BinGeometry) -> None:
    """Raise :class:`ControllerError` unless ``camera`` (centred over the bin) is above the
    bin's rim and its image covers the whole bin."""
    if not camera.height_m > bin_geometry.depth_m:
        raise ControllerError(
            f"the camera is {camera.height_m} m above the bin floor, not above the bin's "
            f"{bin_geometry.depth_m} m rim: a top-down camera must look into the bin"
        )
    view = (camera.view_width_m, camera.view_height_m)
    size = (bin_geometry.length_m, bin_geometry.width_m)
    if any(v < b - camera.pixel_size_m for v, b in zip(view, size, strict=True)):
        raise ControllerError(
            f"the image covers {view[0]:.3g} x {view[1]:.3g} m, the bin is {size[0]:.3g} x "
            f"{size[1]:.3g} m: the camera must see the whole bin"
        )


@dataclass(frozen=True)
class SeenImage:
    """What :meth:`infer` saw: the input camera and a digest of the depth image, so that a
    ``select`` on another image or camera is refused (its heights would not be those rated)."""

    camera: OrthographicCamera
    digest: str
    """BLAKE2b of the depth image's shape and bytes."""

    @classmethod
    def of(cls, depth: np.ndarray, camera: OrthographicCamera) -> SeenImage:
        data = np.ascontiguousarray(depth)
        digest = hashlib.blake2b(repr(data.shape).encode(), digest_size=16)
        digest.update(data.data)
        return cls(camera, digest.hexdigest())

    def check(self, depth: np.ndarray, camera: OrthographicCamera, what: str = "") -> None:
        """Raise :class:`ControllerError` unless ``depth`` and ``camera`` are the ones seen."""
        name = f"{what} " if what else ""
        if camera != self.camera:
            raise ControllerError(
                f"the {name}camera given to select, {camera}, is not the one infer saw, "
                f"{self.camera}"
            )
        if not isinstance(depth, np.ndarray) or SeenImage.of(depth, camera) != self:
            raise ControllerError(
                f"the {name}depth image given to select is not the one infer saw: pass the same "
                "image to both"
            )


def network_image(
    depth: np.ndarray,
    color: np.ndarray | None,
    camera: OrthographicCamera,
    plan: EvaluationPlan,
    manifest: ModelManifest,
) -> torch.Tensor:
    """The checked, resampled (C, H, W) float32 network input of one image for ``plan``:
    depth (H, W) float32 metres, color (H, W, 3) uint8 RGB or None; colour is used only if
    the model takes it (``manifest.input_channels``)."""
    needs_color = len(manifest.input_channels) > 1
    check_images(depth, color, camera, needs_color)
    depth = usable_depth(depth, camera)
    color = color if needs_color else None
    if plan.resample_factor > 1:
        size = (plan.camera.width_px, plan.camera.height_px)
        depth = resample_depth(depth, size)
        color = resample_color(color, size) if color is not None else None
    image = network_input(depth, color, plan.camera)  # (C, H, W)
    if manifest.height_scale_m != HEIGHT_SCALE_M:
        image[0] *= HEIGHT_SCALE_M / manifest.height_scale_m
    return torch.from_numpy(image)
