"""The one training loop (fit_epochs): early stopping, best weights restored, hooks."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from pipeline.training.loop import fit_epochs


def scripted(values: list[float], higher_is_better: bool = False, patience: int | None = 2):
    """Fit a 1-weight model whose weight is set to the epoch number; validation returns
    ``values[epoch - 1]``. Returns (result, final weight, epochs after which the hook ran)."""
    model = nn.Linear(1, 1, bias=False)
    epoch = {"n": 0}
    hooked: list[int] = []

    def run_epoch():
        epoch["n"] += 1
        with torch.no_grad():
            model.weight.fill_(float(epoch["n"]))
        return {"train_loss": float(epoch["n"])}, 10

    result = fit_epochs(
        model,
        run_epoch,
        lambda: {"loss": values[epoch["n"] - 1]},
        epochs=len(values),
        patience=patience,
        monitor="val_loss",
        name="test",
        higher_is_better=higher_is_better,
        after_epoch=hooked.append,
    )
    return result, float(model.weight), hooked


def test_stops_after_patience_and_restores_the_best_epoch():
    result, weight, hooked = scripted([3.0, 1.0, 2.0, 2.5, 0.5])
    assert [r["epoch"] for r in result.history] == [1, 2, 3, 4]  # 2 epochs without a better
    assert result.best_epoch == 2 and weight == 2.0
    assert result.best == {"epoch": 2, "train_loss": 2.0, "val_loss": 1.0}
    assert result.windows_seen == 40
    assert hooked == [1, 2, 3]  # not after the epoch that stopped training


def test_higher_is_better_and_no_patience_runs_every_epoch():
    result, weight, hooked = scripted(
        [0.1, 0.9, 0.2, 0.3, 0.4], higher_is_better=True, patience=None
    )
    assert len(result.history) == 5 and result.best_epoch == 2 and weight == 2.0
    assert hooked == [1, 2, 3, 4, 5]


@pytest.mark.parametrize("values, best", [([math.nan, 2.0, 1.0], 3), ([math.nan, math.nan], 1)])
def test_nan_never_beats_a_number(values, best):
    result, weight, _ = scripted(values, patience=None)
    assert result.best_epoch == best and weight == float(best)
