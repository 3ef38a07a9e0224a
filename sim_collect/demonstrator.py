"""SIMULATION ONLY: the scripted demonstrator that stands in for 5.3's human demonstrations.

The thesis records about 2000 successful human grasps (kinesthetic teaching or a tracked data
glove, Table 5.4) before the actor-critic's self-supervised rounds (section 5.3.2). A
simulation has no human, so :class:`DemonstratorPolicy` demonstrates instead, from what a
human sees and a real robot never knows: the objects' true poses and shapes.

For the bin in view it ranks the ground-truth oracle's planar grasps
(:func:`sim_collect.oracle.plan_grasps`, those with a pad over a wall after the others, since
a 6-DoF hand may tilt away from the wall), completes each with the lateral angles of the
model-based controller (:class:`pipeline.adaptive.LateralAdapter`, section 5.2) and, where that
fails, tries the planar pose too. The tries run from a snapshot of the cell into the other
bin, as the oracle's look-ahead does (:func:`sim_collect.oracle.look_ahead`), and the first
that succeeds is the demonstration: like a human's, a demonstration is a grasp known to work,
filed *without* the force sensor stopping its approach (5.3.3 counts such collisions as
failures; accepting them made 135 of 500 round-0 demonstrations collide, and a critic that
imitates them chose grasps whose pads landed on neighbours). With no such success in
``max_tries`` the first try is executed (logged as what it gave).

Logged with policy ``"demonstrator"``: the behaviour-cloning labels (eq. 5.6,
:mod:`pipeline.tasks.actor_critic.labels`) take its successful grasps as the demonstrated ones. It
must never stand in for a learned policy in an evaluation.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.adaptive import LateralAdapter
from pipeline.geometry import NUM_ROTATIONS
from sim_collect.oracle import GraspCandidate, look_ahead, plan_grasps
from sim_collect.policies import Action, Observation, OraclePolicy
from sim_collect.primitives import PrimitiveResult, grasp
from sim_collect.scene import SCENES

DEMONSTRATION_TRIES = 8
"""Grasps the demonstrator tries at most per attempt (adapted and planar forms counted apart)."""
DEMONSTRATOR_POLICY = "demonstrator"


def clean_success(result: PrimitiveResult) -> bool:
    """A demonstration's outcome: filed, the approach never force-stopped."""
    return result.grasp_success and not result.collision


class DemonstratorPolicy(OraclePolicy):
    """SIMULATION ONLY: successful grasps found from the ground truth, tilted where a 6-DoF
    hand allows (see the module docstring). ``lateral`` is the adapter of a 6-DoF cell (None:
    planar demonstrations)."""

    name = DEMONSTRATOR_POLICY

    def __init__(
        self,
        widths_m: tuple[float, ...],
        num_rotations: int = NUM_ROTATIONS,
        lateral: LateralAdapter | None = None,
        max_tries: int = DEMONSTRATION_TRIES,
    ) -> None:
        super().__init__(widths_m, num_rotations)
        if max_tries < 1:
            raise ValueError(f"max_tries must be >= 1, got {max_tries}")
        self.lateral = lateral
        self.max_tries = max_tries
        self.last_tries: int = 0
        """Grasps tried for the last :meth:`select`."""
        self.last_success_try: int | None = None
        """The 0-based try that succeeded (None: none did)."""

    def _variants(self, observation: Observation, candidates: tuple[GraspCandidate, ...]):
        """Each candidate adapted (6-DoF cell), then its planar form, in rank order."""
        for candidate in candidates:
            if self.lateral is not None:
                pose, _ = self.lateral.adapt(
                    observation.depth, observation.camera, candidate.pose, candidate.width_m
                )
                if not pose.is_planar:
                    yield dataclasses.replace(candidate, pose=pose)
            yield candidate

    def select(self, observation: Observation, rng: np.random.Generator) -> Action:
        cell = self._cell(observation)
        scene = observation.scene
        drop = next(s for s in SCENES if s != scene)
        plan = plan_grasps(cell, scene, observation.depth, self.num_rotations)
        variants = list(self._variants(observation, (*plan.candidates, *plan.outside_walls)))
        if not variants:
            return self._centre(observation)

        def execute(candidate: GraspCandidate) -> PrimitiveResult:
            return grasp(cell, scene, candidate.pose, candidate.width_m, drop)

        found = look_ahead(
            cell, variants, execute, self.max_tries, restore=True, succeeded=clean_success
        )
        self.last_tries, self.last_success_try = found.tries, found.success_try
        return self._action(found.candidate, observation)
