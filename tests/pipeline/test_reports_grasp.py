"""The grasp report's pure parts: heatmap binning, resolution sweep, Markdown and figures."""

import numpy as np
import torch

from pipeline.geometry import BinGeometry, OrthographicCamera, rotation_angles
from pipeline.networks import GraspFCN
from pipeline.tasks.grasp.evaluation import (
    HeatmapSample,
    max_reward_vs_resolution,
    percentile_summary,
)
from pipeline.tasks.grasp.report import (
    heatmap_figure,
    image_heatmap,
    render_markdown,
    resolution_figure,
)
from pipeline.windows import canvas_size_px, output_poses

CAMERA = OrthographicCamera(96, 64, 0.003125, 0.4)


def sample_with_constant_rewards(value: float) -> HeatmapSample:
    angles = rotation_angles(4)
    side = canvas_size_px(BinGeometry(), CAMERA.pixel_size_m)
    x, y = output_poses(CAMERA, angles, side)
    rewards = np.full((4, 2, *x.shape[1:]), value)
    depth = np.full((64, 96), 0.4, np.float32)
    mask = BinGeometry().contains_xy(x, y)
    return HeatmapSample("test", depth, CAMERA, rewards, x, y, (0.0, 0.0), mask, 0.00625)


def test_image_heatmap_bins_outputs_into_pixels():
    heat = image_heatmap(sample_with_constant_rewards(0.25))
    assert heat.shape == (32, 48)
    assert np.nanmax(heat) == np.nanmin(heat) == 0.25
    # every cell inside the bin (80 x 48 px of the 96 x 64 image) is covered
    assert np.all(np.isfinite(heat[5:27, 5:43]))


def test_figures_are_written(tmp_path):
    heatmap_figure(
        [sample_with_constant_rewards(0.1), sample_with_constant_rewards(0.9)],
        tmp_path / "heat.png",
    )
    assert (tmp_path / "heat.png").stat().st_size > 1000


def test_resolution_sweep_more_rotations_never_lower_the_max_on_nested_grids(tmp_path):
    torch.manual_seed(0)
    model = GraspFCN().eval()
    image = torch.rand(4, 64, 96)
    sweep = max_reward_vs_resolution(
        model, [image], CAMERA, BinGeometry(), 1.484, rotation_counts=(2, 3, 5), output_steps=(1, 2)
    )
    # 3 and 5 angles over the same span nest 2 and 3 respectively (endpoints shared)
    r = sweep["max_reward_by_rotations"]
    assert r[1] >= r[0] - 1e-7 and r[2] >= r[1] - 1e-7
    # every 2nd output is a subset of all outputs
    t = sweep["max_reward_by_translation"]
    assert t[0] >= t[1] - 1e-7
    resolution_figure(sweep, tmp_path / "resolution.png")
    assert (tmp_path / "resolution.png").is_file()


def test_percentiles_and_markdown():
    stats = percentile_summary([1.0, 2.0, 3.0, 4.0, 100.0])
    assert stats["median"] == 3.0 and stats["p95"] > 4.0 and stats["count"] == 5
    metrics = {
        "model_id": "abc",
        "training_rows": 10,
        "backend": "onnx",
        "scenarios": {
            "primitives/5_of_20": {
                "grasp_rate": 0.9,
                "grasp_rate_se": 0.03,
                "attempts": 100,
                "trials": 20,
                "picks_per_hour": 700.0,
            },
            "primitives/10_of_20": {
                "grasp_rate": 0.5,
                "grasp_rate_se": 0.05,
                "attempts": 100,
                "trials": 5,
                "incomplete_trials": 2,
                "picks_per_hour": 300.0,
                "oracle": "lookahead",
                "oracle_grasp_rate": 0.98,
                "oracle_grasp_rate_se": 0.014,
                "oracle_attempts": 51,
                "oracle_successes": 50,
                "oracle_incomplete_trials": 0,
                "wall_blocked_objects": 3,
            },
        },
        "controller_ms": stats,
        "controller_steps_ms": {"network": 12.0},
        "figures": ["heatmaps.png"],
        "rounds": [
            {"round": 0, "attempts_before": 0, "dataset_attempts": 100, "collect_grasp_rate": 0.02}
        ],
    }
    metrics["height_rule_comparison"] = {
        "height_rule": "centre",
        "scenarios": {
            "primitives/5_of_20": {"grasp_rate": 0.8, "grasp_rate_se": 0.04, "attempts": 90}
        },
    }
    text = render_markdown(metrics)
    assert "| primitives/5_of_20 | 90.0 | 80.0 | 4.0 | 90 |" in text
    # Without an oracle (older metrics) its cells stay empty; with one it sits beside the model.
    assert (
        "| primitives/5_of_20 | 90.0 | 3.0 | – | 100 (–) | 20 (0, –) | – | 700 | 95.9 ± 1.2 % |"
        in text
    )
    assert (
        "| primitives/10_of_20 | 50.0 | 5.0 | 98.0 ± 1.4 (lookahead) | 100 (51) | 5 (2, 0) | 3 "
        "| 300 |  |" in text
    )
    assert "| 0 | 0 | 2.0 | 100 | nan | nan |" in text
    assert "heatmaps.png" in text and "resolution.png" not in text
    assert "as published." in text and "As published" not in text
    metrics["repeat_guard"] = {"radius_m": 0.02}
    metrics["collision_check"] = True
    metrics["as_published"] = {
        "primitives/10_of_20": {
            "grasp_rate": 0.4,
            "grasp_rate_se": 0.04,
            "attempts": 125,
            "incomplete_trials": 3,
        }
    }
    text = render_markdown(metrics)
    assert "not tried again within 20 mm" in text and "collision check of section 5.3.3" in text
    assert "| primitives/10_of_20 | 50.0 | 40.0 | 4.0 | 100, 125 | 2, 3 |" in text
