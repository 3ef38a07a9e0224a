"""The actor-critic controller (section 5.3.1): the planar engines rank every planar action by
its best hypothesis (eq. 5.7), and the chosen hypothesis completes the pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.adaptive import GripperModel, LateralAdapter
from pipeline.artifacts import ArtifactError, load_torch_model
from pipeline.collision_check import collides
from pipeline.export import export_model
from pipeline.grasp_height import FLOOR_CLEARANCE_M, action_height
from pipeline.inference.backends import fold_batch_norm
from pipeline.inference.plan import usable_depth
from pipeline.networks import ACTION_LIMITS
from pipeline.tasks.actor_critic.controller import ActorCriticController, ActorCriticInference
from tests.models import write_actor_critic_folder, write_model_folder
from tests.pipeline.test_controller import BIN, CELL_CAMERA, scene_images


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("actor_critic")
    write_actor_critic_folder(root / "trained", seed=4, bc_weight=0.5)
    export_model(root / "trained", root / "exported")
    return root / "exported"


@pytest.fixture(scope="module")
def controller(folder) -> ActorCriticController:
    return ActorCriticController.from_folder(folder, backend="torch")


@pytest.fixture(scope="module")
def images():
    return scene_images(CELL_CAMERA, seed=2)


@pytest.fixture(scope="module")
def inference(controller, images) -> ActorCriticInference:
    depth, color = images
    return controller.infer(depth, color, CELL_CAMERA, BIN)


def test_each_planar_reward_is_the_best_hypothesis_of_eq_5_7(controller, inference):
    assert controller.bc_weight == 0.5  # the weight the actor was trained at
    r, n_a = inference.actions.shape[:2]
    p = len(controller.manifest.primitives)
    assert inference.hypothesis_rewards.shape == (r, n_a, p, *inference.rewards.shape[2:])
    np.testing.assert_array_equal(inference.rewards, inference.hypothesis_rewards.max(axis=1))
    chosen = np.take_along_axis(
        inference.hypothesis_rewards, inference.best_hypothesis[:, None], axis=1
    )[:, 0]
    np.testing.assert_array_equal(chosen, inference.rewards)
    inside = inference.mask[:, None, None].repeat(3, axis=2)
    limits = np.array(ACTION_LIMITS)[None, None, :, None, None]
    assert np.all(np.abs(inference.actions) <= limits + 1e-6)
    assert np.abs(inference.actions[np.broadcast_to(inside, inference.actions.shape)]).max() > 0


def test_the_chosen_hypothesis_completes_the_planar_pose(controller, images, inference):
    depth, _ = images
    decision = controller.select(inference, "top:1", np.random.default_rng(0), depth, CELL_CAMERA)
    r, (i, j), k = decision.rotation_index, decision.output_index, decision.primitive_index
    best = float(inference.rewards[inference.valid].max())
    assert decision.estimated_reward == pytest.approx(best, abs=1e-6)
    h = int(inference.best_hypothesis[r, k, i, j])
    dz, b, c = inference.actions[r, h, :, i, j]
    pose = decision.pose
    planar_z = action_height(
        usable_depth(depth, CELL_CAMERA),
        CELL_CAMERA,
        pose.x,
        pose.y,
        pose.a,
        decision.gripper_width_m,
    )
    expected_z = min(max(planar_z + dz, FLOOR_CLEARANCE_M), BIN.depth_m)
    assert pose.z == pytest.approx(expected_z, abs=1e-6)
    assert (pose.b, pose.c) == pytest.approx((float(b), float(c)), abs=1e-6)
    assert "actor" in decision.timings_ms


def test_behaviour_cloning_weight_changes_the_ranking(folder, images):
    depth, color = images
    controller = ActorCriticController.from_folder(folder, backend="torch")
    ranked = {}
    for weight in (0.0, 1.0):
        controller.bc_weight = weight
        ranked[weight] = controller.infer(depth, color, CELL_CAMERA, BIN)
    assert not np.allclose(ranked[0.0].rewards, ranked[1.0].rewards)


def test_exploration_noise_moves_the_action_within_its_limits(folder, images, inference):
    depth, _ = images
    controller = ActorCriticController.from_folder(folder, backend="torch")
    quiet = controller.select(inference, "top:1", np.random.default_rng(1), depth, CELL_CAMERA)
    controller.action_noise = 3.0
    noisy = [
        controller.select(inference, "top:1", np.random.default_rng(s), depth, CELL_CAMERA).pose
        for s in range(8)
    ]
    assert all((p.x, p.y, p.a) == (quiet.pose.x, quiet.pose.y, quiet.pose.a) for p in noisy)
    assert len({(p.b, p.c) for p in noisy}) == 8
    assert all(abs(p.b) <= ACTION_LIMITS[1] and abs(p.c) <= ACTION_LIMITS[2] for p in noisy)


@pytest.mark.parametrize(("backend", "tolerance"), [("onnx", 1e-5), ("torch-bf16", 2e-2)])
def test_every_backend_gives_the_6dof_grasps_of_torch(
    folder, images, inference, backend, tolerance
):
    """ONNX to float precision; torch-bf16 (what ``auto`` picks on a CPU with native bf16)
    within bf16's."""
    depth, color = images
    other = ActorCriticController.from_folder(folder, backend=backend)
    result = other.infer(depth, color, CELL_CAMERA, BIN)
    np.testing.assert_allclose(result.rewards, inference.rewards, atol=tolerance)
    np.testing.assert_allclose(result.actions, inference.actions, atol=tolerance)


def test_folded_batch_norm_is_the_same_actor_critic(folder):
    model, _ = load_torch_model(folder)
    image = torch.rand(2, 4, 40, 50)
    with torch.no_grad():
        np.testing.assert_allclose(fold_batch_norm(model)(image), model(image), atol=1e-5)


def test_it_refuses_a_planar_model_and_a_lateral_adapter(tmp_path, folder, images, inference):
    write_model_folder(tmp_path / "planar")
    with pytest.raises(ArtifactError, match="actor_critic"):
        ActorCriticController.from_folder(tmp_path / "planar", backend="torch")
    controller = ActorCriticController.from_folder(folder, backend="torch")
    controller.lateral = LateralAdapter(GripperModel())
    with pytest.raises(ValueError, match="actor chooses b and c"):
        controller.select(inference, "top:1", np.random.default_rng(0), images[0], CELL_CAMERA)


def test_the_model_based_check_reselects_until_the_gripper_is_free(folder, images, inference):
    depth, _ = images
    hand = GripperModel()
    plain = ActorCriticController.from_folder(folder, backend="torch")
    checked = ActorCriticController.from_folder(folder, backend="torch")
    checked.collision_check = hand
    usable = usable_depth(depth, CELL_CAMERA)
    hits = 0
    for seed in range(6):
        first = plain.select(inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA)
        chosen = checked.select(
            inference, "prob:1", np.random.default_rng(seed), depth, CELL_CAMERA
        )
        assert "collision_check" in chosen.timings_ms
        if collides(usable, CELL_CAMERA, first.pose, first.gripper_width_m, hand):
            hits += 1
            assert checked.last_reselections >= 1 and chosen.pose != first.pose
        else:
            assert checked.last_reselections == 0 and chosen.pose == first.pose
        assert not collides(usable, CELL_CAMERA, chosen.pose, chosen.gripper_width_m, hand)
    assert hits >= 1, "the untrained actor's grasps should meet the boxes now and then"
