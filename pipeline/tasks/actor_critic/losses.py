"""The fully convolutional actor-critic of 6-DoF grasping (thesis section 5.3).

The network, :class:`pipeline.networks.ActorCriticFCN` (5.3.1, Fig. 5.15), is the base layers
of the planar grasp network shared by two heads of 1 x 1 convolutions. The
*actor* proposes :data:`NUM_HYPOTHESES` non-planar actions ``(dz, b, c)`` at every planar pose;
the *critic* maps the base features and one action, concatenated at its first layer, to two
logits per primitive, the grasp reward r_g (eq. 5.5) and the behaviour-cloning reward r_b
(eq. 5.6). Both heads are fully convolutional, so one pass over a rotated canvas gives a
heatmap of actions and rewards, as the planar network does (eq. 5.3).

``dz`` is the height relative to the planar height rule's z (:mod:`pipeline.grasp_height`),
in metres; ``b, c`` are the lateral angles of :mod:`pipeline.geometry`. Each is bounded by
:data:`ACTION_LIMITS` (a scaled tanh).

Training (5.3.2): the critic (with the base) on binary cross-entropy of the rewards that a
sample has (:func:`critic_loss`); then the actor with the base fixed on eq. 5.9
(:func:`actor_loss`), the critic's reward of its *best* hypothesis, so that the hypotheses
spread over the modes of a multi-modal reward. The reward is weighted by eq. 5.7
(:func:`weighted_reward`); exploration adds the Gaussian action noise of eq. 5.8
(:func:`action_noise`). Read where the thesis is ambiguous (docs/deviations.md): eq. 5.9's
``max_j |1 - critic|`` is taken as the best hypothesis (``1 - max_j critic``), which is what
"optimizes for their joint maximum reward" says; eq. 5.8's height deviation of "0.01 cm" is
taken as 1 cm.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from pipeline.networks import (
    ACTION_LIMITS,
    ACTION_NAMES,
    NUM_HYPOTHESES,
    ActorCriticFCN,
)

__all__ = [
    "ACTION_LIMITS",
    "ACTION_NAMES",
    "ACTION_NOISE_STD",
    "NUM_HYPOTHESES",
    "ActorCriticFCN",
    "action_noise",
    "actor_loss",
    "critic_loss",
    "noise_actions",
    "weighted_reward",
]

ACTION_NOISE_STD = (0.01, 0.1, 0.1)
"""Standard deviations of eq. 5.8's exploration noise on (dz, b, c), scaled by epsilon_a."""


def weighted_reward(logits: torch.Tensor, bc_weight: float, dim: int = 1) -> torch.Tensor:
    """Eq. 5.7, ``r = w_b r_b + (1 - w_b) r_g``: probabilities with P channels on ``dim`` from
    the critic's logits with 2P there (r_g first, then r_b, per primitive)."""
    if not 0.0 <= bc_weight <= 1.0:
        raise ValueError(f"the behaviour-cloning weight must be in [0, 1], got {bc_weight}")
    grasp, cloning = torch.sigmoid(logits).chunk(2, dim=dim)
    return bc_weight * cloning + (1.0 - bc_weight) * grasp


def critic_loss(
    logits: torch.Tensor,
    primitive: torch.Tensor,
    grasp_reward: torch.Tensor,
    cloning_reward: torch.Tensor,
) -> torch.Tensor:
    """BCE of the critic at the executed primitive (5.3.2): ``logits`` (B, 2P) of the recorded
    actions, ``primitive`` (B,) long; ``grasp_reward``/``cloning_reward`` (B,) float in {0, 1}
    or NaN where a sample has no such label (a demonstration or its noise has no r_g, a
    self-supervised attempt no r_b). Mean over the labels there are."""
    p = logits.shape[1] // 2
    rows = torch.arange(len(primitive))
    predicted = torch.stack([logits[rows, primitive], logits[rows, p + primitive]], dim=1)
    targets = torch.stack([grasp_reward, cloning_reward], dim=1)
    known = ~torch.isnan(targets)
    if not known.any():
        raise ValueError("no sample has a reward label")
    return nn.functional.binary_cross_entropy_with_logits(predicted[known], targets[known])


def actor_loss(logits: torch.Tensor, bc_weight: float) -> torch.Tensor:
    """Eq. 5.9 on the critic's logits of the actor's hypotheses (B, N_a, 2P[, H', W']): the
    mean over samples, primitives and positions of ``1 - max_j r_j``, r of eq. 5.7."""
    rewards = weighted_reward(logits, bc_weight, dim=2)
    return (1.0 - rewards.max(dim=1).values).mean()


def action_noise(actions: np.ndarray, epsilon: float, rng: np.random.Generator) -> np.ndarray:
    """Eq. 5.8: actions (..., 3) of (dz, b, c) plus ``epsilon`` x N(0, ACTION_NOISE_STD),
    clipped to :data:`ACTION_LIMITS`."""
    if epsilon < 0:
        raise ValueError(f"epsilon must be >= 0, got {epsilon}")
    noisy = actions + epsilon * rng.normal(0.0, ACTION_NOISE_STD, size=np.shape(actions))
    limits = np.array(ACTION_LIMITS)
    return np.clip(noisy, -limits, limits)


def noise_actions(count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) actions uniform over :data:`ACTION_LIMITS`: the negatives of eq. 5.6 at a
    demonstration's planar pose (the actor's part of the noise distribution)."""
    limits = np.array(ACTION_LIMITS)
    return rng.uniform(-limits, limits, size=(count, len(limits)))
