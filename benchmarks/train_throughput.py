"""Training throughput of the grasp network (issue 17: >= 5 k windows/s on 2 cores).

Times :func:`pipeline.training.loop._train_epoch`, the optimiser steps of ``train_grasp``
(the network of Fig. 5.1, masked BCE of eq. 5.2, Adam, the augmentation of section 5.1.3),
on ``--windows`` random RGB-D windows with the jitter margin (throughput does not depend on
their content), for the default recipe and variants of how the step runs, each beside the
default from the same run:

* ``default``: the params' recipe as ``train_grasp`` runs it (kernels and batches
  channels-last, :func:`pipeline.training.loop.fit`);
* ``contiguous``: the same in PyTorch's default memory format (``train_grasp`` before);
* ``batch 128 / 256``: larger batches (a change of the recipe, not only of speed: the number
  of optimiser steps per epoch falls);
* ``precision bf16``: ``train_grasp``'s ``precision: bf16``, the default's forward passes
  under ``torch.autocast("cpu", torch.bfloat16)`` (fast only on a CPU with native bf16,
  AVX512-BF16 or AMX, which ``precision: auto`` picks; emulated elsewhere);
* ``compile`` and ``compile + bf16``: the default's model through ``torch.compile``
  (TorchInductor's fused CPU kernels; not an option of ``train_grasp`` yet), without and with
  bf16 autocast, timed after a warm-up epoch that compiles (its seconds are printed);
  ``compile+bf16 256`` the same at batch 256, all three speed-ups together;
* ``augment only``: the augmentation alone, the share of a step that is not the network.

    python benchmarks/train_throughput.py [--windows 8192] [--epochs 2] [--threads 2]

The last line is ``windows_per_s=<value>`` of the default.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from pipeline.geometry import WINDOW_PX
from pipeline.networks import GraspFCN
from pipeline.training.config import TrainGraspConfig
from pipeline.training.dataset import ActionWindows, augment
from pipeline.training.loop import GRASP_TASK, _train_epoch, make_optimizer


def _data(count: int, margin_px: int, seed: int = 0) -> ActionWindows:
    rng = np.random.default_rng(seed)
    size = WINDOW_PX + 2 * margin_px
    return ActionWindows(
        windows=torch.from_numpy(rng.random((count, 4, size, size), dtype=np.float32)),
        primitive_index=torch.from_numpy(rng.integers(0, 4, count)),
        reward=torch.from_numpy((rng.random(count) < 0.3).astype(np.float32)),
        episode_index=np.arange(count),
        margin_px=margin_px,
        pixel_size_m=0.003125,
        data_hash="benchmark",
    )


def _time_epochs(
    data: ActionWindows,
    config: TrainGraspConfig,
    epochs: int,
    memory_format: torch.memory_format = torch.channels_last,
    compiled: bool = False,
) -> tuple[float, float]:
    """(windows per second of ``epochs`` training epochs after one warm-up epoch, seconds of
    the warm-up epoch); ``compiled``: the steps through ``torch.compile``."""
    torch.manual_seed(0)
    model = GraspFCN(4, 4).to(memory_format=memory_format)
    optimizer = make_optimizer(model, config)
    step_model = torch.compile(model) if compiled else model
    rng = np.random.default_rng(0)
    run = (step_model, optimizer, data, config, rng, GRASP_TASK, memory_format)
    start = time.perf_counter()
    _train_epoch(*run)  # warm-up
    warm_up = time.perf_counter() - start
    start, seen = time.perf_counter(), 0
    for _ in range(epochs):
        seen += _train_epoch(*run)[2]
    return seen / (time.perf_counter() - start), warm_up


def _time_augment(data: ActionWindows, config: TrainGraspConfig) -> float:
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for i in range(0, len(data), config.batch_size):
        augment(data.windows[i : i + config.batch_size], data.margin_px, rng, config.height_noise_m)
    return len(data) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--windows", type=int, default=8192)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    config = TrainGraspConfig()
    data = _data(args.windows, config.jitter_px)
    print(
        f"{torch.__version__}, {args.threads} threads, {args.windows} windows, "
        f"batch {config.batch_size}, {args.epochs} epochs after a warm-up"
    )
    default, warm_up = _time_epochs(data, config, args.epochs)
    rows = [("default", default, warm_up)]
    contiguous = _time_epochs(data, config, args.epochs, torch.contiguous_format)
    rows.append(("contiguous", *contiguous))
    for batch in (128, 256):
        bigger = dataclasses.replace(config, batch_size=batch)
        rows.append((f"batch {batch}", *_time_epochs(data, bigger, args.epochs)))
    bf16 = dataclasses.replace(config, precision="bf16")
    rows.append(("precision bf16", *_time_epochs(data, bf16, args.epochs)))
    rows.append(("compile", *_time_epochs(data, config, args.epochs, compiled=True)))
    rows.append(("compile + bf16", *_time_epochs(data, bf16, args.epochs, compiled=True)))
    bf16_256 = dataclasses.replace(bf16, batch_size=256)
    rows.append(("compile+bf16 256", *_time_epochs(data, bf16_256, args.epochs, compiled=True)))
    rows.append(("augment only", _time_augment(data, config), float("nan")))
    print(f"{'variant':<16}{'windows/s':>12}{'x default':>11}{'warm-up s':>11}")
    for name, value, warm in rows:
        print(f"{name:<16}{value:>12.0f}{value / default:>11.2f}{warm:>11.1f}")
    print(f"windows_per_s={default:.0f}")


if __name__ == "__main__":
    main()
