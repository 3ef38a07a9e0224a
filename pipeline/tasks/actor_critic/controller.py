"""The 6-DoF controller of the fully convolutional actor-critic (thesis section 5.3.1, Fig. 5.15b).

:class:`ActorCriticController` runs an ``actor_critic`` model folder on the shared engines of
:class:`pipeline.controller.GraspController` (backends, evaluation plan, selection): one pass
of :class:`pipeline.networks.ActorCriticFCN` per rotated canvas gives, at every planar pose,
the actor's ``N_a`` hypotheses ``(dz, b, c)`` and the critic's rewards r_g and r_b of each
(Fig. 5.16). The reward of a hypothesis is eq. 5.7's ``w_b r_b + (1 - w_b) r_g`` at the
controller's ``bc_weight`` (by default the one the actor was trained at); each planar action
(rotation, primitive, position) is scored by its best hypothesis, so the selection strategies
of section 3.7 run unchanged on the (R, P, H', W') rewards and the heatmaps are the planar
ones. The chosen action's pose is completed with its hypothesis: z is the planar height rule's
plus ``dz`` (kept between the floor clearance and the rim), and ``b, c`` the actor's.
``action_noise`` (epsilon_a of eq. 5.8) adds the exploration noise of self-supervised
collection; it is 0 for evaluation.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline.artifacts import ArtifactError, ModelManifest, load_manifest
from pipeline.controller import Decision, GraspController, Inference, elapsed_ms
from pipeline.geometry import BinGeometry, OrthographicCamera, Pose
from pipeline.grasp_height import DEFAULT_HEIGHT_RULE, FLOOR_CLEARANCE_M
from pipeline.inference.backends import Backend
from pipeline.inference.plan import MASK_MARGIN_M, SeenImage
from pipeline.networks import ACTOR_CRITIC_NETWORK, unpack_actor_critic
from pipeline.selection import Strategy
from pipeline.tasks.actor_critic.losses import action_noise, weighted_reward


@dataclass(frozen=True)
class ActorCriticInference(Inference):
    """:class:`Inference` with the actor's hypotheses behind each planar reward."""

    actions: np.ndarray | None = None
    """(R, N_a, 3, H', W') float32: (dz m, b rad, c rad) of each hypothesis."""
    best_hypothesis: np.ndarray | None = None
    """(R, P, H', W') int: the hypothesis whose reward ``rewards`` holds."""
    hypothesis_rewards: np.ndarray | None = None
    """(R, N_a, P, H', W') float32: eq. 5.7's reward of every hypothesis."""


def is_actor_critic(folder: Path) -> bool:
    """Whether the model folder holds an actor-critic (else a planar model)."""
    return load_manifest(folder).network == ACTOR_CRITIC_NETWORK


class ActorCriticController(GraspController):
    """6-DoF grasps with an actor-critic model folder: :meth:`infer` then :meth:`select`."""

    def __init__(
        self,
        manifest: ModelManifest,
        backend: Backend,
        backend_name: str,
        mask_margin_m: float = MASK_MARGIN_M,
        height_rule: str = DEFAULT_HEIGHT_RULE,
    ) -> None:
        if manifest.network != ACTOR_CRITIC_NETWORK:
            raise ArtifactError(
                f"the actor-critic controller runs {ACTOR_CRITIC_NETWORK!r} models, not "
                f"{manifest.network!r}"
            )
        super().__init__(manifest, backend, backend_name, mask_margin_m, height_rule)
        self.num_hypotheses = int(manifest.network_args["num_hypotheses"])
        self.bc_weight = float(manifest.training.get("bc_weight", 0.0))
        """w_b of eq. 5.7 that ranks the hypotheses (default: the actor's training weight)."""
        self.action_noise = 0.0
        """epsilon_a of eq. 5.8: the scale of the exploration noise on the chosen action."""

    def infer(
        self,
        depth: np.ndarray,
        color: np.ndarray | None,
        camera: OrthographicCamera,
        bin_geometry: BinGeometry,
    ) -> ActorCriticInference:
        """Rewards (R, P, H', W') of every planar action's best hypothesis, with the
        hypotheses (see :class:`ActorCriticInference`); images as for
        :meth:`GraspController.infer`."""
        start = time.perf_counter()
        plan, outputs, timings = self._forward(depth, color, camera, bin_geometry)
        step = time.perf_counter()
        packed = torch.from_numpy(self._scatter(plan, outputs))  # (R, N_a (3 + 2P), n, n)
        actions, logits = unpack_actor_critic(packed, self.num_hypotheses)
        rewards = weighted_reward(logits, self.bc_weight, dim=2)
        best = rewards.max(dim=1)
        timings["postprocess"] = elapsed_ms(step)
        timings["total"] = elapsed_ms(start)
        return ActorCriticInference(
            best.values.numpy(),
            plan,
            timings,
            seen=SeenImage.of(depth, camera),
            actions=actions.numpy(),
            best_hypothesis=best.indices.numpy(),
            hypothesis_rewards=rewards.numpy(),
        )

    def _choose(
        self,
        inference: ActorCriticInference,
        strategy: Strategy,
        rng: np.random.Generator,
        heights: np.ndarray | None,
        camera: OrthographicCamera,
        kind: str,
        invert: bool,
    ) -> Decision:
        """The planar choice of :meth:`GraspController.select` on the best hypotheses, the
        pose completed with the chosen hypothesis (and eq. 5.8's noise, if any); the base
        class's model-based check (section 5.3.3) then tests the completed 6-DoF pose."""
        if not isinstance(inference, ActorCriticInference) or inference.actions is None:
            raise TypeError("select needs the ActorCriticInference of this controller's infer")
        if self.lateral is not None:
            raise ValueError("the actor chooses b and c: the model-based adapter does not apply")
        planar = super()._choose(inference, strategy, rng, heights, camera, kind, invert)
        return self._complete(inference, planar, rng)

    def _complete(
        self, inference: ActorCriticInference, decision: Decision, rng: np.random.Generator
    ) -> Decision:
        """The planar ``decision`` with its best hypothesis (and eq. 5.8's noise)."""
        step = time.perf_counter()
        r, (i, j), p = decision.rotation_index, decision.output_index, decision.primitive_index
        hypothesis = int(inference.best_hypothesis[r, p, i, j])
        action = inference.actions[r, hypothesis, :, i, j].astype(np.float64)
        if self.action_noise > 0:
            action = action_noise(action, self.action_noise, rng)
        dz, b, c = (float(v) for v in action)
        planar = decision.pose
        # Inside the bin: never below the floor clearance, never above the rim.
        z = min(max(planar.z + dz, FLOOR_CLEARANCE_M), inference.plan.bin_geometry.depth_m)
        timings = dict(decision.timings_ms)
        timings["actor"] = elapsed_ms(step)
        return dataclasses.replace(
            decision, pose=Pose(planar.x, planar.y, z, planar.a, b, c), timings_ms=timings
        )
