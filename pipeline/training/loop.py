"""The training loop of every network, and the masked loss of the FCNs (sections 3.6, 5.1.2).

:func:`fit_epochs` is the one loop: epochs, validation, early stopping (section 3.6.5) and
the best weights restored; each task plugs in its epoch and its validation (grasp and shift
through :func:`fit`, the semantic and pick-and-place networks in their own modules).

The FCN has one output per primitive, but each window was tried with one primitive only:
the loss takes the executed primitive's output and no other (the Kronecker delta of eq. 5.2),
so the other outputs get no gradient from that window. The constant factor 1/|M| of eq. 5.2
only scales the step size and is left out. A :class:`Task` names the loss (grasp: BCE of eq.
5.2; shift: MSE of section 5.4.1), the validation metrics and the one early stopping watches.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm import tqdm

from pipeline.training.config import CHANGED_REWARD, TrainGraspConfig
from pipeline.training.dataset import ActionWindows, augment, oversampled_order
from pipeline.training.metrics import grasp_metrics

EVAL_BATCH = 1024


def forward_precision(config: TrainGraspConfig) -> torch.autocast:
    """The context of a training step's forward pass and loss: bf16 autocast when
    ``config.uses_bf16`` (the loss is taken on the logits cast back to fp32), else a no-op."""
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=config.uses_bf16)


def masked_bce(
    logits: torch.Tensor, primitive_index: torch.Tensor, reward: torch.Tensor
) -> torch.Tensor:
    """Eq. 5.2: (B, P) logits, (B,) executed primitive, (B,) reward -> mean BCE of the executed."""
    executed = logits.gather(1, primitive_index[:, None])[:, 0]  # (B,)
    return F.binary_cross_entropy_with_logits(executed, reward)


@dataclass(frozen=True)
class Task:
    """What a network learns: its masked loss, validation metrics and stopping criterion."""

    name: str
    """Shown on the progress bar, e.g. ``"train_grasp"``."""
    loss: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
    """(B, P) logits, (B,) executed primitive, (B,) label -> scalar loss."""
    metrics: Callable[[np.ndarray, np.ndarray], dict[str, float]]
    """(N,) executed logits, (N,) labels -> validation metrics."""
    monitor: str
    """The metric early stopping minimises; also the name of the training loss in the history."""
    flip_primitive: tuple[int, ...] | None = None
    """Primitive index of each output after rotating a window by pi (``None``: unchanged)."""


GRASP_TASK = Task("train_grasp", masked_bce, grasp_metrics, "bce")


@torch.no_grad()
def executed_logits(model: nn.Module, data: ActionWindows) -> np.ndarray:
    """(N,) logits of the executed primitive on the centred windows, model in eval mode."""
    model.eval()
    windows = data.centre()
    out = [
        model(windows[i : i + EVAL_BATCH]).flatten(1)  # (B, P, 1, 1) -> (B, P)
        for i in range(0, len(windows), EVAL_BATCH)
    ]
    logits = torch.cat(out).gather(1, data.primitive_index[:, None])[:, 0]
    return logits.numpy()


def changed_count(data: ActionWindows) -> int:
    """Labels further than ``CHANGED_REWARD`` from 0.5 (shifts that changed something);
    with none or only such labels, ``balance="changed"`` leaves the epoch unbalanced."""
    return int(np.sum(np.abs(data.reward.numpy() - 0.5) > CHANGED_REWARD))


def make_optimizer(
    model: nn.Module,
    config: TrainGraspConfig,
    step_sizes: tuple[tuple[nn.Module, float], ...] | None = None,
    kernel_decays: tuple[float, ...] | None = None,
) -> torch.optim.Optimizer:
    """Adam with weight decay on the kernels only; ``step_sizes`` gives each listed
    submodule (together covering ``model``) its own learning rate, ``kernel_decays`` (one per
    submodule) its own weight decay instead of ``config.weight_decay``."""
    parts = step_sizes or ((model, config.learning_rate),)
    decays = kernel_decays or (config.weight_decay,) * len(parts)
    if len(decays) != len(parts):
        raise ValueError(f"{len(decays)} kernel decays for {len(parts)} submodules")
    groups = []
    for (module, lr), decay in zip(parts, decays, strict=True):
        params = list(module.parameters())
        groups += [
            {"params": [p for p in params if p.ndim > 1], "weight_decay": decay},
            {"params": [p for p in params if p.ndim <= 1], "weight_decay": 0.0},
        ]
        groups[-2]["lr"] = groups[-1]["lr"] = lr
    return torch.optim.Adam(groups, lr=config.learning_rate)


def make_lr_scheduler(
    optimizer: torch.optim.Optimizer, config: TrainGraspConfig
) -> torch.optim.lr_scheduler.LRScheduler | None:
    """The per-epoch step-size schedule of ``config.lr_schedule``; None for "constant"."""
    if config.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=config.epochs)
    return None


@dataclass
class FitResult:
    """Per-epoch metrics and where the kept weights came from."""

    history: list[dict[str, float]]
    """One dict per epoch: epoch, train_bce, train_positive_rate, val_* (see metrics)."""
    best_epoch: int
    train_seconds: float
    """Wall time of the optimiser steps (without validation)."""
    windows_seen: int
    """Training windows processed in all epochs."""

    @property
    def best(self) -> dict[str, float]:
        return self.history[self.best_epoch - 1]

    @property
    def windows_per_s(self) -> float:
        return self.windows_seen / self.train_seconds if self.train_seconds > 0 else 0.0


def _train_epoch(
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    data: ActionWindows,
    config: TrainGraspConfig,
    rng: np.random.Generator,
    task: Task,
    memory_format: torch.memory_format = torch.channels_last,
) -> tuple[float, float, int]:
    """One pass; returns the mean training loss, the mean reward seen and the windows seen.
    The batches are laid out in ``memory_format``, the one of the model's kernels."""
    if config.balance == "oversample":
        order = oversampled_order(data.reward.numpy(), rng)
    elif config.balance == "changed" and 0 < changed_count(data) < len(data):
        changed = np.abs(data.reward.numpy() - 0.5) > CHANGED_REWARD
        order = oversampled_order(changed.astype(np.float32), rng)
    else:
        order = rng.permutation(len(data))
    model.train()
    loss_sum, reward_sum, seen = 0.0, 0.0, 0
    for start in range(0, len(order), config.batch_size):
        rows = torch.from_numpy(order[start : start + config.batch_size])
        if len(rows) < 2:  # batch norm needs two windows
            continue
        primitive = data.primitive_index[rows]
        if config.augment:
            x, flipped = augment(data.windows[rows], data.margin_px, rng, config.height_noise_m)
            if task.flip_primitive is not None:
                mapped = torch.tensor(task.flip_primitive)[primitive]
                primitive = torch.where(flipped, mapped, primitive)
        else:
            x = data.centre()[rows]
        x = x.contiguous(memory_format=memory_format)
        with forward_precision(config):
            logits = model(x).flatten(1).float()
        loss = task.loss(logits, primitive, data.reward[rows])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        loss_sum += loss.item() * len(rows)
        reward_sum += float(data.reward[rows].sum())
        seen += len(rows)
    return loss_sum / seen, reward_sum / seen, seen


def _better(value: float, best: float, higher_is_better: bool) -> bool:
    """Whether ``value`` beats ``best``: NaN never does, anything else beats a NaN."""
    if np.isnan(best):
        return not np.isnan(value)
    return value > best if higher_is_better else value < best


def fit_epochs(
    model: nn.Module,
    run_epoch: Callable[[], tuple[dict[str, float], int]],
    validate: Callable[[], dict[str, float]],
    *,
    epochs: int,
    patience: int | None,
    monitor: str,
    name: str,
    higher_is_better: bool = False,
    after_epoch: Callable[[int], None] | None = None,
    shown: tuple[str, ...] | None = None,
) -> FitResult:
    """The training loop of every network: epochs with early stopping on a validation metric
    (section 3.6.5); the best epoch's weights are restored and the model left in eval mode.

    The task plugs in its hooks: ``run_epoch()`` trains one epoch and returns its ``train_*``
    metrics and the samples it processed; ``validate()`` returns the validation metrics
    (without prefix, stored as ``val_*``); ``after_epoch(epoch)`` runs after an epoch that did
    not stop training (e.g. confident learning). ``monitor`` is the record key watched (e.g.
    ``"val_bce"``), ``patience`` the epochs without a better one before stopping (``None``:
    run all), ``shown`` the keys on the progress bar (default: ``monitor`` and its ``train_``
    twin). Training time excludes validation.
    """
    shown = shown or (monitor.replace("val_", "train_", 1), monitor)
    history: list[dict[str, float]] = []
    best_value, best_epoch, best_state = float("nan"), 0, None
    train_seconds, seen = 0.0, 0
    progress = tqdm(range(1, epochs + 1), desc=name, unit="epoch")
    for epoch in progress:
        start = time.perf_counter()
        train_metrics, epoch_seen = run_epoch()
        train_seconds += time.perf_counter() - start
        seen += epoch_seen
        record = {"epoch": epoch, **train_metrics}
        record |= {f"val_{k}": v for k, v in validate().items()}
        history.append(record)
        progress.set_postfix({k: f"{record[k]:.3f}" for k in shown if k in record})
        if best_state is None or _better(record[monitor], best_value, higher_is_better):
            best_value, best_epoch = record[monitor], epoch
            best_state = copy.deepcopy(model.state_dict())
        elif patience is not None and epoch - best_epoch >= patience:
            break
        if after_epoch is not None:
            after_epoch(epoch)
    progress.close()
    model.load_state_dict(best_state)
    model.eval()
    return FitResult(history, best_epoch, train_seconds, seen)


def fit(
    model: nn.Module,
    train: ActionWindows,
    val: ActionWindows,
    config: TrainGraspConfig,
    rng: np.random.Generator,
    task: Task = GRASP_TASK,
) -> FitResult:
    """Train ``model`` in place until ``config.epochs`` or early stopping; keeps the best one.

    The kernels and the batches are channels-last while training: the same arithmetic, about
    1.5x the windows per second on a CPU (``benchmarks/train_throughput.py``); the model is
    returned in the default memory format."""
    model.to(memory_format=torch.channels_last)
    try:
        return _fit(model, train, val, config, rng, task)
    finally:
        model.to(memory_format=torch.contiguous_format)


def _fit(
    model: nn.Module,
    train: ActionWindows,
    val: ActionWindows,
    config: TrainGraspConfig,
    rng: np.random.Generator,
    task: Task,
) -> FitResult:
    optimizer = make_optimizer(model, config)
    scheduler = make_lr_scheduler(optimizer, config)

    def run_epoch() -> tuple[dict[str, float], int]:
        loss, rate, seen = _train_epoch(model, optimizer, train, config, rng, task)
        if scheduler is not None:
            scheduler.step()
        return {f"train_{task.monitor}": loss, "train_positive_rate": rate}, seen

    return fit_epochs(
        model,
        run_epoch,
        lambda: task.metrics(executed_logits(model, val), val.reward.numpy()),
        epochs=config.epochs,
        patience=config.patience,
        monitor=f"val_{task.monitor}",
        name=task.name,
    )
