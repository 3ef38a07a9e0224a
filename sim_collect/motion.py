"""Online trajectory generation with Ruckig (thesis section 4.2) in the gripper's Cartesian DoFs.

:class:`OnlineTrajectory` is stepped once per control cycle: it keeps the commanded kinematic
state (position, velocity, acceleration per DoF) and moves it towards a target state along a
time-optimal, jerk-limited trajectory. A sensor event switches it at once to Ruckig's velocity
interface with zero target velocity, which brakes within the limits (section 4.2: "react
instantaneously to collisions and other sensor events").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    Synchronization,
)

from sim_collect.config import FRANKA_CARTESIAN_LIMITS


@dataclass(frozen=True)
class KinematicLimits:
    """Per-DoF maxima of |velocity|, |acceleration| and |jerk|, shape (dofs,) each."""

    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    jerk: tuple[float, ...]

    @classmethod
    def cartesian(cls, dof_kinds: Sequence[str], factor: float) -> KinematicLimits:
        """Franka-like limits scaled by ``factor`` for DoFs of kind translation/rotation."""
        rows = [FRANKA_CARTESIAN_LIMITS[kind] for kind in dof_kinds]
        return cls(
            velocity=tuple(factor * r["velocity"] for r in rows),
            acceleration=tuple(factor * r["acceleration"] for r in rows),
            jerk=tuple(factor * r["jerk"] for r in rows),
        )

    def with_max_velocity(self, velocity: float, dofs: Sequence[int]) -> KinematicLimits:
        """These limits with the velocity of ``dofs`` capped at ``velocity``."""
        v = list(self.velocity)
        for i in dofs:
            v[i] = min(v[i], velocity)
        return KinematicLimits(tuple(v), self.acceleration, self.jerk)


_INPUT_FIELDS = (
    "current_position",
    "current_velocity",
    "current_acceleration",
    "target_position",
    "target_velocity",
    "target_acceleration",
    "max_velocity",
    "max_acceleration",
    "max_jerk",
    "control_interface",
    "synchronization",
)
"""The fields of Ruckig's input that :class:`OnlineTrajectory` sets (a snapshot keeps them)."""


@dataclass(frozen=True)
class TrajectoryState:
    """A copy of an :class:`OnlineTrajectory`'s state (Ruckig's objects cannot be copied).

    ``inputs`` pairs each of :data:`_INPUT_FIELDS` with its value (tuples of per-DoF floats,
    the control interface); ``active`` tells whether a motion or brake was running.
    """

    inputs: tuple[tuple[str, Any], ...]
    active: bool


class OnlineTrajectory:
    """Commanded state of ``dofs`` DoFs, advanced by Ruckig every ``dt`` seconds."""

    def __init__(self, position: Sequence[float], dt: float) -> None:
        self.dofs = len(position)
        self.dt = dt
        self._new_generator()
        self._inp.current_position = list(map(float, position))
        self._inp.current_velocity = [0.0] * self.dofs
        self._inp.current_acceleration = [0.0] * self.dofs
        self._active = False

    def _new_generator(self) -> None:
        self._otg = Ruckig(self.dofs, self.dt)
        self._inp = InputParameter(self.dofs)
        self._out = OutputParameter(self.dofs)

    def snapshot(self) -> TrajectoryState:
        """The commanded state, target, limits and interface, to :meth:`restore` later."""
        inputs = tuple((name, _frozen(getattr(self._inp, name))) for name in _INPUT_FIELDS)
        return TrajectoryState(inputs, self._active)

    def restore(self, state: TrajectoryState) -> None:
        """Go back to a :meth:`snapshot`: a fresh Ruckig generator with the saved input.

        Exact for a state taken at rest (between motions: the next :meth:`move_to` plans
        from scratch either way); a state taken mid-motion is re-planned from the saved
        kinematic state towards the same target, which follows the same time-optimal path
        up to round-off.
        """
        self._new_generator()
        for name, value in state.inputs:
            # Whole lists are assigned (element assignment into these properties is lost).
            setattr(self._inp, name, list(value) if isinstance(value, tuple) else value)
        self._active = state.active

    @property
    def position(self) -> np.ndarray:
        return np.array(self._inp.current_position)

    @property
    def velocity(self) -> np.ndarray:
        return np.array(self._inp.current_velocity)

    @property
    def acceleration(self) -> np.ndarray:
        return np.array(self._inp.current_acceleration)

    @property
    def done(self) -> bool:
        """Whether the last motion (or brake) has finished."""
        return not self._active

    def _set_limits(self, limits: KinematicLimits) -> None:
        # Whole lists are assigned: element assignment into these properties is silently lost.
        self._inp.max_velocity = list(limits.velocity)
        self._inp.max_acceleration = list(limits.acceleration)
        self._inp.max_jerk = list(limits.jerk)

    def move_to(
        self, target: Sequence[float], limits: KinematicLimits, straight: bool = False
    ) -> None:
        """Start a state-to-state motion to ``target`` at rest.

        Every DoF arrives at the same time (Ruckig's time synchronization); ``straight`` also
        keeps them in phase (phase synchronization), so that a motion from rest to rest runs
        along the straight line between the two joint positions: the tilted approach of a
        6-DoF primitive along its finger axis.
        """
        target = list(map(float, target))
        if np.allclose(target, self._inp.current_position, rtol=0.0, atol=1e-9):
            self.hold(target)
            return
        self._set_limits(limits)
        self._inp.control_interface = ControlInterface.Position
        self._inp.synchronization = Synchronization.Phase if straight else Synchronization.Time
        self._inp.target_position = target
        self._inp.target_velocity = [0.0] * self.dofs
        self._inp.target_acceleration = [0.0] * self.dofs
        self._active = True

    def brake(self, limits: KinematicLimits) -> None:
        """Switch to the velocity interface and come to rest as fast as the limits allow."""
        self._set_limits(limits)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.target_velocity = [0.0] * self.dofs
        self._inp.target_acceleration = [0.0] * self.dofs
        self._active = True

    def hold(self, position: Sequence[float]) -> None:
        """Stop any motion and command ``position`` at rest (e.g. after a collision)."""
        self._inp.current_position = list(map(float, position))
        self._inp.current_velocity = [0.0] * self.dofs
        self._inp.current_acceleration = [0.0] * self.dofs
        self._active = False

    def step(self) -> bool:
        """Advance the commanded state by one cycle. Returns True once the motion is done."""
        if not self._active:
            return True
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f"Ruckig failed with {result} for input {self._inp}")
        self._out.pass_to_input(self._inp)
        if result == Result.Finished:
            # Snap to rest: round-off velocities of ~1e-14 make Ruckig's next start fail.
            position = (
                self._inp.target_position
                if self._inp.control_interface == ControlInterface.Position
                else self._inp.current_position
            )
            self.hold(position)
            return True
        return False


def _frozen(value):
    """A per-DoF list of Ruckig's input as a tuple of floats; anything else unchanged."""
    return tuple(map(float, value)) if isinstance(value, list) else value
