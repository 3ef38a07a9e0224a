"""The self-supervised pick-and-place loop of one shard (thesis section 6.6), to MCAP.

Two bins: the cell grasps out of the *grasp scene* and, after a successful grasp, places the
object into the other bin, the *place scene*; the object stays in the hand in between
(:func:`~sim_collect.primitives.grasp` with ``release=False``, then
:func:`~sim_collect.primitives.place`). Grasp and place turn the hand to their angles exactly
(``exact_yaw``), so the object turns by the place angle minus the grasp angle, the rotation
between the logged grasp and place windows. When the grasp scene is empty, or after
``switch_after_failures`` consecutive failed grasps, the bins swap roles and a new episode
starts, so every episode is a run of places into one scene and later places of the episode
provide *further hindsight* (section 6.4, Fig. 6.3).

Per attempt the log has (section 6.3, Fig. 6.2):

1. the grasp scene before (``s_grasp``) and the place scene before (``s_place``), both taken
   before the grasp; the place scene does not change while the object is carried above it;
2. the grasp action and its result, with the grasp scene after;
3. after a successful grasp, the place action (``grasp_action_id`` names the grasp) and its
   result, with the place scene after (``s_{t+1;place}``, the *place result*).

Goals (section 6.6): each place names a goal image (``goal_image_time_ns``) drawn from the
shard's *goal database*, the place results of the same scene logged so far in earlier
episodes, so the goal is an earlier image on the scene's own topics. The ``model`` policy
places towards it; the random policies log it for the "goal" negatives of the labels.

Deviation: the thesis starts with single objects and raises their number over time (a
curriculum); here every episode starts with the shard's ``num_objects`` objects.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from pipeline import messages as msg
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.loop import (
    ShardSpec,
    ShardSummary,
    finish_shard,
    other_bin,
    record_outcome,
    shard_objects,
    shard_recorder,
)
from sim_collect.policies import Observation
from sim_collect.primitives import grasp, place
from sim_collect.scene import SCENES
from sim_collect.tasks.place.policies import PLACE_POLICIES

TASK = "pick_and_place"
GOAL_DATABASE_SIZE = 64
"""Place results kept per scene as goals (the newest; older ones are forgotten)."""


class GoalDatabase:
    """Earlier place results per scene, to draw goals from (section 6.6)."""

    def __init__(self, size: int = GOAL_DATABASE_SIZE) -> None:
        self.size = size
        self.goals: dict[str, list[Observation]] = {scene: [] for scene in SCENES}
        self.pending: dict[str, list[Observation]] = {scene: [] for scene in SCENES}

    def add(self, observation: Observation) -> None:
        """A place result of the current episode: a goal from the next episode on."""
        self.pending[observation.scene].append(observation)

    def end_episode(self) -> None:
        for scene, new in self.pending.items():
            self.goals[scene] = (self.goals[scene] + new)[-self.size :]
            new.clear()

    def draw(self, scene: str, rng: np.random.Generator) -> Observation | None:
        goals = self.goals[scene]
        return goals[int(rng.integers(len(goals)))] if goals else None


def _start(cell: Cell, scene: str, rng: np.random.Generator) -> None:
    """Drop every object into the grasp scene if it is empty (a fresh shard)."""
    if not cell.objects_in(scene) and not cell.objects_in(other_bin(scene)):
        cell.drop_objects(range(len(cell.objects)), scene, rng)


def run_place_shard(
    config: CellConfig,
    shard: ShardSpec,
    progress: Callable[[int], None] | None = None,
) -> ShardSummary:
    """Run ``shard.attempts`` pick-and-place attempts, write them to ``shard.path`` (atomic).

    An attempt is one grasp and, if it succeeded, one place; ``summary.successes`` counts
    the successful grasps and ``summary.places`` the places.
    """
    wall_start = time.perf_counter()
    objects, rng = shard_objects(config, shard)
    if shard.policy not in PLACE_POLICIES:
        known = ", ".join(sorted(PLACE_POLICIES))
        raise ValueError(f"unknown place policy {shard.policy!r}; known: {known}")
    policy = PLACE_POLICIES[shard.policy](config.grasp_widths_m, **shard.policy_options())
    cell = Cell(config, objects)
    summary = ShardSummary(index=shard.index, path=str(shard.path))
    scene_xml = cell.spec.to_xml().encode()
    grasp_scene = SCENES[0]
    everything = range(len(objects))
    _start(cell, grasp_scene, rng)
    goals = GoalDatabase()
    with shard_recorder(config, shard, cell, objects, TASK, scene_xml) as rec:
        episode, failures, action_id = 0, 0, 0
        rec.episode(episode, grasp_scene, "start", None)
        grasp_obs = rec.observe(grasp_scene)
        place_obs = rec.observe(other_bin(grasp_scene))
        for _ in range(shard.attempts):
            reason = None
            if not cell.objects_in(grasp_scene):
                reason = "bin_empty"
            elif failures >= config.switch_after_failures:
                reason = "consecutive_failures"
            if reason is not None:
                rec.episode(episode, grasp_scene, "end", reason)
                goals.end_episode()
                grasp_scene, episode, failures = other_bin(grasp_scene), episode + 1, 0
                rec.episode(episode, grasp_scene, "start", None)
                grasp_obs = rec.observe(grasp_scene)
                place_obs = rec.observe(other_bin(grasp_scene))
            place_scene = other_bin(grasp_scene)
            goal = goals.draw(place_scene, rng)
            grasp_action, place_action = policy.select(grasp_obs, place_obs, goal, rng)

            grasp_id = action_id
            rec.action(grasp_id, episode, grasp_scene, grasp_action, grasp_obs.time_ns)
            health = cell.instability_count(), cell.time_s
            width = grasp_action.gripper_width_m
            result = grasp(
                cell,
                grasp_scene,
                grasp_action.pose,
                width,
                place_scene,
                release=False,
                exact_yaw=True,
            )
            grasp_obs, unstable = record_outcome(
                rec,
                summary,
                grasp_id,
                grasp_scene,
                result,
                health,
                rng,
                lambda lost: cell.drop_objects(lost, grasp_scene, rng),  # noqa: B023
                everything,
            )
            action_id += 1
            summary.attempts += 1
            success = result.grasp_success and not unstable
            summary.successes += int(success)
            failures = 0 if success else failures + 1
            if not success:
                # A failed grasp may drop its object anywhere (and an unstable one drops every
                # object anew): the place scene is imaged again.
                place_obs = rec.observe(place_scene)
            else:
                place_id = action_id
                rec.action(
                    place_id,
                    episode,
                    place_scene,
                    place_action,
                    place_obs.time_ns,
                    grasp_action_id=grasp_id,
                    goal_image_time_ns=None if goal is None else goal.time_ns,
                )
                health = cell.instability_count(), cell.time_s
                outcome = place(cell, place_scene, place_action.pose)
                place_obs, unstable = record_outcome(
                    rec,
                    summary,
                    place_id,
                    place_scene,
                    outcome,
                    health,
                    rng,
                    lambda lost: cell.drop_objects(lost, grasp_scene, rng),  # noqa: B023
                    everything,
                )
                action_id += 1
                summary.places += 1
                if unstable or msg.FLAG_OBJECTS_RESET in outcome.flags:
                    grasp_obs = rec.observe(grasp_scene)  # objects were dropped there anew
                if not unstable:
                    goals.add(place_obs)
            if progress is not None:
                progress(1)
        rec.end_shard(episode, grasp_scene, summary)
    return finish_shard(cell, shard, summary, wall_start)
