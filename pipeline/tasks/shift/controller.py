"""Grasping and shifting combined (thesis section 5.4): Fig. 5.29 and the exploration of 5.4.1.

:class:`CombinedController` is the deployable state machine of Fig. 5.29 on a combined model
(:class:`~pipeline.networks.GraspShiftFCN`): one inference gives every grasp probability psi
and every shift reward rho; if the best psi exceeds the grasp threshold psi_g the robot
grasps, else if the best rho exceeds the shift threshold rho_s it shifts (and then looks
again), else it takes the bin to be empty. psi_g is the readiness to risk a grasp rather than
improve it by shifting first (Fig. 5.31).

:class:`ShiftExploration` is the self-supervised exploration of section 5.4.1: while the bin's
best grasp probability is below ``low`` the cell shifts to raise it, once it reaches ``high``
it shifts to lower it again, so both kinds of shift are explored without a person resetting
the bin.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.controller import Decision, GraspController, Inference
from pipeline.geometry import BIN_MARGIN_M, BinGeometry, OrthographicCamera
from pipeline.inference.backends import DEFAULT_BACKEND
from pipeline.inference.plan import ControllerError
from pipeline.repeat_guard import RepeatGuard
from pipeline.selection import Strategy

GRASP_THRESHOLD = 0.75
"""psi_g of Fig. 5.29: grasp when the best grasp probability exceeds it."""
SHIFT_THRESHOLD = 0.6
"""rho_s of Fig. 5.29: otherwise shift when the best shift reward exceeds it, else "empty"."""
EXPLORE_LOW, EXPLORE_HIGH = 0.2, 0.8
"""Section 5.4.1: below ``low`` shift to raise the grasp probability until ``high``, then
shift to lower it until ``low`` again."""
GRASP, SHIFT, EMPTY = "grasp", "shift", "empty"
INCREASE, DECREASE = "increase", "decrease"


def combined_action(
    max_grasp: float, max_shift: float, grasp_threshold: float, shift_threshold: float
) -> str:
    """Fig. 5.29 on the best grasp probability and the best shift reward: grasp, shift or empty."""
    if max_grasp > grasp_threshold:
        return GRASP
    if max_shift > shift_threshold:
        return SHIFT
    return EMPTY


def _check_threshold(name: str, value: float) -> float:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be in [0, 1], got {value}")
    return float(value)


@dataclass(frozen=True)
class CombinedDecision:
    """What the state machine chose for one image, and why."""

    action: str
    """``"grasp"``, ``"shift"`` or ``"empty"``."""
    decision: Decision | None
    """The selected primitive and pose; None for ``"empty"``."""
    max_grasp: float
    """Best grasp probability in the bin (psi)."""
    max_shift: float
    """Best shift reward in the bin (rho)."""
    inference: Inference
    timings_ms: dict[str, float]
    """The inference steps, select, and the end-to-end total."""


class CombinedController:
    """Fig. 5.29 on a model folder with grasp and shift primitives."""

    def __init__(
        self,
        controller: GraspController,
        grasp_threshold: float = GRASP_THRESHOLD,
        shift_threshold: float = SHIFT_THRESHOLD,
    ) -> None:
        if not controller.has_shift:
            raise ControllerError(
                "the combined controller needs a model with shift primitives (train_shift)"
            )
        self.controller = controller
        self.grasp_threshold = _check_threshold("grasp_threshold", grasp_threshold)
        self.shift_threshold = _check_threshold("shift_threshold", shift_threshold)

    @classmethod
    def from_folder(
        cls,
        folder: Path,
        grasp_threshold: float = GRASP_THRESHOLD,
        shift_threshold: float = SHIFT_THRESHOLD,
        backend: str = DEFAULT_BACKEND,
        num_threads: int | None = None,
        mask_margin_m: float = BIN_MARGIN_M,
    ) -> CombinedController:
        controller = GraspController.from_folder(folder, backend, num_threads, mask_margin_m)
        return cls(controller, grasp_threshold, shift_threshold)

    @property
    def manifest(self):
        return self.controller.manifest

    def step(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
        rng: np.random.Generator,
        grasp_strategy: Strategy | str = "top:1",
        shift_strategy: Strategy | str = "top:1",
        guard: RepeatGuard | None = None,
    ) -> CombinedDecision:
        """One decision of Fig. 5.29 (inputs as in :meth:`GraspController.infer`).

        ``guard``: the bin's :class:`~pipeline.repeat_guard.RepeatGuard`, which sees the image,
        rules out the actions that left the scene unchanged before the thresholds are applied,
        and is told the chosen action; None runs Fig. 5.29 as published.
        """
        start = time.perf_counter()
        inference = self.controller.infer(depth, color, camera, bin_geometry)
        if guard is not None:
            kinds = [p.kind for p in self.manifest.primitives]
            inference = guard.rule_out(inference, depth, camera, kinds)
        max_grasp = self.controller.max_reward(inference, GRASP)
        max_shift = self.controller.max_reward(inference, SHIFT)
        action = combined_action(max_grasp, max_shift, self.grasp_threshold, self.shift_threshold)
        decision = None
        if action != EMPTY:
            strategy = grasp_strategy if action == GRASP else shift_strategy
            decision = self.controller.select(inference, strategy, rng, depth, camera, kind=action)
            if guard is not None:
                guard.acted(action, decision.pose.x, decision.pose.y)
        timings = dict(decision.timings_ms if decision else inference.timings_ms)
        timings["total"] = (time.perf_counter() - start) * 1e3
        return CombinedDecision(action, decision, max_grasp, max_shift, inference, timings)


class ShiftExploration:
    """The hysteresis of section 5.4.1 on the bin's best grasp probability."""

    def __init__(
        self, low: float = EXPLORE_LOW, high: float = EXPLORE_HIGH, mode: str = INCREASE
    ) -> None:
        if not 0.0 <= low < high <= 1.0:
            raise ValueError(f"need 0 <= low < high <= 1, got low={low}, high={high}")
        if mode not in (INCREASE, DECREASE):
            raise ValueError(f"mode must be {INCREASE!r} or {DECREASE!r}, got {mode!r}")
        self.low, self.high, self.mode = low, high, mode

    def update(self, max_grasp: float) -> str:
        """The mode for a bin whose best grasp probability is ``max_grasp``: below ``low``
        "increase", from ``high`` on "decrease", in between unchanged."""
        if max_grasp < self.low:
            self.mode = INCREASE
        elif max_grasp >= self.high:
            self.mode = DECREASE
        return self.mode

    @property
    def invert(self) -> bool:
        """Select shifts on 1 - rho (the negative action-value of section 5.4.1)."""
        return self.mode == DECREASE
