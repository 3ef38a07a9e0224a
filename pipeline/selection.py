"""Selection policies sigma: choose one action from estimated rewards (thesis section 3.7).

The policy is pi = sigma o Q(s, a): the controller estimates Q for every action (rotation x
primitive x output position), a selection method picks one. All methods here take a flat
array of rewards and a boolean validity mask of the same shape (actions outside the bin are
invalid), a ``numpy.random.Generator``, and return the flat index of the chosen action.

* ``top:N`` -- Top(N), eq. 3.29: uniform among the N highest valid rewards; Top(1) is the
  greedy argmax of eq. 3.27.
* ``prob:n`` -- Prob(n), eq. 3.30: P(a) proportional to |Q(a) / max Q|^n; n = 0 is uniform.
* ``egreedy:eps:<fallback>:<greedy>`` -- the soft switch of section 5.1.3: with probability
  eps the fallback strategy, otherwise the greedy one, e.g. ``egreedy:0.2:prob:2:top:25``
  ("Prob(2) with probability eps, otherwise Top(25)"). ``egreedy:eps:random:top:1`` is the
  classic eps-greedy of eq. 3.28 (its random branch may also draw the argmax).
* ``random`` -- uniform over the valid actions (exploration without a model).

Specs are parsed by :func:`parse_strategy` through the :data:`STRATEGIES` registry.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np


class SelectionError(ValueError):
    """No action can be selected, or a strategy spec is malformed."""


class Strategy(Protocol):
    """A selection method sigma."""

    @property
    def spec(self) -> str:
        """The canonical spec string, e.g. ``"top:25"`` (logged as the action's policy)."""
        ...

    def choose(self, rewards: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> int:
        """Flat index of the chosen action; ``rewards`` and ``valid`` have the same shape."""
        ...


def _valid_indices(rewards: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Flat indices of the valid actions; raises when there are none or rewards are bad."""
    if rewards.shape != valid.shape:
        raise SelectionError(
            f"rewards {rewards.shape} and validity mask {valid.shape} differ in shape"
        )
    if valid.dtype != np.bool_:
        raise SelectionError(f"the validity mask must be bool, got {valid.dtype}")
    indices = np.flatnonzero(valid)
    if indices.size == 0:
        raise SelectionError("no valid action to select: every action is masked out")
    if not np.all(np.isfinite(rewards.ravel()[indices])):
        raise SelectionError("rewards of valid actions must be finite")
    return indices


@dataclass(frozen=True)
class Uniform:
    """Uniform random over the valid actions."""

    @property
    def spec(self) -> str:
        return "random"

    def choose(self, rewards: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> int:
        indices = _valid_indices(rewards, valid)
        return int(indices[rng.integers(indices.size)])


@dataclass(frozen=True)
class Top:
    """Top(N), eq. 3.29: one of the N highest valid rewards, uniformly.

    With fewer than N valid actions it is uniform over all of them (the limit N = |A|).
    """

    n: int

    def __post_init__(self) -> None:
        if self.n < 1:
            raise SelectionError(f"Top(N) needs N >= 1, got {self.n}")

    @property
    def spec(self) -> str:
        return f"top:{self.n}"

    def choose(self, rewards: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> int:
        indices = _valid_indices(rewards, valid)
        values = rewards.ravel()[indices]
        if self.n == 1:
            return int(indices[np.argmax(values)])
        n = min(self.n, indices.size)
        best = np.argpartition(values, indices.size - n)[indices.size - n :]
        return int(indices[best[rng.integers(n)]])


@dataclass(frozen=True)
class Prob:
    """Prob(n), eq. 3.30: P(a) proportional to |Q(a) / max_a Q|^n over the valid actions.

    n = 0 is uniform, n -> infinity greedy. If every valid reward is 0 it is uniform.
    """

    n: float

    def __post_init__(self) -> None:
        if not self.n >= 0:
            raise SelectionError(f"Prob(n) needs n >= 0, got {self.n}")

    @property
    def spec(self) -> str:
        return f"prob:{self.n:g}"

    def choose(self, rewards: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> int:
        indices = _valid_indices(rewards, valid)
        values = np.abs(rewards.ravel()[indices].astype(np.float64))
        top = values.max()
        if top == 0 or self.n == 0:
            return int(indices[rng.integers(indices.size)])
        cumulative = np.cumsum((values / top) ** self.n)
        k = np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right")
        return int(indices[min(k, indices.size - 1)])


@dataclass(frozen=True)
class EpsilonGreedy:
    """With probability ``epsilon`` the ``fallback`` strategy, else the ``greedy`` one (5.1.3)."""

    epsilon: float
    fallback: Strategy
    greedy: Strategy

    def __post_init__(self) -> None:
        if not 0 <= self.epsilon <= 1:
            raise SelectionError(f"epsilon must be in [0, 1], got {self.epsilon}")

    @property
    def spec(self) -> str:
        return f"egreedy:{self.epsilon:g}:{self.fallback.spec}:{self.greedy.spec}"

    def choose(self, rewards: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> int:
        branch = self.fallback if rng.random() < self.epsilon else self.greedy
        return branch.choose(rewards, valid, rng)


def _number(tokens: list[str], kind: type, what: str) -> int | float:
    if not tokens:
        raise SelectionError(f"{what} is missing")
    token = tokens.pop(0)
    try:
        return kind(token)
    except ValueError as error:
        raise SelectionError(f"{what} must be {kind.__name__}, got {token!r}") from error


def _parse_top(tokens: list[str]) -> Strategy:
    return Top(int(_number(tokens, int, "top:N needs N, which")))


def _parse_prob(tokens: list[str]) -> Strategy:
    return Prob(float(_number(tokens, float, "prob:n needs n, which")))


def _parse_random(tokens: list[str]) -> Strategy:
    return Uniform()


def _parse_egreedy(tokens: list[str]) -> Strategy:
    epsilon = float(_number(tokens, float, "egreedy:eps needs eps, which"))
    fallback = _parse(tokens)
    greedy = _parse(tokens)
    return EpsilonGreedy(epsilon, fallback, greedy)


STRATEGIES: dict[str, Callable[[list[str]], Strategy]] = {
    "top": _parse_top,
    "prob": _parse_prob,
    "egreedy": _parse_egreedy,
    "random": _parse_random,
}
"""Spec keyword -> parser consuming its arguments from the remaining ``:``-separated tokens."""


def _parse(tokens: list[str]) -> Strategy:
    if not tokens:
        raise SelectionError("a strategy is missing (egreedy needs a fallback and a greedy one)")
    name = tokens.pop(0)
    if name not in STRATEGIES:
        raise SelectionError(f"unknown strategy {name!r}; known: {', '.join(sorted(STRATEGIES))}")
    return STRATEGIES[name](tokens)


def parse_strategy(spec: str | Strategy) -> Strategy:
    """``"top:10"``, ``"prob:2"``, ``"egreedy:0.2:prob:2:top:25"``, ``"random"`` -> Strategy.

    A :class:`Strategy` passes through unchanged.
    """
    if not isinstance(spec, str):
        return spec
    tokens = spec.strip().lower().split(":")
    strategy = _parse(tokens)
    if tokens:
        raise SelectionError(f"unexpected {':'.join(tokens)!r} at the end of strategy {spec!r}")
    return strategy
