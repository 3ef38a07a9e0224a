"""The grasping and shifting report (thesis section 5.4.3): Tables 5.9-5.10, Figs. 5.28, 5.31.

Pure functions over measured results; the closed-loop trials of the combined controller
(grasp if the maximum grasp probability exceeds psi_g, else shift if the maximum shift reward
exceeds rho_s, else declare the bin empty; Fig. 5.29) run in the simulated cell elsewhere.
``metrics.json`` is shaped ``{"model_id", "backend", "thresholds": {"grasp", "shift"},
"scenarios": {"<set>/<n>_of_<m>[/non_graspable]": {"grasp_rate", "grasp_rate_se",
"attempts", "successes", "shifts", "shifts_per_grasp", "trials", "incomplete_trials",
"bins_emptied", "bin_emptied_rate", "declared_empty_early", "picks_per_hour",
"motion_s_per_action", "start_graspable_rate", "per_shape", and with the oracle "oracle_*",
"wall_blocked_objects"}}, "threshold_sweep",
"dataset", "training", "controller_ms": {"median", "p95"}, "grasp_model_id"}``; everything
but the model id, backend, thresholds and scenarios is optional.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.reports.common import plt, save_figure
from pipeline.tasks.shift.evaluation import ShiftHeatmapSample, best_grasp_threshold

THESIS_TABLE_5_9 = {
    "blocks/1_of_1": "323 ± 3 PPH, 100 %, 0.02 shifts",
    "blocks/1_of_1/non_graspable": "170 ± 3, 98.2 ± 1.8 %, 1.02",
    "blocks/10_of_10": "272 ± 6, 98.4 ± 1.1 %, 0.10",
    "blocks/10_of_20": "299.6 ± 1.4, 100 %, 0",
    "blocks/20_of_20": "274 ± 3, 98.4 ± 1.0 %, 0.07",
}
"""Table 5.9 (real robot: PPH, grasp rate, shifts per grasp); targets, never our results."""

THESIS_TABLE_5_10_OVERALL = "92 ± 7 %, 1.2 ± 0.3 shifts"
"""Table 5.10, all novel objects from non-graspable positions (grasp rate, shifts)."""

THESIS_BEST_GRASP_THRESHOLD = 0.75
"""Fig. 5.31: psi_g with the most picks per hour (10 out of 10)."""

THESIS_SHIFT_DATASET = "mean shift reward 0.521 ± 0.112"
THESIS_SHIFT_TRAINING = "cross-validated MSE 0.053, about 14 % mean error of the difference"
THESIS_CONTROLLER = "about 30 ms network inference, under 100 ms per action with image capture"

HEAT_MIN = 0.5
"""Shift rewards below this (the shift lowers the grasp probability) are left transparent."""

BLOCKS = "blocks"
"""Object set of the Table 5.9 scenarios; other sets get the Table 5.10 per-shape table."""


def _check_sample(sample: ShiftHeatmapSample) -> None:
    cam = sample.camera
    if np.shape(sample.depth) != (cam.height_px, cam.width_px):
        raise ValueError(
            f"{sample.title}: depth {np.shape(sample.depth)} does not match the camera "
            f"({cam.height_px}, {cam.width_px})"
        )
    heat = np.shape(sample.heat)
    if len(heat) != 2 or np.shape(sample.x) != heat or np.shape(sample.y) != heat:
        raise ValueError(
            f"{sample.title}: heat {heat}, x {np.shape(sample.x)} and y {np.shape(sample.y)} "
            "must be the same 2-D shape"
        )
    if sample.color is not None and np.shape(sample.color) != (cam.height_px, cam.width_px, 3):
        raise ValueError(f"{sample.title}: color {np.shape(sample.color)} is not (H, W, 3)")
    for arrow in sample.arrows:
        if len(arrow) != 5:
            raise ValueError(f"{sample.title}: an arrow is (x, y, dx, dy, reward), got {arrow}")


def shift_heatmap_figure(samples: Sequence[ShiftHeatmapSample], path: Path) -> None:
    """Fig. 5.28: each image with its maximum shift reward (blue 0.5 to red 1) and best shifts.

    Drawn in pixel coordinates through ``camera.xy_to_pixel`` (image right is +x, image up
    is +y); rewards below :data:`HEAT_MIN` are transparent, the listed best shifts are white
    arrows from the shift pose along its push direction.
    """
    if not samples:
        raise ValueError("no samples to draw")
    for sample in samples:
        _check_sample(sample)
    fig, axes = plt.subplots(1, len(samples), figsize=(4.5 * len(samples), 3.2), squeeze=False)
    mesh = None
    for ax, sample in zip(axes[0], samples, strict=True):
        cam = sample.camera
        if sample.color is not None:
            ax.imshow(sample.color, interpolation="nearest")
        else:
            ax.imshow(sample.depth, cmap="gray_r", interpolation="nearest")
        u, v = cam.xy_to_pixel(sample.x, sample.y)
        heat = np.ma.masked_where(
            ~np.isfinite(sample.heat) | (np.asarray(sample.heat) < HEAT_MIN), sample.heat
        )
        mesh = ax.pcolormesh(
            u, v, heat, cmap="jet", vmin=HEAT_MIN, vmax=1.0, alpha=0.55, shading="nearest"
        )
        for x, y, dx, dy, _ in sample.arrows:
            start = cam.xy_to_pixel(x, y)
            end = cam.xy_to_pixel(x + dx, y + dy)
            ax.annotate(
                "",
                xy=(float(end[0]), float(end[1])),
                xytext=(float(start[0]), float(start[1])),
                arrowprops={"arrowstyle": "->", "color": "white", "lw": 1.5},
            )
        ax.set_xlim(-0.5, cam.width_px - 0.5)
        ax.set_ylim(cam.height_px - 0.5, -0.5)
        ax.set_title(sample.title)
        ax.set_xlabel("u (px), +x")
        ax.set_ylabel("v (px), -y")
    fig.colorbar(mesh, ax=axes[0].tolist(), label="max shift reward ρ")
    save_figure(fig, path)


def threshold_sweep_figure(sweep: dict, path: Path) -> None:
    """Fig. 5.31: picks per hour (left) and grasp rate in % (right) against psi_g.

    ``sweep`` is ``{"scenario", "points": [{"grasp_threshold", "picks_per_hour",
    "grasp_rate", ...}], "best_grasp_threshold"}``; the best threshold (by picks per hour
    when absent) is marked with a dashed line.
    """
    points = sorted(sweep.get("points", []), key=lambda p: p["grasp_threshold"])
    if not points:
        raise ValueError("the threshold sweep has no points")
    best = sweep.get("best_grasp_threshold")
    best = best_grasp_threshold(points) if best is None else float(best)
    thresholds = [p["grasp_threshold"] for p in points]
    fig, left = plt.subplots(figsize=(5.5, 3.4))
    right = left.twinx()
    pph = left.plot(thresholds, [p["picks_per_hour"] for p in points], "o-", color="C0")
    rate = right.plot(
        thresholds, [100 * p["grasp_rate"] for p in points], "s--", color="C3", label="grasp rate"
    )
    mark = left.axvline(best, color="k", linestyle=":", label=f"best ψ_g = {best:.2f}")
    pph[0].set_label("picks per hour")
    left.set_xlabel("grasp threshold ψ_g")
    left.set_ylabel("picks per hour", color="C0")
    right.set_ylabel("grasp rate (%)", color="C3")
    left.grid(alpha=0.3)
    handles = [pph[0], rate[0], mark]
    left.legend(handles, [h.get_label() for h in handles], loc="best", fontsize=8)
    if sweep.get("scenario"):
        left.set_title(sweep["scenario"])
    save_figure(fig, path)


def _missing(value: object) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _num(value: object, spec: str = ".2f") -> str:
    return "–" if _missing(value) else format(value, spec)


def _pct(value: object, spec: str = ".1f") -> str:
    return "–" if _missing(value) else format(100 * value, spec)


def _rate_with_se(s: dict) -> str:
    if _missing(s.get("grasp_rate")):
        return "–"
    if _missing(s.get("grasp_rate_se")):
        return _pct(s["grasp_rate"])
    return f"{_pct(s['grasp_rate'])} ± {_pct(s['grasp_rate_se'])}"


def _bins_emptied(s: dict) -> str:
    """``emptied / trials (rate %)``; "–" where no bin is to be emptied (n < m)."""
    if _missing(s.get("bin_emptied_rate")):
        return "–"
    rate = _pct(s["bin_emptied_rate"], ".0f")
    return f"{s.get('bins_emptied', '–')} / {s.get('trials', '–')} ({rate} %)"


def _object_set(key: str) -> str:
    return key.split("/", 1)[0]


def _extra_values(section: dict, shown: set[str]) -> str:
    extra = [
        f"{k} = {_num(v, '.4g') if isinstance(v, float) else v}"
        for k, v in sorted(section.items())
        if k not in shown and isinstance(v, (int, float, str)) and not isinstance(v, bool)
    ]
    return "; ".join(extra)


def _chosen(thresholds: dict) -> str:
    if thresholds.get("grasp_chosen_by") == "sweep":
        return "; the best of the sweep below, by picks per hour"
    return ""


def _guard_text(guard: dict | None) -> str:
    if not guard:
        return "The state machine runs as published (no repeat guard)."
    return (
        "Deviation from Fig. 5.29: a repeat guard (`pipeline.repeat_guard`) rules out, "
        f"within {1e3 * guard['radius_m']:.0f} mm, an action after which the depth image did "
        "not change, until the scene changes; without it the controller retries a grasp "
        "that closes on air on an unchanged bin."
    )


def _oracle_lines(scenarios: dict) -> list[str]:
    """The oracle beside the model, scenario by scenario (none without an oracle run)."""
    rows = {k: s for k, s in scenarios.items() if not _missing(s.get("oracle_grasp_rate"))}
    if not rows:
        return []
    lines = [
        "",
        "### Beside the oracle (the cell's ceiling)",
        "",
        "The ground-truth oracle on the same trials (seeds and starts): it grasps from the "
        "simulator's object poses through the same primitive (a look-ahead over candidate "
        "grasps on a copy of the physics state) and shifts towards the bin's centre what no "
        "grasp can take. *Wall-blocked* objects had no grasp whose pads clear the walls.",
        "",
        "| scenario | grasp rate (%): model | oracle ± SE | bins emptied: model | oracle "
        "| shifts per grasp: model | oracle | wall-blocked objects |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, s in rows.items():
        oracle = {k.removeprefix("oracle_"): v for k, v in s.items() if k.startswith("oracle_")}
        lines.append(
            f"| {key} | {_pct(s.get('grasp_rate'))} | {_rate_with_se(oracle)} "
            f"| {_bins_emptied(s)} | {_bins_emptied(oracle)} "
            f"| {_num(s.get('shifts_per_grasp'))} | {_num(oracle.get('shifts_per_grasp'))} "
            f"| {s.get('wall_blocked_objects', '–')} |"
        )
    return lines


def render_markdown(metrics: dict) -> str:
    """The report as Markdown; the optional sections (sweep, dataset, training, timing,
    per-shape rows) are left out when absent."""
    thresholds = metrics.get("thresholds", {})
    grasp_model = metrics.get("grasp_model_id")
    models = f"Model `{metrics.get('model_id', '–')}`" + (
        f" with grasp model `{grasp_model}`" if grasp_model else ""
    )
    lines = [
        "# Grasping and shifting: closed-loop evaluation",
        "",
        f"{models}, backend `{metrics.get('backend', '–')}`, thresholds "
        f"ψ_g = {_num(thresholds.get('grasp'))} (grasp or shift{_chosen(thresholds)}) and "
        f"ρ_s = {_num(thresholds.get('shift'))} (shift or declare the bin empty). "
        "The combined controller grasps when the maximum grasp probability exceeds ψ_g, else "
        "shifts when the maximum shift reward exceeds ρ_s, else declares the bin empty "
        "(section 5.4.2, Fig. 5.29). Evaluated in the simulated cell: n objects are taken "
        "from a bin of m without replacement; *non_graspable* scenarios start from object "
        "poses that need at least one shift. Picks per hour come from the simulated Ruckig "
        "motion times plus the measured controller time, not the real robot.",
        "",
        _guard_text(metrics.get("repeat_guard")),
        "",
        "## Bin picking (Table 5.9)",
        "",
        "The thesis column holds the real robot's results from Table 5.9 (PPH, grasp rate, "
        "shifts per grasp) as targets to compare with; they are not results of this run.",
        "",
        "| scenario | picks / h | grasp rate (%) ± SE | shifts per grasp | grasp attempts "
        "| bins emptied / trials | thesis (Table 5.9) |",
        "|---|---|---|---|---|---|---|",
    ]
    scenarios = metrics.get("scenarios", {})
    for key, s in scenarios.items():
        lines.append(
            f"| {key} | {_num(s.get('picks_per_hour'), '.0f')} | {_rate_with_se(s)} "
            f"| {_num(s.get('shifts_per_grasp'))} | {s.get('attempts', '–')} "
            f"| {_bins_emptied(s)} | {THESIS_TABLE_5_9.get(key, '')} |"
        )
    lines += _oracle_lines(scenarios)
    lines += [
        "",
        "| scenario | successes | shifts | trials | incomplete | declared empty early "
        "| motion s / action | graspable at start (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, s in scenarios.items():
        lines.append(
            f"| {key} | {s.get('successes', '–')} | {s.get('shifts', '–')} "
            f"| {s.get('trials', '–')} | {s.get('incomplete_trials', '–')} "
            f"| {s.get('declared_empty_early', '–')} "
            f"| {_num(s.get('motion_s_per_action'))} | {_pct(s.get('start_graspable_rate'))} |"
        )

    traced = {k: s["per_trial"] for k, s in scenarios.items() if s.get("per_trial")}
    if traced:
        lines += [
            "",
            "### Trials",
            "",
            "Each trial as successes / grasps, shifts, objects left, the longest run of failed "
            "grasps and how it ended (taken, declared empty, or the action limit of 4 n + 20).",
            "",
            "| scenario | trials |",
            "|---|---|",
        ]
        for key, trials in traced.items():
            cells = "; ".join(
                f"{t['successes']}/{t['grasps']}, {t['shifts']} sh, {t['objects_left']} left, "
                f"{t['longest_failure_streak']} fails, {t['end']}"
                for t in trials
            )
            lines.append(f"| {key} | {cells} |")

    unguarded = metrics.get("without_repeat_guard") or {}
    if unguarded:
        lines += [
            "",
            "### Without the repeat guard (Fig. 5.29 as published)",
            "",
            "The same trials (same seeds) with the state machine alone, against the guarded "
            "run above.",
            "",
            "| scenario | picks / h: guard, none | grasp rate (%): guard, none "
            "| shifts per grasp: guard, none | bins emptied: guard, none |",
            "|---|---|---|---|---|",
        ]
        for key, off in unguarded.items():
            on = scenarios.get(key, {})
            lines.append(
                f"| {key} | {_num(on.get('picks_per_hour'), '.0f')}, "
                f"{_num(off.get('picks_per_hour'), '.0f')} | {_rate_with_se(on)}, "
                f"{_rate_with_se(off)} | {_num(on.get('shifts_per_grasp'))}, "
                f"{_num(off.get('shifts_per_grasp'))} | {_bins_emptied(on)}, {_bins_emptied(off)} |"
            )

    novel = {k: s for k, s in scenarios.items() if _object_set(k) != BLOCKS}
    if novel:
        lines += [
            "",
            "## Other object sets (Table 5.10)",
            "",
            "Per shape; the thesis column is the thesis' overall result on its novel objects "
            "from non-graspable positions (Table 5.10), a target rather than a result of this run.",
            "",
            "| scenario | shape | grasp rate (%) | shifts per grasp | successes / attempts "
            "| thesis (Table 5.10) |",
            "|---|---|---|---|---|---|",
        ]
        for key, s in novel.items():
            lines.append(
                f"| {key} | all | {_rate_with_se(s)} | {_num(s.get('shifts_per_grasp'))} "
                f"| {s.get('successes', '–')} / {s.get('attempts', '–')} "
                f"| {THESIS_TABLE_5_10_OVERALL if key.endswith('/non_graspable') else ''} |"
            )
            for shape, p in sorted((s.get("per_shape") or {}).items()):
                lines.append(
                    f"| {key} | {shape} | {_pct(p.get('grasp_rate'))} "
                    f"| {_num(p.get('shifts_per_grasp'))} "
                    f"| {p.get('successes', '–')} / {p.get('attempts', '–')} | |"
                )

    sweep = metrics.get("threshold_sweep")
    points = sorted((sweep or {}).get("points") or [], key=lambda p: p["grasp_threshold"])
    if points:
        best = sweep.get("best_grasp_threshold")
        best = best_grasp_threshold(points) if best is None else float(best)
        lines += [
            "",
            "## Grasp threshold (Fig. 5.31)",
            "",
            f"Swept on `{sweep.get('scenario', '–')}`. Best ψ_g = {best:.2f} by picks per hour "
            f"(thesis: optimum ψ_g ≈ {THESIS_BEST_GRASP_THRESHOLD:.2f} on 10 out of 10).",
            "",
            "| ψ_g | picks / h | grasp rate (%) | shifts per grasp | grasp attempts | |",
            "|---|---|---|---|---|---|",
        ]
        for p in points:
            mark = "best" if math.isclose(p["grasp_threshold"], best, abs_tol=1e-9) else ""
            lines.append(
                f"| {p['grasp_threshold']:.2f} | {_num(p.get('picks_per_hour'), '.0f')} "
                f"| {_pct(p.get('grasp_rate'))} | {_num(p.get('shifts_per_grasp'))} "
                f"| {p.get('attempts', '–')} | {mark} |"
            )

    dataset = metrics.get("dataset")
    training = metrics.get("training")
    timing = metrics.get("controller_ms")
    if dataset or training or timing:
        lines += ["", "## Data, training and timing (section 5.4.3)", ""]
    if dataset:
        text = (
            f"Shift dataset: {dataset.get('shifts', '–')} shifts, mean reward "
            f"{_num(dataset.get('mean_reward'), '.3f')} ± {_num(dataset.get('std_reward'), '.3f')} "
            f"(thesis: {THESIS_SHIFT_DATASET})."
        )
        extra = _extra_values(dataset, {"shifts", "mean_reward", "std_reward"})
        lines += [text + (f" Also: {extra}." if extra else ""), ""]
    if training:
        text = (
            f"Shift model validation: MSE {_num(training.get('val_mse'), '.4f')}, mean absolute "
            "error of the grasp-probability difference "
            f"{_pct(training.get('val_mae_probability'))} % (thesis: {THESIS_SHIFT_TRAINING})."
        )
        extra = _extra_values(training, {"val_mse", "val_mae_probability"})
        lines += [text + (f" Also: {extra}." if extra else ""), ""]
    if timing:
        lines += [
            f"Controller end to end: median {_num(timing.get('median'), '.1f')} ms, p95 "
            f"{_num(timing.get('p95'), '.1f')} ms per decision (thesis: {THESIS_CONTROLLER}).",
            "",
        ]

    if lines[-1]:
        lines.append("")
    lines += ["## Figures", ""]
    figures = metrics.get("figures")
    for name, caption, shown in (
        ("heatmaps.png", "Maximum shift reward and the ten best shifts (Fig. 5.28)", True),
        ("threshold_sweep.png", "Picks per hour and grasp rate against ψ_g (Fig. 5.31)", points),
    ):
        if (name in figures) if figures is not None else bool(shown):
            lines.append(f"![{caption}]({name})\n\n*{caption}.*\n")
    return "\n".join(lines).rstrip("\n") + "\n"


def write_report(out_dir: Path, metrics: dict) -> None:
    """``metrics.json`` and ``report.md`` in ``out_dir``; the figures are written by the caller."""
    out_dir = Path(out_dir)
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
