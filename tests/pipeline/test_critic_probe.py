"""The critic probe: a critic blind to the action sweeps flat, one that reads it does not."""

import numpy as np
import pytest
import torch

from pipeline.networks import ACTION_NAMES, ActorCriticFCN
from pipeline.tasks.actor_critic.critic_probe import (
    action_sweep,
    demonstration_ranking,
    main,
    observed_grasp_rates,
)
from pipeline.tasks.actor_critic.training import CriticWindows

N = 24


def windows(action: torch.Tensor, grasp_reward: torch.Tensor) -> CriticWindows:
    gen = torch.Generator().manual_seed(0)
    return CriticWindows(
        windows=torch.rand((len(action), 4, 32, 32), generator=gen),
        primitive_index=torch.arange(len(action)) % 4,
        reward=grasp_reward,
        episode_index=np.zeros(len(action), dtype=np.int64),
        margin_px=0,
        pixel_size_m=0.003125,
        data_hash="",
        action=action,
        grasp_reward=grasp_reward,
        cloning_reward=torch.full((len(action),), float("nan")),
    )


def critic(action_weight: float) -> ActorCriticFCN:
    """A fresh critic whose first layer weighs the three action channels by ``action_weight``."""
    torch.manual_seed(0)
    model = ActorCriticFCN(in_channels=4).eval()
    first = model.critic_head[0]
    with torch.no_grad():
        first.weight[:, -len(ACTION_NAMES) :] = action_weight
    return model


@pytest.fixture(scope="module")
def data() -> CriticWindows:
    gen = torch.Generator().manual_seed(1)
    action = (torch.rand((N, 3), generator=gen) - 0.5) * torch.tensor([0.06, 1.0, 1.0])
    return windows(action, (torch.rand(N, generator=gen) > 0.5).float())


def test_a_critic_blind_to_the_action_sweeps_flat(data):
    for component in ACTION_NAMES:
        points = action_sweep(critic(0.0), data, component)
        means = [p.grasp_reward for p in points]
        assert max(means) - min(means) < 1e-6
        assert all(p.correlation == pytest.approx(1.0) for p in points)


def test_a_critic_that_reads_b_changes_with_it(data):
    points = action_sweep(critic(2.0), data, "b")
    assert [p.value for p in points] == pytest.approx([-0.5, -0.25, 0.0, 0.25, 0.5])
    means = [p.grasp_reward for p in points]
    assert max(means) - min(means) > 0.05


def demonstrations(b: float) -> CriticWindows:
    action = torch.zeros((N, 3))
    action[:, 1] = b
    demos = windows(action, torch.ones(N))
    return CriticWindows(**{**demos.__dict__, "cloning_reward": torch.ones(N)})


def test_a_blind_critic_ranks_demonstrations_at_chance():
    rng = np.random.default_rng(0)
    for component in ACTION_NAMES:
        ranking = demonstration_ranking(critic(0.0), demonstrations(0.5), component, rng)
        assert (ranking.cloning, ranking.grasp) == (0.5, 0.5)
        assert ranking.pairs > N  # 5 draws, those near the demonstrated value left out


def test_a_critic_rising_in_b_ranks_demonstrations_at_the_upper_limit_first():
    model = critic(2.0)
    with torch.no_grad():  # non-negative later layers: every reward rises with b
        for layer in (model.critic_head[2], model.critic_head[4]):
            layer.weight.abs_()
    rng = np.random.default_rng(0)
    top = demonstration_ranking(model, demonstrations(0.5), "b", rng)
    bottom = demonstration_ranking(model, demonstrations(-0.5), "b", rng)
    assert min(top.cloning, top.grasp) > 0.9  # ties where the sigmoid saturates count 1/2
    assert max(bottom.cloning, bottom.grasp) < 0.1


def test_observed_rates_bin_the_size_of_a_component():
    action = torch.zeros((6, 3))
    action[:, 1] = torch.tensor([0.05, -0.05, 0.15, 0.45, -0.48, 0.5])
    grasp = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0, float("nan")])
    rates = observed_grasp_rates(windows(action, grasp), "b", bins=5)
    assert rates == [(0.1, 0.5, 2), (0.2, 1.0, 1), (0.5, 0.0, 2)]


def test_the_cli_rejects_a_missing_model(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--model", str(tmp_path / "none"), "--tuples", "t", "--labels", "l"])
    assert stop.value.code == 2
    assert "none" in capsys.readouterr().err
