"""The self-supervised loop of one shard (thesis sections 4.1 and 5.1.3), recorded to MCAP.

The cell grasps out of one bin into the other. It switches bins when the current one has no
objects left or after ``switch_after_failures`` consecutive failures (with
``arrange_objects`` it then arranges the new bin's objects in hard positions, section 5.4.3),
puts objects that left the workspace back into the current bin, and flags an attempt during
which MuJoCo reported an instability (then it drops every object anew) so that no bad data
is used. Each stretch of attempts in one bin is an *episode*.

Every message's time is simulated time, so the same config and seed give the same log.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

from pipeline import messages as msg
from pipeline.provenance import code_revision
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.objects import ObjectSpec, sample_objects
from sim_collect.policies import (
    Action,
    Observation,
    collision_check_options,
    lateral_options,
    make_policy,
)
from sim_collect.primitives import PrimitiveResult, grasp
from sim_collect.scene import SCENES, object_body_name

CAMERA_OPTICAL_QUAT = (0.0, 1.0, 0.0, 0.0)
"""A top-down camera's optical frame (z forward, y down) is the world rotated by pi about x."""
TASK = "bin_picking"
LOG_CHUNK_BYTES = 1024 * 1024
"""Chunk size of the shard logs: a killed run loses at most this much of its end (about 30
attempts); smaller chunks compress worse (256 KiB: 48 MB per 1000 attempts, 1 MiB: 30 MB)."""


@dataclass(frozen=True)
class ShardSpec:
    """One shard: a number of attempts with its own seed, written to one MCAP file."""

    index: int
    attempts: int
    seed: int
    path: Path
    policy: str = "random"
    round: int = 0
    """Self-supervised round the shard belongs to (stored in the log's run metadata)."""
    chunk_bytes: int = LOG_CHUNK_BYTES
    """MCAP chunk size of the log."""
    model_dir: Path | None = None
    """Model folder of the ``"model"`` policy."""
    strategy: str | None = None
    """Selection strategy spec of the ``"model"`` policy (:mod:`pipeline.selection`)."""
    task: str = "grasp"
    """``"grasp"``: the bin-picking loop of this module; ``"shift"``: the shifting loop of
    :mod:`sim_collect.tasks.shift.loop` (section 5.4.1); ``"semantic"``: bin picking with object
    images (:mod:`sim_collect.tasks.semantic.loop`, section 5.5.3)."""
    controller_url: str | None = None
    """The controller service a model policy (every task's ``"model"``, the place task's
    ``"grasp_model"``) calls instead of loading ``model_dir`` (:mod:`pipeline.serve`)."""
    action_noise: float | None = None
    """epsilon_a of eq. 5.8 for an actor-critic ``"model"`` (section 5.3.2; None: none)."""
    collision_check: bool = False
    """The grasp task's ``"model"`` policy rules out grasps the model-based check predicts
    to collide (section 5.3.3; :func:`sim_collect.policies.collision_check_options`)."""
    lateral: str = "adapted"
    """How a 6-DoF cell's grasp policy completes its planar grasps with lateral angles (a key
    of :data:`pipeline.planar_first.LATERAL_COMPLETIONS`;
    :func:`sim_collect.policies.lateral_options`)."""

    def policy_options(self) -> dict:
        """The keyword arguments of :func:`make_policy` beyond the policy name and widths."""
        options = {
            "model_dir": self.model_dir,
            "strategy": self.strategy,
            "controller_url": self.controller_url,
            "action_noise": self.action_noise,
        }
        return {k: v for k, v in options.items() if v is not None}


@dataclass
class ShardSummary:
    """What a shard did; times in seconds, ``sim_time_s`` simulated, ``wall_time_s`` real."""

    index: int
    path: str
    attempts: int = 0
    successes: int = 0
    shifts: int = 0
    places: int = 0
    flagged_unstable: int = 0
    objects_reset: int = 0
    episodes: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    max_penetration_m: float = 0.0
    max_held_slip_m: float = 0.0
    log_bytes: int = 0


def grasp_policy_options(config: CellConfig, shard: ShardSpec) -> dict:
    """The keyword arguments of a grasp shard's policy on ``config``'s cell: the shard's own
    (:meth:`ShardSpec.policy_options`), the lateral adapter of a 6-DoF cell and the model-based
    collision check. ValueError for a task or policy that has neither form."""
    options = shard.policy_options() | lateral_options(
        config, shard.task, shard.policy, shard.lateral
    )
    return options | collision_check_options(
        config, shard.task, shard.policy, shard.collision_check
    )


MAX_OBJECT_DRAWS = 100
"""Draws of a shard's objects before it gives up finding a set that fits the bin. A count
that :func:`sim_collect.collect.validate` accepts fits on average (its mean volume fits), so
about half of all draws or more fit."""


def shard_objects(config: CellConfig, shard: ShardSpec) -> tuple[list[ObjectSpec], object]:
    """The objects of a shard and the shard's generator (seeded by ``[seed, shard index]``).

    A draw whose solid volume fills more than ``config.max_fill_fraction`` of the bin is
    replaced by the generator's next draw, so the objects still depend only on the seed and
    the shard index. ValueError if :data:`MAX_OBJECT_DRAWS` draws all overfill it.
    """
    rng = np.random.default_rng([shard.seed, shard.index])
    capacity_m3 = config.max_fill_fraction * config.bin.volume_m3
    for _ in range(MAX_OBJECT_DRAWS):
        objects = sample_objects(config.object_set, config.num_objects, rng)
        if sum(o.volume_m3 for o in objects) <= capacity_m3:
            return objects, rng
    raise ValueError(
        f"no draw of {config.num_objects} {config.object_set} objects for shard {shard.index} "
        f"in {MAX_OBJECT_DRAWS} fits {config.max_fill_fraction:.0%} of the bin"
    )


def _versions() -> dict[str, str]:
    names = ("mujoco", "ruckig", "mcap", "numpy", "primitive-manipulation")
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


class ShardRecorder:
    """Writes the cell's observations, actions and results of one shard to a :class:`LogWriter`."""

    def __init__(
        self,
        log: msg.LogWriter,
        cell: Cell,
        objects: list[ObjectSpec],
        task: str = TASK,
        scenes: tuple[str, ...] = SCENES,
    ) -> None:
        self.log = log
        self.cell = cell
        self.objects = objects
        self.task = task
        self.scenes = scenes
        """The scenes whose cameras the log has (the bins; semantic grasping adds
        ``OBJECT_SCENE``)."""
        self._acting: dict[int, tuple[str, Action]] = {}
        """Scene and action of each logged action until its result (its scene update)."""

    def write_static(self) -> None:
        for scene in self.scenes:
            camera = self.cell.camera_of(scene)
            self.log.write_calibration(scene, 0, camera, f"camera_{scene}")

    def _transforms(self) -> list:
        cell = self.cell
        tfs = []
        for scene in self.scenes:
            origin = cell.layout.bin_origin(scene)
            tfs.append(("world", scene, tuple(origin), (1.0, 0.0, 0.0, 0.0)))
            camera_pos = (origin[0], origin[1], origin[2] + cell.camera_of(scene).height_m)
            tfs.append(("world", f"camera_{scene}", camera_pos, CAMERA_OPTICAL_QUAT))
        gripper = cell.world_pose()
        tfs.append(("world", "gripper", (gripper.x, gripper.y, gripper.z), gripper.quaternion()))
        return tfs

    def _ground_truth(self, event: str, action_id: int | None, held: list[int]) -> dict:
        scenes = self.cell.scene_of_objects()
        positions = self.cell.object_positions()
        quats = self.cell.object_quaternions()
        objects = [
            {
                "id": i,
                "name": object_body_name(i),
                "object_set": obj.object_set,
                "shape": obj.shape,
                "object_class": obj.object_class,
                "scene": scenes[i],
                "position": [float(v) for v in positions[i]],
                "quaternion": [float(v) for v in quats[i]],
            }
            for i, obj in enumerate(self.objects)
        ]
        return {"event": event, "action_id": action_id, "held_object_ids": held, "objects": objects}

    def observe(self, scene: str) -> Observation:
        """Render both images of a scene, log them with transforms and ground truth."""
        cell = self.cell
        t = cell.time_ns
        depth, color = cell.render(scene, color=cell.config.render_color)
        camera = cell.camera_of(scene)
        self.log.write_depth(scene, t, depth, f"camera_{scene}")
        if color is not None:
            self.log.write_color(scene, t, color, f"camera_{scene}")
        self.log.write_point_cloud(scene, t, depth, color, camera)
        self.log.write_transforms(t, self._transforms())
        self.log.write_json(msg.GROUND_TRUTH_TOPIC, t, self._ground_truth("observation", None, []))
        return Observation(scene, depth, color, camera, cell.config.bin, t, cell)

    def action(
        self,
        action_id: int,
        episode: int,
        scene: str,
        a: Action,
        image_t: int,
        **place: int | None,
    ) -> None:
        """Log an action; ``place`` holds a place's ``grasp_action_id`` and
        ``goal_image_time_ns`` (pick-and-place, format 1.2)."""
        self._acting[action_id] = (scene, a)
        self.log.write_json(
            msg.ACTION_TOPIC,
            self.cell.time_ns,
            place
            | {
                "action_id": action_id,
                "episode_index": episode,
                "scene": scene,
                "primitive": a.primitive,
                "primitive_index": a.primitive_index,
                "pose": a.pose.to_dict(),
                "pixel": {"u": a.pixel[0], "v": a.pixel[1]},
                "rotation_index": a.rotation_index,
                "gripper_width_m": a.gripper_width_m,
                "policy": a.policy,
                "estimated_reward": a.estimated_reward,
                "model_id": a.model_id,
                "image_time_ns": image_t,
            },
        )

    def result(self, action_id: int, r: PrimitiveResult, after_t: int | None) -> None:
        t = self.cell.time_ns
        self.log.write_json(
            msg.GRIPPER_TOPIC,
            t,
            {
                "width_m": r.final_gripper_width_m,
                "force_n": self.cell.wrist_force_magnitude(),
                "pose": self.cell.world_pose().to_dict(),
                "phase": "after_action",
            },
        )
        self.log.write_json(
            msg.RESULT_TOPIC,
            t,
            {
                "action_id": action_id,
                "reward": r.reward,
                "grasp_success": r.grasp_success,
                "collision": r.collision,
                "final_gripper_width_m": r.final_gripper_width_m,
                "durations_s": r.durations_s,
                "duration_s": r.duration_s,
                "image_time_ns": after_t,
                "object_image_time_ns": r.object_image_time_ns,
                "executed_pose": None if r.executed_pose is None else r.executed_pose.to_dict(),
                "flags": r.flags,
            },
        )
        self.log.write_json(
            msg.GROUND_TRUTH_TOPIC, t, self._ground_truth("result", action_id, r.held_object_ids)
        )
        scene, a = self._acting.pop(action_id)
        success = r.grasp_success if a.primitive.startswith("grasp") else r.reward >= 0.5
        pose = a.pose if r.executed_pose is None else r.executed_pose
        self.log.write_action_scene(
            scene, t, action_id, a.primitive, pose, a.gripper_width_m, success, r.reward
        )

    def end_shard(self, episode: int, scene: str, summary: ShardSummary) -> None:
        """Log the end of the shard's last episode and note the episodes and simulated time."""
        self.episode(episode, scene, "end", "shard_complete")
        summary.episodes = episode + 1
        summary.sim_time_s = self.cell.time_s

    def episode(self, episode: int, scene: str, event: str, reason: str | None) -> None:
        self.log.write_json(
            msg.EPISODE_TOPIC,
            self.cell.time_ns,
            {
                "episode_index": episode,
                "task": self.task,
                "scene": scene,
                "event": event,
                "goal_image_time_ns": None,
                "reason": reason,
            },
        )


def other_bin(scene: str) -> str:
    """The bin that is not ``scene``: where the loop files what it grasps."""
    return SCENES[1] if scene == SCENES[0] else SCENES[0]


def shard_metadata(config: CellConfig, shard: ShardSpec) -> dict:
    """MCAP metadata of a shard: the cell config, the run (seed, round, policy) and versions."""
    return {
        "cell_config": {"json": json.dumps(config.to_dict(), sort_keys=True)},
        "run": {
            "seed": str(shard.seed),
            "shard_index": str(shard.index),
            "round": str(shard.round),
            "attempts": str(shard.attempts),
            "task": shard.task,
            "policy": shard.policy,
            **{k: str(v) for k, v in shard.policy_options().items()},
            **({"collision_check": "true"} if shard.collision_check else {}),
            **({"lateral": shard.lateral} if shard.lateral != "adapted" else {}),
            "object_set": config.object_set,
            "code_revision": code_revision(),
        },
        "versions": _versions(),
    }


@contextmanager
def shard_recorder(
    config: CellConfig,
    shard: ShardSpec,
    cell: Cell,
    objects: list[ObjectSpec],
    task: str,
    scene_xml: bytes,
    scenes: tuple[str, ...] = SCENES,
) -> Iterator[ShardRecorder]:
    """The log of one shard (written atomically to ``shard.path``: its metadata, ``scene_xml``
    attached as ``scene.xml``) and its recorder of ``task``, the static messages written."""
    attachments = [("scene.xml", "application/xml", scene_xml)]
    with msg.LogWriter(
        shard.path,
        metadata=shard_metadata(config, shard),
        attachments=attachments,
        chunk_size=shard.chunk_bytes,
    ) as log:
        rec = ShardRecorder(log, cell, objects, task=task, scenes=scenes)
        rec.write_static()
        yield rec


def record_outcome(
    rec: ShardRecorder,
    summary: ShardSummary,
    action_id: int,
    scene: str,
    result: PrimitiveResult,
    health: tuple[int, float],
    rng: np.random.Generator,
    put_back: Callable[[list[int]], None],
    active: range | list[int],
) -> tuple[Observation, bool]:
    """Check the attempt's physics, put lost objects back, observe and log the result.

    ``health`` is (instability count, simulated time) before the action. MuJoCo resets
    unstable data silently: a changed counter or a clock that went back flags the attempt
    (its reward is voided, every object dropped anew, no after-image logged). Objects of
    ``active`` that left the workspace are flagged and handed to ``put_back``. Returns the
    next observation and whether the attempt was flagged unstable.
    """
    cell = rec.cell
    summary.max_penetration_m = max(summary.max_penetration_m, cell.max_penetration_m())
    if result.held_slip_m is not None:
        summary.max_held_slip_m = max(summary.max_held_slip_m, result.held_slip_m)
    warnings_before, time_before = health
    if cell.instability_count() != warnings_before or cell.time_s < time_before:
        result.flags.append(msg.FLAG_UNSTABLE)
        result.reward, result.grasp_success = 0.0, False
        summary.flagged_unstable += 1
        cell.recover(time_before + result.duration_s, scene, rng)
        rec.result(action_id, result, None)
        return rec.observe(scene), True
    scenes = cell.scene_of_objects()
    lost = [i for i in active if scenes[i] is None]
    if lost:
        result.flags.append(msg.FLAG_OBJECTS_RESET)
        summary.objects_reset += len(lost)
        put_back(lost)
    observation = rec.observe(scene)
    rec.result(action_id, result, observation.time_ns)
    return observation, False


def _fill(cell: Cell, scene: str, rng: np.random.Generator) -> None:
    """Start an episode in ``scene``: drop every object into it if it is empty; with
    ``arrange_objects``, arrange the objects it holds (or all of them) in hard positions."""
    present = cell.objects_in(scene)
    if cell.config.arrange_objects:
        cell.arrange_objects(present or range(len(cell.objects)), scene, rng)
    elif not present:
        cell.drop_objects(range(len(cell.objects)), scene, rng)


Execute = Callable[[ShardRecorder, str, Action], PrimitiveResult]
"""Runs one grasp attempt of the loop: (recorder, scene, chosen action) -> result."""


def grasp_into_other_bin(rec: ShardRecorder, scene: str, action: Action) -> PrimitiveResult:
    """The bin-picking attempt of section 5.1.3: grasp, and drop into the other bin."""
    return grasp(rec.cell, scene, action.pose, action.gripper_width_m, other_bin(scene))


def run_shard(
    config: CellConfig,
    shard: ShardSpec,
    progress: Callable[[int], None] | None = None,
    execute: Execute = grasp_into_other_bin,
    task: str = TASK,
    scenes: tuple[str, ...] = SCENES,
) -> ShardSummary:
    """Run ``shard.attempts`` grasp attempts and write them to ``shard.path`` (atomically).

    ``execute`` carries out each attempt (default: grasp into the other bin); ``task`` is the
    log's task and ``scenes`` the cameras it records.
    """
    wall_start = time.perf_counter()
    objects, rng = shard_objects(config, shard)
    policy = make_policy(shard.policy, config.grasp_widths_m, **grasp_policy_options(config, shard))
    cell = Cell(config, objects)
    summary = ShardSummary(index=shard.index, path=str(shard.path))
    scene_xml = cell.spec.to_xml().encode()
    scene = SCENES[0]
    all_objects = range(len(objects))
    _fill(cell, scene, rng)
    with shard_recorder(config, shard, cell, objects, task, scene_xml, scenes) as rec:
        episode, failures = 0, 0
        rec.episode(episode, scene, "start", None)
        observation = rec.observe(scene)
        for action_id in range(shard.attempts):
            reason = None
            if not cell.objects_in(scene):
                reason = "bin_empty"
            elif failures >= config.switch_after_failures:
                reason = "consecutive_failures"
            if reason is not None:
                rec.episode(episode, scene, "end", reason)
                scene, episode, failures = other_bin(scene), episode + 1, 0
                _fill(cell, scene, rng)
                rec.episode(episode, scene, "start", None)
                observation = rec.observe(scene)
            action = policy.select(observation, rng)
            rec.action(action_id, episode, scene, action, observation.time_ns)
            health = cell.instability_count(), cell.time_s
            result = execute(rec, scene, action)
            observation, _ = record_outcome(
                rec,
                summary,
                action_id,
                scene,
                result,
                health,
                rng,
                lambda lost: cell.drop_objects(lost, scene, rng),  # noqa: B023 (called at once)
                all_objects,
            )
            summary.attempts += 1
            summary.successes += int(result.grasp_success)
            failures = 0 if result.grasp_success else failures + 1
            if progress is not None:
                progress(1)
        rec.end_shard(episode, scene, summary)
    return finish_shard(cell, shard, summary, wall_start)


def finish_shard(
    cell: Cell, shard: ShardSpec, summary: ShardSummary, wall_start: float
) -> ShardSummary:
    """Close the shard's cell and complete ``summary`` with the size of the closed log and the
    wall time since ``wall_start`` (:func:`time.perf_counter`)."""
    cell.close()
    summary.log_bytes = shard.path.stat().st_size
    summary.wall_time_s = time.perf_counter() - wall_start
    return summary
