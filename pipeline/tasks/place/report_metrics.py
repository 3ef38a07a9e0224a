"""The pick-and-place report's figures of merit (thesis section 6.7): ``metrics.json``.

Pure functions over a measured evaluation, a
:class:`pipeline.tasks.place.evaluation.PlaceEvaluation` that the closed-loop trials of
:class:`pipeline.tasks.place.controller.PickPlaceController` in the simulated cell
(``sim_collect.tasks.place.trials``) write: placements, selections, multi-step trials, insertions
and one example decision (``{"grasp", "place", "goal"}`` observations and the ``"decision"``, a
:class:`pipeline.tasks.place.controller.PickPlaceDecision`; may be empty).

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

import numpy as np

from pipeline.tasks.place.evaluation import PlaceEvaluation

TRAINED_OBJECT_SET = "place_blocks"
"""The object set the model is trained on (``sim_collect.tasks.place.trials.TRAINED_SET``)."""
UNKNOWN_OBJECT_SET = "unknown_shapes"
"""The held-out object set (``sim_collect.tasks.place.trials.UNKNOWN_SET``)."""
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
"""``PickPlaceDecision.timings_ms`` in the order
:class:`pipeline.tasks.place.controller.PickPlaceController` runs them (infer, then select);
the report's order for the example decision's phases."""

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

SECTIONS = (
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


def mode_key(mode: str) -> tuple:
    """The known modes first, in their order, then the rest by name."""
    known = (*MODES, *SELECTION_MODES)
    return (known.index(mode), "") if mode in known else (len(known), mode)


def ordered_metrics(metrics: Mapping) -> dict:
    """``metrics`` with its sections in the report's order (metrics.json sorts its keys):
    scenarios by the configured object sets and clutter, modes default first, insertion
    columns by mode then isolated first, the decision's phases as the controller runs them."""
    object_sets = list((metrics.get("run") or {}).get("object_sets", []))
    scenarios = sorted(metrics.get("placement") or {}, key=lambda s: _scenario_key(s, object_sets))
    result = dict(metrics)
    result["placement"] = {
        s: {m: metrics["placement"][s][m] for m in sorted(metrics["placement"][s], key=mode_key)}
        for s in scenarios
    }
    ratios = metrics.get("separated_to_default") or {}
    result["separated_to_default"] = {s: ratios[s] for s in scenarios if s in ratios}
    selection = metrics.get("selection") or {}
    modes = sorted((m for m in selection if m != "random_success_rate"), key=mode_key)
    result["selection"] = {m: selection[m] for m in modes} | {
        k: v for k, v in selection.items() if k == "random_success_rate"
    }
    insertion = metrics.get("insertion") or {}
    result["insertion"] = {
        g: insertion[g]
        for g in sorted(
            insertion, key=lambda g: (mode_key(g.partition("/")[0]), g.endswith("/clutter"))
        )
    }
    phases = metrics.get("example_decision_ms") or {}
    result["example_decision_ms"] = {p: phases[p] for p in sorted(phases, key=_phase_key)}
    result["training"] = dict(sorted((metrics.get("training") or {}).items()))
    return result


def scenario_layout(scenario: str) -> str:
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
    reserved = set(SECTIONS) & set(meta)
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
