"""Network inputs: image preprocessing, windows at an action pose, and rotated canvases.

Training crops a 32 x 32 window :math:`\\hat s` centred at the action pose (x, y, alpha) with its
x axis along the gripper's closing direction (thesis section 5.1.2, Fig. 5.6). Inference
rotates the whole image once per rotation index into a *canvas* and runs the fully
convolutional network on it; output pixel (i, j) of a canvas is the window whose top-left
corner is canvas pixel (2j, 2i). Both sample the source image at the same points with the
same bilinear interpolation (``grid_sample``), so the network's value at an output pixel
equals its value on the cropped window of :func:`output_poses` (tested).

Conventions: images are (C, H, W) float32 tensors at the camera's pixel size; a target pixel
(p, q) is offset ((p - (W-1)/2) * s, ((H-1)/2 - q) * s) from its frame's origin along the
frame's x and y axes, and the frame is rotated by alpha about z.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from pipeline.geometry import WINDOW_PX, BinGeometry, OrthographicCamera

HEIGHT_SCALE_M = 0.1
"""The height channel is metres above the bin floor divided by this (0.1 m -> 1.0)."""
MAX_HEIGHT_M = 0.2
CHANNELS_RGBD = ("height", "red", "green", "blue")


def network_input(
    depth: np.ndarray, color: np.ndarray | None, camera: OrthographicCamera
) -> np.ndarray:
    """(H, W) depth metres (+ (H, W, 3) uint8 colour) -> (C, H, W) float32 network input.

    Channel 0 is the height above the bin floor / HEIGHT_SCALE_M (missing depth -> 0), then
    r, g, b in [0, 1] when colour is given.
    """
    if depth.shape != (camera.height_px, camera.width_px):
        raise ValueError(
            f"depth image of shape {depth.shape} does not match the camera "
            f"({camera.height_px}, {camera.width_px})"
        )
    height = np.clip(np.nan_to_num(camera.depth_to_z(depth), nan=0.0), 0.0, MAX_HEIGHT_M)
    channels = [(height / HEIGHT_SCALE_M).astype(np.float32)]
    if color is not None:
        if color.shape != (*depth.shape, 3) or color.dtype != np.uint8:
            raise ValueError(f"colour must be {(*depth.shape, 3)} uint8, got {color.shape}")
        channels += list(np.moveaxis(color.astype(np.float32) / 255.0, 2, 0))
    return np.stack(channels)


def _target_offsets(width: int, height: int, pixel_size_m: float) -> np.ndarray:
    """(H, W, 2) metric offsets (dx, dy) of target pixels from the frame origin."""
    p = (np.arange(width) - (width - 1) / 2) * pixel_size_m
    q = ((height - 1) / 2 - np.arange(height)) * pixel_size_m
    dx, dy = np.meshgrid(p, q)
    return np.stack([dx, dy], axis=-1)


def sampling_grid(
    camera: OrthographicCamera,
    origins_xy: np.ndarray,
    angles: np.ndarray,
    width: int,
    height: int,
) -> torch.Tensor:
    """(B, height, width, 2) ``grid_sample`` grid of frames at ``origins_xy`` rotated by ``angles``.

    origins_xy: (B, 2) bin-frame metres; angles: (B,) radians. Target pixels have the
    camera's pixel size.
    """
    offsets = _target_offsets(width, height, camera.pixel_size_m)  # (H, W, 2)
    cos, sin = np.cos(angles)[:, None, None], np.sin(angles)[:, None, None]
    x = origins_xy[:, 0, None, None] + cos * offsets[..., 0] - sin * offsets[..., 1]
    y = origins_xy[:, 1, None, None] + sin * offsets[..., 0] + cos * offsets[..., 1]
    u, v = camera.xy_to_pixel(x, y)  # (B, H, W) source pixel coordinates
    gx = u / (camera.width_px - 1) * 2 - 1
    gy = v / (camera.height_px - 1) * 2 - 1
    return torch.from_numpy(np.stack([gx, gy], axis=-1).astype(np.float32))


def _sample(images: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    return F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=True)


def crop_windows(
    images: torch.Tensor,
    camera: OrthographicCamera,
    poses_xya: np.ndarray,
    size_px: int = WINDOW_PX,
) -> torch.Tensor:
    """Windows at action poses: (B, C, H, W) images, (B, 3) x, y, alpha -> (B, C, s, s).

    Image b is cropped at pose b; the window's x axis is the gripper's closing direction.
    """
    if images.ndim != 4 or len(images) != len(poses_xya):
        raise ValueError(
            f"need one pose per image, got {tuple(images.shape)} and {poses_xya.shape}"
        )
    grid = sampling_grid(camera, poses_xya[:, :2], poses_xya[:, 2], size_px, size_px)
    return _sample(images, grid)


def canvas_size_px(bin_geometry: BinGeometry, pixel_size_m: float) -> int:
    """Side of a square canvas whose outputs cover the bin at every rotation (even, >= 32)."""
    diagonal = math.hypot(bin_geometry.length_m, bin_geometry.width_m)
    side = math.ceil(diagonal / pixel_size_m) + WINDOW_PX
    return side + side % 2


def rotated_canvases(
    image: torch.Tensor, camera: OrthographicCamera, angles: np.ndarray, side_px: int
) -> torch.Tensor:
    """One (C, H, W) image -> (R, C, side, side) canvases, canvas r rotated by ``angles[r]``."""
    if image.ndim != 3:
        raise ValueError(f"expected one (C, H, W) image, got {tuple(image.shape)}")
    origins = np.zeros((len(angles), 2))
    grid = sampling_grid(camera, origins, np.asarray(angles, dtype=float), side_px, side_px)
    return _sample(image.expand(len(angles), -1, -1, -1), grid)


def output_poses(
    camera: OrthographicCamera, angles: np.ndarray, side_px: int
) -> tuple[np.ndarray, np.ndarray]:
    """Bin-frame (x, y) of every canvas output: two (R, H', W') arrays of metres.

    Output (r, i, j) is the window centred at canvas pixel (2j + 15.5, 2i + 15.5).
    """
    n = (side_px - WINDOW_PX) // 2 + 1
    centre = (side_px - 1) / 2
    j = np.arange(n)
    dx = (2 * j + (WINDOW_PX - 1) / 2 - centre) * camera.pixel_size_m
    dy = (centre - (2 * j + (WINDOW_PX - 1) / 2)) * camera.pixel_size_m
    dxx, dyy = np.meshgrid(dx, dy)  # (H', W'): columns j along x, rows i along -y
    cos = np.cos(angles)[:, None, None]
    sin = np.sin(angles)[:, None, None]
    return cos * dxx - sin * dyy, sin * dxx + cos * dyy
