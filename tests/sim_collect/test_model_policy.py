"""The cell collecting with a model: policy "model" runs the deployable controller (5.1.3)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from pipeline import messages as msg
from pipeline.artifacts import ModelManifest
from pipeline.collision_check import collides
from pipeline.geometry import BinGeometry, OrthographicCamera, Pose
from pipeline.grasp_height import jaws_inside_bin
from pipeline.inference.plan import usable_depth
from sim_collect.cli import app
from sim_collect.collect import CollectJob, validate
from sim_collect.config import CellConfig
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.policies import (
    GRASP_POLICIES,
    ModelPolicy,
    Observation,
    RandomPolicy,
    collision_check_options,
    make_policy,
)
from sim_collect.scene import gripper_model
from tests.models import write_model_folder

TINY = CellConfig(num_objects=3, render_color=True)


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> tuple[Path, ModelManifest]:
    folder = tmp_path_factory.mktemp("model") / "grasp"
    return folder, write_model_folder(folder)


def test_make_policy_builds_both_policies_compatibly(model):
    folder, manifest = model
    assert isinstance(make_policy("random", TINY.grasp_widths_m), RandomPolicy)
    policy = make_policy("model", TINY.grasp_widths_m, model_dir=folder, strategy="top:5")
    assert isinstance(policy, ModelPolicy) and GRASP_POLICIES["model"] is ModelPolicy
    assert policy.policy_name == "model:top:5"
    assert policy.controller.manifest.model_id == manifest.model_id
    with pytest.raises(ValueError, match="grasps with widths"):
        make_policy("model", (0.03, 0.06), model_dir=folder)


def test_a_shard_with_the_model_policy_logs_estimated_reward_and_model_id(model, tmp_path):
    folder, manifest = model
    path = tmp_path / "model.mcap"
    shard = ShardSpec(0, 3, 7, path, policy="model", model_dir=folder, strategy="prob:2")
    summary = run_shard(TINY, shard)
    assert summary.attempts == 3
    log = msg.read_log(path)
    actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
    assert len(actions) == 3
    for action in actions:
        assert action["policy"] == "model:prob:2"
        assert action["model_id"] == manifest.model_id
        assert 0.0 <= action["estimated_reward"] <= 1.0
        assert abs(action["pose"]["x"]) < TINY.bin.length_m / 2
    assert log.metadata["run"]["policy"] == "model"
    assert log.metadata["run"]["strategy"] == "prob:2"


def test_collecting_with_a_model_is_deterministic(model, tmp_path):
    folder, _ = model
    logs = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.mcap"
        run_shard(TINY, ShardSpec(0, 2, 11, path, policy="model", model_dir=folder))
        logs.append([m.data for m in msg.read_log(path).messages if m.topic == msg.ACTION_TOPIC])
    assert logs[0] == logs[1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"policy": "model"}, "needs a model folder"),
        ({"policy": "model", "model_dir": "<missing>"}, "no model folder at"),
        ({"policy": "model", "model_dir": "<model>", "strategy": "best:1"}, "unknown strategy"),
        ({"strategy": "top:1"}, "apply to policy 'model'"),
        ({"collision_check": True}, "collision check in collection works with"),
        (
            {"policy": "model", "model_dir": "<model>", "task": "shift", "collision_check": True},
            "collision check in collection works with",
        ),
        (
            {
                "policy": "model",
                "model_dir": "<model>",
                "config": CellConfig(num_objects=3, render_color=False),
            },
            "needs colour images",
        ),
    ],
)
def test_bad_model_jobs_are_rejected_before_any_work(model, tmp_path, change, message):
    paths = {"<model>": model[0], "<missing>": tmp_path / "missing"}
    values = {"config": TINY, "attempts": 2, "seed": 0, "out_dir": tmp_path / "out"}
    values.update({k: paths.get(v, v) if isinstance(v, str) else v for k, v in change.items()})
    with pytest.raises(ValueError, match=message):
        validate(CollectJob(**values), force=False)
    assert not (tmp_path / "out").exists()


def test_collecting_with_the_collision_check_logs_only_grasps_it_passes(model, tmp_path):
    """Section 5.3.3's check in collection: every grasp of a checked shard keeps the hand out of
    the depth image it was chosen on, while the same shard unchecked meets the objects."""
    folder, _ = model
    config = replace(TINY, num_objects=5)
    options = collision_check_options(config, "grasp", "model", True)
    assert options == {"collision_check": gripper_model(config)}
    assert collision_check_options(config, "grasp", "model", False) == {}
    policy = make_policy("model", config.grasp_widths_m, model_dir=folder, **options)
    assert policy.controller.collision_check == gripper_model(config)
    hits, hand = {}, gripper_model(config)
    for check in (False, True):
        path = tmp_path / f"check-{check}.mcap"
        shard = ShardSpec(0, 4, 3, path, "model", model_dir=folder, collision_check=check)
        run_shard(config, shard)
        log = msg.read_log(path)
        assert (log.metadata["run"].get("collision_check") == "true") is check
        by_topic = {(m.topic, m.log_time_ns): m.data for m in log.messages}
        cameras = {m.topic: m.data for m in log.messages if m.topic.endswith("/projection")}
        actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
        hits[check] = 0
        for a in actions:
            camera = cameras[msg.projection_topic(a["scene"])]
            depth = by_topic[(msg.depth_topic(a["scene"]), a["image_time_ns"])]
            pose, width = Pose(**a["pose"]), a["gripper_width_m"]
            hits[check] += collides(usable_depth(depth, camera), camera, pose, width, hand)
    assert hits[False] >= 1, "the untrained network's grasps should meet the objects"
    assert hits[True] == 0


def test_cli_passes_model_and_strategy(model, tmp_path):
    folder, _ = model
    out = tmp_path / "raw"
    args = ["-n", "2", "-m", "2", "-o", str(out), "-q", "--policy", "model"]
    model_args = ["--model", str(folder), "--strategy", "top:3", "--collision-check"]
    result = CliRunner().invoke(app, [*args, *model_args])
    assert result.exit_code == 0, result.output
    log = msg.read_log(out / "shard-0000.mcap")
    actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
    assert [a["policy"] for a in actions] == ["model:top:3"] * 2
    assert log.metadata["run"]["collision_check"] == "true"


def test_the_collect_stage_refuses_a_collision_check_that_is_not_a_bool(model, tmp_path, capsys):
    from stages import collect as collect_stage

    section = {"attempts": 2, "policy": "model", "model": str(model[0]), "collision_check": "yes"}
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"collect_x": section}))
    argv = ["--params", str(params), "--section", "collect_x", "--out", str(tmp_path / "raw")]
    with pytest.raises(SystemExit):
        collect_stage.main(argv)
    assert "collision_check must be true or false" in capsys.readouterr().err
    assert not (tmp_path / "raw").exists()


def test_random_grasps_keep_both_pads_inside_the_walls():
    # A pad over a wall lands on its rim and the hand is pushed aside (pose_error): 11 of 200
    # random grasps were, before the policy kept to the pixels where the pads clear the walls.
    camera = OrthographicCamera(96, 64, 0.003125, 0.4)
    geometry = BinGeometry()
    depth = np.full((64, 96), 0.4, np.float32)
    observation = Observation("bin_a", depth, None, camera, geometry, 0)
    policy = RandomPolicy(TINY.grasp_widths_m)
    rng = np.random.default_rng(0)
    actions = [policy.select(observation, rng) for _ in range(300)]
    for a in actions:
        assert jaws_inside_bin(a.pose.x, a.pose.y, a.pose.a, a.gripper_width_m, geometry), a
    assert len({a.rotation_index for a in actions}) == 20
    assert len({a.primitive_index for a in actions}) == len(TINY.grasp_widths_m)


@pytest.fixture(scope="module")
def service(model):
    from pipeline.service.server import create_app
    from tests.serving import Served

    served = Served(create_app(model[0], backend="torch"))
    yield served
    served.stop()


def test_the_model_policy_can_call_the_controller_service(model, service, tmp_path):
    """The path a real cell takes: decisions from `python -m pipeline.serve`, reproducibly."""
    _, manifest = model
    runs = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.mcap"
        shard = ShardSpec(0, 3, 7, path, policy="model", strategy="prob:2")
        run_shard(TINY, replace(shard, controller_url=service.url))
        log = msg.read_log(path)
        runs.append([m.data for m in log.messages if m.topic == msg.ACTION_TOPIC])
    assert runs[0] == runs[1] and len(runs[0]) == 3
    for action in runs[0]:
        assert action["policy"] == "model:prob:2" and action["model_id"] == manifest.model_id
        assert 0.0 <= action["estimated_reward"] <= 1.0
    assert log.metadata["run"]["controller_url"] == service.url


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"model_dir": "<model>"}, "a model folder or a controller URL, not both"),
        ({"policy": "random"}, "apply to policy 'model'"),
        ({"task": "shift"}, "has no shift outputs"),
        (
            {"controller_url": "http://127.0.0.1:9"},
            r"cannot load the model at http://127\.0\.0\.1:9",
        ),
    ],
)
def test_bad_controller_service_jobs_are_refused(model, service, tmp_path, change, message):
    values = {"policy": "model", "controller_url": service.url, **change}
    if values.get("model_dir") == "<model>":
        values["model_dir"] = model[0]
    job = CollectJob(TINY, 2, 0, tmp_path / "out", **values)
    with pytest.raises(ValueError, match=message):
        validate(job, force=False)


@pytest.mark.parametrize(("task", "policy"), [("semantic", "model"), ("place", "grasp_model")])
def test_every_model_policy_takes_a_controller_url(model, service, tmp_path, task, policy):
    job = CollectJob(TINY, 2, 0, tmp_path / "out", task=task, policy=policy)
    validate(replace(job, controller_url=service.url), force=False)
