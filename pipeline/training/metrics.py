"""Validation metrics of a grasp network on the executed primitives' outputs.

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
