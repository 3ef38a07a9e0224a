"""The fully convolutional actor-critic of thesis 5.3: shapes, bounds, the fully convolutional
identity, the two rewards, and that the actor's loss (eq. 5.9) finds a critic's optimum."""

import numpy as np
import pytest
import torch

from pipeline.networks import output_size
from pipeline.tasks.actor_critic.losses import (
    ACTION_LIMITS,
    ActorCriticFCN,
    action_noise,
    actor_loss,
    critic_loss,
    noise_actions,
    weighted_reward,
)
from pipeline.tasks.actor_critic.training import (
    CriticWindows,
    TrainActorCriticConfig,
    critic_optimizer,
    fit_actor,
    fit_critic,
)
from pipeline.training.common import torch_threads


@pytest.fixture(scope="module")
def net() -> ActorCriticFCN:
    torch.manual_seed(0)
    return ActorCriticFCN(in_channels=4, num_primitives=4).eval()


def test_a_window_gives_one_pose_and_a_canvas_a_heatmap_of_actions_and_rewards(net):
    with torch.no_grad():
        actions, logits = net.unpack(net(torch.randn(2, 4, 32, 32)))
        assert actions.shape == (2, 3, 3, 1, 1) and logits.shape == (2, 3, 8, 1, 1)
        canvas = torch.randn(1, 4, 64, 80)
        actions, logits = net.unpack(net(canvas))
    h, w = output_size(64), output_size(80)
    assert actions.shape == (1, 3, 3, h, w) and logits.shape == (1, 3, 8, h, w)
    limits = torch.tensor(ACTION_LIMITS).view(1, 1, 3, 1, 1)
    assert torch.all(actions.abs() <= limits)


def test_the_canvas_output_at_a_pose_is_the_windows(net):
    canvas = torch.randn(1, 4, 48, 48)
    with torch.no_grad():
        actions, logits = net.unpack(net(canvas))
        # Output (i, j) sees the 32 x 32 window starting at (2 i, 2 j).
        window_actions, window_logits = net.unpack(net(canvas[:, :, 6 : 6 + 32, 10 : 10 + 32]))
    torch.testing.assert_close(actions[..., 3, 5], window_actions[..., 0, 0], atol=1e-5, rtol=0)
    torch.testing.assert_close(logits[..., 3, 5], window_logits[..., 0, 0], atol=1e-5, rtol=0)


def test_the_critic_scores_the_action_it_is_given(net):
    with torch.no_grad():
        features = net.features(torch.randn(3, 4, 32, 32))
        a = net.critic(features, torch.zeros(3, 3))
        b = net.critic(features, torch.tensor([[0.02, 0.3, -0.2]] * 3))
    assert a.shape == (3, 8, 1, 1)
    assert not torch.allclose(a, b)


def test_the_weighted_reward_moves_from_cloning_to_grasping():
    logits = torch.tensor([[2.0, -1.0, -3.0, 0.5]])  # P = 2: r_g logits, then r_b logits
    g, b = torch.sigmoid(logits[:, :2]), torch.sigmoid(logits[:, 2:])
    torch.testing.assert_close(weighted_reward(logits, 1.0), b)
    torch.testing.assert_close(weighted_reward(logits, 0.0), g)
    torch.testing.assert_close(weighted_reward(logits, 0.25), 0.25 * b + 0.75 * g)
    with pytest.raises(ValueError, match="weight"):
        weighted_reward(logits, 1.5)


def test_the_critic_loss_uses_only_the_labels_a_sample_has():
    logits = torch.tensor([[4.0, -4.0, 0.0, 0.0], [0.0, 0.0, -4.0, 4.0]])  # P = 2
    nan = float("nan")
    # Sample 0: a self-supervised grasp with primitive 0, r_g = 1 (no r_b); sample 1: a
    # demonstration with primitive 1, r_b = 1 (no r_g). Both are predicted well.
    good = critic_loss(
        logits, torch.tensor([0, 1]), torch.tensor([1.0, nan]), torch.tensor([nan, 1.0])
    )
    bad = critic_loss(
        logits, torch.tensor([1, 0]), torch.tensor([1.0, nan]), torch.tensor([nan, 1.0])
    )
    assert good < 0.05 < bad
    with pytest.raises(ValueError, match="no sample"):
        critic_loss(
            logits, torch.tensor([0, 1]), torch.tensor([nan, nan]), torch.tensor([nan, nan])
        )


def test_the_actor_learns_the_action_a_fixed_critic_rewards_most():
    """With the base and critic fixed, eq. 5.9 moves the best hypothesis onto the action the
    critic rewards: here a critic whose reward peaks at (dz, b, c) = (0.01, 0.3, -0.2)."""
    torch.manual_seed(1)
    net = ActorCriticFCN(num_primitives=1, num_hypotheses=3)
    target = torch.tensor([0.01, 0.3, -0.2])
    limits = torch.tensor(ACTION_LIMITS)

    def critic(features, action):
        distance = (((action[:, :, 0, 0] - target) / limits) ** 2).sum(dim=1)
        r_g = 6.0 - 40.0 * distance
        return torch.stack([r_g, torch.zeros_like(r_g)], dim=1)[:, :, None, None]

    net.critic = critic
    optimizer = torch.optim.Adam(net.actor_parameters(), lr=3e-3)
    net.eval()
    with torch.no_grad():
        features = net.features(torch.randn(8, 4, 32, 32))
    base_before = [p.detach().clone() for p in net.base.parameters()]
    for _ in range(300):
        _, logits = net.propose(features)
        loss = actor_loss(logits, bc_weight=0.0)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    actions, _ = net.propose(features)
    best = actions[:, :, :, 0, 0]  # (B, N_a, 3)
    error = ((best - target) / limits).norm(dim=2).min(dim=1).values
    assert error.max() < 0.05, error
    assert all(torch.equal(a, b) for a, b in zip(base_before, net.base.parameters(), strict=True))


def test_exploration_noise_and_noise_actions_stay_within_the_limits():
    rng = np.random.default_rng(0)
    actions = np.zeros((5000, 3))
    noisy = action_noise(actions, 1.0, rng)
    limits = np.array(ACTION_LIMITS)
    assert np.all(np.abs(noisy) <= limits)
    np.testing.assert_allclose(noisy.std(axis=0), [0.01, 0.1, 0.1], rtol=0.1)
    assert np.array_equal(action_noise(actions, 0.0, rng), actions)
    uniform = noise_actions(5000, rng)
    assert uniform.shape == (5000, 3) and np.all(np.abs(uniform) <= limits)
    np.testing.assert_allclose(np.abs(uniform).max(axis=0), limits, rtol=0.01)


def _demonstrations_and_pose_noise(count: int, g: torch.Generator):
    """Actions (5 count, 3) and r_b: ``count`` demonstrations near (0.007, 0.1, -0.1)
    (r_b = 1), then four uniform actions of eq. 5.6's pose noise per demonstration (r_b = 0)."""
    limits = torch.tensor(ACTION_LIMITS)
    demo = torch.tensor([0.007, 0.1, -0.1]) + 0.1 * limits * torch.randn(count, 3, generator=g)
    noise = (2 * torch.rand(4 * count, 3, generator=g) - 1) * limits
    return torch.cat([demo, noise]), torch.cat([torch.ones(count), torch.zeros(4 * count)])


@pytest.mark.parametrize("head_weight_decay", [0.0, 0.01])
def test_the_critic_learns_a_reward_peaked_at_the_demonstrated_action(head_weight_decay):
    """Demonstrations against pose noise on the same window, so only the action tells them
    apart, through the critic's optimizer of the training. With the base's L2 (0.01) on its
    head the round-0 critic ranked a demonstration above its own pose noise in 66 % of
    validation pairs; the default (none on the heads) must rank held-out pairs right in
    >= 90 %, and the head's L2 must stay the reason it did not."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(0)
    model = ActorCriticFCN(num_primitives=1)
    features = torch.randn(1, model.critic_head[0].in_channels - 3, 1, 1, generator=g)
    config = TrainActorCriticConfig(head_weight_decay=head_weight_decay)
    optimizer = critic_optimizer(model, config)
    actions, cloning = _demonstrations_and_pose_noise(200, g)
    primitive = torch.zeros(len(actions), dtype=torch.int64)
    no_grasp = torch.full((len(actions),), float("nan"))
    with torch_threads(1):
        for _ in range(25):
            for rows in torch.randperm(len(actions), generator=g).split(32):
                logits = model.critic(features.expand(len(rows), -1, -1, -1), actions[rows])
                loss = critic_loss(
                    logits.flatten(1), primitive[rows], no_grasp[rows], cloning[rows]
                )
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
    held_out, _ = _demonstrations_and_pose_noise(50, g)
    with torch.no_grad():
        r_b = model.critic(features.expand(len(held_out), -1, -1, -1), held_out)[:, 1, 0, 0]
    ranked_right = (r_b[:50][None] > r_b[50:].view(4, 50)).float().mean().item()
    if head_weight_decay == 0.0:
        assert ranked_right >= 0.9
    else:
        assert ranked_right < 0.9


def _critic_windows(n: int) -> CriticWindows:
    g = torch.Generator().manual_seed(3)
    grasp = (torch.rand(n, generator=g) > 0.5).float()
    return CriticWindows(
        windows=torch.rand((n, 4, 36, 36), generator=g),
        primitive_index=torch.arange(n) % 4,
        reward=grasp,
        episode_index=np.arange(n) % 4,
        margin_px=2,
        pixel_size_m=0.003125,
        data_hash="",
        action=(torch.rand((n, 3), generator=g) - 0.5) * torch.tensor([0.06, 1.0, 1.0]),
        grasp_reward=grasp,
        cloning_reward=torch.full((n,), float("nan")),
    )


def test_the_critic_follows_its_step_size_schedule():
    """``lr_schedule: cosine`` anneals the critic's steps (it was ignored before): two runs
    of the same seed agree at a constant step size and part at the annealed one."""
    data = _critic_windows(32)

    def weights(schedule: str) -> torch.Tensor:
        config = TrainActorCriticConfig(
            epochs=2, patience=2, batch_size=8, seed=0, lr_schedule=schedule
        )
        torch.manual_seed(0)
        model = ActorCriticFCN(in_channels=4, num_primitives=4)
        with torch_threads(1):
            fit_critic(model, data, data, config, np.random.default_rng(0))
        return model.critic_head[0].weight.detach().clone()

    constant = weights("constant")
    assert torch.equal(constant, weights("constant"))
    assert not torch.allclose(constant, weights("cosine"))


def test_bf16_steps_train_the_critic_and_the_actor_in_fp32_weights():
    """``precision: bf16`` runs both fits' forward passes under bf16 autocast: the weights stay
    fp32, the losses finite, and the steps differ from fp32's."""
    data = _critic_windows(32)

    def fitted(precision: str) -> ActorCriticFCN:
        config = TrainActorCriticConfig(
            epochs=2, patience=2, actor_epochs=2, batch_size=8, seed=0, precision=precision
        )
        torch.manual_seed(0)
        model = ActorCriticFCN(in_channels=4, num_primitives=4)
        with torch_threads(1):
            critic = fit_critic(model, data, data, config, np.random.default_rng(0))
            actor = fit_actor(model, data, data, config, np.random.default_rng(0))
        for result in (critic, actor):
            assert all(np.isfinite(v) for h in result.history for v in h.values())
        return model

    fp32, bf16 = fitted("fp32"), fitted("bf16")
    assert all(p.dtype == torch.float32 for p in bf16.parameters())
    for part in ("critic_head", "actor_head"):
        a, b = getattr(fp32, part)[0].weight, getattr(bf16, part)[0].weight
        assert not torch.equal(a, b)
        torch.testing.assert_close(a, b, atol=0.05, rtol=0)
