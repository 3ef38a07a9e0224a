"""The semantic grasping report (thesis section 5.5.3): Tables 5.11-5.12, Figs. 5.33, 5.35.

Pure functions over measured results; the closed-loop trials of
:class:`pipeline.tasks.semantic.controller.SemanticController` run in the simulated cell elsewhere.
A scenario "n out of m" fills the bin with m objects and asks for n targets one after another, each
an object still in the bin, grasping without replacement. Rates (section 5.5.3):

* grasp rate = successful grasps / attempts,
* selection attempt rate = grasps of the target class / attempts,
* selection grasp rate = grasps of the target class / successful grasps,
* the random baseline of the selection rate, :func:`random_selection_rate`.

``metrics.json`` is shaped ``{"scenarios": {"<set>/<n>_of_<m>": {"object_set", "n", "m",
"object_weight", "attempts", "grasps", "correct", "grasp_rate", "selection_attempt_rate",
"selection_grasp_rate", "random_selection_attempt_rate", "picks_per_hour", and with the
oracle "oracle_attempts", "oracle_grasps", "oracle_correct", "oracle_grasp_rate",
"oracle_selection_attempt_rate", "oracle_selection_grasp_rate"}}, "sweep":
{"<set>/<n>_of_<m>": {"points": [<scenario entries>], "best_object_weight"}}, "timings":
{"<row>": {"count", "<phase>": {"mean", "std"}}}, "figures": [...]}`` plus the caller's
``meta`` (model ids, backend, ...) at the top level; rates without a denominator are null.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.reports.common import plt, save_figure
from pipeline.tasks.semantic.evaluation import (
    TIMING_PHASES,
    SemanticHeatmapSample,
    SemanticScenarioResult,
    SemanticSweep,
    TimingRow,
)

THESIS_TABLE_5_11 = {
    "colored_cubes/1_of_6": (0.38, 0.40, 0.97, 52),
    "semantic/1_of_6": (0.88, 0.90, 0.98, 52),
    "semantic/1_of_15": (0.75, 0.76, 0.97, 52),
    "semantic/15_of_15": (0.76, 0.83, 0.91, 66),
    "semantic_unknown/1_of_6": (0.49, 0.63, 0.77, 53),
}
"""Table 5.11 (real robot): selection attempt rate, selection grasp rate, grasp rate,
attempts, keyed by our scenario of the same objects (coloured cubes, trained, unknown);
targets to compare with, never our results."""

THESIS_BEST_OBJECT_WEIGHT = 0.5
"""Fig. 5.35 (1 out of 3, trained and unknown objects): the best selection attempt rate."""

PHASE_LABELS = {
    "rendering": "Rendering",
    "embedding": "Object embedding",
    "preprocess": "Pre-processing",
    "network": "NN inference",
    "selection": "Selection",
    "total": "Total",
}
THESIS_TABLE_5_12 = {
    "planar grasping": {
        "rendering": (23.9, 0.4),
        "preprocess": (7.6, 1.0),
        "network": (13.5, 0.9),
        "selection": (2.3, 0.1),
        "total": (47.3, 2.3),
    },
    "semantic grasping": {
        "rendering": (43.5, 0.6),
        "preprocess": (9.7, 1.3),
        "network": (133.0, 8.0),
        "selection": (14.2, 1.8),
        "total": (200.0, 11.0),
    },
}
"""Table 5.12 (real robot, ms, mean ± std); the thesis counts the object image in rendering and
pre-processing and the object NN in the NN inference. Targets, never our results."""
THESIS_CACHED_TOTAL_MS = 80.0
"""Section 5.5.3: semantic grasping with a saved embedding takes around 80 ms."""


_SECTIONS = ("scenarios", "sweep", "timings", "figures")
"""Top-level keys of metrics.json that the report writes; everything else is the caller's."""


def _overlay(ax: plt.Axes, sample: SemanticHeatmapSample, heat: np.ndarray, title: str):
    """The bin image with ``heat`` (blue 0 to red 1) drawn over it in pixel coordinates."""
    cam = sample.camera
    ax.imshow(sample.color, interpolation="nearest")
    u, v = cam.xy_to_pixel(sample.x, sample.y)
    masked = np.ma.masked_invalid(np.asarray(heat, dtype=float))
    mesh = ax.pcolormesh(u, v, masked, cmap="jet", vmin=0, vmax=1, alpha=0.55, shading="nearest")
    ax.set_xlim(-0.5, cam.width_px - 0.5)
    ax.set_ylim(cam.height_px - 0.5, -0.5)
    ax.set_title(title, fontsize=9)
    ax.set_axis_off()
    return mesh


def semantic_heatmap_figure(samples: Sequence[SemanticHeatmapSample], path: Path) -> None:
    """Fig. 5.33: per sample the bin image, its grasp reward r_g, then each target's object
    image next to its object reward r_o over the bin."""
    if not samples:
        raise ValueError("no samples to draw")
    columns = 2 + 2 * max(len(s.targets) for s in samples)
    fig, axes = plt.subplots(
        len(samples), columns, figsize=(2.8 * columns, 2.4 * len(samples)), squeeze=False
    )
    mesh = None
    for row, sample in zip(axes, samples, strict=True):
        row[0].imshow(sample.color, interpolation="nearest")
        row[0].set_title(sample.title, fontsize=9)
        row[0].set_axis_off()
        mesh = _overlay(row[1], sample, sample.grasp_heat, "grasp reward r_g")
        for k, target in enumerate(sample.targets):
            row[2 + 2 * k].imshow(target.object_color, interpolation="nearest")
            row[2 + 2 * k].set_title(target.title, fontsize=9)
            row[2 + 2 * k].set_axis_off()
            _overlay(row[3 + 2 * k], sample, target.heat, f"object reward r_o: {target.title}")
        for ax in row[2 + 2 * len(sample.targets) :]:
            ax.set_axis_off()
    fig.colorbar(mesh, ax=axes.ravel().tolist(), label="estimated reward", shrink=0.8)
    save_figure(fig, path)


def object_weight_figure(sweeps: Sequence[SemanticSweep], path: Path) -> None:
    """Fig. 5.35: grasp rate, selection attempt rate and selection grasp rate (%) against the
    object weight w, one panel per swept scenario; the random selection rate dashed."""
    if not sweeps:
        raise ValueError("no sweeps to draw")
    fig, axes = plt.subplots(1, len(sweeps), figsize=(5 * len(sweeps), 3.4), squeeze=False)
    for ax, sweep in zip(axes[0], sweeps, strict=True):
        points = sweep.ordered
        weights = [p.object_weight for p in points]
        for attribute, label, style in (
            ("grasp_rate", "grasp rate", "o-"),
            ("selection_attempt_rate", "selection attempt rate", "s-"),
            ("selection_grasp_rate", "selection grasp rate", "^-"),
        ):
            ax.plot(weights, [100 * getattr(p, attribute) for p in points], style, label=label)
        ax.axhline(
            100 * points[0].random_selection_attempt_rate,
            color="grey",
            linestyle="--",
            label="random selection",
        )
        if sweep.best_object_weight is not None:
            ax.axvline(sweep.best_object_weight, color="k", linestyle=":", label="best w")
        ax.set_xlabel("object reward weight w = ω_o")
        ax.set_ylabel("rate (%)")
        ax.set_ylim(0, 105)
        ax.set_title(sweep.name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    save_figure(fig, path)


def _pct(value: float | None) -> str:
    return "–" if value is None or math.isnan(value) else f"{100 * value:.1f}"


def _thesis_5_11(name: str) -> str:
    if name not in THESIS_TABLE_5_11:
        return ""
    attempt, grasp, rate, attempts = THESIS_TABLE_5_11[name]
    return f"{attempt:.0%} / {grasp:.0%} / {rate:.0%}, {attempts} attempts"


def _mean_std(entry: dict | tuple[float, float] | None) -> str:
    """``{"mean", "std"}`` (ours) or ``(mean, std)`` (the thesis') as "mean ± std"."""
    if entry is None:
        return "–"
    mean, std = (entry["mean"], entry["std"]) if isinstance(entry, dict) else entry
    return f"{mean:.1f} ± {std:.1f}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _value(value: object) -> str:
    """A number as a number (floats to 4 digits), anything else as code."""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else f"`{value}`"


def _meta_lines(metrics: dict) -> list[str]:
    """The caller's ``meta``: scalars on one line, a mapping (e.g. training metrics) as a
    two-column table of its own."""
    keys = [k for k in sorted(metrics) if k not in _SECTIONS]
    scalars = [k for k in keys if not isinstance(metrics[k], Mapping)]
    lines = [", ".join(f"{k} {_value(metrics[k])}" for k in scalars) + ".", ""] if scalars else []
    for key in (k for k in keys if isinstance(metrics[k], Mapping)):
        lines += [f"| {key} | |", "|---|---|"]
        lines += [f"| {name} | {_value(value)} |" for name, value in metrics[key].items()]
        lines.append("")
    return lines


def _oracle_lines(scenarios: dict) -> list[str]:
    """The oracle beside the model, scenario by scenario (none without an oracle run)."""
    rows = {k: s for k, s in scenarios.items() if "oracle_attempts" in s}
    if not rows:
        return []
    lines = [
        "",
        "### Beside the oracle (the cell's ceiling)",
        "",
        "The ground-truth oracle on the same trials (the same bins and first targets): it "
        "grasps only objects of the target class, chosen from the simulator's object poses "
        "through the same primitive (a look-ahead over candidate grasps on a copy of the "
        "physics state). Its grasp rate is what the cell allows for the right object.",
        "",
        "| scenario | selection grasp rate (%): model | oracle | grasp rate (%): model "
        "| oracle | attempts: model | oracle |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, s in rows.items():
        lines.append(
            f"| {name} | {_pct(s['selection_grasp_rate'])} "
            f"| {_pct(s['oracle_selection_grasp_rate'])} | {_pct(s['grasp_rate'])} "
            f"| {_pct(s['oracle_grasp_rate'])} | {s['attempts']} | {s['oracle_attempts']} |"
        )
    return lines


def render_markdown(metrics: dict) -> str:
    """The report as Markdown from the ``metrics.json`` content; empty sections are left out."""
    lines = [
        "# Semantic grasping: closed-loop evaluation",
        "",
        *_meta_lines(metrics),
        "Evaluated in the simulated cell through the deployable semantic controller "
        "(section 5.5): for n out of m, n targets are asked for one after another, each an "
        "object still in the bin, and taken without replacement; selection uses "
        "r = r_g^(1-w) r_o^w (eq. 5.11 with w = ω_o). The selection attempt rate is correct "
        "grasps over attempts, the selection grasp rate correct grasps over successful "
        "grasps; the random baseline is (1/m + ... + 1/(m-n+1)) / n.",
        "",
        "## Selection rates (Table 5.11)",
        "",
        "The thesis column holds the real robot's results from Table 5.11 (selection attempt "
        "rate / selection grasp rate / grasp rate, attempts) as targets to compare with; they "
        "are not results of this run.",
        "",
        "| scenario | n out of m | w | selection attempt rate (%) | selection grasp rate (%) "
        "| grasp rate (%) | attempts | random selection (%) | picks / h "
        "| thesis (Table 5.11, target) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in metrics["scenarios"].items():
        pph = s.get("picks_per_hour")
        lines.append(
            f"| {name} | {s['n']} out of {s['m']} | {s['object_weight']:.2f} "
            f"| {_pct(s['selection_attempt_rate'])} | {_pct(s['selection_grasp_rate'])} "
            f"| {_pct(s['grasp_rate'])} | {s['attempts']} "
            f"| {_pct(s['random_selection_attempt_rate'])} "
            f"| {'–' if pph is None else f'{pph:.0f}'} | {_thesis_5_11(name)} |"
        )

    lines += _oracle_lines(metrics["scenarios"])

    for name, sweep in (metrics.get("sweep") or {}).items():
        best = sweep.get("best_object_weight")
        lines += [
            "",
            f"## Object reward weight (Fig. 5.35): {name}",
            "",
            f"Best w = {'–' if best is None else f'{best:.2f}'} by the selection attempt rate "
            f"(thesis: maximum at ω_o = {THESIS_BEST_OBJECT_WEIGHT}, 1 out of 3, a target).",
            "",
            "| w | grasp rate (%) | selection attempt rate (%) | selection grasp rate (%) "
            "| attempts | |",
            "|---|---|---|---|---|---|",
        ]
        for p in sweep["points"]:
            mark = "best" if best is not None and math.isclose(p["object_weight"], best) else ""
            lines.append(
                f"| {p['object_weight']:.2f} | {_pct(p['grasp_rate'])} "
                f"| {_pct(p['selection_attempt_rate'])} | {_pct(p['selection_grasp_rate'])} "
                f"| {p['attempts']} | {mark} |"
            )

    timings = metrics.get("timings") or {}
    if timings:
        rows = list(timings)
        thesis = list(THESIS_TABLE_5_12)
        lines += [
            "",
            "## Calculation time (Table 5.12)",
            "",
            "Mean ± standard deviation in ms per decision. The thesis columns are the real "
            "robot's (Table 5.12), targets rather than results of this run; the thesis counts "
            "the object image in rendering and pre-processing and the object NN in the NN "
            f"inference, and reports around {THESIS_CACHED_TOTAL_MS:.0f} ms in total with a "
            "saved embedding.",
            "",
            _row(["phase", *rows, *(f"thesis: {t} (target)" for t in thesis)]),
            _row(["---"] * (1 + len(rows) + len(thesis))),
        ]
        for phase in TIMING_PHASES:
            if not any(phase in timings[r] for r in rows):
                continue
            ours = [_mean_std(timings[r].get(phase)) for r in rows]
            targets = [_mean_std(THESIS_TABLE_5_12[t].get(phase)) for t in thesis]
            lines.append(_row([PHASE_LABELS[phase], *ours, *targets]))
        counts = [str(timings[r]["count"]) for r in rows]
        lines.append(_row(["decisions", *counts, *([""] * len(thesis))]))

    figures = metrics.get("figures") or []
    if figures:
        lines += ["", "## Figures", ""]
    for name, caption in (
        (
            "heatmaps.png",
            "Bin image, grasp reward r_g and the object rewards r_o of two target "
            "images (Fig. 5.33)",
        ),
        ("object_weight.png", "Grasp and selection rates against the object weight (Fig. 5.35)"),
    ):
        if name in figures:
            lines.append(f"![{caption}]({name})\n\n*{caption}.*\n")
    return "\n".join(lines).rstrip("\n") + "\n"


def write_report(
    out_dir: Path,
    scenarios: Sequence[SemanticScenarioResult],
    sweeps: Sequence[SemanticSweep] = (),
    timings: Sequence[TimingRow] = (),
    heatmaps: Sequence[SemanticHeatmapSample] = (),
    meta: Mapping[str, object] | None = None,
) -> dict:
    """Write ``metrics.json``, ``report.md`` and the figures (``heatmaps.png`` with samples,
    ``object_weight.png`` with sweeps) into ``out_dir``, each atomically. ``meta`` (model ids,
    backend, ...) goes into metrics.json's top level and the report's first line. Returns the
    metrics."""
    out_dir = Path(out_dir)
    meta = dict(meta or {})
    reserved = set(_SECTIONS) & set(meta)
    if reserved:
        raise ValueError(f"meta may not set {sorted(reserved)}")
    for kind, names in (
        ("scenario", [s.name for s in scenarios]),
        ("sweep", [s.name for s in sweeps]),
        ("timing row", [t.name for t in timings]),
    ):
        if len(set(names)) != len(names):
            raise ValueError(f"repeated {kind} names: {names}")
    figures = []
    if heatmaps:
        semantic_heatmap_figure(heatmaps, out_dir / "heatmaps.png")
        figures.append("heatmaps.png")
    if sweeps:
        object_weight_figure(sweeps, out_dir / "object_weight.png")
        figures.append("object_weight.png")
    metrics = meta | {
        "scenarios": {s.name: s.metrics() for s in scenarios},
        "sweep": {s.name: s.metrics() for s in sweeps},
        "timings": {t.name: t.metrics() for t in timings},
        "figures": figures,
    }
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
    return metrics
