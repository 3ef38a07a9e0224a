"""Selection policies of section 3.7: sampling distributions over many draws, masks, specs."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.selection import (
    STRATEGIES,
    EpsilonGreedy,
    Prob,
    SelectionError,
    Top,
    Uniform,
    parse_strategy,
)

DRAWS = 20_000


def draw_counts(strategy, rewards, valid, seed=0, draws=DRAWS) -> np.ndarray:
    rng = np.random.default_rng(seed)
    counts = np.zeros(rewards.size, int)
    for _ in range(draws):
        counts[strategy.choose(rewards, valid, rng)] += 1
    return counts


def assert_distribution(counts: np.ndarray, probabilities: np.ndarray) -> None:
    """Zero counts where p = 0 and a chi-square below the 99.9 % quantile elsewhere."""
    assert counts[probabilities == 0].sum() == 0
    support = probabilities > 0
    expected = counts.sum() * probabilities[support]
    chi2 = float(np.sum((counts[support] - expected) ** 2 / expected))
    dof = max(int(support.sum()) - 1, 1)
    # Wilson-Hilferty approximation of the chi-square 99.9 % quantile.
    quantile = dof * (1 - 2 / (9 * dof) + 3.09 * np.sqrt(2 / (9 * dof))) ** 3
    assert chi2 < quantile, (chi2, quantile)


@pytest.fixture
def scene() -> tuple[np.ndarray, np.ndarray]:
    """12 rewards in [0, 1] with 8 valid, as an (R, P, H', W') = (2, 2, 1, 3) tensor."""
    rng = np.random.default_rng(42)
    rewards = rng.uniform(0.05, 1.0, (2, 2, 1, 3)).astype(np.float32)
    valid = np.ones(rewards.shape, bool)
    valid.ravel()[[1, 4, 7, 10]] = False
    rewards.ravel()[4] = 1.5  # the largest reward, but masked out
    return rewards, valid


def test_top1_is_the_argmax_over_valid_actions(scene):
    rewards, valid = scene
    best = np.flatnonzero(valid)[np.argmax(rewards.ravel()[valid.ravel()])]
    rng = np.random.default_rng(0)
    assert all(Top(1).choose(rewards, valid, rng) == best for _ in range(20))


def test_top_n_is_uniform_over_the_n_best_valid(scene):
    rewards, valid = scene
    flat = np.where(valid.ravel(), rewards.ravel(), -np.inf)
    best = np.argsort(flat)[-3:]
    probabilities = np.zeros(rewards.size)
    probabilities[best] = 1 / 3
    assert_distribution(draw_counts(Top(3), rewards, valid), probabilities)


def test_top_n_beyond_the_valid_count_is_uniform_over_all_valid(scene):
    rewards, valid = scene
    probabilities = valid.ravel() / valid.sum()
    assert_distribution(draw_counts(Top(100), rewards, valid), probabilities)


@pytest.mark.parametrize("n", [0, 1, 2, 6])
def test_prob_n_follows_eq_3_30(scene, n):
    rewards, valid = scene
    q = np.where(valid.ravel(), rewards.ravel(), 0.0).astype(float)
    weights = np.where(valid.ravel(), (q / q.max()) ** n, 0.0)
    assert_distribution(draw_counts(Prob(n), rewards, valid), weights / weights.sum())


def test_prob_with_all_rewards_zero_is_uniform(scene):
    _, valid = scene
    rewards = np.zeros(valid.shape, np.float32)
    assert_distribution(draw_counts(Prob(2), rewards, valid), valid.ravel() / valid.sum())


def test_uniform_random_respects_the_mask(scene):
    rewards, valid = scene
    assert_distribution(draw_counts(Uniform(), rewards, valid), valid.ravel() / valid.sum())


def test_epsilon_greedy_mixes_fallback_and_greedy(scene):
    rewards, valid = scene
    epsilon = 0.3
    fallback = valid.ravel() / valid.sum()
    greedy = np.zeros(rewards.size)
    greedy[np.flatnonzero(valid)[np.argmax(rewards.ravel()[valid.ravel()])]] = 1.0
    strategy = EpsilonGreedy(epsilon, Uniform(), Top(1))
    counts = draw_counts(strategy, rewards, valid)
    assert_distribution(counts, epsilon * fallback + (1 - epsilon) * greedy)


def test_epsilon_limits_are_the_pure_strategies(scene):
    rewards, valid = scene
    rng = np.random.default_rng(3)
    best = Top(1).choose(rewards, valid, rng)
    assert {
        EpsilonGreedy(0.0, Uniform(), Top(1)).choose(rewards, valid, rng) for _ in range(50)
    } == {best}
    picks = {EpsilonGreedy(1.0, Uniform(), Top(1)).choose(rewards, valid, rng) for _ in range(500)}
    assert picks == set(np.flatnonzero(valid))


def test_all_masked_is_a_clear_error(scene):
    rewards, valid = scene
    for strategy in (
        Top(1),
        Top(5),
        Prob(2),
        Uniform(),
        parse_strategy("egreedy:0.5:prob:1:top:3"),
    ):
        with pytest.raises(SelectionError, match="every action is masked"):
            strategy.choose(rewards, np.zeros_like(valid), np.random.default_rng(0))


def test_bad_rewards_and_masks_are_rejected(scene):
    rewards, valid = scene
    rng = np.random.default_rng(0)
    with pytest.raises(SelectionError, match="differ in shape"):
        Top(1).choose(rewards, valid.ravel(), rng)
    with pytest.raises(SelectionError, match="must be bool"):
        Top(1).choose(rewards, valid.astype(int), rng)
    broken = rewards.copy()
    broken.ravel()[0] = np.nan
    with pytest.raises(SelectionError, match="finite"):
        Prob(1).choose(broken, valid, rng)


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("top:1", Top(1)),
        ("top:10", Top(10)),
        ("prob:2", Prob(2.0)),
        ("prob:0.5", Prob(0.5)),
        ("random", Uniform()),
        ("egreedy:0.2:prob:2:top:25", EpsilonGreedy(0.2, Prob(2.0), Top(25))),
        ("egreedy:0.1:random:egreedy:0.5:prob:1:top:5", None),
    ],
)
def test_specs_parse_and_round_trip(spec, expected):
    strategy = parse_strategy(spec)
    if expected is not None:
        assert strategy == expected
    assert strategy.spec == spec
    assert parse_strategy(strategy) is strategy


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("best:3", "unknown strategy 'best'"),
        ("top", "top:N needs N"),
        ("top:x", "must be int"),
        ("top:0", "N >= 1"),
        ("prob:-1", "n >= 0"),
        ("egreedy:1.5:random:top:1", r"epsilon must be in \[0, 1\]"),
        ("egreedy:0.2:prob:2", "a strategy is missing"),
        ("top:5:top:3", "unexpected 'top:3'"),
    ],
)
def test_bad_specs_fail_loudly(spec, message):
    with pytest.raises(SelectionError, match=message):
        parse_strategy(spec)


def test_registry_names_every_strategy():
    assert set(STRATEGIES) == {"top", "prob", "egreedy", "random"}
