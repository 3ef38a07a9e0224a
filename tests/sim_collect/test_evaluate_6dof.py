"""The 6-DoF evaluation stage (thesis 5.2.4) at a tiny size: every variant runs its model in
its cell, the adaptive ones through the lateral adapter, and the report holds Table 5.2,
Table 5.3 and Fig. 5.14."""

import json

import polars as pl
import pytest
import torch
import yaml

from pipeline.adaptive import LateralAdapter
from pipeline.planar_first import PlanarFirstAdapter
from sim_collect import evaluate
from sim_collect.config import CellConfig
from sim_collect.variants import VariantsConfig, controller_for
from stages import evaluate_6dof
from tests.models import write_model_folder

CELL = {"render_color": True}
VARIANTS = [
    {
        "name": "6dof",
        "model": "6dof",
        "cell": {"lateral_hinges": True},
        "scenarios": ["primitives/1_of_1"],
    },
    {
        "name": "planar",
        "model": "planar",
        "collision_check": True,
        "scenarios": ["primitives/1_of_1"],
    },
    {
        "name": "short_6dof",
        "model": "6dof",
        "cell": {"lateral_hinges": True, "finger_length_m": 0.05},
        "lateral": "planar_first",
        "collision_check": True,
        "tilt_margin": 0.2,
        "scenarios": ["primitives/1_of_1"],
    },
]


def test_the_stage_evaluates_every_variant_and_writes_the_tables(tmp_path, monkeypatch):
    # A tiny budget: the untrained models fail, so each trial ends after its 3 attempts.
    monkeypatch.setattr(evaluate, "EXTRA_ATTEMPTS", 0)
    six_dof, planar = tmp_path / "six_dof", tmp_path / "planar"
    write_model_folder(six_dof, seed=1)
    write_model_folder(planar, seed=2)
    params = tmp_path / "params.yaml"
    section = {"trials": 1, "seed": 3, "oracle": "heuristic", "cell": CELL, "variants": VARIANTS}
    section["repeat_guard_m"] = 0.02
    params.write_text(yaml.safe_dump({"evaluate_6dof": section}))
    tuples = tmp_path / "tuples.parquet"
    pl.DataFrame(
        {
            "pose_b": [0.1, -0.2, 0.0, 0.3],
            "pose_c": [0.0, 0.2, -0.1, 0.4],
            "reward": [1.0, 0.0, 1.0, 0.0],
        }
    ).write_parquet(tuples)
    out = tmp_path / "report"
    threads = torch.get_num_threads()
    try:
        evaluate_6dof.main(
            [
                "--params",
                str(params),
                "--model",
                str(six_dof),
                "--planar-model",
                str(planar),
                "--tuples",
                str(tuples),
                "--out",
                str(out),
            ]
        )
    finally:
        torch.set_num_threads(threads)  # the stage gives torch one thread beside the oracle
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["variants"]) == ["6dof", "planar", "short_6dof"]
    for name, variant in metrics["variants"].items():
        scenario = variant["scenarios"]["primitives/1_of_1"]
        assert scenario["attempts"] >= 1, name
        # The planar oracle ran in its own process on the same trial.
        assert scenario["oracle"] == "heuristic" and scenario["oracle_attempts"] >= 1, name
        adaptive = name != "planar"
        assert ("lateral" in variant["controller_steps_ms"]) == adaptive, name
        checked = name != "6dof"
        assert variant.get("collision_check", False) == checked, name
        assert ("collision_check" in variant["controller_steps_ms"]) == checked, name
    assert metrics["variants"]["short_6dof"]["cell"] == "6-DoF, short fingers"
    report = (out / "report.md").read_text()
    assert "Table 5.2" in report and "Table 5.3" in report and "96.3 ± 1.6 %" not in report
    assert "| planar | planar, normal fingers | – | yes | primitives/1_of_1 |" in report
    assert "| 6dof | 6-DoF, normal fingers | adapted | no | primitives/1_of_1 |" in report
    assert (
        "| short_6dof | 6-DoF, short fingers | planar first | yes + planar within 0.2 |" in report
    )
    assert metrics["variants"]["short_6dof"]["lateral"] == "planar_first"
    assert metrics["variants"]["short_6dof"]["tilt_margin"] == 0.2
    assert metrics["repeat_guard"] == {"radius_m": 0.02} and "again within 20 mm" in report
    assert "tilt_histograms.png" in metrics["figures"] and (out / "tilt_histograms.png").is_file()


def test_a_lateral_cell_gets_the_adapter_of_its_own_hand(tmp_path):
    write_model_folder(tmp_path / "m")
    short = CellConfig(lateral_hinges=True, finger_length_m=0.05)
    controller = controller_for(tmp_path / "m", short, "torch")
    assert isinstance(controller.lateral, LateralAdapter)
    assert controller.lateral.gripper.finger_length_m == 0.05
    assert controller_for(tmp_path / "m", CellConfig(), "torch").lateral is None


def test_a_planar_first_variant_completes_its_grasps_planar_first(tmp_path):
    write_model_folder(tmp_path / "m")
    config = VariantsConfig.from_dict(
        {"variants": [{**VARIANTS[0], "lateral": "planar_first", "collision_check": True}]},
        "evaluate_6dof",
    )
    variant = config.variants[0]
    controller = controller_for(tmp_path / "m", config.cell_of(variant), "torch", variant)
    assert isinstance(controller.lateral, PlanarFirstAdapter)
    assert type(controller_for(tmp_path / "m", config.cell_of(variant), "torch").lateral) is (
        LateralAdapter
    )
    with pytest.raises(ValueError, match="unknown lateral 'tilted'"):
        VariantsConfig.from_dict({"variants": [{**VARIANTS[0], "lateral": "tilted"}]}, "x")
    with pytest.raises(ValueError, match="needs lateral hinges"):
        VariantsConfig.from_dict({"variants": [{**VARIANTS[1], "lateral": "planar_first"}]}, "x")


def test_the_config_refuses_what_it_cannot_run():
    with pytest.raises(ValueError, match="at least one variant"):
        VariantsConfig.from_dict({}, "evaluate_6dof")
    with pytest.raises(ValueError, match="unique"):
        VariantsConfig.from_dict({"variants": [VARIANTS[1], VARIANTS[1]]}, "evaluate_6dof")
    with pytest.raises(ValueError, match="bad scenario"):
        VariantsConfig.from_dict(
            {"variants": [{"name": "x", "model": "planar", "scenarios": ["five of twenty"]}]},
            "evaluate_6dof",
        )
    with pytest.raises(ValueError, match="repeat_guard_m must be >= 0"):
        VariantsConfig.from_dict({"variants": [VARIANTS[1]], "repeat_guard_m": -1}, "evaluate_6dof")
    config = VariantsConfig.from_dict({"variants": [VARIANTS[1]]}, "evaluate_6dof")
    assert config.repeat_guard_m == 0
    with pytest.raises(ValueError, match="model must be one of"):
        config.check_models(["6dof"])
