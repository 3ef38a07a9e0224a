"""The actor-critic report (thesis section 5.3.3): Tables 5.5, 5.6, 5.7 and Fig. 5.24.

Each *variant* is one model in one cell (:mod:`sim_collect.variants`): the final actor-critic
on the 6-DoF cell (collisions as failures), the same data labelled ignoring collisions, the
model-based collision check, round 0's model trained on the demonstrations alone, inference
weights w_b of eq. 5.7 (Fig. 5.24) and the planar model on the planar cell. The oracle column
is the ground-truth look-ahead oracle on the same trials of the same cell: tilted grasps after
the planar ones on the 6-DoF cell, planar ones on the planar cell.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from pipeline.atomic import write_json_atomic, write_text_atomic
from pipeline.reports.common import save_figure

THESIS_TABLE_5_5 = {
    ("actor_critic", "primitives/1_of_1"): "100 %",
    ("actor_critic", "primitives/1_of_5"): "99.2 ± 0.8 %",
    ("actor_critic", "primitives/5_of_5"): "98.4 ± 1.1 %",
    ("actor_critic", "primitives/5_of_20"): "96.8 ± 1.5 %",
    ("actor_critic", "primitives/10_of_20"): "95.5 ± 1.2 %",
    ("actor_critic", "primitives/15_of_20"): "93.3 ± 1.3 %",
    ("actor_critic", "unknown_shapes/1_of_1"): "92.2 ± 2.5 %",
    ("actor_critic", "unknown_shapes/5_of_10"): "83.7 ± 2.2 %",
    ("actor_critic", "primitives/1_of_1/corner"): "87 % (objects no planar grasp reaches)",
    ("planar", "primitives/1_of_1"): "98.8 ± 0.9 %",
    ("planar", "primitives/10_of_20"): "92.3 ± 1.7 %",
    ("planar", "unknown_shapes/1_of_1"): "73.3 ± 3.6 %",
    ("planar", "unknown_shapes/5_of_10"): "51.3 ± 4.3 %",
}
"""Table 5.5's grasp rates (real robot, real objects) by (variant, scenario)."""
THESIS_TABLE_5_6_MS = {
    "planar": {"preprocessing": 7.6, "inference": 13.5, "selection": 2.3, "total": 47.3},
    "actor_critic": {"preprocessing": 7.6, "inference": 32.5, "selection": 2.7, "total": 66.7},
    "cropped": {"preprocessing": 4919, "inference": 3980, "selection": 191.0, "total": 9114},
}
"""Table 5.6 (ms; the thesis' totals include 23.9 ms of rendering the orthographic image)."""
THESIS_TABLE_5_7 = {
    "ignore_collisions": ("34 ± 3 %", "94.2 ± 1.6 %"),
    "actor_critic": ("19 ± 2 %", "95.5 ± 1.2 %"),
    "model_based_check": ("3 ± 1 %", "94.6 ± 1.1 %"),
}
"""Table 5.7 at 10 of 20: (collision rate, grasp rate) per collision mode (variant name)."""
COMPARISON_SCENARIO = "primitives/10_of_20"
"""Where Table 5.7 and Fig. 5.24 compare (unless the model-based check's variant runs
elsewhere: its first scenario then)."""
COLLISION_MODES = (
    ("ignore_collisions", "ignore collisions"),
    ("actor_critic", "collisions as failures"),
    ("model_based_check", "model-based check"),
)
STEP_GROUPS = {
    "preprocessing": ("preprocess", "rotate"),
    "inference": ("network",),
    "selection": ("postprocess", "select", "height", "actor", "collision_check", "heatmap"),
}
"""Table 5.6's rows: which controller steps each is made of."""
BC_WEIGHT_FIGURE = "bc_weight.png"


def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


def comparison_scenario(metrics: dict) -> str:
    """The scenario of Table 5.7 and Fig. 5.24: the model-based check's, else 10 of 20."""
    check = metrics["variants"].get("model_based_check")
    return next(iter(check["scenarios"])) if check else COMPARISON_SCENARIO


def bc_weight_points(metrics: dict) -> list[tuple[float, float, float]]:
    """(w_b, grasp rate, SE) of the final actor-critic's variants at the comparison scenario,
    by inference weight (Fig. 5.24), sorted by w_b."""
    points = []
    scenario = comparison_scenario(metrics)
    for variant in metrics["variants"].values():
        s = variant["scenarios"].get(scenario)
        if variant["model"] == "actor_critic" and "bc_weight" in variant and s is not None:
            if variant.get("collision_check"):
                continue
            points.append((variant["bc_weight"], s["grasp_rate"], s["grasp_rate_se"]))
    return sorted(set(points))


def bc_weight_figure(points: list[tuple[float, float, float]], path: Path, scenario: str) -> None:
    """Fig. 5.24: grasp rate at ``scenario`` against the inference weight w_b of eq. 5.7."""
    figure, axes = plt.subplots(figsize=(5, 3.5))
    weights, rates, errors = zip(*points, strict=True)
    axes.errorbar(weights, [100 * r for r in rates], [100 * e for e in errors], marker="o")
    axes.set(xlabel="behaviour-cloning weight w_b", ylabel="grasp rate (%)", ylim=(0, 100))
    axes.set_title(f"Grasp rate by w_b, {scenario} (Fig. 5.24)")
    axes.grid(alpha=0.3)
    save_figure(figure, path)


def _rate_table(metrics: dict) -> list[str]:
    lines = [
        "| variant | cell | w_b | scenario | grasp rate (%) | ± SE | attempts | collisions (%) "
        "| oracle (%) | ms per decision | thesis |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, variant in metrics["variants"].items():
        total = variant["controller_steps_ms"].get("total", 0.0)
        weight = f"{variant['bc_weight']:g}" if "bc_weight" in variant else "–"
        for key, s in variant["scenarios"].items():
            oracle = (
                f"{_pct(s['oracle_grasp_rate'])} ± {_pct(s['oracle_grasp_rate_se'])}"
                if "oracle_grasp_rate" in s
                else "–"
            )
            lines.append(
                f"| {name} | {variant['cell']} | {weight} | {key} | {_pct(s['grasp_rate'])} "
                f"| {_pct(s['grasp_rate_se'])} | {s['attempts']} | {_pct(s['collision_rate'])} "
                f"| {oracle} | {total:.1f} | {THESIS_TABLE_5_5.get((name, key), '')} |"
            )
    return lines


def step_groups(steps_ms: dict[str, float]) -> dict[str, float]:
    """Table 5.6's rows from a controller's median step times (ms)."""
    grouped = {row: sum(steps_ms.get(s, 0.0) for s in names) for row, names in STEP_GROUPS.items()}
    return grouped | {"total": steps_ms.get("total", 0.0)}


def _timing_table(metrics: dict) -> list[str]:
    lines = [
        "| controller | preprocessing | inference | selection | total | thesis (prep. / inf. / "
        "sel. / total) |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("planar", "actor_critic"):
        variant = metrics["variants"].get(name)
        if variant is None or not variant["controller_steps_ms"]:
            continue
        rows = step_groups(variant["controller_steps_ms"])
        thesis = THESIS_TABLE_5_6_MS[name]
        lines.append(
            f"| {name} ({variant['backend']}) | "
            + " | ".join(f"{rows[k]:.1f}" for k in ("preprocessing", "inference", "selection"))
            + f" | {rows['total']:.1f} | "
            + " / ".join(
                f"{thesis[k]:g}" for k in ("preprocessing", "inference", "selection", "total")
            )
            + " |"
        )
    return lines


def render_markdown(metrics: dict) -> str:
    cropping = metrics["cropping"]
    lines = [
        "# 6-DoF grasping: the fully convolutional actor-critic (section 5.3)",
        "",
        f"Final model `{metrics['model_id']}` (critic and actor trained on "
        f"{metrics['training_rows']} labelled windows: demonstrations, their noise "
        "samples of eq. 5.6 and the self-supervised grasps). The demonstrations are the "
        "successful grasps of a scripted demonstrator that knows the objects' poses "
        "(simulation only, standing in for 5.3.3's human demonstrations). Closed loop in the "
        "simulated cell with lateral hinges, Top(1) after a success and Top(10) after a "
        "failure.",
        "",
        "## Rounds",
        "",
        "| round | model | w_b (actor) | training windows | critic val BCE | r_g accuracy "
        "| r_b accuracy | actor loss |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(metrics["rounds"]):
        scores = " | ".join(
            f"{r.get(key, float('nan')):.3f}"
            for key in ("val_bce", "val_grasp_accuracy", "val_cloning_accuracy", "val_actor_loss")
        )
        lines.append(
            f"| {k} | `{r['model_id']}` | {r.get('bc_weight', '')} | {r.get('num_train', '')} "
            f"| {scores} |"
        )
    lines += ["", "## Grasp rate (Table 5.5)", "", *_rate_table(metrics)]
    lines += [
        "",
        "## Calculation time (Table 5.6)",
        "",
        f"Median milliseconds per decision ({metrics['cpu']}); the simulated camera renders the "
        "orthographic image itself, so there is no rendering step.",
        "",
        *_timing_table(metrics),
        "",
        f"Not fully convolutional: the same actor-critic on each of the {cropping['windows']} "
        f"windows of one scene cropped on its own took {cropping['cropped_ms']:.0f} ms against "
        f"{cropping['fully_convolutional_ms']:.0f} ms for the fully convolutional inference "
        f"(both `{cropping['backend']}`, x{cropping['speedup']:.0f}; thesis 9114 against "
        "66.7 ms).",
    ]
    modes = [(name, label) for name, label in COLLISION_MODES if name in metrics["variants"]]
    scenario = comparison_scenario(metrics)
    if modes:
        lines += [
            "",
            f"## Collision rate ({scenario}, Table 5.7)",
            "",
            "A collision is an approach the force sensor stopped.",
            "",
            "| mode | collision rate (%) | grasp rate (%) | attempts "
            "| thesis (collisions / grasps) |",
            "|---|---|---|---|---|",
        ]
        for name, label in modes:
            s = metrics["variants"][name]["scenarios"].get(scenario)
            if s is None:
                continue
            thesis = THESIS_TABLE_5_7.get(name, ("", ""))
            lines.append(
                f"| {label} | {_pct(s['collision_rate'])} | {_pct(s['grasp_rate'])} "
                f"| {s['attempts']} | {thesis[0]} / {thesis[1]} |"
            )
    if BC_WEIGHT_FIGURE in metrics.get("figures", []):
        lines += [
            "",
            "## Behaviour-cloning weight (Fig. 5.24)",
            "",
            f"![Grasp rate by w_b]({BC_WEIGHT_FIGURE})",
            "",
            f"*The final model's grasp rate at {scenario} with the hypotheses ranked by eq. 5.7 "
            "at each w_b (thesis: highest at w_b = 0; 73 ± 4 % on demonstrations alone).*",
        ]
    return "\n".join(lines) + "\n"


def write_report(out_dir: Path, metrics: dict) -> None:
    """``metrics.json``, ``report.md`` and, with two or more w_b points, Fig. 5.24."""
    points = bc_weight_points(metrics)
    figures = []
    if len(points) >= 2:
        bc_weight_figure(points, out_dir / BC_WEIGHT_FIGURE, comparison_scenario(metrics))
        figures.append(BC_WEIGHT_FIGURE)
    metrics = {**metrics, "figures": figures}
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_text_atomic(out_dir / "report.md", render_markdown(metrics))
