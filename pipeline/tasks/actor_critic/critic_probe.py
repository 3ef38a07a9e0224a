"""How much a trained actor-critic's critic depends on the action (section 5.3.1).

The critic of Fig. 5.15 scores a window *and* an action (dz, b, c). A critic whose rewards
hardly change with the action is a predictor of the window alone, and an actor trained on it
(eq. 5.9, above all at w_b = 0) drifts to the action limits where the critic is untested. This
probe sets one action component of every labelled window to a fixed value, sweeps that value
over the actor's range and prints the mean r_g and r_b beside what the labels say: the
observed grasp rate of the recorded actions by the size of that component. Then, on the
demonstrations (r_b = 1), how often the critic ranks a demonstration above the same action with
one component redrawn far from it: 0.5 is a critic blind to that component.

    python -m pipeline.tasks.actor_critic.critic_probe --model data/train/actor_critic_r2 \\
        --tuples data/tuples/ac_r2.parquet --labels data/labels/actor_critic_r2.parquet
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from pipeline.artifacts import ArtifactError, load_torch_model
from pipeline.networks import ACTION_LIMITS, ACTION_NAMES, ActorCriticFCN
from pipeline.tasks.actor_critic.training import CriticWindows, critic_logits, load_critic_windows
from pipeline.training.dataset import INPUT_CHANNELS

SWEEP_FRACTIONS = (-1.0, -0.5, 0.0, 0.5, 1.0)
"""Swept values of a component, as fractions of its limit in :data:`ACTION_LIMITS`."""


@dataclass(frozen=True)
class SweepPoint:
    """The critic with one action component set to ``value`` on every window."""

    value: float
    """The component's value (m for dz, rad for b and c)."""
    grasp_reward: float
    """Mean r_g over the windows."""
    cloning_reward: float
    """Mean r_b over the windows."""
    correlation: float
    """Pearson correlation of the windows' r_g with their r_g at the recorded action: 1.0 where
    the component changes nothing but a constant."""


def executed_rewards(model: ActorCriticFCN, data: CriticWindows) -> tuple[np.ndarray, np.ndarray]:
    """(N,) r_g and (N,) r_b of each window's recorded action at its executed primitive."""
    logits = critic_logits(model, data)
    rows, primitive = np.arange(len(data)), data.primitive_index.numpy()
    p = logits.shape[1] // 2
    rewards = torch.sigmoid(torch.from_numpy(logits)).numpy()  # no overflow at large logits
    return rewards[rows, primitive], rewards[rows, p + primitive]


def action_sweep(
    model: ActorCriticFCN, data: CriticWindows, component: str, fractions=SWEEP_FRACTIONS
) -> list[SweepPoint]:
    """The critic's mean rewards with ``component`` (one of :data:`ACTION_NAMES`) set to each
    fraction of its limit on every window, the other two components as recorded."""
    k = ACTION_NAMES.index(component)
    recorded, _ = executed_rewards(model, data)
    points = []
    for fraction in fractions:
        action = data.action.clone()
        action[:, k] = fraction * ACTION_LIMITS[k]
        grasp, cloning = executed_rewards(model, replace(data, action=action))
        spread = grasp.std() * recorded.std()
        correlation = float(np.corrcoef(grasp, recorded)[0, 1]) if spread > 0 else 1.0
        points.append(
            SweepPoint(
                fraction * ACTION_LIMITS[k], float(grasp.mean()), float(cloning.mean()), correlation
            )
        )
    return points


def observed_grasp_rates(
    data: CriticWindows, component: str, bins: int = 5
) -> list[tuple[float, float, int]]:
    """(upper edge of |component|, r_g rate, count) of the labelled grasps in ``bins`` equal
    bins of |component| up to its limit: what the critic should have learnt."""
    k = ACTION_NAMES.index(component)
    known = ~torch.isnan(data.grasp_reward)
    size = data.action[known, k].abs().numpy()
    reward = data.grasp_reward[known].numpy()
    edges = np.linspace(0.0, ACTION_LIMITS[k], bins + 1)
    which = np.clip(np.digitize(size, edges[1:-1]), 0, bins - 1)
    return [
        (float(edges[i + 1]), float(reward[which == i].mean()), int((which == i).sum()))
        for i in range(bins)
        if (which == i).any()
    ]


@dataclass(frozen=True)
class Ranking:
    """How often a demonstration outranks its action with one component redrawn."""

    component: str
    cloning: float
    """Fraction of pairs with r_b(demonstration) above r_b(redrawn); ties count 1/2."""
    grasp: float
    """The same for r_g."""
    pairs: int


def demonstration_ranking(
    model: ActorCriticFCN,
    demos: CriticWindows,
    component: str,
    rng: np.random.Generator,
    draws: int = 5,
    min_gap: float = 0.3,
) -> Ranking:
    """Redraw ``component`` of each demonstration's action ``draws`` times uniform over its
    limit, keep the draws at least ``min_gap`` x the limit away from the demonstrated value,
    and compare the critic's rewards of the two actions on the same window."""
    k = ACTION_NAMES.index(component)
    limit = ACTION_LIMITS[k]
    grasp, cloning = executed_rewards(model, demos)
    wins_b, wins_g = [], []
    for _ in range(draws):
        action = demos.action.clone()
        action[:, k] = torch.from_numpy(rng.uniform(-limit, limit, len(demos))).float()
        far = (action[:, k] - demos.action[:, k]).abs().numpy() >= min_gap * limit
        other_g, other_b = executed_rewards(model, replace(demos, action=action))
        wins_b.append(((cloning > other_b) + 0.5 * (cloning == other_b))[far])
        wins_g.append(((grasp > other_g) + 0.5 * (grasp == other_g))[far])
    b, g = np.concatenate(wins_b), np.concatenate(wins_g)
    return Ranking(component, float(b.mean()), float(g.mean()), len(b))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m pipeline.tasks.actor_critic.critic_probe",
        description="How much an actor-critic's critic depends on the action: its mean r_g and "
        "r_b with one action component swept over the actor's range on labelled windows, beside "
        "the labels' grasp rate by the size of that component.",
    )
    parser.add_argument("--model", type=Path, required=True, help="an actor_critic model folder")
    parser.add_argument("--tuples", type=Path, required=True, help="the tuples the labels index")
    parser.add_argument("--labels", type=Path, required=True, help="actor-critic labels (Parquet)")
    parser.add_argument(
        "--rows",
        type=int,
        default=600,
        help="labelled r_g rows drawn, and at most as many demonstrations (default 600)",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        model, manifest = load_torch_model(args.model)
        labels = pq.read_table(args.labels)
    except (OSError, ArtifactError, ValueError) as error:
        parser.error(str(error))
    if not isinstance(model, ActorCriticFCN):
        parser.error(f"{args.model} holds a {manifest.network!r} network, not an actor-critic")
    grasp = labels.column("grasp_reward").to_numpy(zero_copy_only=False)
    cloning = labels.column("cloning_reward").to_numpy(zero_copy_only=False)
    rows = np.flatnonzero(~np.isnan(grasp))
    if len(rows) == 0:
        parser.error(f"{args.labels} has no r_g labels")
    rng = np.random.default_rng(args.seed)
    rows = np.sort(rng.choice(rows, min(args.rows, len(rows)), replace=False))
    demo_rows = np.flatnonzero(cloning == 1.0)
    demo_rows = np.sort(rng.choice(demo_rows, min(args.rows, len(demo_rows)), replace=False))
    channels = {v: k for k, v in INPUT_CHANNELS.items()}.get(tuple(manifest.input_channels))
    if channels is None:
        parser.error(f"{args.model}: no training channels match {manifest.input_channels}")
    data = load_critic_windows(args.tuples, labels.take(rows), channels, margin_px=0)
    print(f"{len(data)} labelled grasps of {args.labels}, model {manifest.model_id}")
    for component in ACTION_NAMES:
        print(f"\n{component}: value  mean r_g  mean r_b  corr(r_g, recorded)")
        for point in action_sweep(model, data, component):
            print(
                f"  {point.value:+.3f}  {point.grasp_reward:.3f}  {point.cloning_reward:.3f}  "
                f"{point.correlation:.2f}"
            )
        rates = ", ".join(
            f"≤{e:.3f}: {r:.1%} of {n}" for e, r, n in observed_grasp_rates(data, component)
        )
        print(f"  labels, grasp rate by |{component}|: {rates}")
    if len(demo_rows):
        demos = load_critic_windows(args.tuples, labels.take(demo_rows), channels, margin_px=0)
        print(
            f"\n{len(demos)} demonstrations ranked above their action with one component "
            "redrawn (0.5: blind to it)"
        )
        for component in ACTION_NAMES:
            r = demonstration_ranking(model, demos, component, rng)
            print(f"  {component}: r_b {r.cloning:.2f}, r_g {r.grasp:.2f} ({r.pairs} pairs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
