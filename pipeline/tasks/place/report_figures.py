"""The pick-and-place report's figures (thesis section 6.7): Figs. 6.6, 6.8 and 6.10 from
the metrics of :mod:`pipeline.tasks.place.report_metrics` and one example decision."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from pipeline.geometry import OrthographicCamera
from pipeline.inference.plan import heatmap_grid_xy
from pipeline.reports.common import plt, save_figure
from pipeline.tasks.place.report_metrics import FIG_6_6_PROPOSALS, MODES, mode_key

# --- figures ------------------------------------------------------------------------------


def placement_error_figure(placement: Mapping, path: Path) -> None:
    """Fig. 6.8: mean translation (mm) and rotation (°) error per scenario, default and
    separated side by side, with standard-error bars; a mode without a defined mean has no
    bar and is marked "n/a"."""
    scenarios = list(placement)
    if not scenarios:
        raise ValueError("no placement scenarios to draw")
    fig, axes = plt.subplots(1, 2, figsize=(max(6.0, 1.6 * len(scenarios) + 3), 3.6))
    width = 0.8 / len(MODES)
    x = np.arange(len(scenarios))
    for ax, key, label in (
        (axes[0], "translation_error_mm", "translation error (mm)"),
        (axes[1], "rotation_error_deg", "rotation error (°)"),
    ):
        for k, mode in enumerate(MODES):
            stats = [placement[s].get(mode, {}).get(key, {}) for s in scenarios]
            mean = np.array([np.nan if s.get("mean") is None else s["mean"] for s in stats])
            se = np.array([np.nan if s.get("se") is None else s["se"] for s in stats])
            offset = x + (k - (len(MODES) - 1) / 2) * width
            ax.bar(offset, np.nan_to_num(mean), width, yerr=se, capsize=3, label=mode)
            for xi, m in zip(offset, mean, strict=True):
                if np.isnan(m):
                    ax.text(xi, 0, "n/a", ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, [s.replace("/", "\n") for s in scenarios], fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Placement error, mean ± standard error (Fig. 6.8)", fontsize=10)
    save_figure(fig, path)


def selection_figure(selection: Mapping, path: Path) -> None:
    """Fig. 6.10: success rate (%) of the model, template matching and random selection
    (analytic, hatched), with binomial standard-error bars and k / n labels."""
    names, rates, errors, labels = [], [], [], []
    for mode in sorted((m for m in selection if m != "random_success_rate"), key=mode_key):
        s = selection[mode]
        if not s["trials"]:
            continue
        names.append({"default": "model", "template_matching": "template matching"}.get(mode, mode))
        rates.append(100 * s["success_rate"])
        errors.append(100 * s["success_rate_se"])
        labels.append(f"{s['correct']} / {s['trials']}")
    if not names:
        raise ValueError("no selection trials to draw")
    names.append("random")
    rates.append(100 * selection["random_success_rate"])
    errors.append(np.nan)
    labels.append("analytic")
    fig, ax = plt.subplots(figsize=(4.5, 3.4))
    colors = [f"C{k}" for k in range(len(names) - 1)] + ["C7"]
    bars = ax.bar(names, rates, yerr=errors, capsize=4, color=colors)
    bars[-1].set_hatch("//")
    for bar, rate, error, text in zip(bars, rates, errors, labels, strict=True):
        top = rate + np.nan_to_num(error)
        ax.text(bar.get_x() + bar.get_width() / 2, top + 2, text, ha="center", fontsize=8)
    ax.set_ylim(0, 112)
    ax.set_ylabel("success rate (%)")
    ax.set_title("1-out-of-5 selection (Fig. 6.10)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    save_figure(fig, path)


def _scene_panel(ax, observation, title: str, heat=None, pixel_size_m=None, points=None):
    """A scene's height image (m above the floor, grey), optionally with a reward heatmap
    (blue 0 to red 1, cells without a reward transparent) and proposals (white dots)."""
    camera = observation.camera
    heights = np.nan_to_num(camera.depth_to_z(observation.depth), nan=0.0)
    ax.imshow(heights, cmap="gray", vmin=0, vmax=max(float(heights.max()), 1e-3))
    mesh = None
    if heat is not None:
        u, v = camera.xy_to_pixel(*heatmap_grid_xy(np.shape(heat), pixel_size_m))
        shown = np.ma.masked_where(~(np.asarray(heat) > 0), heat)
        mesh = ax.pcolormesh(u, v, shown, cmap="jet", vmin=0, vmax=1, alpha=0.5, shading="nearest")
    if points is not None and len(points):
        pu, pv = camera.xy_to_pixel(points[:, 0], points[:, 1])
        ax.plot(pu, pv, ".", color="white", ms=3)
    ax.set_xlim(-0.5, camera.width_px - 0.5)
    ax.set_ylim(camera.height_px - 0.5, -0.5)
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()
    return mesh


def _draw_action(ax, camera: OrthographicCamera, pose, width_m: float) -> None:
    """A grasp or place (magenta): a cross at (x, y), the jaws' line of ``width_m`` along a."""
    dx, dy = width_m / 2 * math.cos(pose.a), width_m / 2 * math.sin(pose.a)
    u, v = camera.xy_to_pixel(
        np.array([pose.x - dx, pose.x + dx]), np.array([pose.y - dy, pose.y + dy])
    )
    ax.plot(u, v, "-", color="magenta", lw=2)
    cu, cv = camera.xy_to_pixel(pose.x, pose.y)
    ax.plot([float(cu)], [float(cv)], "x", color="magenta", ms=9, mew=2)


def heatmap_figure(example: Mapping, pixel_size_m: float, path: Path) -> None:
    """Fig. 6.6: the grasp scene's height image with psi_g (mean over rotations and
    primitives), the first :data:`FIG_6_6_PROPOSALS` grasp proposals (white) and the chosen
    grasp (magenta: centre and open jaws); the place scene with psi_p1, the place proposals
    and the chosen place; the goal image. ``pixel_size_m`` is the model's (the heatmaps'
    output grid); ``example`` holds the observations ``"grasp"``, ``"place"``, ``"goal"`` and
    the ``"decision"``."""
    decision = example["decision"]
    proposals = decision.proposals
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, scene, heat, xy, pose, title in (
        (
            axes[0],
            "grasp",
            decision.grasp_heatmap,
            None if proposals is None else proposals.grasp_xy,
            decision.grasp_pose,
            f"grasp scene: ψ_g\nchosen: ψ_g = {decision.psi_g:.2f}",
        ),
        (
            axes[1],
            "place",
            decision.place_heatmap,
            None if proposals is None else proposals.place_xy,
            decision.place_pose,
            f"place scene: ψ_p1\nchosen: ψ_p = {decision.psi_p:.2f}, r = {decision.reward:.2f}",
        ),
    ):
        points = None if xy is None else np.asarray(xy)[:FIG_6_6_PROPOSALS]
        mesh = _scene_panel(ax, example[scene], title, heat, pixel_size_m, points)
        _draw_action(ax, example[scene].camera, pose, decision.gripper_width_m)
    _scene_panel(axes[2], example["goal"], "goal image\n(demonstration)")
    fig.colorbar(mesh, ax=axes[:2].tolist(), label="estimated reward", shrink=0.8)
    save_figure(fig, path)
