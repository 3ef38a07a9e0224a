"""The training loop of the FCNs: a masked loss, Adam, early stopping (sections 3.6, 5.1.2).

The network has one output per primitive, but each window was tried with one primitive only:
the loss takes the executed primitive's output and no other (the Kronecker delta of eq. 5.2),
so the other outputs get no gradient from that window. The constant factor 1/|M| of eq. 5.2
only scales the step size and is left out. A :class:`Task` names the loss (grasp: BCE of eq.
5.2; shift: MSE of section 5.4.1), the validation metrics and the one early stopping (section
3.6.5) watches; the best weights are restored.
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
) -> torch.optim.Optimizer:
    """Adam with weight decay on the kernels only; ``step_sizes`` gives each listed
    submodule (together covering ``model``) its own learning rate."""
    parts = step_sizes or ((model, config.learning_rate),)
    groups = []
    for module, lr in parts:
        params = list(module.parameters())
        groups += [
            {"params": [p for p in params if p.ndim > 1], "weight_decay": config.weight_decay},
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
) -> tuple[float, float, int]:
    """One pass; returns the mean training loss, the mean reward seen and the windows seen."""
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
        loss = task.loss(model(x).flatten(1), primitive, data.reward[rows])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        loss_sum += loss.item() * len(rows)
        reward_sum += float(data.reward[rows].sum())
        seen += len(rows)
    return loss_sum / seen, reward_sum / seen, seen


def fit(
    model: nn.Module,
    train: ActionWindows,
    val: ActionWindows,
    config: TrainGraspConfig,
    rng: np.random.Generator,
    task: Task = GRASP_TASK,
) -> FitResult:
    """Train ``model`` in place until ``config.epochs`` or early stopping; keeps the best one."""
    optimizer = make_optimizer(model, config)
    scheduler = make_lr_scheduler(optimizer, config)
    history: list[dict[str, float]] = []
    best_loss, best_epoch, best_state = float("inf"), 0, None
    train_seconds, windows_seen = 0.0, 0
    train_key, val_key = f"train_{task.monitor}", f"val_{task.monitor}"
    progress = tqdm(range(1, config.epochs + 1), desc=task.name, unit="epoch")
    for epoch in progress:
        start = time.perf_counter()
        train_loss, train_rate, seen = _train_epoch(model, optimizer, train, config, rng, task)
        if scheduler is not None:
            scheduler.step()
        train_seconds += time.perf_counter() - start
        windows_seen += seen
        val_metrics = task.metrics(executed_logits(model, val), val.reward.numpy())
        record = {"epoch": epoch, train_key: train_loss, "train_positive_rate": train_rate}
        record |= {f"val_{k}": v for k, v in val_metrics.items()}
        history.append(record)
        progress.set_postfix({train_key: f"{train_loss:.3f}", val_key: f"{record[val_key]:.3f}"})
        if record[val_key] < best_loss:
            best_loss, best_epoch = record[val_key], epoch
            best_state = copy.deepcopy(model.state_dict())
        elif epoch - best_epoch >= config.patience:
            break
    progress.close()
    model.load_state_dict(best_state)
    model.eval()
    return FitResult(history, best_epoch, train_seconds, windows_seen)
