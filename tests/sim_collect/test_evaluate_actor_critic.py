"""The actor-critic evaluation stage (thesis 5.3.3) at a tiny size: its variants run in their
cells with their w_b and collision check, and the report holds Tables 5.5-5.7 and Fig. 5.24."""

import json

import pytest
import torch
import yaml

from pipeline.tasks.actor_critic.controller import ActorCriticController
from sim_collect import evaluate
from sim_collect.config import CellConfig
from sim_collect.variants import Variant, controller_for
from stages import evaluate_actor_critic
from tests.models import write_actor_critic_folder, write_model_folder

SCENARIO = "primitives/1_of_1"
VARIANTS = [
    {"name": "actor_critic", "model": "actor_critic", "scenarios": [SCENARIO]},
    {
        "name": "model_based_check",
        "model": "actor_critic",
        "collision_check": True,
        "scenarios": [SCENARIO],
    },
    {"name": "ignore_collisions", "model": "ignore_collisions", "scenarios": [SCENARIO]},
    {"name": "bc_weight_1", "model": "actor_critic", "bc_weight": 1.0, "scenarios": [SCENARIO]},
    {
        "name": "planar",
        "model": "planar",
        "cell": {"lateral_hinges": False},
        "scenarios": [SCENARIO],
    },
]


def test_the_stage_evaluates_every_variant_and_writes_the_tables(tmp_path, monkeypatch):
    # A tiny budget: the untrained models fail, so each trial ends after its 3 attempts.
    monkeypatch.setattr(evaluate, "EXTRA_ATTEMPTS", 0)
    folders = {
        "model": tmp_path / "ac",
        "ignore-model": tmp_path / "ignore",
        "planar-model": tmp_path / "planar",
    }
    write_actor_critic_folder(folders["model"], seed=1, bc_weight=0.0)
    write_actor_critic_folder(folders["ignore-model"], seed=2)
    write_model_folder(folders["planar-model"], seed=3)
    section = {
        "trials": 1,
        "seed": 3,
        "oracle": "heuristic",
        "cell": {"lateral_hinges": True, "render_color": True},
        "scenario_trials": {},
        "variants": VARIANTS,
    }
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"evaluate_actor_critic": section}))
    out = tmp_path / "report"
    argv = ["--params", str(params), "--out", str(out), "--rounds", str(folders["model"])]
    for flag, folder in folders.items():
        argv += [f"--{flag}", str(folder)]
    threads = torch.get_num_threads()
    try:
        evaluate_actor_critic.main(argv)
    finally:
        torch.set_num_threads(threads)
    metrics = json.loads((out / "metrics.json").read_text())
    variants = metrics["variants"]
    assert sorted(variants) == sorted(v["name"] for v in VARIANTS)
    for name, variant in variants.items():
        scenario = variant["scenarios"][SCENARIO]
        assert scenario["attempts"] >= 1 and "collision_rate" in scenario, name
        assert scenario["oracle_attempts"] >= 1, name
    assert (
        variants["bc_weight_1"]["bc_weight"] == 1.0 and variants["actor_critic"]["bc_weight"] == 0.0
    )
    assert "collision_check" in variants["model_based_check"]["controller_steps_ms"]
    assert "actor" in variants["actor_critic"]["controller_steps_ms"]
    assert "actor" not in variants["planar"]["controller_steps_ms"]
    # The planar oracle ran once for the four variants of the 6-DoF cell: the same trials.
    oracles = {
        v["scenarios"][SCENARIO]["oracle_grasp_rate"] for n, v in variants.items() if n != "planar"
    }
    assert len(oracles) == 1
    cropping = metrics["cropping"]
    assert (
        cropping["windows"] > 1000 and cropping["cropped_ms"] > cropping["fully_convolutional_ms"]
    )
    assert metrics["figures"] == ["bc_weight.png"] and (out / "bc_weight.png").is_file()
    report = (out / "report.md").read_text()
    for table in ("Table 5.5", "Table 5.6", "Table 5.7", "Fig. 5.24"):
        assert table in report, table
    assert len(metrics["rounds"]) == 1


def test_w_b_goes_to_an_actor_critic_only_and_the_check_to_either(tmp_path):
    write_actor_critic_folder(tmp_path / "ac")
    write_model_folder(tmp_path / "planar")
    cell = CellConfig(lateral_hinges=True)
    variant = Variant("v", "x", ("primitives/1_of_1",), bc_weight=0.25, collision_check=True)
    controller = controller_for(tmp_path / "ac", cell, "torch", variant)
    assert isinstance(controller, ActorCriticController)
    assert controller.bc_weight == 0.25 and controller.collision_check is not None
    assert controller.lateral is None
    with pytest.raises(ValueError, match="bc_weight is an actor-critic's option"):
        controller_for(tmp_path / "planar", cell, "torch", variant)
    checked = Variant("v", "x", ("primitives/1_of_1",), collision_check=True)
    planar = controller_for(tmp_path / "planar", cell, "torch", checked)
    assert planar.collision_check is not None and planar.lateral is not None
    assert controller_for(tmp_path / "planar", cell, "torch").collision_check is None
    with pytest.raises(ValueError, match="bc_weight"):
        Variant("v", "x", ("primitives/1_of_1",), bc_weight=2.0)


def test_the_tilt_search_goes_to_a_checked_planar_model_on_the_6dof_cell_only(tmp_path):
    write_actor_critic_folder(tmp_path / "ac")
    write_model_folder(tmp_path / "planar")
    searching = Variant("v", "x", ("primitives/1_of_1",), collision_check=True, tilt_search=True)
    controller = controller_for(
        tmp_path / "planar", CellConfig(lateral_hinges=True), "torch", searching
    )
    assert controller.tilt_search and controller.lateral is not None
    assert not controller_for(
        tmp_path / "planar", CellConfig(lateral_hinges=True), "torch"
    ).tilt_search
    with pytest.raises(ValueError, match="need lateral hinges"):
        controller_for(tmp_path / "planar", CellConfig(), "torch", searching)
    with pytest.raises(ValueError, match="planar model's option"):
        controller_for(tmp_path / "ac", CellConfig(lateral_hinges=True), "torch", searching)
    with pytest.raises(ValueError, match="needs collision_check"):
        Variant("v", "x", ("primitives/1_of_1",), tilt_search=True)
    waiting = Variant("v", "x", ("primitives/1_of_1",), collision_check=True, tilt_margin=0.2)
    assert (
        controller_for(
            tmp_path / "planar", CellConfig(lateral_hinges=True), "torch", waiting
        ).tilt_margin
        == 0.2
    )
    assert (
        controller_for(tmp_path / "planar", CellConfig(lateral_hinges=True), "torch").tilt_margin
        is None
    )
    with pytest.raises(ValueError, match="need lateral hinges"):
        controller_for(tmp_path / "planar", CellConfig(), "torch", waiting)
    with pytest.raises(ValueError, match="planar model's option"):
        controller_for(tmp_path / "ac", CellConfig(lateral_hinges=True), "torch", waiting)
    for bad in ({"tilt_margin": 0.2}, {"collision_check": True, "tilt_margin": 1.5}):
        with pytest.raises(ValueError, match="tilt_margin needs collision_check"):
            Variant("v", "x", ("primitives/1_of_1",), **bad)
