"""Planar first: the lateral completion that tilts a grasp only where its planar hand collides.

Not in the thesis. Section 5.2 completes every grasp of the planar network with the lateral
angles of the controller ``C_bc`` (:class:`pipeline.adaptive.LateralAdapter`). On this cell
that adaptation costs grasps the planar pose would have made: the planar chain's network
grasped 95.2 % of 5 of 20 and 85.5 % of 20 of 30 on the 6-DoF cell with planar poses, 84.0 and
67.6 % adapted (the same trials, the model-based check on; docs/results.md, *What the
adaptation costs*). So this completion keeps the planar pose wherever the hand clears the
depth image (:func:`pipeline.collision_check.collides`), tilts it to the least lateral angles
that clear it where it does not (:func:`pipeline.collision_check.clear_tilt`: a grasp at a
wall or in a corner), and falls back to 5.2.2's adapted angles where no tilt clears. The
network trained on its grasps learns the reward of that completion, as 5.2.4's network learns
the reward of the adapted grasp.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pipeline.adaptive import LateralAdapter, LateralAngles
from pipeline.collision_check import clear_tilt, collides
from pipeline.geometry import OrthographicCamera, Pose


@dataclass(frozen=True)
class PlanarFirstAdapter(LateralAdapter):
    """A :class:`~pipeline.adaptive.LateralAdapter` that keeps a grasp planar while its hand
    clears the scene (the module docstring). The returned angles keep the controller's model
    angles and free intervals (``b_model``, ``c_model``, ``b_free``, ``c_free``) and report the
    executed ``b, c``."""

    def adapt(
        self, depth: np.ndarray, camera: OrthographicCamera, pose: Pose, width_m: float
    ) -> tuple[Pose, LateralAngles]:
        """``pose`` (planar, bin frame) completed for jaws at ``width_m`` on the depth image
        (H, W) float32 metres of ``camera`` (NaN = no depth): planar where the hand clears the
        image, else the least clearing tilt, else the adapted grasp of 5.2.2."""
        adapted, angles = super().adapt(depth, camera, pose, width_m)
        planar = Pose(pose.x, pose.y, pose.z, pose.a)
        if not collides(depth, camera, planar, width_m, self.gripper):
            return planar, replace(angles, b=0.0, c=0.0)
        tilted = clear_tilt(depth, camera, planar, width_m, self.gripper)
        if tilted is not None:
            return tilted, replace(angles, b=tilted.b, c=tilted.c)
        return adapted, angles


LATERAL_COMPLETIONS = {"adapted": LateralAdapter, "planar_first": PlanarFirstAdapter}
"""How a 6-DoF cell completes a planar grasp with its lateral angles, by name: ``adapted``
(section 5.2.2 as built, the default) or ``planar_first`` (this module)."""
