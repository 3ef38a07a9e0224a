"""The pick-and-place report (thesis section 6.7): ``report.md`` with Figs. 6.6, 6.8, 6.10,
6.11 and the thesis' targets, written with ``metrics.json``
(:mod:`pipeline.tasks.place.report_metrics`) and the figures
(:mod:`pipeline.tasks.place.report_figures`).

One module of about 580 lines, on purpose: it is one Markdown document (the report's sections
and their comparison with the thesis); the constants, metrics and figures are apart.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.tasks.place.evaluation import PlaceEvaluation
from pipeline.tasks.place.report_figures import (
    heatmap_figure,
    placement_error_figure,
    selection_figure,
)
from pipeline.tasks.place.report_metrics import (
    FIG_6_6,
    FIG_6_6_PROPOSALS,
    FIG_6_8,
    FIG_6_10,
    MODES,
    RANDOM_SELECTION_RATE,
    SECTIONS,
    THESIS_CLUTTER_GRASP_RATE,
    THESIS_INSERTION_RATE,
    THESIS_MULTI_STEP,
    THESIS_PLACEMENT_ERROR,
    THESIS_SELECTION_RATE,
    THESIS_SEPARATED_FACTOR,
    TRAINED_OBJECT_SET,
    UNKNOWN_OBJECT_SET,
    error_summary,
    ordered_metrics,
    place_metrics,
    scenario_layout,
)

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
    metrics = ordered_metrics(metrics)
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
        if scenario_layout(scenario) == "clutter" and object_set in THESIS_CLUTTER_GRASP_RATE:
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
    meta = [k for k in sorted(metrics) if k not in SECTIONS]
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
    metrics = ordered_metrics(metrics)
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
    metrics = ordered_metrics(metrics)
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
