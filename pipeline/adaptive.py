"""Model-based adaptive primitives for 6-DoF grasping (thesis section 5.2): the lateral angles.

The learned network keeps choosing the planar pose ``(x, y, a)`` and the pre-shaped width; this
module computes the lateral rotations ``(b, c)`` of that grasp from the depth image alone, by
the controller ``C_bc`` of section 5.2.2 (eq. 5.4), clipped to the collision-free interval of
section 5.2.3. It is deterministic and continuous, so the network can learn the reward of the
*adapted* grasp (Fig. 5.12).

Frames (:mod:`pipeline.geometry`): the gripper frame's x is the closing direction, y runs
along the pads' width, z along the fingers up to the hand; a pose turns by ``rot_z(a)
rot_x(b) rot_y(c)``. The finger axis of ``(b, c)`` is ``(sin c, -sin b cos c, cos b cos c)`` in
the frame turned by ``a``, so a hand orthogonal to a surface ``s(x, y)`` has ``tan b = ds/dy``
and ``tan c = -ds/dx``. The thesis' beta is ``b`` (rotation about the closing direction:
collision avoidance) and its gamma is ``c`` (rotation about the pads' width: grasp quality).

Reading of the thesis where it is ambiguous (docs/deviations.md):

* beta: the weighted mean of the slope across the jaws, the Gaussian weight (sigma = 1.5
  finger widths) normalised, with the sign of 5.2.2 as printed (``tan b = -g`` for a plane of
  slope g across the jaws in this module's rotation convention): the finger axis leans
  towards the rising side, against the surface normal. On the planar model's own grasps of
  5 of 20 (40 trials, same seeds, the model-based check on) the adapter so (gamma off)
  grasped 90.5 %, the planar grasps 93.0 % and the adapter read normal-aligned with gamma
  67.1 % (b alone normal-aligned 85.8 %; docs/results.md);
* gamma: the case distinction of 5.2.2 cannot hold as printed (with ``gamma_l`` in (-pi, 0)
  and ``gamma_r`` in (0, pi) its first case never holds). Read with the surface normals'
  tilts ``t_lo = atan(-max g)`` and ``t_hi = atan(-min g)`` of the steepest slopes ``g(y)``
  along the closing direction: when the profile falls to both sides (``min g <= 0 <= max
  g``, both flanks of an object visible) ``c = (t_lo + t_hi) / 2 + c_m``; when only one flank
  is visible, the approach turns towards being antiparallel to that flank's steepest normal,
  ``c = (rho t + c_m) / (1 + rho)``; ``c_m = atan(-mean g)`` is the mean normal (the thesis'
  ``gamma_m``) and ``rho`` the certainty (0.5). It enters the adapted c with
  :attr:`LateralConfig.gamma_weight`, 0 by default (a deviation): on the same trials c alone
  cost the planar model's grasps 17 points with this sign and 7.5 with the other (76.0 and
  85.5 against 93.0 %);
* the collision interval of 5.2.3 is computed numerically rather than by its closed form
  (printed garbled): the hand above the fingers is a rectangle (``d_l`` to ``d_u`` along the
  finger axis, ``2 r`` wide) turned about the TCP, and so are the fingers themselves from
  :data:`FINGER_CHECK_FROM_M` above their tips up to the palm (not in the thesis: with the
  palm alone, tilting about the closing direction swept the fingers into neighbours and took
  a planar model's grasps from 90.9 % to 42.9 %; with the fingers, 69.8 %, measured by
  ``benchmarks/lateral_ablation.py``); an angle is free when no surface of the maximum profile
  under each part reaches into it, and each angle is clipped to the free interval around the
  planar grasp (0) that it lies in.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.geometry import OrthographicCamera, Pose


@dataclass(frozen=True)
class GripperModel:
    """The gripper as the lateral controller sees it: metres (the simulated hand's defaults).

    ``finger_length_m`` is ``d_l`` (fingertips to the palm); the palm, ``palm_length_m`` along
    the closing direction, ``palm_width_m`` across it and ``palm_height_m`` along the fingers,
    is the collision rectangle of 5.2.3 (``d_u = d_l + palm_height_m``).
    """

    finger_length_m: float = 0.10
    finger_width_m: float = 0.02
    finger_thickness_m: float = 0.01
    palm_length_m: float = 0.13
    palm_width_m: float = 0.05
    palm_height_m: float = 0.04

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not value > 0:
                raise ValueError(f"GripperModel.{name} must be positive, got {value}")


@dataclass(frozen=True)
class LateralConfig:
    """Parameters of the lateral controller (section 5.2.2) and its collision check (5.2.3)."""

    certainty: float = 0.5
    """``rho`` of 5.2.2: how far a one-sided profile turns the hand towards that side's normal."""
    max_tilt_rad: float = 0.5
    """Both angles are cropped to this (Fig. 5.14: the learned angles stay within ~0.5 rad)."""
    weight_sigma_fingers: float = 1.5
    """Sigma of beta's Gaussian weight, in finger widths (5.2.2: ``N(0, 1.5 finger width)``)."""
    window_across_m: float = 0.03
    """Half extent ``d_y`` of the gradient window across the jaws (along y)."""
    clearance_m: float = 0.005
    """The palm must stay this far above every surface of the profile."""
    step_rad: float = 0.02
    """Resolution of the collision interval's search."""
    gamma_weight: float = 0.0
    """Weight of 5.2.2's gamma in the adapted c: 1 is the thesis' controller, 0 (the default,
    a deviation measured in the module's docstring) keeps c planar."""

    def __post_init__(self) -> None:
        if self.certainty < 0:
            raise ValueError(f"certainty must be >= 0, got {self.certainty}")
        if not 0 < self.max_tilt_rad < np.pi / 2:
            raise ValueError(f"max_tilt_rad must be in (0, pi/2), got {self.max_tilt_rad}")
        if not 0 < self.step_rad <= 0.1:
            raise ValueError(f"step_rad must be in (0, 0.1], got {self.step_rad}")
        if self.window_across_m <= 0 or self.weight_sigma_fingers <= 0:
            raise ValueError("window_across_m and weight_sigma_fingers must be positive")
        if self.clearance_m < 0:
            raise ValueError(f"clearance_m must be >= 0, got {self.clearance_m}")
        if not 0.0 <= self.gamma_weight <= 1.0:
            raise ValueError(f"gamma_weight must be in [0, 1], got {self.gamma_weight}")


@dataclass(frozen=True)
class LateralAngles:
    """The adapted lateral angles of one grasp and how they came about (radians).

    ``b_model``/``c_model`` are the controller's angles before clipping; ``b_free``/``c_free``
    the collision-free intervals ``[lo, hi]`` around the planar grasp.
    """

    b: float
    c: float
    b_model: float
    c_model: float
    b_free: tuple[float, float]
    c_free: tuple[float, float]


@dataclass(frozen=True)
class HeightWindow:
    """Heights around a grasp point in the gripper frame turned by its yaw (metres).

    ``heights[i, j]`` is at ``(u[j], v[i])``: ``u`` along the closing direction, ``v`` across
    it, both ascending, ``step_m`` apart; NaN outside the image or next to a missing pixel.
    """

    heights: np.ndarray
    u: np.ndarray
    v: np.ndarray
    step_m: float


def height_window(
    heights: np.ndarray,
    camera: OrthographicCamera,
    x: float,
    y: float,
    a: float,
    half_extent_m: tuple[float, float],
) -> HeightWindow:
    """The height map around ``(x, y)`` in the gripper frame turned by ``a``, ``u`` from
    ``-half_extent_m[0]`` to ``+``, ``v`` likewise with ``half_extent_m[1]``, sampled at the
    camera's pixel size (bilinear).

    heights: (H, W) bin-frame surface heights in metres (NaN = no depth).
    """
    step = camera.pixel_size_m
    nu = int(np.ceil(half_extent_m[0] / step))
    nv = int(np.ceil(half_extent_m[1] / step))
    u = np.arange(-nu, nu + 1) * step
    v = np.arange(-nv, nv + 1) * step
    uu, vv = np.meshgrid(u, v)
    cos, sin = np.cos(a), np.sin(a)
    px, py = camera.xy_to_pixel(x + cos * uu - sin * vv, y + sin * uu + cos * vv)
    window = cv2.remap(
        heights.astype(np.float32),
        px.astype(np.float32),
        py.astype(np.float32),
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    return HeightWindow(window, u, v, step)


def _nanmean(values: np.ndarray, weights: np.ndarray | None = None) -> float:
    finite = np.isfinite(values)
    if weights is None:
        weights = np.ones_like(values)
    total = float(np.sum(weights[finite]))
    return float(np.sum(values[finite] * weights[finite]) / total) if total > 0 else 0.0


def model_angles(
    window: HeightWindow, width_m: float, gripper: GripperModel, config: LateralConfig
) -> tuple[float, float]:
    """The controller ``C_bc`` of 5.2.2 on a height window (:func:`height_window`): ``(b, c)``,
    c weighted by ``config.gamma_weight``.

    The gradient window spans the open jaws along the closing direction (``d_x`` = half the
    pre-shaped ``width_m`` plus a finger's thickness) and ``config.window_across_m`` across.
    """
    u, v = window.u, window.v
    in_u = np.abs(u) <= width_m / 2 + gripper.finger_thickness_m
    in_v = np.abs(v) <= config.window_across_m
    patch = window.heights[np.ix_(in_v, in_u)]
    ds_dv, ds_du = np.gradient(patch, window.step_m)
    sigma = config.weight_sigma_fingers * gripper.finger_width_m
    weight = np.broadcast_to(np.exp(-0.5 * (v[in_v] / sigma) ** 2)[:, None], patch.shape)
    b = float(np.arctan(-_nanmean(ds_dv, weight)))
    slopes = np.array([_nanmean(row) for row in ds_du])
    c_mean = float(np.arctan(-_nanmean(ds_du)))
    if slopes.size == 0:
        return b, config.gamma_weight * c_mean
    tilt_lo, tilt_hi = np.arctan(-slopes.max()), np.arctan(-slopes.min())
    rho = config.certainty
    if slopes.min() <= 0 <= slopes.max():
        c = 0.5 * (tilt_lo + tilt_hi) + c_mean
    elif slopes.max() < 0:  # falls towards +x only: the flank faces +x
        c = (rho * tilt_hi + c_mean) / (1 + rho)
    else:  # rises towards +x only: the flank faces -x
        c = (rho * tilt_lo + c_mean) / (1 + rho)
    return b, float(config.gamma_weight * c)


def _max_profile(window: HeightWindow, keep_axis: int, extent: np.ndarray) -> np.ndarray:
    """Maximum of the window over the rotation axis within ``extent`` (a mask along it), kept
    along ``keep_axis`` (0: a function of the rows' v, 1: of the columns' u); -inf where no
    height is known."""
    part = window.heights[:, extent] if keep_axis == 0 else window.heights[extent, :]
    return np.max(np.where(np.isfinite(part), part, -np.inf), axis=1 - keep_axis)


FINGER_CHECK_FROM_M = 0.01
"""The fingers' part of the collision check starts this far up from the fingertips: what the
fingertips themselves meet, the guarded approach stops on, as for a planar grasp."""


@dataclass(frozen=True)
class _Body:
    """A rectangle of the gripper in the plane of one lateral angle and the surface it must
    clear: metres along the finger axis from the TCP and across it (at tau = 0, across is the
    lateral coordinate), with the maximum profile of the depth image under that part."""

    profile: np.ndarray
    lateral_m: np.ndarray
    along_m: tuple[float, float]
    across_m: tuple[float, float]


def _collides(bodies: list[_Body], tcp_z: float, tau: float, clearance_m: float) -> bool:
    """Whether any body, turned by ``tau`` about the TCP in the plane of ``(lateral, z)``,
    reaches below its profile (plus the clearance)."""
    for body in bodies:
        tt, ww = np.meshgrid(np.linspace(*body.along_m, 9), np.linspace(*body.across_m, 15))
        # Axis (sin tau, cos tau) and its perpendicular (cos tau, -sin tau) in (lateral, z).
        q = tt * np.sin(tau) + ww * np.cos(tau)
        z = tcp_z + tt * np.cos(tau) - ww * np.sin(tau)
        surface = np.interp(q.ravel(), body.lateral_m, body.profile, left=-np.inf, right=-np.inf)
        if np.any(z.ravel() < surface + clearance_m):
            return True
    return False


def free_interval(bodies: list[_Body], tcp_z: float, config: LateralConfig) -> tuple[float, float]:
    """The collision-free interval ``[lo, hi]`` (radians, within the max tilt) around the
    planar grasp (0) of one lateral angle, by stepping outwards until a part of the gripper
    touches its profile (section 5.2.3). ``(0, 0)`` when the planar gripper itself does."""

    def blocked(tau: float) -> bool:
        return _collides(bodies, tcp_z, tau, config.clearance_m)

    if blocked(0.0):
        return 0.0, 0.0
    bounds = []
    for sign in (-1.0, 1.0):
        edge = 0.0
        for tau in np.arange(config.step_rad, config.max_tilt_rad + 1e-9, config.step_rad):
            if blocked(sign * tau):
                break
            edge = sign * float(tau)
        bounds.append(edge)
    return bounds[0], bounds[1]


def lateral_angles(
    heights: np.ndarray,
    camera: OrthographicCamera,
    x: float,
    y: float,
    z: float,
    a: float,
    width_m: float,
    gripper: GripperModel | None = None,
    config: LateralConfig | None = None,
) -> LateralAngles:
    """The adapted ``(b, c)`` of a planar grasp ``(x, y, z, a)`` of pre-shaped ``width_m``.

    heights: (H, W) bin-frame surface heights (metres, NaN = no depth) of the top-down
    camera ``camera`` (``camera.depth_to_z(depth)``). The controller of 5.2.2 gives the model
    angles; both are cropped to ``config.max_tilt_rad`` and clipped into their free interval
    of 5.2.3, searched on the maximum profiles along each rotation axis under the palm and
    under the fingers above their tips (b turns about the closing direction, so its profiles
    run across the jaws; c about the pads' width, so its profiles run along the closing
    direction).
    """
    gripper = gripper or GripperModel()
    config = config or LateralConfig()
    reach = gripper.finger_length_m + gripper.palm_height_m + gripper.palm_length_m / 2
    window = height_window(heights, camera, x, y, a, (reach, reach))
    b_model, c_model = model_angles(window, width_m, gripper, config)
    u, v, step = window.u, window.v, window.step_m
    # b turns the finger axis to (-sin b, cos b) in the (v, z) plane: its lateral axis is -v.
    # The palm spans its length along u; the fingers stand in the pads' columns of u (the
    # object between the jaws is not in their way). c turns it to (sin c, cos c) in (u, z).
    d_l, d_u = gripper.finger_length_m, gripper.finger_length_m + gripper.palm_height_m
    fingers_along = (min(FINGER_CHECK_FROM_M, d_l), d_l)
    inner, outer = width_m / 2, width_m / 2 + gripper.finger_thickness_m
    pads = (np.abs(u) >= inner - step / 2) & (np.abs(u) <= outer + step / 2)
    half_palm_w, half_palm_l = gripper.palm_width_m / 2, gripper.palm_length_m / 2
    half_finger_w = gripper.finger_width_m / 2

    def across_v(extent: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _max_profile(window, 0, extent)[::-1], -v[::-1]

    b_bodies = [
        _Body(*across_v(np.abs(u) <= half_palm_l), (d_l, d_u), (-half_palm_w, half_palm_w)),
        _Body(*across_v(pads), fingers_along, (-half_finger_w, half_finger_w)),
    ]
    palm_profile = _max_profile(window, 1, np.abs(v) <= half_palm_w)
    finger_profile = _max_profile(window, 1, np.abs(v) <= half_finger_w + step / 2)
    c_bodies = [
        _Body(palm_profile, u, (d_l, d_u), (-half_palm_l, half_palm_l)),
        _Body(finger_profile, u, fingers_along, (inner, outer)),
        _Body(finger_profile, u, fingers_along, (-outer, -inner)),
    ]
    b_free = free_interval(b_bodies, z, config)
    c_free = free_interval(c_bodies, z, config)
    limit = config.max_tilt_rad
    b = float(np.clip(np.clip(b_model, -limit, limit), *b_free))
    c = float(np.clip(np.clip(c_model, -limit, limit), *c_free))
    return LateralAngles(b, c, b_model, c_model, b_free, c_free)


def fingertip_drop(gripper: GripperModel, width_m: float, b: float, c: float) -> float:
    """How far (metres, >= 0) the lowest fingertip corner of jaws opened to ``width_m`` lies
    below the TCP when the hand is turned by ``(b, c)``: a planar hand's fingertips are level
    with its TCP, a tilted one dips a pad's corner by up to half its opening times sin c."""
    rotation = Pose(0.0, 0.0, 0.0, 0.0, b, c).rotation_matrix()
    xs = (width_m / 2, width_m / 2 + gripper.finger_thickness_m)
    corners = np.array(
        [
            (side * x, across * gripper.finger_width_m / 2, 0.0)
            for side in (-1.0, 1.0)
            for x in xs
            for across in (-1.0, 1.0)
        ]
    )
    return float(max(0.0, -np.min(corners @ rotation[2])))


@dataclass(frozen=True)
class LateralAdapter:
    """Completes a planar grasp pose with its lateral angles (the adaptive primitive of 5.2):
    what a controller or policy of a 6-DoF cell applies to every grasp it selects."""

    gripper: GripperModel = GripperModel()
    config: LateralConfig = LateralConfig()

    def adapt(
        self, depth: np.ndarray, camera: OrthographicCamera, pose: Pose, width_m: float
    ) -> tuple[Pose, LateralAngles]:
        """``pose`` (planar, bin frame) with the ``b, c`` of :func:`lateral_angles` on the
        depth image (H, W) float32 metres of ``camera`` (NaN = no depth), and those angles.

        The TCP rises by the :func:`fingertip_drop` of the tilt, so that the lowest fingertip
        ends where the planar height rule put the fingertips (else a tilted grasp near the
        floor stops on it: 10 of 33 force stops of adapted random grasps, measured)."""
        angles = lateral_angles(
            camera.depth_to_z(depth),
            camera,
            pose.x,
            pose.y,
            pose.z,
            pose.a,
            width_m,
            self.gripper,
            self.config,
        )
        z = pose.z + fingertip_drop(self.gripper, width_m, angles.b, angles.c)
        return Pose(pose.x, pose.y, z, pose.a, angles.b, angles.c), angles
