"""The planar grasping report (thesis section 5.1.3-5.1.4): Table 5.1, Figs. 5.2, 5.5, 5.7.

Pure functions over measured results; the closed-loop trials themselves run in the simulated
cell (``sim_collect.evaluate``). ``metrics.json`` is shaped
``{"scenarios": {"<set>/<n>_of_<m>": {"grasp_rate", "grasp_rate_se", "attempts",
"picks_per_hour", ...}}, "controller_ms": {"median", "p95"}, ...}``. A scenario evaluated with
the simulator's ground-truth oracle beside the model also has ``oracle`` (its mode),
``oracle_grasp_rate``, ``oracle_grasp_rate_se``, ``oracle_attempts``, ``oracle_successes``,
``oracle_incomplete_trials`` and ``wall_blocked_objects`` (plain numbers: this module never
sees the simulator).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.reports.common import plt, save_figure
from pipeline.tasks.grasp.evaluation import HeatmapSample

THESIS_TABLE_5_1 = {
    "primitives/5_of_20": "95.9 ± 1.2 %",
}
"""Targets from the thesis to compare with (never written into our results)."""


def image_heatmap(sample: HeatmapSample) -> np.ndarray:
    """Mean reward over rotations and primitives in image cells of the output spacing.

    Cells as large as the output spacing are all covered inside the bin. Returns
    (H // cell, W // cell) for cells of ``cell`` camera pixels, NaN where no output falls.
    """
    camera = sample.camera
    cell_px = max(1, round(sample.output_spacing_m / camera.pixel_size_m))
    keep = np.ones(sample.x.shape, bool) if sample.mask is None else sample.mask
    values = sample.rewards.mean(axis=1)[keep]
    u, v = camera.xy_to_pixel(sample.x[keep], sample.y[keep])
    cu = np.floor((u + 0.5) / cell_px).astype(int)
    cv = np.floor((v + 0.5) / cell_px).astype(int)
    shape = (camera.height_px // cell_px, camera.width_px // cell_px)
    inside = (cu >= 0) & (cu < shape[1]) & (cv >= 0) & (cv < shape[0])
    total = np.zeros(shape)
    count = np.zeros(shape)
    np.add.at(total, (cv[inside], cu[inside]), values[inside])
    np.add.at(count, (cv[inside], cu[inside]), 1)
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def heatmap_figure(samples: Sequence[HeatmapSample], path: Path) -> None:
    """Fig. 5.2: depth images with the mean grasp reward (blue 0 to red 1) and the chosen grasp."""
    fig, axes = plt.subplots(1, len(samples), figsize=(4.5 * len(samples), 3.2), squeeze=False)
    for ax, sample in zip(axes[0], samples, strict=True):
        cam = sample.camera
        extent = (
            -cam.view_width_m / 2,
            cam.view_width_m / 2,
            -cam.view_height_m / 2,
            cam.view_height_m / 2,
        )
        ax.imshow(sample.depth, cmap="gray_r", extent=extent)
        heat = ax.imshow(
            image_heatmap(sample),
            cmap="jet",
            vmin=0,
            vmax=1,
            alpha=0.55,
            extent=extent,
            interpolation="nearest",
        )
        ax.plot(*sample.chosen_xy, "w+", markersize=14, markeredgewidth=2)
        ax.set_title(sample.title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.colorbar(heat, ax=axes[0].tolist(), label="grasp probability")
    save_figure(fig, path)


def resolution_figure(sweep: dict, path: Path) -> None:
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.2))
    left.plot(sweep["rotation_resolution_deg"], sweep["max_reward_by_rotations"], "o-")
    left.set_xlabel("rotational resolution (deg)")
    left.set_ylabel("max grasp reward")
    left.invert_xaxis()
    right.plot(sweep["translation_resolution_mm"], sweep["max_reward_by_translation"], "o-")
    right.set_xlabel("translational resolution (mm)")
    right.invert_xaxis()
    for ax in (left, right):
        ax.grid(alpha=0.3)
    save_figure(fig, path)


def dataset_size_figure(rounds: Sequence[dict], path: Path) -> None:
    """Fig. 5.5 style: collection grasp rate and model validation metrics vs dataset size."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.4))
    before = [r["attempts_before"] for r in rounds]
    sizes = [r["dataset_attempts"] for r in rounds]
    left.plot(before, [r["collect_grasp_rate"] for r in rounds], "o-", label="collection")
    left.set_xlabel("attempts the collecting model saw")
    left.set_ylabel("grasp rate while collecting")
    left.grid(alpha=0.3)
    right.plot(sizes, [r.get("final_val_bce", np.nan) for r in rounds], "o-", label="BCE")
    right.plot(
        sizes,
        [r.get("final_val_precision_top5", np.nan) for r in rounds],
        "s-",
        label="precision of the top 5 %",
    )
    right.set_xlabel("training attempts (scored on the final val split)")
    right.legend()
    right.grid(alpha=0.3)
    save_figure(fig, path)


def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


def _oracle(scenario: dict) -> str:
    """The oracle's grasp rate cell of a scenario row: ``"97.0 ± 1.2 (lookahead)"`` or –."""
    if "oracle_grasp_rate" not in scenario:
        return "–"
    rate = f"{_pct(scenario['oracle_grasp_rate'])} ± {_pct(scenario['oracle_grasp_rate_se'])}"
    mode = scenario.get("oracle")
    return f"{rate} ({mode})" if mode else rate


def _protocol_text(metrics: dict) -> str:
    """How the trials deviate from section 5.1.3 (``repeat_guard``, ``collision_check``)."""
    guard, check = metrics.get("repeat_guard"), metrics.get("collision_check")
    lines = []
    if guard:
        lines.append(
            f"A grasp after which the depth image did not change is not tried again within "
            f"{1e3 * guard['radius_m']:.0f} mm until the bin changes (`pipeline.repeat_guard`, "
            "a deviation from section 5.1.3: a simulated grasp that closes on air moves "
            "nothing, so Top(10) chose among the same spot's neighbours until the trial's "
            "limit); the oracle does not repeat such a grasp either. With every grasp ruled "
            "out the trial ends."
        )
    if check:
        lines.append(
            "The model-based collision check of section 5.3.3 runs on the planar grasps "
            "(`GraspController.collision_check`, a deviation: the thesis checks its 6-DoF "
            "grasps): a grasp whose fingers or palm would reach into the depth image is "
            "ruled out and the next one taken, at most 20 times per decision."
        )
    return " ".join(lines) or "Section 5.1.3's protocol as published."


def render_markdown(metrics: dict) -> str:
    lines = [
        "# Planar grasping: closed-loop evaluation",
        "",
        f"Model `{metrics['model_id']}`, trained on {metrics['training_rows']} grasp attempts. "
        "Evaluated in the simulated cell through the deployable controller: Top(1) after a "
        "success, Top(10) after a failure (section 5.1.3). A trial that has not taken n objects "
        "after 3 n + 20 attempts stops and counts as incomplete. Picks per hour use the "
        "simulated Ruckig motion times plus the measured controller time, not the real robot's.",
        "",
        _protocol_text(metrics),
        "",
        "## Grasp rate (Table 5.1)",
        "",
        "The oracle grasps on the same trials (the same objects dropped the same way) with "
        "the simulator's ground truth: the object poses and shapes give each object's grasp "
        "(rotation, pre-shaped width, height, both pads inside the walls), ranked by free "
        "pads; `lookahead` tries its top candidates from a snapshot of the simulation and "
        "keeps the first that succeeds, `heuristic` takes the best-ranked one. It is the "
        "cell's ceiling, not a model: where it fails, the gripper, bin or physics cannot do "
        "it. Wall-blocked: objects the oracle saw fitting a width only with a pad on a wall "
        "(per trial, summed).",
        "",
        "| scenario | grasp rate (%) | ± SE | oracle (%) | attempts (oracle) "
        "| trials (incomplete: model, oracle) | wall-blocked | picks / h | thesis |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, s in metrics["scenarios"].items():
        lines.append(
            f"| {key} | {_pct(s['grasp_rate'])} | {_pct(s['grasp_rate_se'])} | {_oracle(s)} "
            f"| {s['attempts']} ({s.get('oracle_attempts', '–')}) "
            f"| {s['trials']} ({s.get('incomplete_trials', 0)}, "
            f"{s.get('oracle_incomplete_trials', '–')}) | {s.get('wall_blocked_objects', '–')} "
            f"| {s['picks_per_hour']:.0f} | {THESIS_TABLE_5_1.get(key, '')} |"
        )
    published = metrics.get("as_published") or {}
    if published:
        lines += [
            "",
            "### As published (section 5.1.3: no repeat guard, no collision check)",
            "",
            "The same model and trials with Top(1) and Top(10) alone.",
            "",
            "| scenario | grasp rate, above (%) | grasp rate, as published (%) | ± SE "
            "| attempts: above, as published | incomplete trials: above, as published |",
            "|---|---|---|---|---|---|",
        ]
        for key, off in published.items():
            on = metrics["scenarios"].get(key, {})
            lines.append(
                f"| {key} | {_pct(on['grasp_rate']) if on else '–'} | {_pct(off['grasp_rate'])} "
                f"| {_pct(off['grasp_rate_se'])} | {on.get('attempts', '–')}, {off['attempts']} "
                f"| {on.get('incomplete_trials', '–')}, {off['incomplete_trials']} |"
            )
    comparison = metrics.get("height_rule_comparison")
    if comparison:
        other = comparison["height_rule"]
        lines += [
            "",
            "## Height rule (section 5.1.1)",
            "",
            f"The same model and trials with the grasp height of rule `{other}` instead of "
            f"`{metrics.get('height_rule', 'jaw_side')}` (`jaw_side`: never below the highest "
            "surface under either finger pad; `centre`: the depth at the grasp point alone, "
            "the guarded approach stopping on contact).",
            "",
            f"| scenario | grasp rate, `{metrics.get('height_rule', 'jaw_side')}` (%) "
            f"| grasp rate, `{other}` (%) | ± SE | attempts |",
            "|---|---|---|---|---|",
        ]
        for key, s in comparison["scenarios"].items():
            main = metrics["scenarios"].get(key)
            lines.append(
                f"| {key} | {_pct(main['grasp_rate']) if main else '–'} "
                f"| {_pct(s['grasp_rate'])} | {_pct(s['grasp_rate_se'])} | {s['attempts']} |"
            )
    timing = metrics["controller_ms"]
    lines += [
        "",
        "## Calculation time (section 5.1.4)",
        "",
        f"Controller end to end: median {timing['median']:.1f} ms, p95 {timing['p95']:.1f} ms "
        f"over {timing['count']} decisions (backend `{metrics['backend']}`).",
        "",
        "| step | median (ms) |",
        "|---|---|",
    ]
    for step, value in metrics["controller_steps_ms"].items():
        lines.append(f"| {step} | {value:.2f} |")
    lines += ["", "## Figures", ""]
    for name, caption in (
        ("heatmaps.png", "Mean grasp reward over rotations and widths (Fig. 5.2)"),
        ("resolution.png", "Maximum grasp reward against resolution (Fig. 5.7)"),
        ("dataset_size.png", "Grasp rate and validation metrics against dataset size (Fig. 5.5)"),
    ):
        if name in metrics["figures"]:
            lines.append(f"![{caption}]({name})\n\n*{caption}.*\n")
    if metrics.get("rounds"):
        lines += [
            "## Self-supervised rounds",
            "",
            "The grasp rate while collecting is that of the previous round's model. Each "
            "round's model is scored on the validation episodes of the final dataset (section "
            "5.1.3, Fig. 5.5); a random ranking's precision is the positive rate.",
            "",
            "| round | collected with a model of (attempts) | grasp rate while collecting (%) "
            "| model trained on (attempts) | BCE | precision of the top 5 % | positive rate |",
            "|---|---|---|---|---|---|---|",
        ]
        nan = float("nan")
        for r in metrics["rounds"]:
            lines.append(
                f"| {r['round']} | {r['attempts_before']} | {_pct(r['collect_grasp_rate'])} | "
                f"{r['dataset_attempts']} | {r.get('final_val_bce', nan):.3f} | "
                f"{r.get('final_val_precision_top5', nan):.3f} | "
                f"{r.get('final_val_positive_rate', nan):.3f} |"
            )
    return "\n".join(lines) + "\n"


def write_report(out_dir: Path, metrics: dict) -> None:
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
