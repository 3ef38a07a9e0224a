"""The pick-and-place report (thesis section 6.7): Figs. 6.6, 6.8, 6.10, 6.11 and the targets.

Pure functions over a measured evaluation, a :class:`pipeline.evaluation.place.PlaceEvaluation`
that the closed-loop trials of :class:`pipeline.place.PickPlaceController` in the simulated
cell (``sim_collect.evaluate_place``) write: placements, selections, multi-step trials,
insertions and one example decision (``{"grasp", "place", "goal"}`` observations and the
``"decision"``, a :class:`pipeline.place.PickPlaceDecision`; may be empty).

Statistics: a placement error is "mean ± standard error of the mean" over the placed trials
(sample std / sqrt(n), undefined below two values) and its median; a rotation error that is
NaN (a sphere has no orientation) is skipped and counted as ``undefined``. A grasp succeeded
if it held an object: the demonstrated one (``placed``) or another (``wrong_object_grasps``).
A selection rate carries the binomial standard error sqrt(p (1 - p) / n).

``metrics.json`` is shaped ``{"run": {<EvaluatePlaceConfig fields>}, "placement":
{"<set>/<isolated|clutter_k>": {"<mode>": {"trials", "placed", "place_rate",
"grasp_attempts", "grasps", "grasp_rate", "wrong_object_grasps", "translation_error_mm":
<errors>, "rotation_error_deg": <errors>, "same_face", "face_defined", "yaw_error_deg":
<errors>, and where the oracle ran (:func:`oracle_metrics`) "oracle_trials",
"oracle_placed", "oracle_grasp_attempts", "oracle_translation_error_mm": <errors>,
"oracle_rotation_error_deg": <errors>, "oracle_same_face"}}}, "separated_to_default":
{"<scenario>": {"translation", "rotation"}}, "selection": {"<mode>": {"trials", "correct",
"success_rate", "success_rate_se", "grasp_attempts"}, "random_success_rate"}, "multi_step":
{"trials",
"objects", "attempts", "placed", "place_rate", "complete_trials", "translation_error_mm",
"rotation_error_deg"}, "insertion": {"<mode>/<isolated|clutter>": {"trials", "inserted",
"success_rate", "success_rate_se", "grasp_attempts", "translation_error_mm", "per_shape":
{"<shape>": {"trials", "inserted"}}}}, "controller_ms": {"count", "mean", "median", "p90"},
"example_decision_ms": {<phase>: ms}, "training": {...}, "figures": [...]}`` plus the
caller's ``meta`` (model id, wall time) at the top level, where ``<errors>`` is
``{"count", "undefined", "mean", "se", "median"}``. Every undefined number is null. The
thesis' real-robot results are the ``THESIS_*`` constants below: the report prints them
beside ours as targets; they never enter ``metrics.json``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.evaluation.place import PlaceEvaluation
from pipeline.geometry import OrthographicCamera
from pipeline.inference.plan import heatmap_grid_xy
from pipeline.reports.common import plt, save_figure

TRAINED_OBJECT_SET = "place_blocks"
"""The object set the model is trained on (``sim_collect.evaluate_place.TRAINED_SET``)."""
UNKNOWN_OBJECT_SET = "unknown_shapes"
"""The held-out object set (``sim_collect.evaluate_place.UNKNOWN_SET``)."""
MODES = ("default", "separated")
"""Placement modes of Fig. 6.8: N proposals with the merge NN, and N = 1."""
SELECTION_MODES = ("default", "template_matching")
SELECTION_OBJECTS = 5
"""Objects in the grasp bin of the 1-out-of-5 selection task (section 6.7.4)."""
RANDOM_SELECTION_RATE = 1.0 / SELECTION_OBJECTS
"""Success rate of a random choice among the five (analytic, not simulated)."""
FIG_6_6_PROPOSALS = 80
"""Proposals drawn per kind in Fig. 6.6 ("we reduce the number ... to N = 80")."""

DECISION_PHASES = (
    "preprocess",
    "rotate",
    "grasp_network",
    "place_network",
    "postprocess",
    "sample",
    "merge",
    "select",
    "height",
    "heatmap",
    "total",
)
"""``PickPlaceDecision.timings_ms`` in the order :class:`pipeline.place.PickPlaceController`
runs them (infer, then select); the report's order for the example decision's phases."""

FIG_6_6 = "fig_6_6_heatmaps.png"
FIG_6_8 = "fig_6_8_placement_error.png"
FIG_6_10 = "fig_6_10_selection.png"

# --- the thesis' results (real robot): targets to compare with, never ours -----------------

THESIS_PLACEMENT_ERROR = {
    TRAINED_OBJECT_SET: ((2.7, 0.2), (2.6, 0.8), "section 6.8, trained objects"),
    UNKNOWN_OBJECT_SET: ((6.0, None), (4.0, None), "section 6.7.2, unknown objects"),
}
"""Object set -> ((translation mm, ±), (rotation °, ±), source) of the default controller;
± None where the thesis gives none."""
THESIS_SEPARATED_FACTOR = (4.0, 5.0)
"""Section 6.8: the separated approach (N = 1) is "four to five times" less precise."""
THESIS_SELECTION_RATE = {
    TRAINED_OBJECT_SET: (0.86, 0.05),
    UNKNOWN_OBJECT_SET: (0.60, 0.07),
}
"""Section 6.7.4, 1-out-of-5 selection: success rate ± of the model (random: 20 %)."""
THESIS_CLUTTER_GRASP_RATE = {TRAINED_OBJECT_SET: 0.95, UNKNOWN_OBJECT_SET: 0.85}
"""Section 6.7.2: "typical grasp rates lie around 95 % for trained objects, and around 85 %
for unknown objects" in clutter."""
THESIS_INSERTION_RATE = {
    "default/isolated": 0.72,
    "default/clutter": 0.52,
    "separated/isolated": 0.20,
    "separated/clutter": 0.02,
}
"""Table 6.1 (peg game, 5 shapes x 10 trials each): success rate per ``"<mode>/<grasp
scene>"``; "around 1 mm" of tolerance, never trained to insert."""
THESIS_MULTI_STEP = (
    "6 actions from 1 goal (KIT logo), 3 from 1 goal (screws), 6 from 4 goals (a house of blocks)"
)
"""Fig. 6.11 / section 6.7.5: shown, not measured."""

_SECTIONS = (
    "run",
    "placement",
    "separated_to_default",
    "selection",
    "multi_step",
    "insertion",
    "controller_ms",
    "example_decision_ms",
    "training",
    "figures",
)
"""Top-level keys of metrics.json that the report writes; everything else is the caller's."""


# --- statistics ---------------------------------------------------------------------------


def _number(value: float | None) -> float | None:
    """A finite float, else None (JSON has no NaN)."""
    return None if value is None or not math.isfinite(value) else float(value)


def _ratio(numerator: float, denominator: float) -> float | None:
    return numerator / denominator if denominator else None


def error_summary(values: Iterable[float | None]) -> dict:
    """``{"count", "undefined", "mean", "se", "median"}`` of the finite values; None and NaN
    are skipped and counted in ``undefined``; ``se`` = sample std / sqrt(count) needs two
    values, the rest one (else None)."""
    values = list(values)
    finite = np.array([v for v in values if _number(v) is not None], dtype=float)
    n = int(finite.size)
    return {
        "count": n,
        "undefined": len(values) - n,
        "mean": float(finite.mean()) if n else None,
        "se": float(finite.std(ddof=1) / math.sqrt(n)) if n > 1 else None,
        "median": float(np.median(finite)) if n else None,
    }


def rate_se(successes: int, trials: int) -> float | None:
    """Binomial standard error sqrt(p (1 - p) / n) of a rate (None without trials)."""
    if not trials:
        return None
    p = successes / trials
    return math.sqrt(p * (1 - p) / trials)


def _timing_summary(values: Sequence[float]) -> dict:
    arr = np.asarray(values, dtype=float)
    if not arr.size:
        return {"count": 0, "mean": None, "median": None, "p90": None}
    return {
        "count": int(arr.size),
        "mean": _number(arr.mean()),
        "median": _number(np.median(arr)),
        "p90": _number(np.percentile(arr, 90)),
    }


def _scenario_key(scenario: str, object_sets: Sequence[str]) -> tuple:
    """Order: the configured object sets, then isolated before clutter by count."""
    object_set, _, layout = scenario.partition("/")
    rank = object_sets.index(object_set) if object_set in object_sets else len(object_sets)
    count = layout.rpartition("_")[2]
    return rank, object_set, int(count) if count.isdigit() else 0, layout


def _phase_key(phase: str) -> tuple:
    """The controller's phases in the order they run, unknown ones before the total."""
    if phase in DECISION_PHASES:
        return (DECISION_PHASES.index(phase), "")
    return (DECISION_PHASES.index("total") - 0.5, phase)


def _mode_key(mode: str) -> tuple:
    """The known modes first, in their order, then the rest by name."""
    known = (*MODES, *SELECTION_MODES)
    return (known.index(mode), "") if mode in known else (len(known), mode)


def _ordered(metrics: Mapping) -> dict:
    """``metrics`` with its sections in the report's order (metrics.json sorts its keys):
    scenarios by the configured object sets and clutter, modes default first, insertion
    columns by mode then isolated first, the decision's phases as the controller runs them."""
    object_sets = list((metrics.get("run") or {}).get("object_sets", []))
    scenarios = sorted(metrics.get("placement") or {}, key=lambda s: _scenario_key(s, object_sets))
    result = dict(metrics)
    result["placement"] = {
        s: {m: metrics["placement"][s][m] for m in sorted(metrics["placement"][s], key=_mode_key)}
        for s in scenarios
    }
    ratios = metrics.get("separated_to_default") or {}
    result["separated_to_default"] = {s: ratios[s] for s in scenarios if s in ratios}
    selection = metrics.get("selection") or {}
    modes = sorted((m for m in selection if m != "random_success_rate"), key=_mode_key)
    result["selection"] = {m: selection[m] for m in modes} | {
        k: v for k, v in selection.items() if k == "random_success_rate"
    }
    insertion = metrics.get("insertion") or {}
    result["insertion"] = {
        g: insertion[g]
        for g in sorted(
            insertion, key=lambda g: (_mode_key(g.partition("/")[0]), g.endswith("/clutter"))
        )
    }
    phases = metrics.get("example_decision_ms") or {}
    result["example_decision_ms"] = {p: phases[p] for p in sorted(phases, key=_phase_key)}
    result["training"] = dict(sorted((metrics.get("training") or {}).items()))
    return result


def _layout(scenario: str) -> str:
    """``"isolated"`` or ``"clutter"`` (Table 6.1's columns)."""
    return "isolated" if scenario.endswith("/isolated") else "clutter"


# --- metrics ------------------------------------------------------------------------------


def _mean_ratio(numerator: Mapping, denominator: Mapping, key: str) -> float | None:
    """Ratio of two modes' mean ``key`` error (None if either is undefined or the second 0)."""
    a, b = numerator[key]["mean"], denominator[key]["mean"]
    return None if a is None or not b else a / b


def placement_metrics(trials: Sequence) -> dict:
    """One scenario and mode of Fig. 6.8 (see the module docstring)."""
    placed = [t for t in trials if t.placed]
    attempts = sum(t.grasp_attempts for t in trials)
    wrong = sum(t.wrong_object_grasps for t in trials)
    grasps = len(placed) + wrong
    return {
        "trials": len(trials),
        "placed": len(placed),
        "place_rate": _ratio(len(placed), len(trials)),
        "grasp_attempts": attempts,
        "grasps": grasps,
        "grasp_rate": _ratio(grasps, attempts),
        "wrong_object_grasps": wrong,
        "translation_error_mm": error_summary(t.translation_error_mm for t in placed),
        "rotation_error_deg": error_summary(t.rotation_error_deg for t in placed),
        "same_face": sum(getattr(t, "same_face", None) is True for t in placed),
        "face_defined": sum(getattr(t, "same_face", None) is not None for t in placed),
        "yaw_error_deg": error_summary(getattr(t, "yaw_error_deg", None) for t in placed),
        **oracle_metrics(trials),
    }


def oracle_metrics(trials: Sequence) -> dict:
    """The ground truth's pick-and-place on the same scenes (a trial's ``oracle``, None where
    it did not run): ``oracle_trials``, ``oracle_placed``, ``oracle_grasp_attempts``,
    ``oracle_translation_error_mm`` and ``oracle_rotation_error_deg`` (<errors>), and
    ``oracle_same_face``; {} when no trial has one."""
    oracles = [t.oracle for t in trials if getattr(t, "oracle", None) is not None]
    if not oracles:
        return {}
    placed = [o for o in oracles if o.placed]
    return {
        "oracle_trials": len(oracles),
        "oracle_placed": len(placed),
        "oracle_grasp_attempts": sum(o.grasp_attempts for o in oracles),
        "oracle_translation_error_mm": error_summary(o.translation_error_mm for o in placed),
        "oracle_rotation_error_deg": error_summary(o.rotation_error_deg for o in placed),
        "oracle_same_face": sum(o.same_face is True for o in placed),
    }


def selection_metrics(trials: Sequence) -> dict:
    """Fig. 6.10: success rate per selection mode and the analytic random baseline."""
    modes = [*SELECTION_MODES, *sorted({t.mode for t in trials} - set(SELECTION_MODES))]
    result: dict = {}
    for mode in modes:
        of_mode = [t for t in trials if t.mode == mode]
        correct = sum(bool(t.correct) for t in of_mode)
        result[mode] = {
            "trials": len(of_mode),
            "correct": correct,
            "success_rate": _ratio(correct, len(of_mode)),
            "success_rate_se": rate_se(correct, len(of_mode)),
            "grasp_attempts": sum(t.grasp_attempts for t in of_mode),
        }
    result["random_success_rate"] = RANDOM_SELECTION_RATE
    return result


def multi_step_metrics(trials: Sequence) -> dict:
    """Fig. 6.11: objects placed from one goal image and their final errors (NaN entries, of
    objects not placed or without orientation, are skipped)."""
    objects = sum(t.objects for t in trials)
    placed = sum(t.placed for t in trials)
    return {
        "trials": len(trials),
        "objects": objects,
        "attempts": sum(t.attempts for t in trials),
        "placed": placed,
        "place_rate": _ratio(placed, objects),
        "complete_trials": sum(t.placed == t.objects for t in trials),
        "translation_error_mm": error_summary(e for t in trials for e in t.translation_errors_mm),
        "rotation_error_deg": error_summary(e for t in trials for e in t.rotation_errors_deg),
    }


def insertion_metrics(trials: Sequence) -> dict:
    """Table 6.1: per ``"<mode>/<isolated|clutter>"`` with trials, the insertions, their rate
    and its standard error, the translation error of the places made, and counts per shape."""
    result = {}
    modes = [*MODES, *sorted({t.mode for t in trials} - set(MODES))]
    for mode in modes:
        for layout in ("isolated", "clutter"):
            group = [
                t for t in trials if t.mode == mode and (t.clutter == 0) == (layout == "isolated")
            ]
            if not group:
                continue
            inserted = sum(bool(t.inserted) for t in group)
            result[f"{mode}/{layout}"] = {
                "trials": len(group),
                "inserted": inserted,
                "success_rate": inserted / len(group),
                "success_rate_se": rate_se(inserted, len(group)),
                "grasp_attempts": sum(t.grasp_attempts for t in group),
                "translation_error_mm": error_summary(t.translation_error_mm for t in group),
                "per_shape": {
                    shape: {
                        "trials": sum(t.shape == shape for t in group),
                        "inserted": sum(t.shape == shape and bool(t.inserted) for t in group),
                    }
                    for shape in sorted({t.shape for t in group})
                },
            }
    return result


def _run_section(config: object) -> dict:
    """The evaluation config's fields, JSON-ready (tuples as lists)."""
    fields = dataclasses.asdict(config)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}


def _scalars(values: Mapping) -> dict:
    """The numbers and strings of a mapping (training metrics), NaN as None."""
    return {
        key: _number(value) if isinstance(value, float) else value
        for key, value in values.items()
        if isinstance(value, bool | int | float | str)
    }


def place_metrics(
    evaluation: PlaceEvaluation,
    training_metrics: Mapping,
    config: object,
    meta: Mapping | None = None,
) -> dict:
    """The ``metrics.json`` content of an evaluation (module docstring), without figures."""
    meta = dict(meta or {})
    reserved = set(_SECTIONS) & set(meta)
    if reserved:
        raise ValueError(f"meta may not set {sorted(reserved)}")
    run = _run_section(config)
    object_sets = list(run.get("object_sets", []))
    scenarios = sorted(
        {t.scenario for t in evaluation.placements}, key=lambda s: _scenario_key(s, object_sets)
    )
    placement = {}
    ratios = {}
    for scenario in scenarios:
        trials = [t for t in evaluation.placements if t.scenario == scenario]
        modes = [*MODES, *sorted({t.mode for t in trials} - set(MODES))]
        placement[scenario] = {
            mode: placement_metrics([t for t in trials if t.mode == mode]) for mode in modes
        }
        default, separated = placement[scenario]["default"], placement[scenario]["separated"]
        ratios[scenario] = {
            "translation": _mean_ratio(separated, default, "translation_error_mm"),
            "rotation": _mean_ratio(separated, default, "rotation_error_deg"),
        }
    decision = (evaluation.example or {}).get("decision")
    example_ms = {k: _number(float(v)) for k, v in decision.timings_ms.items()} if decision else {}
    return meta | {
        "run": run,
        "placement": placement,
        "separated_to_default": ratios,
        "selection": selection_metrics(evaluation.selections),
        "multi_step": multi_step_metrics(evaluation.multi_step),
        "insertion": insertion_metrics(evaluation.insertions),
        "controller_ms": _timing_summary(
            [ms for t in evaluation.placements for ms in t.controller_ms]
        ),
        "example_decision_ms": example_ms,
        "training": _scalars(training_metrics),
        "figures": [],
    }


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
    for mode in sorted((m for m in selection if m != "random_success_rate"), key=_mode_key):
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


# --- Markdown -----------------------------------------------------------------------------

DASH = "—"


def _num(value: object, spec: str = ".2f") -> str:
    return DASH if value is None else format(value, spec)


def _pct(value: float | None, spec: str = ".1f") -> str:
    return DASH if value is None else format(100 * value, spec)


def _mean_se(stats: Mapping | None, spec: str = ".2f") -> str:
    """``{"mean", "se"}`` as "mean ± se" (just the mean below two values)."""
    if not stats or stats.get("mean") is None:
        return DASH
    if stats.get("se") is None:
        return format(stats["mean"], spec)
    return f"{stats['mean']:{spec}} ± {stats['se']:{spec}}"


def _rate_se(rate: float | None, se: float | None) -> str:
    if rate is None:
        return DASH
    return _pct(rate) if se is None else f"{_pct(rate)} ± {_pct(se)}"


def _target(value: float, plus_minus: float | None, unit: str) -> str:
    """A thesis number: "2.7 ± 0.2 mm", or "around 6 mm" where it gives no ±."""
    if plus_minus is None:
        return f"around {value:g} {unit}"
    return f"{value:g} ± {plus_minus:g} {unit}"


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a rate (95 % with the default z); sensible at 0 and n."""
    if trials < 1:
        raise ValueError("a rate's interval needs at least one trial")
    p, n = successes / trials, trials
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(centre - half, 0.0), min(centre + half, 1.0)


def _error_verdict(mean: float, se: float | None, target: float, target_pm: float | None) -> str:
    """Whether a mean error (± se) agrees with a target within two combined standard errors."""
    if se is None:
        return "a single place, no uncertainty to judge by"
    spread = math.hypot(se, target_pm or 0.0)
    if abs(mean - target) <= 2 * spread:
        return "within two standard errors of the target"
    return "above the target" if mean > target else "below the target"


def _rate_verdict(successes: int, trials: int, target: float, target_pm: float | None) -> str:
    """Whether the 95 % Wilson interval of k / n meets the target (± two of its ±)."""
    lo, hi = wilson_interval(successes, trials)
    band = 2 * (target_pm or 0.0)
    interval = f"95 % interval {_pct(lo, '.0f')}–{_pct(hi, '.0f')} %"
    if hi < target - band:
        return f"below the target ({interval})"
    if lo > target + band:
        return f"above the target ({interval})"
    return f"consistent with the target ({interval})"


def _rate_text(successes: int, trials: int, what: str = "") -> str:
    return f"{_pct(successes / trials)} % ({successes} / {trials}{' ' + what if what else ''})"


def _error_line(scenario: str, name: str, stats: Mapping, target: tuple, unit: str, source: str):
    value, plus_minus = target
    thesis = f"{_target(value, plus_minus, unit)} ({source})"
    if stats["mean"] is None:
        return f"- {scenario}, default, {name}: nothing placed; thesis {thesis}."
    verdict = _error_verdict(stats["mean"], stats["se"], value, plus_minus)
    return (
        f"- {scenario}, default, {name}: {_mean_se(stats)} {unit} over {stats['count']} "
        f"places, {stats['mean'] / value:.2f}× the thesis' {thesis}: {verdict}."
    )


def _thesis_insertion() -> str:
    return ", ".join(f"{k} {_pct(v, '.0f')} %" for k, v in THESIS_INSERTION_RATE.items())


def _insertion_comparison(insertion: Mapping) -> list[str]:
    if not insertion:
        return [f"- Insertion (Table 6.1) was not run; thesis {_thesis_insertion()}."]
    lines = []
    for group, m in insertion.items():
        if group in THESIS_INSERTION_RATE:
            target = THESIS_INSERTION_RATE[group]
            lines.append(
                f"- Insertion, {group}: {_rate_text(m['inserted'], m['trials'])}; thesis "
                f"{_pct(target, '.0f')} % (Table 6.1, real pegs): "
                f"{_rate_verdict(m['inserted'], m['trials'], target, None)}."
            )
    for layout in ("isolated", "clutter"):
        default, separated = (insertion.get(f"{mode}/{layout}") for mode in MODES)
        if default and separated:
            ours = 100 * (default["success_rate"] - separated["success_rate"])
            thesis = 100 * (
                THESIS_INSERTION_RATE[f"default/{layout}"]
                - THESIS_INSERTION_RATE[f"separated/{layout}"]
            )
            lines.append(
                f"- Insertion, {layout}: the default controller inserts {ours:+.0f} percentage "
                f"points more often than the separated one (thesis {thesis:+.0f})."
            )
    return lines


def comparison_lines(metrics: Mapping) -> list[str]:
    """The "how it compares" bullets, each from the measured numbers and a thesis target."""
    metrics = _ordered(metrics)
    placement = metrics.get("placement") or {}
    lines = [] if placement else ["- No placement trials were run."]
    for scenario, modes in placement.items():
        object_set = scenario.partition("/")[0]
        default = modes.get("default")
        if not default or not default["trials"]:
            continue
        if object_set in THESIS_PLACEMENT_ERROR:
            translation, rotation, source = THESIS_PLACEMENT_ERROR[object_set]
            lines += [
                _error_line(
                    scenario,
                    "translation",
                    default["translation_error_mm"],
                    translation,
                    "mm",
                    source,
                ),
                _error_line(
                    scenario, "rotation", default["rotation_error_deg"], rotation, "°", source
                ),
            ]
        if default.get("oracle_placed"):
            t, r = default["oracle_translation_error_mm"], default["oracle_rotation_error_deg"]
            lines.append(
                f"- {scenario}: the oracle's pick-and-place on the same scenes (the cell's "
                f"ceiling) is off by {_mean_se(t)} mm and {_mean_se(r)}° "
                f"({default['oracle_placed']} of {default['oracle_trials']} placed)."
            )
        if _layout(scenario) == "clutter" and object_set in THESIS_CLUTTER_GRASP_RATE:
            target = THESIS_CLUTTER_GRASP_RATE[object_set]
            k, n = default["grasps"], default["grasp_attempts"]
            lines.append(
                f"- {scenario}, default, grasp rate: {_rate_text(k, n, 'attempts')}; thesis "
                f"typically {_pct(target, '.0f')} % in clutter (section 6.7.2): "
                f"{_rate_verdict(k, n, target, None)}."
            )
    low, high = THESIS_SEPARATED_FACTOR
    for scenario, ratios in (metrics.get("separated_to_default") or {}).items():
        for name in ("translation", "rotation"):
            ratio = ratios.get(name)
            if ratio is not None:
                where = "within" if low <= ratio <= high else ("below" if ratio < low else "above")
                lines.append(
                    f"- {scenario}: the separated controller's mean {name} error is "
                    f"{ratio:.2f}× the default's, {where} the thesis' {low:g}–{high:g}× "
                    "(section 6.8)."
                )
    selection = metrics.get("selection") or {}
    model = selection.get("default") or {}
    if model.get("trials"):
        k, n = model["correct"], model["trials"]
        target, target_pm = THESIS_SELECTION_RATE[TRAINED_OBJECT_SET]
        random = selection["random_success_rate"]
        text = (
            f"- Selection, 1 out of 5: {_rate_text(k, n)}; thesis "
            f"{_pct(target, '.0f')} ± {_pct(target_pm, '.0f')} % for trained objects "
            f"(section 6.7.4): {_rate_verdict(k, n, target, target_pm)}; "
            f"{model['success_rate'] / random:.1f}× random ({_pct(random, '.0f')} %)"
        )
        template = selection.get("template_matching") or {}
        if template.get("trials"):
            ours, other = model["success_rate"], template["success_rate"]
            relation = "above" if ours > other else ("equal to" if ours == other else "below")
            text += (
                f"; {relation} template matching, "
                f"{_rate_text(template['correct'], template['trials'])}"
            )
        lines.append(text + ".")
    multi = metrics.get("multi_step") or {}
    if multi.get("trials"):
        lines.append(
            f"- Multi-step: {multi['placed']} of {multi['objects']} demonstrated objects placed "
            f"({multi['complete_trials']} of {multi['trials']} goals complete), translation "
            f"error {_mean_se(multi['translation_error_mm'])} mm; the thesis shows multi-step "
            f"goals only qualitatively (Fig. 6.11: {THESIS_MULTI_STEP})."
        )
    return lines + _insertion_comparison(metrics.get("insertion") or {})


def _value(value: object) -> str:
    """A number as a number (floats to 4 digits), None as a dash, anything else as code."""
    if value is None:
        return DASH
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value) if isinstance(value, int) and not isinstance(value, bool) else f"`{value}`"


def _run_lines(metrics: Mapping) -> list[str]:
    run = metrics.get("run") or {}
    meta = [k for k in sorted(metrics) if k not in _SECTIONS]
    lines = []
    if meta:
        lines += [", ".join(f"{k} {_value(metrics[k])}" for k in meta) + ".", ""]
    if run:
        lines += [
            "Evaluated in the simulated cell through the deployable pick-and-place controller "
            "(Fig. 6.7): each trial drops the objects into the grasp bin, demonstrates the "
            "object(s) at random poses in the empty place bin, each on the face it rests on in "
            "the grasp bin (a planar pick-and-place cannot turn it onto another), takes the "
            "goal image, puts the grasp bin back as dropped and lets the controller grasp and "
            "place towards the goal. Placement errors come from the "
            "simulator's ground-truth poses (the thesis aligned goal and result images); "
            "rotation errors respect each shape's symmetry. Every trial has its own random "
            f"generator seeded from (seed {run.get('seed')}, experiment, trial).",
            "",
            f"Run: {run.get('trials')} trials per placement scenario and mode on the object "
            f"sets {', '.join(f'`{s}`' for s in run.get('object_sets', []))}, isolated and "
            f"with {run.get('clutter')} other objects; N = {run.get('proposals')} proposals "
            f"(separated: N = 1), at most {run.get('max_grasp_attempts')} grasp attempts per "
            f"object; {run.get('selection_trials')} selection trials; "
            f"{run.get('multi_step_trials')} multi-step goals of "
            f"{run.get('multi_step_objects')} objects; {run.get('insertion_trials')} insertion "
            f"trials per shape, mode and grasp scene; backend `{run.get('backend')}`.",
            "",
        ]
    return lines


def _insertion_lines(insertion: Mapping) -> list[str]:
    """Table 6.1 as measured: inserted / trials per shape and column, then the totals."""
    if not insertion:
        return []
    groups = list(insertion)
    shapes = sorted({shape for m in insertion.values() for shape in m["per_shape"]})
    lines = [
        "",
        "## Measured: insertion (Table 6.1)",
        "",
        "The demonstration sets the object into a pocket fixture with a small clearance in the "
        "place bin; the robot picks it from the grasp bin (isolated or in clutter) and must "
        "place it back in. It never learned to insert.",
        "",
        "| object | " + " | ".join(groups) + " |",
        "|---|" + "---|" * len(groups),
    ]
    for shape in shapes:
        cells = []
        for group in groups:
            count = insertion[group]["per_shape"].get(shape)
            cells.append(DASH if count is None else f"{count['inserted']} / {count['trials']}")
        lines.append(f"| {shape} | " + " | ".join(cells) + " |")
    rows = (
        ("success rate (%) ± s.e.", lambda m: _rate_se(m["success_rate"], m["success_rate_se"])),
        ("grasp attempts", lambda m: str(m["grasp_attempts"])),
        ("translation error (mm)", lambda m: _mean_se(m["translation_error_mm"])),
    )
    for name, cell in rows:
        lines.append(f"| {name} | " + " | ".join(cell(insertion[g]) for g in groups) + " |")
    return lines


def render_markdown(metrics: Mapping) -> str:
    """The report as Markdown from the ``metrics.json`` content. The measured sections hold
    only measured numbers; the thesis' are in their own section and the comparison."""
    metrics = _ordered(metrics)
    lines = ["# Pick-and-place: closed-loop evaluation (chapter 6)", "", *_run_lines(metrics)]
    training = metrics.get("training") or {}
    if training:
        lines += ["## Training (model manifest)", "", "| metric | value |", "|---|---|"]
        lines += [f"| {k} | {_value(v)} |" for k, v in training.items()]
        lines.append("")

    placement = metrics.get("placement") or {}
    lines += [
        "## Measured: placement error (Fig. 6.8)",
        "",
        "Mean ± standard error over the placed trials, then the median. Only places of the "
        "demonstrated object count; a failed grasp or one of another object is retried. "
        "A grasp succeeded if it held any object; undefined rotations (no orientation) are "
        "skipped.",
        "",
        "| scenario | mode | trials | placed | grasp attempts | grasp rate (%) "
        "| wrong-object grasps | translation (mm) | median (mm) | rotation (°) | median (°) "
        "| rotation undefined |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scenario, modes in placement.items():
        for mode, m in modes.items():
            t, r = m["translation_error_mm"], m["rotation_error_deg"]
            lines.append(
                f"| {scenario} | {mode} | {m['trials']} | {m['placed']} | {m['grasp_attempts']} "
                f"| {_pct(m['grasp_rate'])} | {m['wrong_object_grasps']} | {_mean_se(t)} "
                f"| {_num(t['median'])} | {_mean_se(r)} | {_num(r['median'])} "
                f"| {r['undefined']} |"
            )
    if not placement:
        lines.append(f"| {DASH} | | 0 | | | | | | | | | |")
    if placement:
        lines += [
            "",
            "A planar pick-and-place cannot turn an object onto another face: placed objects "
            "that rest on the demonstrated face (up to the shape's symmetries), and their yaw "
            "error (cylinders and bottles: the yaw of a lying one's axis, the face only when "
            "upright).",
            "",
            "| scenario | mode | on the demonstrated face | yaw error (°) | median (°) |",
            "|---|---|---|---|---|",
        ]
        for scenario, modes in placement.items():
            for mode, m in modes.items():
                y = m.get("yaw_error_deg") or error_summary([])
                lines.append(
                    f"| {scenario} | {mode} | {m.get('same_face', 0)} / {m.get('face_defined', 0)} "
                    f"| {_mean_se(y)} | {_num(y['median'])} |"
                )
    if any("oracle_trials" in m for modes in placement.values() for m in modes.values()):
        lines += [
            "",
            "The cell's ceiling: the oracle (simulator ground truth) grasps the demonstrated "
            "object through the same grasp and place primitives from the same scene and sets "
            "it down at the demonstrated pose.",
            "",
            "| scenario | mode | oracle trials | oracle placed | oracle grasp attempts "
            "| oracle translation (mm) | median (mm) | oracle rotation (°) | median (°) "
            "| on the demonstrated face |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for scenario, modes in placement.items():
            for mode, m in modes.items():
                if "oracle_trials" not in m:
                    continue
                t, r = m["oracle_translation_error_mm"], m["oracle_rotation_error_deg"]
                lines.append(
                    f"| {scenario} | {mode} | {m['oracle_trials']} | {m['oracle_placed']} "
                    f"| {m['oracle_grasp_attempts']} | {_mean_se(t)} | {_num(t['median'])} "
                    f"| {_mean_se(r)} | {_num(r['median'])} "
                    f"| {m['oracle_same_face']} / {m['oracle_placed']} |"
                )
    ratios = metrics.get("separated_to_default") or {}
    if ratios:
        lines += [
            "",
            "| scenario | separated / default, translation | separated / default, rotation |",
            "|---|---|---|",
        ]
        lines += [
            f"| {s} | {_num(r.get('translation'))} | {_num(r.get('rotation'))} |"
            for s, r in ratios.items()
        ]

    selection = metrics.get("selection") or {}
    lines += [
        "",
        "## Measured: selection (Fig. 6.10)",
        "",
        "1 out of 5: the demonstrated object lies among five; a trial succeeds if it is the "
        "object picked. Random selection is analytic (1 / 5), not simulated.",
        "",
        "| method | trials | correct | success rate (%) ± s.e. | grasp attempts |",
        "|---|---|---|---|---|",
    ]
    for mode, s in selection.items():
        if mode == "random_success_rate":
            continue
        lines.append(
            f"| {mode} | {s['trials']} | {s['correct']} "
            f"| {_rate_se(s['success_rate'], s['success_rate_se'])} | {s['grasp_attempts']} |"
        )
    if "random_success_rate" in selection:
        lines.append(f"| random (analytic) | | | {_pct(selection['random_success_rate'])} | |")

    multi = metrics.get("multi_step") or {}
    if multi:
        lines += [
            "",
            "## Measured: multi-step (Fig. 6.11)",
            "",
            "One goal image with several demonstrated objects, pick-and-place repeated with the "
            "same goal; errors of the placed objects at the end.",
            "",
            "| goals | objects | placed | complete goals | attempts | translation (mm) "
            "| rotation (°) |",
            "|---|---|---|---|---|---|---|",
            f"| {multi['trials']} | {multi['objects']} | {multi['placed']} "
            f"| {multi['complete_trials']} | {multi['attempts']} "
            f"| {_mean_se(multi['translation_error_mm'])} "
            f"| {_mean_se(multi['rotation_error_deg'])} |",
        ]

    lines += _insertion_lines(metrics.get("insertion") or {})

    timing = metrics.get("controller_ms") or {}
    phases = metrics.get("example_decision_ms") or {}
    if timing or phases:
        lines += ["", "## Measured: inference time", ""]
    if timing:
        lines += [
            "The controller's end-to-end time per decision (inference and selection, "
            "Fig. 6.7), over every decision of the placement trials, in ms.",
            "",
            "| decisions | mean | median | p90 |",
            "|---|---|---|---|",
            f"| {timing['count']} | {_num(timing['mean'], '.1f')} "
            f"| {_num(timing['median'], '.1f')} | {_num(timing['p90'], '.1f')} |",
        ]
    if phases:
        lines += [
            "",
            "Phases of the Fig. 6.6 decision (one decision, ms):",
            "",
            "| " + " | ".join(phases) + " |",
            "|" + "---|" * len(phases),
            "| " + " | ".join(f"{v:.1f}" for v in phases.values()) + " |",
        ]

    translation, rotation, _ = THESIS_PLACEMENT_ERROR[TRAINED_OBJECT_SET]
    unknown_t, unknown_r, _ = THESIS_PLACEMENT_ERROR[UNKNOWN_OBJECT_SET]
    trained_grasp = THESIS_CLUTTER_GRASP_RATE[TRAINED_OBJECT_SET]
    unknown_grasp = THESIS_CLUTTER_GRASP_RATE[UNKNOWN_OBJECT_SET]
    trained_sel, unknown_sel = (
        THESIS_SELECTION_RATE[TRAINED_OBJECT_SET],
        THESIS_SELECTION_RATE[UNKNOWN_OBJECT_SET],
    )
    lines += [
        "",
        "## Thesis targets (real robot; not results of this run)",
        "",
        "| quantity | thesis | source |",
        "|---|---|---|",
        f"| placement error, trained objects, default | {_target(*translation, 'mm')}, "
        f"{_target(*rotation, '°')} | section 6.8 |",
        f"| placement error, unknown objects, default | {_target(*unknown_t, 'mm')}, "
        f"{_target(*unknown_r, '°')} | section 6.7.2 |",
        f"| separated (N = 1) against default | {THESIS_SEPARATED_FACTOR[0]:g}–"
        f"{THESIS_SEPARATED_FACTOR[1]:g}× the error | section 6.8 |",
        f"| grasp rate in clutter | around {_pct(trained_grasp, '.0f')} % trained, "
        f"{_pct(unknown_grasp, '.0f')} % unknown | section 6.7.2 |",
        f"| 1-out-of-5 selection | {_pct(trained_sel[0], '.0f')} ± {_pct(trained_sel[1], '.0f')} "
        f"% trained, {_pct(unknown_sel[0], '.0f')} ± {_pct(unknown_sel[1], '.0f')} % unknown, "
        f"random {_pct(RANDOM_SELECTION_RATE, '.0f')} % | section 6.7.4, Fig. 6.10 |",
        f"| insertion (peg game) | {_thesis_insertion()} | Table 6.1 |",
        f"| multiple steps | qualitative: {THESIS_MULTI_STEP} | section 6.7.5, Fig. 6.11 |",
        "",
        "## How it compares",
        "",
        'Generated from the numbers above. A mean error is "within two standard errors" of a '
        "target when the difference is at most twice our standard error combined with the "
        'thesis\' ±; a rate is "consistent" when its 95 % Wilson interval reaches the target '
        "(widened by twice the thesis' ±). The thesis ran a real robot with real objects; this "
        "run is a simulated cell, so the targets are a yardstick, not an expectation.",
        "",
        *comparison_lines(metrics),
    ]

    figures = metrics.get("figures") or []
    if figures:
        lines += ["", "## Figures", ""]
    for name, caption in (
        (FIG_6_8, "Mean placement error per scenario, default and separated (Fig. 6.8)"),
        (
            FIG_6_6,
            "Grasp reward ψ_g and pre-estimated place reward ψ_p1 averaged over rotations, "
            f"the first {FIG_6_6_PROPOSALS} proposals (white) and the chosen grasp and place "
            "(magenta), and the goal image (Fig. 6.6)",
        ),
        (FIG_6_10, "1-out-of-5 selection: model, template matching, random (Fig. 6.10)"),
    ):
        if name in figures:
            lines.append(f"![{caption}]({name})\n\n*{caption}.*\n")
    return "\n".join(lines).rstrip("\n") + "\n"


def write_report(
    evaluation: PlaceEvaluation,
    training_metrics: Mapping,
    config: object,
    out_dir: Path,
    *,
    model_pixel_size_m: float,
    meta: Mapping | None = None,
) -> dict:
    """Write ``metrics.json``, ``report.md`` and the figures into ``out_dir``, each atomically,
    and return the metrics. ``config`` is the evaluation's ``EvaluatePlaceConfig`` (a
    dataclass), ``training_metrics``
    the model manifest's metrics to show, ``model_pixel_size_m`` the model's input pixel size
    (the heatmaps' grid), ``meta`` (model id, backend, ...) top-level extras. Figures without
    data are left out: Fig. 6.8 without placement trials, Fig. 6.10 without selection trials,
    Fig. 6.6 without an example decision."""
    out_dir = Path(out_dir)
    metrics = place_metrics(evaluation, training_metrics, config, meta)
    if metrics["placement"]:
        placement_error_figure(metrics["placement"], out_dir / FIG_6_8)
        metrics["figures"].append(FIG_6_8)
    example = evaluation.example or {}
    if example.get("decision") is not None:
        heatmap_figure(example, model_pixel_size_m, out_dir / FIG_6_6)
        metrics["figures"].append(FIG_6_6)
    if any(m["trials"] for k, m in metrics["selection"].items() if k != "random_success_rate"):
        selection_figure(metrics["selection"], out_dir / FIG_6_10)
        metrics["figures"].append(FIG_6_10)
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
    return metrics


def headline_lines(metrics: Mapping) -> list[str]:
    """A few lines of the measured headline numbers (for the stage's console output)."""
    metrics = _ordered(metrics)
    lines = []
    for scenario, modes in (metrics.get("placement") or {}).items():
        for mode, m in modes.items():
            lines.append(
                f"{scenario:<28} {mode:<9} placed {m['placed']}/{m['trials']}, translation "
                f"{_mean_se(m['translation_error_mm'])} mm, rotation "
                f"{_mean_se(m['rotation_error_deg'])} °"
            )
    selection = metrics.get("selection") or {}
    rates = [
        f"{mode} {_pct(s['success_rate'])} % ({s['correct']}/{s['trials']})"
        for mode, s in selection.items()
        if mode != "random_success_rate"
    ]
    if "random_success_rate" in selection:
        rates.append(f"random {_pct(selection['random_success_rate'])} %")
    lines.append("selection 1 of 5: " + ", ".join(rates))
    multi = metrics.get("multi_step") or {}
    if multi:
        lines.append(f"multi-step: placed {multi['placed']}/{multi['objects']} objects")
    timing = metrics.get("controller_ms") or {}
    if timing:
        lines.append(
            f"controller: median {_num(timing['median'], '.1f')} ms, p90 "
            f"{_num(timing['p90'], '.1f')} ms over {timing['count']} decisions"
        )
    return lines
