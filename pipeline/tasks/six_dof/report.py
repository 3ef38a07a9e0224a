"""The 6-DoF grasping report (thesis section 5.2.4): Table 5.2, Fig. 5.14 and Table 5.3.

Each *variant* is one model evaluated in one cell: the 6-DoF model (its planar network trained
on the rewards of its rounds' completed grasps) on the cell with lateral hinges, the planar
model on the planar cell, the planar model with the lateral adaptation (*planar + model*) or
completed planar first, and both with short fingers. A variant with ``collision_check`` also
tests each grasp against the depth image with the cell's hand and takes the next one while it
collides (5.3.3's model-based check, a deviation from 5.2 as published). The oracle column is
the ground-truth look-ahead oracle on the same trials of the same cell: on a cell with lateral
hinges it tries tilted grasps after the planar ones (the ceiling of 6-DoF grasps there), on a
planar cell planar grasps only.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.reports.common import save_figure

THESIS_TABLE_5_2 = {
    ("6dof", "primitives/1_of_1"): "100 %",
    ("6dof", "primitives/1_of_5"): "99.0 ± 1.0 %",
    ("6dof", "primitives/5_of_20"): "96.3 ± 1.6 %",
    ("6dof_as_published", "primitives/5_of_20"): "96.3 ± 1.6 %",
    ("6dof", "primitives/20_of_30"): "92.1 ± 2.2 %",
    ("planar", "primitives/20_of_30"): "95.2 ± 2.0 %",
    ("planar_model", "primitives/20_of_30"): "73.5 ± 2.0 %",
    ("short_6dof", "primitives/5_of_20"): "90.9 ± 2.5 %",
    ("short_6dof_adapted", "primitives/5_of_20"): "90.9 ± 2.5 %",
    ("short_planar", "primitives/5_of_20"): "37.0 ± 6.9 %",
    ("6dof", "unknown_shapes/1_of_1"): "85.1 ± 3.3 % (unknown objects)",
    ("6dof", "unknown_shapes/5_of_20"): "81.7 ± 3.4 % (unknown objects)",
    ("6dof", "primitives/1_of_1/corner"): "87 % (5.2.4's text; objects out of planar reach)",
    ("6dof_adapted", "primitives/5_of_20"): "96.3 ± 1.6 %",
}
"""Table 5.2's grasp rates (real robot, real objects) by (variant, scenario)."""
THESIS_TABLE_5_3_MS = {"6dof": (15.3, 33.0, 48.3), "planar": (9.8, 32.8, 42.6)}
"""Table 5.3: processing, inference and overall milliseconds of the thesis' controllers."""
INFERENCE_STEPS = ("network",)
"""Controller steps that are the network itself; every other step is processing."""
TILT_BINS_RAD = np.linspace(-0.55, 0.55, 12)
"""Fig. 5.14's bin edges: 0.1 rad wide, centred on -0.5 ... 0.5 (the adapter's crop), so the
untilted grasps (b or c = 0) fill the bin centred on 0 instead of the bin right of an edge."""


def tilt_bins(values: np.ndarray, reward: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(centres, counts, rates)`` of Fig. 5.14 for one lateral angle: the bin centres of
    :data:`TILT_BINS_RAD` (radians), the grasps in each bin and their mean success (NaN where
    a bin is empty); values (N,) radians, angles beyond the edges counted in the end bins,
    reward (N,) 0/1."""
    edges = TILT_BINS_RAD
    centres = (edges[:-1] + edges[1:]) / 2
    index = np.clip(np.digitize(values, edges) - 1, 0, len(centres) - 1)
    counts = np.bincount(index, minlength=len(centres))
    sums = np.bincount(index, weights=reward, minlength=len(centres))
    rates = np.full(len(centres), np.nan)
    np.divide(sums, counts, out=rates, where=counts > 0)
    return centres, counts, rates


def tilt_figure(b: np.ndarray, c: np.ndarray, reward: np.ndarray, path: Path) -> None:
    """Fig. 5.14: histograms of the lateral angles of the training grasps (top) and the mean
    grasp success in each bin (bottom); b, c radians, reward 0/1, shape (N,) each."""
    figure, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex=True)
    width = 0.9 * (TILT_BINS_RAD[1] - TILT_BINS_RAD[0])
    for column, (name, values) in enumerate((("b (beta)", b), ("c (gamma)", c))):
        centres, counts, rates = tilt_bins(values, reward)
        axes[0, column].bar(centres, counts, width=width, color="tab:blue")
        axes[0, column].set_title(f"lateral angle {name}")
        axes[0, column].set_ylabel("grasps")
        axes[1, column].bar(centres, rates, width=width, color="tab:green")
        axes[1, column].set_ylim(0, 1)
        axes[1, column].set_xlabel("radians")
        axes[1, column].set_ylabel("grasp success")
    figure.suptitle("Lateral angles of the adapted training grasps and their success (Fig. 5.14)")
    save_figure(figure, path)


def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


def split_timing(steps_ms: dict[str, float]) -> tuple[float, float]:
    """``(processing, inference)`` milliseconds of a controller's median step times: the
    network's steps (:data:`INFERENCE_STEPS`) against everything else but the total."""
    inference = sum(v for k, v in steps_ms.items() if k in INFERENCE_STEPS)
    processing = sum(v for k, v in steps_ms.items() if k not in INFERENCE_STEPS and k != "total")
    return processing, inference


def _guard_text(metrics: dict) -> str:
    guard = metrics.get("repeat_guard")
    if not guard:
        return "No repeat guard."
    return (
        f"A grasp that left the depth image unchanged is not tried again within "
        f"{1e3 * guard['radius_m']:.0f} mm until the bin changes (`pipeline.repeat_guard`, "
        "as in `evaluate_grasp`; a deviation from 5.1.3)."
    )


def _completion(variant: dict) -> str:
    """How a variant's grasps got their lateral angles: ``–`` on a planar cell."""
    if not variant["cell"].startswith("6-DoF"):
        return "–"
    return variant.get("lateral", "adapted").replace("_", " ")


def render_markdown(metrics: dict) -> str:
    lines = [
        "# 6-DoF grasping: model-based adaptive primitives (section 5.2)",
        "",
        f"6-DoF model `{metrics['model_id']}` (a planar network trained on the rewards of "
        f"{metrics['training_rows']} grasps: its rounds' on the 6-DoF cell, completed as they "
        "were collected, and in the last round the planar chain's too); planar model "
        f"`{metrics['planar_model_id']}`. "
        "Every grasp of a 6-DoF cell is the planar choice of the network completed with lateral "
        "angles: *adapted* by the lateral controller (5.2.2) inside its collision-free "
        "interval (5.2.3), or *planar first* (not in the thesis: planar wherever the hand "
        "clears the depth image, else the least tilt that clears it, else adapted; "
        "`pipeline.planar_first`). Closed loop in "
        "the simulated cell, Top(1) after a success and Top(10) after a failure (5.1.3). A "
        "`/corner` scenario arranges its object in a corner of the bin, 9-10 mm from both "
        "walls (less than a finger is thick), drawn until the oracle's planar plan has no grasp "
        "of it with both pads inside the walls: the objects of Fig. 5.10a. " + _guard_text(metrics),
        "",
        "## Grasp rate (Table 5.2)",
        "",
        "A variant marked *checked* tests each grasp against the depth image with its cell's "
        "hand and takes the next while it collides (5.3.3's model-based check; a deviation "
        "from 5.2 as published, which the unchecked variants keep); *checked + tilt* first "
        "tilts a colliding grasp to the least lateral angles that clear the scene (not in the "
        "thesis: 5.2.3's interval models only the hand above the fingers); *checked + planar "
        "within m* passes a tilted grasp over for the next choice while their estimated "
        "rewards stay within m of the first's, so a planar grasp nearly as good goes first "
        "(`GraspController.tilt_margin`, not in the thesis).",
        "",
        "| variant | cell | completion | checked | scenario | grasp rate (%) | ± SE | attempts "
        "| oracle (%) | mean abs b / c (rad) | thesis |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, variant in metrics["variants"].items():
        for key, s in variant["scenarios"].items():
            oracle = (
                f"{_pct(s['oracle_grasp_rate'])} ± {_pct(s['oracle_grasp_rate_se'])}"
                if "oracle_grasp_rate" in s
                else "–"
            )
            tilts = (
                f"{s['mean_abs_b_rad']:.2f} / {s['mean_abs_c_rad']:.2f}"
                if "mean_abs_b_rad" in s
                else "0 / 0"
            )
            checked = "yes" if variant.get("collision_check") else "no"
            checked += " + tilt" if variant.get("tilt_search") else ""
            if variant.get("tilt_margin") is not None:
                checked += f" + planar within {variant['tilt_margin']:g}"
            lines.append(
                f"| {name} | {variant['cell']} | {_completion(variant)} | {checked} | {key} "
                f"| {_pct(s['grasp_rate'])} "
                f"| {_pct(s['grasp_rate_se'])} | {s['attempts']} | {oracle} | {tilts} "
                f"| {THESIS_TABLE_5_2.get((name, key), '')} |"
            )
    lines += [
        "",
        "## Processing and inference time (Table 5.3)",
        "",
        f"Median milliseconds per decision (backend `{metrics['backend']}`, "
        f"{metrics['cpu']}); processing is every step but the network.",
        "",
        "| variant | processing | inference | overall | lateral step | thesis (proc. / inf. "
        "/ overall) |",
        "|---|---|---|---|---|---|",
    ]
    for name, variant in metrics["variants"].items():
        steps = variant["controller_steps_ms"]
        if not steps:
            continue
        processing, inference = split_timing(steps)
        thesis = THESIS_TABLE_5_3_MS.get(name)
        lines.append(
            f"| {name} | {processing:.1f} | {inference:.1f} | {steps.get('total', 0.0):.1f} "
            f"| {steps.get('lateral', 0.0):.1f} "
            f"| {' / '.join(f'{v:.1f}' for v in thesis) if thesis else ''} |"
        )
    if "tilt_histograms.png" in metrics["figures"]:
        lines += [
            "",
            "## Lateral angles (Fig. 5.14)",
            "",
            "![Lateral angles of the training grasps and their success](tilt_histograms.png)",
            "",
            "*Histograms of b and c over the adapted training grasps (top) and their mean "
            "success (bottom).*",
        ]
    return "\n".join(lines) + "\n"


def write_report(out_dir: Path, metrics: dict) -> None:
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
