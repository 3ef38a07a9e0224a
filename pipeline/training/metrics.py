"""Validation metrics of the grasp and shift networks on the executed primitives' outputs.

Besides the BCE (eq. 5.2) and the accuracy (section 3.6), the precision among the best-ranked
windows: a policy executes only the top of the ranking, and a false positive there is a real
failed grasp (section 5.1.3), so it matters more than the accuracy over all windows.
"""

from __future__ import annotations

import math

import numpy as np

TOP_FRACTIONS = {"precision_top5": 0.05, "precision_top20": 0.20}
"""Metric name -> fraction of the windows with the highest predicted reward."""


def precision_at_top(scores: np.ndarray, reward: np.ndarray, fraction: float) -> float:
    """Mean reward of the ``ceil(fraction * N)`` windows with the highest scores (at least 1)."""
    k = max(1, math.ceil(fraction * len(scores)))
    top = np.argsort(-scores, kind="stable")[:k]
    return float(reward[top].mean())


def grasp_metrics(logits: np.ndarray, reward: np.ndarray) -> dict[str, float]:
    """(N,) logits of the executed primitives and (N,) rewards in {0, 1} -> metrics.

    ``bce`` (natural log), ``accuracy`` at probability 0.5, ``precision_top5``/``_top20`` and
    ``positive_rate`` (the mean reward, the precision a random ranking would reach).
    """
    if len(logits) == 0 or len(logits) != len(reward):
        raise ValueError(
            f"need matching, non-empty logits and rewards: {len(logits)}, {len(reward)}"
        )
    logits, reward = logits.astype(np.float64), reward.astype(np.float64)
    bce = np.logaddexp(0.0, logits) - reward * logits  # -log sigmoid(z) or -log(1 - sigmoid(z))
    metrics = {
        "bce": float(bce.mean()),
        "accuracy": float(np.mean((logits > 0) == (reward >= 0.5))),
    }
    for name, fraction in TOP_FRACTIONS.items():
        metrics[name] = precision_at_top(logits, reward, fraction)
    metrics["positive_rate"] = float(reward.mean())
    return metrics


def shift_metrics(logits: np.ndarray, reward: np.ndarray) -> dict[str, float]:
    """(N,) logits of the executed shift primitives and (N,) rewards r_s in [0, 1] -> metrics.

    ``mse`` of rho = sigmoid(logit) (section 5.4.1), ``mae``, ``mae_probability`` (the error of
    the grasp-probability difference ceil(psi') - ceil(psi) = 2 r_s - 1 that rho implies, the
    thesis' "mean error ... of around 14 %"), ``mse_constant`` (the MSE of always predicting
    the mean reward: what the network has to beat), ``direction_accuracy`` (rho and r_s on the
    same side of 0.5, over shifts that changed the grasp probability by more than 0.1),
    ``mean_reward`` and ``top_decile_reward`` (the mean r_s of the tenth of the shifts with the
    highest rho: what choosing the best shift gains over ``mean_reward``).
    """
    if len(logits) == 0 or len(logits) != len(reward):
        raise ValueError(
            f"need matching, non-empty logits and rewards: {len(logits)}, {len(reward)}"
        )
    rho = 1.0 / (1.0 + np.exp(-logits.astype(np.float64)))
    reward = reward.astype(np.float64)
    error = rho - reward
    changed = np.abs(reward - 0.5) > 0.05
    same_side = (rho > 0.5) == (reward > 0.5)
    return {
        "mse": float(np.mean(error**2)),
        "mae": float(np.mean(np.abs(error))),
        "mae_probability": float(2 * np.mean(np.abs(error))),
        "mse_constant": float(np.var(reward)),
        "direction_accuracy": float(same_side[changed].mean()) if changed.any() else 0.0,
        "mean_reward": float(reward.mean()),
        "top_decile_reward": float(reward[np.argsort(-rho)[: max(1, len(rho) // 10)]].mean()),
    }
