"""The fully convolutional actor-critic of 6-DoF grasping (thesis section 5.3).

:class:`ActorCriticFCN` (5.3.1, Fig. 5.15): the base layers of the planar grasp network
(:data:`pipeline.networks.HIDDEN_CHANNELS`) shared by two heads of 1 x 1 convolutions. The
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

from pipeline.networks import HIDDEN_CHANNELS, LEAKY_SLOPE, base_layers

ACTION_NAMES = ("dz", "b", "c")
ACTION_LIMITS = (0.03, 0.5, 0.5)
"""Bounds of the actor's actions: metres of height offset, radians of b and c (the lateral
angles of Fig. 5.14 stay within about 0.5 rad)."""
NUM_HYPOTHESES = 3
"""N_a, the actor's action hypotheses per planar pose (5.3.1: "in the order of three")."""
HEAD_CHANNELS = 64
ACTION_NOISE_STD = (0.01, 0.1, 0.1)
"""Standard deviations of eq. 5.8's exploration noise on (dz, b, c), scaled by epsilon_a."""


class ActorCriticFCN(nn.Module):
    """(B, C, H, W) image -> actions (B, N_a, 3, H', W') and reward logits (B, N_a, 2P, H', W').

    The logits are the critic's of each hypothesis: channels ``[0, P)`` the grasp reward
    r_g, ``[P, 2P)`` the behaviour-cloning reward r_b, per primitive. ``critic(features,
    action)`` scores any action, e.g. a recorded one in training.
    """

    def __init__(
        self,
        in_channels: int = 4,
        num_primitives: int = 4,
        num_hypotheses: int = NUM_HYPOTHESES,
        head_channels: int = HEAD_CHANNELS,
    ) -> None:
        super().__init__()
        if num_hypotheses < 1:
            raise ValueError(f"num_hypotheses must be >= 1, got {num_hypotheses}")
        self.in_channels = in_channels
        self.num_primitives = num_primitives
        self.num_hypotheses = num_hypotheses
        self.base = base_layers(in_channels)
        features = HIDDEN_CHANNELS[-1]
        actions = len(ACTION_NAMES)
        self.actor_head = nn.Sequential(
            nn.Conv2d(features, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, num_hypotheses * actions, 1),
        )
        self.critic_head = nn.Sequential(
            nn.Conv2d(features + actions, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, head_channels, 1),
            nn.LeakyReLU(LEAKY_SLOPE),
            nn.Conv2d(head_channels, 2 * num_primitives, 1),
        )
        self.register_buffer("limits", torch.tensor(ACTION_LIMITS).view(1, actions, 1, 1))

    def features(self, image: torch.Tensor) -> torch.Tensor:
        """image: (B, C, H, W), H, W >= 32. Returns the base features (B, F, H', W')."""
        if image.ndim != 4 or image.shape[1] != self.in_channels:
            raise ValueError(f"expected (B, {self.in_channels}, H, W), got {tuple(image.shape)}")
        return self.base(image)

    def actor(self, features: torch.Tensor) -> torch.Tensor:
        """(B, F, H', W') -> actions (B, N_a, 3, H', W') within :data:`ACTION_LIMITS`."""
        b, _, h, w = features.shape
        raw = self.actor_head(features).view(b * self.num_hypotheses, -1, h, w)
        return (torch.tanh(raw) * self.limits).view(b, self.num_hypotheses, -1, h, w)

    def critic(self, features: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Reward logits (B, 2P, H', W') of ``action`` (B, 3, H', W') or (B, 3), broadcast
        over the positions, given the base features (B, F, H', W')."""
        if action.ndim == 2:
            action = action[:, :, None, None].expand(-1, -1, *features.shape[2:])
        return self.critic_head(torch.cat([features, action / self.limits], dim=1))

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.propose(self.features(image))

    def propose(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's hypotheses on base features and the critic's logits of each: actions
        (B, N_a, 3, H', W'), logits (B, N_a, 2P, H', W'). The actor's training calls it on
        features computed without gradients (the base stays fixed)."""
        actions = self.actor(features)
        logits = torch.stack(
            [self.critic(features, actions[:, j]) for j in range(self.num_hypotheses)], dim=1
        )
        return actions, logits

    def critic_parameters(self) -> list[nn.Parameter]:
        """What the critic's training updates: the base and the critic head."""
        return [*self.base.parameters(), *self.critic_head.parameters()]

    def actor_parameters(self) -> list[nn.Parameter]:
        """What the actor's training updates (the base stays fixed, 5.3.2)."""
        return list(self.actor_head.parameters())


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
