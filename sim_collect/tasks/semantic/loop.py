"""The self-supervised semantic grasping loop of one shard (thesis section 5.5.3), to MCAP.

Bin picking as in :mod:`sim_collect.loop` (grasp out of one bin, switch bins when it is empty
or after ``switch_after_failures`` failures), but a successful grasp does not drop the object
into the other bin at once. As in the thesis, the cell

1. carries the object to the object table (``OBJECT_SCENE``, a third scene beside the bins),
   moves down until the wrist feels a force, opens the gripper and lifts;
2. takes the object image (colour and depth) with the object table's fixed top-down camera
   and logs it on ``/camera/object/*``; the grasp's result carries its time
   (``object_image_time_ns``), which ties the image to the grasp it belongs to;
3. grasps the object again and drops it into the other (filing) bin.

So the loop runs without a person. Failed grasps are logged as in bin picking (their grasp
labels are reused) and have no object image. If the second grasp fails, the object is put back
into the bin like any object that left the workspace (flag ``objects_reset``) and the result
is flagged ``regrasp_failed``. The attempt's durations include setting down and grasping
again.

Deviation: the thesis grasps the object on the table "again with the previously learned
policy"; here the cell grasps it again where it let go of it (the same x, y and yaw, the
height from the object image's depth by :func:`pipeline.grasp_height.action_height`), which
needs no second inference.
"""

from __future__ import annotations

from collections.abc import Callable

from pipeline.geometry import Pose
from pipeline.grasp_height import action_height
from pipeline.object_image import OBJECT_SCENE
from sim_collect.config import CellConfig
from sim_collect.loop import ShardRecorder, ShardSpec, ShardSummary, other_bin, run_shard
from sim_collect.policies import Action
from sim_collect.primitives import PrimitiveResult, grasp, place
from sim_collect.scene import SCENES

TASK = "semantic_grasping"
SEMANTIC_SCENES = (*SCENES, OBJECT_SCENE)
FLAG_REGRASP_FAILED = "regrasp_failed"
"""Result flag: the object was imaged but the second grasp off the object table failed."""


def _add(durations: dict[str, float], prefix: str, other: dict[str, float]) -> None:
    for key, value in other.items():
        durations[f"{prefix}_{key}"] = value


def semantic_grasp(rec: ShardRecorder, scene: str, action: Action) -> PrimitiveResult:
    """One attempt of section 5.5.3: grasp; on success set down, image, grasp again, file."""
    cell = rec.cell
    filing = other_bin(scene)
    width = action.gripper_width_m
    result = grasp(cell, scene, action.pose, width, OBJECT_SCENE, release=False)
    if not result.grasp_success:
        return result
    yaw = float(cell.trajectory.position[3])
    _add(
        result.durations_s, "place", place(cell, OBJECT_SCENE, Pose(0.0, 0.0, 0.0, yaw)).durations_s
    )
    observation = rec.observe(OBJECT_SCENE)
    result.object_image_time_ns = observation.time_ns
    z = action_height(observation.depth, observation.camera, 0.0, 0.0, yaw, width)
    again = grasp(cell, OBJECT_SCENE, Pose(0.0, 0.0, z, yaw), width, filing)
    _add(result.durations_s, "regrasp", again.durations_s)
    if not again.grasp_success:
        result.flags.append(FLAG_REGRASP_FAILED)
    return result


def run_semantic_shard(
    config: CellConfig,
    shard: ShardSpec,
    progress: Callable[[int], None] | None = None,
) -> ShardSummary:
    """Run ``shard.attempts`` semantic grasp attempts, write them to ``shard.path`` (atomic)."""
    return run_shard(config, shard, progress, semantic_grasp, TASK, SEMANTIC_SCENES)
