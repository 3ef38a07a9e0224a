"""What the lateral adaptation of 6-DoF grasping (thesis 5.2) does to a planar model's grasps.

Runs a planar grasp model in closed loop on the 6-DoF cell (``lateral_hinges``) with its
selected grasps completed in six ways, on the same trials: planar (the baseline: b = c = 0),
the default adapter of ``pipeline.adaptive`` (b, gamma off), and with 5.2.2's gamma on
(``gamma_weight`` 1): b only, c only, both, and both without the fingertip lift. Prints each
grasp rate beside the planar one.

    MUJOCO_GL=egl python benchmarks/lateral_ablation.py --model data/models/grasp
        [--scenario primitives/5_of_20] [--trials 6]
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass
from pathlib import Path

from pipeline.adaptive import LateralAdapter, LateralConfig, fingertip_drop
from pipeline.controller import GraspController
from pipeline.geometry import Pose

THESIS_GAMMA = LateralConfig(gamma_weight=1.0)
"""The lateral controller with 5.2.2's gamma, for the modes that turn c."""
MODES = ("planar", "default", "b", "c", "both", "both_without_lift")


@dataclass(frozen=True)
class PartialAdapter(LateralAdapter):
    """The lateral adapter with some of its parts switched off (``mode`` of :data:`MODES`)."""

    mode: str = "both"

    def adapt(self, depth, camera, pose, width_m):
        _, angles = super().adapt(depth, camera, pose, width_m)
        b = angles.b if self.mode in ("b", "both", "both_without_lift") else 0.0
        c = angles.c if self.mode in ("c", "both", "both_without_lift") else 0.0
        lift = (
            0.0 if self.mode == "both_without_lift" else fingertip_drop(self.gripper, width_m, b, c)
        )
        return Pose(pose.x, pose.y, pose.z + lift, pose.a, b, c), angles


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="a planar grasp model folder")
    parser.add_argument("--scenario", default="primitives/5_of_20", help="the trials' scenario")
    parser.add_argument("--trials", type=int, default=6, help="trials per mode (same seeds)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim_collect.config import CellConfig  # the simulator only for the trials
    from sim_collect.evaluate import Scenario, evaluate_scenario
    from sim_collect.scene import gripper_model

    cell = CellConfig(lateral_hinges=True)
    controller = GraspController.from_folder(args.model)
    scenario = Scenario.parse(args.scenario)
    rates = {}
    for mode in MODES:
        gripper = gripper_model(cell)
        if mode == "planar":
            controller.lateral = None
        elif mode == "default":
            controller.lateral = LateralAdapter(gripper)
        else:
            controller.lateral = PartialAdapter(gripper, THESIS_GAMMA, mode=mode)
        result = evaluate_scenario(controller, cell, scenario, args.trials, args.seed)
        rates[mode] = result.grasp_rate
        print(
            f"{mode:<18} {100 * result.grasp_rate:5.1f} % of {result.attempts} attempts"
            f"  ({100 * (result.grasp_rate - rates['planar']):+.1f} points against planar)"
        )


if __name__ == "__main__":
    main()
