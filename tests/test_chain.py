"""The whole chain at a tiny size, stage by stage as ``dvc.yaml`` runs it.

collect (random) -> convert -> label_grasp -> train_grasp -> export -> collect (with the
model) -> evaluate_grasp. Real cell, real logs, real training; only the sizes are tiny.
"""

import json

import pytest
import yaml

from pipeline.artifacts import ONNX_FILE, load_manifest
from stages import collect, convert, evaluate_grasp, export, label_grasp, train_grasp

CELL = {
    "object_set": "primitives",
    "num_objects": 10,
    "bin_inner_m": [0.15, 0.10, 0.09],
    "max_fill_fraction": 0.65,
}


@pytest.mark.slow
def test_the_chain_at_a_tiny_size(tmp_path):
    d = tmp_path
    params = {
        "collect_r0": {"round": 0, "attempts": 150, "seed": 1, "workers": 1, "cell": CELL},
        "collect_r1": {
            "round": 1,
            "attempts": 10,
            "seed": 4,
            "policy": "model",
            "model": str(d / "models/grasp_r0"),
            "strategy": "prob:2",
            "cell": CELL,
        },
        "convert": {"pixel_size_m": 0.003125},
        "label_grasp": {"collision_as_failure": False},
        "train_grasp": {
            "epochs": 2,
            "patience": 2,
            "seed": 0,
            "num_threads": 2,
            "bin_size_m": CELL["bin_inner_m"],
        },
        "evaluate_grasp": {"trials": 1, "scenarios": ["primitives/1_of_3"], "cell": CELL},
    }
    p = d / "params.yaml"
    p.write_text(yaml.safe_dump(params))
    run = ["--params", str(p)]
    collect.main(
        [
            *run,
            "--section",
            "collect_r0",
            "--out",
            str(d / "raw/r0"),
            "--metrics",
            str(d / "m/c0.json"),
        ]
    )
    assert json.loads((d / "m/c0.json").read_text())["successes"] >= 2
    convert.main([*run, "--raw", str(d / "raw/r0"), "--out", str(d / "t.parquet"), "-q"])
    label_grasp.main([*run, "--tuples", str(d / "t.parquet"), "--out", str(d / "g.parquet")])
    train_grasp.main(
        [
            *run,
            "--tuples",
            str(d / "t.parquet"),
            "--labels",
            str(d / "g.parquet"),
            "--out",
            str(d / "train/grasp_r0"),
        ]
    )
    export.main(["--model", str(d / "train/grasp_r0"), "--out", str(d / "models/grasp_r0")])
    assert (d / "models/grasp_r0" / ONNX_FILE).is_file()
    collect.main(
        [
            *run,
            "--section",
            "collect_r1",
            "--out",
            str(d / "raw/r1"),
            "--metrics",
            str(d / "m/c1.json"),
        ]
    )
    evaluate_grasp.main(
        [
            *run,
            "--model",
            str(d / "models/grasp_r0"),
            "--out",
            str(d / "rep"),
            "--rounds",
            f"{d / 'm/c0.json'}:{d / 'train/grasp_r0'}",
            str(d / "m/c1.json"),
            "--tuples",
            str(d / "t.parquet"),
            "--labels",
            str(d / "g.parquet"),
        ]
    )
    metrics = json.loads((d / "rep/metrics.json").read_text())
    scenario = metrics["scenarios"]["primitives/1_of_3"]
    assert scenario["attempts"] >= 1
    assert metrics["model_id"] == load_manifest(d / "models/grasp_r0").model_id
    assert metrics["controller_ms"]["count"] == scenario["attempts"]
    assert (d / "rep/report.md").read_text().startswith("# Planar grasping")
    assert {"heatmaps.png", "resolution.png", "dataset_size.png"} <= set(metrics["figures"])
    assert 0.0 <= metrics["rounds"][0]["final_val_positive_rate"] <= 1.0
    assert "final_val_positive_rate" not in metrics["rounds"][1]  # round 1 has no model here
