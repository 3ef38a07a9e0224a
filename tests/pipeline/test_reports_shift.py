"""The shift report's pure parts: Fig. 5.28 heatmaps, Fig. 5.31 sweep, Markdown, files."""

import json

import numpy as np
import pytest

from pipeline.geometry import OrthographicCamera
from pipeline.tasks.shift.evaluation import ShiftHeatmapSample, best_grasp_threshold
from pipeline.tasks.shift.report import (
    THESIS_TABLE_5_9,
    render_markdown,
    shift_heatmap_figure,
    threshold_sweep_figure,
    write_report,
)

CAMERA = OrthographicCamera(96, 64, 0.003125, 0.4)
PNG = b"\x89PNG\r\n\x1a\n"


def sample(color: bool = False, heat_value: float | None = None) -> ShiftHeatmapSample:
    rng = np.random.default_rng(0)
    depth = np.full((64, 96), 0.4, np.float32)
    depth[20:40, 30:50] = 0.36
    x, y = np.meshgrid(np.linspace(-0.12, 0.12, 10), np.linspace(0.08, -0.08, 10))
    heat = rng.uniform(0.3, 1.0, (10, 10)) if heat_value is None else np.full((10, 10), heat_value)
    heat[0, 0] = np.nan
    arrows = tuple(
        (float(x[0, i]), float(y[5, 0]), 0.03, 0.0 if i % 2 else 0.03, 0.9) for i in range(10)
    )
    rgb = rng.integers(0, 255, (64, 96, 3), dtype=np.uint8) if color else None
    return ShiftHeatmapSample("test", depth, CAMERA, heat, x, y, arrows, rgb)


def metrics() -> dict:
    def scenario(**kw):
        base = {
            "grasp_rate": 0.95,
            "grasp_rate_se": 0.02,
            "attempts": 120,
            "successes": 114,
            "shifts": 12,
            "shifts_per_grasp": 0.105,
            "trials": 12,
            "incomplete_trials": 1,
            "bins_emptied": 11,
            "bin_emptied_rate": 11 / 12,
            "declared_empty_early": 0,
            "picks_per_hour": 281.4,
            "motion_s_per_action": 11.2,
            "start_graspable_rate": 0.8,
        }
        return base | kw

    return {
        "model_id": "shift123",
        "backend": "onnx",
        "grasp_model_id": "grasp456",
        "thresholds": {"grasp": 0.75, "shift": 0.6},
        "scenarios": {
            "blocks/10_of_10": scenario(
                per_trial=[
                    {
                        "successes": 10,
                        "grasps": 11,
                        "shifts": 1,
                        "objects_left": 0,
                        "longest_failure_streak": 1,
                        "end": "taken",
                        "motion_s": 120.0,
                    },
                    {
                        "successes": 4,
                        "grasps": 58,
                        "shifts": 2,
                        "objects_left": 6,
                        "longest_failure_streak": 41,
                        "end": "action_limit",
                        "motion_s": 600.0,
                    },
                ]
            ),
            "blocks/10_of_20": scenario(bins_emptied=0, bin_emptied_rate=None),
            "unknown_shapes/1_of_1/non_graspable": scenario(
                attempts=20,
                successes=18,
                grasp_rate=0.9,
                per_shape={
                    "mug": {
                        "grasp_rate": 0.8,
                        "shifts_per_grasp": 1.5,
                        "attempts": 10,
                        "successes": 8,
                    },
                    "wedge": {
                        "grasp_rate": 1.0,
                        "shifts_per_grasp": 1.1,
                        "attempts": 10,
                        "successes": 10,
                    },
                },
            ),
        },
        "threshold_sweep": {
            "scenario": "blocks/10_of_10",
            "points": [
                {
                    "grasp_threshold": t,
                    "picks_per_hour": p,
                    "grasp_rate": r,
                    "shifts_per_grasp": s,
                    "attempts": 30,
                }
                for t, p, r, s in (
                    (0.6, 250.0, 0.9, 0.05),
                    (0.75, 280.0, 0.97, 0.1),
                    (0.9, 260.0, 1.0, 0.3),
                )
            ],
            "best_grasp_threshold": 0.75,
        },
        "dataset": {"shifts": 2500, "mean_reward": 0.53, "std_reward": 0.11, "episodes": 40},
        "training": {"val_mse": 0.05, "val_mae_probability": 0.15, "epochs": 30},
        "controller_ms": {"median": 42.0, "p95": 61.5},
    }


def test_heatmap_figure_is_a_png(tmp_path):
    shift_heatmap_figure([sample(), sample(color=True)], tmp_path / "heatmaps.png")
    data = (tmp_path / "heatmaps.png").read_bytes()
    assert data.startswith(PNG) and len(data) > 5000


def test_heatmap_figure_draws_when_no_reward_reaches_the_colour_range(tmp_path):
    shift_heatmap_figure([sample(heat_value=0.2)], tmp_path / "low.png")
    assert (tmp_path / "low.png").read_bytes().startswith(PNG)


def test_heatmap_figure_rejects_mismatched_shapes(tmp_path):
    bad = sample()
    bad = ShiftHeatmapSample(bad.title, bad.depth, bad.camera, bad.heat[:5], bad.x, bad.y)
    with pytest.raises(ValueError, match="same 2-D shape"):
        shift_heatmap_figure([bad], tmp_path / "bad.png")
    assert not (tmp_path / "bad.png").exists()


def test_sweep_figure_is_a_png(tmp_path):
    sweep = metrics()["threshold_sweep"]
    threshold_sweep_figure(sweep, tmp_path / "threshold_sweep.png")
    data = (tmp_path / "threshold_sweep.png").read_bytes()
    assert data.startswith(PNG) and len(data) > 5000
    # without a stored best, the most picks per hour decide
    del sweep["best_grasp_threshold"]
    threshold_sweep_figure(sweep, tmp_path / "again.png")
    assert best_grasp_threshold(sweep["points"]) == 0.75


def test_markdown_tables_and_thesis_column():
    text = render_markdown(metrics())
    assert "`shift123`" in text and "`grasp456`" in text and "ψ_g = 0.75" in text
    assert "ρ_s = 0.60" in text and "`onnx`" in text
    assert (
        "| blocks/10_of_10 | 281 | 95.0 ± 2.0 | 0.10 | 120 | 11 / 12 (92 %) "
        f"| {THESIS_TABLE_5_9['blocks/10_of_10']} |"
    ) in text
    # n < m: no bin to empty
    assert "| blocks/10_of_20 | 281 | 95.0 ± 2.0 | 0.10 | 120 | – | 299.6 ± 1.4, 100 %, 0 |" in text
    # Table 5.10 style: the overall row has the thesis target, per-shape rows follow
    assert (
        "| unknown_shapes/1_of_1/non_graspable | all | 90.0 ± 2.0 | 0.10 | 18 / 20 "
        "| 92 ± 7 %, 1.2 ± 0.3 shifts |"
    ) in text
    assert "| unknown_shapes/1_of_1/non_graspable | mug | 80.0 | 1.50 | 8 / 10 | |" in text
    # sweep with the best threshold marked, next to the thesis optimum
    assert "Best ψ_g = 0.75" in text and "ψ_g ≈ 0.75" in text
    assert "| 0.75 | 280 | 97.0 | 0.10 | 30 | best |" in text
    assert "0.530 ± 0.110" in text and "0.521 ± 0.112" in text and "episodes = 40" in text
    assert "MSE 0.0500" in text and "0.053" in text and "epochs = 30" in text
    assert "median 42.0 ms" in text and "p95 61.5 ms" in text
    assert "(heatmaps.png)" in text and "(threshold_sweep.png)" in text
    assert "Ruckig" in text and "not the real robot" in text
    # each trial of a scenario that kept them, in order
    assert (
        "| blocks/10_of_10 | 10/11, 1 sh, 0 left, 1 fails, taken; "
        "4/58, 2 sh, 6 left, 41 fails, action_limit |"
    ) in text
    assert "| blocks/10_of_20 | 114" in text and "| blocks/10_of_20 | 10/" not in text
    assert "published (no repeat guard)" in text and "### Without the repeat guard" not in text


def test_markdown_compares_the_guarded_run_with_fig_5_29_alone():
    m = metrics()
    unguarded = m["scenarios"]["blocks/10_of_10"] | {
        "grasp_rate": 0.5,
        "grasp_rate_se": 0.05,
        "picks_per_hour": 150.2,
        "shifts_per_grasp": 0.0,
        "bins_emptied": 2,
        "bin_emptied_rate": 2 / 12,
    }
    m |= {
        "repeat_guard": {"radius_m": 0.02},
        "without_repeat_guard": {"blocks/10_of_10": unguarded},
    }
    text = render_markdown(m)
    assert "Deviation from Fig. 5.29" in text and "within 20 mm" in text
    assert (
        "| blocks/10_of_10 | 281, 150 | 95.0 ± 2.0, 50.0 ± 5.0 | 0.10, 0.00 "
        "| 11 / 12 (92 %), 2 / 12 (17 %) |"
    ) in text


def test_markdown_without_optional_sections():
    m = metrics()
    for key in ("threshold_sweep", "dataset", "training", "controller_ms", "grasp_model_id"):
        del m[key]
    del m["scenarios"]["unknown_shapes/1_of_1/non_graspable"]["per_shape"]
    m["scenarios"]["blocks/10_of_10"]["start_graspable_rate"] = None
    del m["scenarios"]["blocks/10_of_10"]["per_trial"]
    text = render_markdown(m)
    assert "### Trials" not in text
    assert "Fig. 5.31" not in text and "threshold_sweep.png" not in text
    assert "heatmaps.png" in text and "Shift dataset" not in text
    assert "| unknown_shapes/1_of_1/non_graspable | all |" in text
    assert "| 11.20 | – |" in text


def test_write_report(tmp_path):
    m = metrics()
    write_report(tmp_path / "out", m)
    assert json.loads((tmp_path / "out" / "metrics.json").read_text()) == json.loads(json.dumps(m))
    assert (tmp_path / "out" / "report.md").read_text() == render_markdown(m)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["metrics.json", "report.md"]


def test_the_best_threshold_is_chosen_on_simulated_motion_where_points_have_it():
    points = [
        {"grasp_threshold": 0.5, "picks_per_hour": 251.0, "motion_picks_per_hour": 300.0},
        {"grasp_threshold": 0.7, "picks_per_hour": 252.0, "motion_picks_per_hour": 300.0},
        {"grasp_threshold": 0.8, "picks_per_hour": 240.0, "motion_picks_per_hour": 290.0},
    ]
    assert best_grasp_threshold(points) == 0.5  # a tie on motion: the lowest
    points[1]["motion_picks_per_hour"] = 301.0
    assert best_grasp_threshold(points) == 0.7


def test_markdown_puts_the_oracle_beside_the_model():
    m = metrics()
    assert "Beside the oracle" not in render_markdown(m)
    m["scenarios"]["blocks/10_of_10"] |= {
        "oracle_grasp_rate": 0.99,
        "oracle_grasp_rate_se": 0.01,
        "oracle_trials": 12,
        "oracle_bins_emptied": 12,
        "oracle_bin_emptied_rate": 1.0,
        "oracle_shifts_per_grasp": 0.02,
        "wall_blocked_objects": 3,
    }
    text = render_markdown(m)
    assert "Beside the oracle" in text
    assert (
        "| blocks/10_of_10 | 95.0 | 99.0 ± 1.0 | 11 / 12 (92 %) | 12 / 12 (100 %) "
        "| 0.10 | 0.02 | 3 |"
    ) in text
