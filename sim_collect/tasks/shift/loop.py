"""The self-supervised shifting loop of one shard (thesis section 5.4.1), recorded to MCAP.

Each episode puts a random number of the shard's objects (1 to ``num_objects``: the thesis
started with one object and added more over time) into the first bin in positions where many
cannot be grasped directly (:meth:`Cell.arrange_objects`: against walls, in corners, packed
together), parks the others, and shifts ``shifts_per_episode`` times; the images before and
after every shift are logged, the reward of eq. 5.10 is derived offline from them
(``stages/label_shift``). Objects that leave the workspace are arranged anew; an attempt
with a physics instability is flagged and ends the episode. Every message's time is
simulated time, so the same config and seed give the same log.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.loop import (
    ShardSpec,
    ShardSummary,
    finish_shard,
    record_outcome,
    shard_objects,
    shard_recorder,
)
from sim_collect.policies import make_policy
from sim_collect.primitives import shift
from sim_collect.scene import SCENES

TASK = "pre_grasping"
SHIFT_SCENE = SCENES[0]


def _start_episode(cell: Cell, rng: np.random.Generator) -> list[int]:
    """Arrange 1..N random objects in the shift bin, park the rest; returns the active ids."""
    total = len(cell.objects)
    count = int(rng.integers(1, total + 1))
    active = sorted(int(i) for i in rng.choice(total, size=count, replace=False))
    cell.park_objects([i for i in range(total) if i not in active])
    cell.arrange_objects(active, SHIFT_SCENE, rng)
    return active


def run_shift_shard(
    config: CellConfig,
    shard: ShardSpec,
    progress: Callable[[int], None] | None = None,
) -> ShardSummary:
    """Run ``shard.attempts`` shifts and write them to ``shard.path`` (atomically)."""
    wall_start = time.perf_counter()
    objects, rng = shard_objects(config, shard)
    policy = make_policy(
        shard.policy, config.grasp_widths_m, task="shift", **shard.policy_options()
    )
    cell = Cell(config, objects)
    summary = ShardSummary(index=shard.index, path=str(shard.path))
    scene_xml = cell.spec.to_xml().encode()
    scene = SHIFT_SCENE
    with shard_recorder(config, shard, cell, objects, TASK, scene_xml) as rec:
        episode, shifts_in_episode = 0, 0
        active = _start_episode(cell, rng)
        rec.episode(episode, scene, "start", None)
        observation = rec.observe(scene)
        for action_id in range(shard.attempts):
            if shifts_in_episode >= config.shifts_per_episode:
                rec.episode(episode, scene, "end", "episode_complete")
                episode, shifts_in_episode = episode + 1, 0
                active = _start_episode(cell, rng)
                rec.episode(episode, scene, "start", None)
                observation = rec.observe(scene)
            action = policy.select(observation, rng)
            rec.action(action_id, episode, scene, action, observation.time_ns)
            health = cell.instability_count(), cell.time_s
            direction = action.primitive.removeprefix("shift_")
            result = shift(cell, scene, action.pose, direction)
            observation, unstable = record_outcome(
                rec,
                summary,
                action_id,
                scene,
                result,
                health,
                rng,
                lambda lost: cell.arrange_objects(lost, scene, rng),
                active,
            )
            # An unstable attempt dropped every object anew: start over with a new episode.
            shifts_in_episode = config.shifts_per_episode if unstable else shifts_in_episode + 1
            summary.attempts += 1
            summary.shifts += 1
            if progress is not None:
                progress(1)
        rec.end_shard(episode, scene, summary)
    return finish_shard(cell, shard, summary, wall_start)
