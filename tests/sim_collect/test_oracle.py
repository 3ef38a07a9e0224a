"""The ground-truth oracle in the real cell: its grasps, its look-ahead, walls and the loop."""

import subprocess
import sys
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from pipeline import messages as msg
from pipeline.geometry import Pose, wrap_gripper_angle
from sim_collect.cell import Cell
from sim_collect.config import CellConfig
from sim_collect.evaluate import OracleAttempt, Scenario, ScenarioResult
from sim_collect.loop import ShardSpec, run_shard
from sim_collect.oracle import (
    LOOKAHEAD_TRIES,
    MIN_LEAN,
    TILTED_TRIES,
    GraspCandidate,
    Oracle,
    hand_lean,
    look_ahead,
    plan_grasps,
    tilted_candidates,
)
from sim_collect.policies import Observation, make_policy
from sim_collect.primitives import grasp
from tests.sim_collect.conftest import BOX_HALF_M, box_spec

SCENE, FILING = "bin_a", "bin_b"


def cell_with_boxes(*placements, half: float = BOX_HALF_M, lateral: bool = False) -> Cell:
    """A cell with one box per (x, y, yaw) placement on the floor of ``SCENE``."""
    config = CellConfig(num_objects=len(placements), lateral_hinges=lateral)
    cell = Cell(config, [box_spec(half) for _ in placements])
    cell.set_down(range(len(placements)), SCENE, placements)
    return cell


def execute(cell: Cell):
    return lambda c: grasp(cell, SCENE, c.pose, c.width_m, FILING)


@pytest.mark.parametrize("yaw", [0.0, 0.45, 0.8, -1.1])
def test_the_oracle_turns_the_gripper_to_the_cube_and_grasps_it(yaw):
    cell = cell_with_boxes((0.02, -0.01, yaw))
    depth, _ = cell.render(SCENE, color=False)
    best = plan_grasps(cell, SCENE, depth).best
    # The jaws close on two faces: the closing direction is a face normal to within half the
    # widest gap of the rotations (+-1.484 rad leave 0.087 rad to +-pi/2), whatever the yaw.
    off_face = abs(wrap_gripper_angle(2 * (best.pose.a - yaw)) / 2)
    assert off_face <= 0.088
    assert best.pads_free and best.inside_walls and best.square
    assert best.width_m == 0.05  # 40 mm (+ at most 3.5 mm turned off the face) fits 50 mm
    assert np.hypot(best.pose.x - 0.02, best.pose.y + 0.01) < 1e-3
    assert 0.003 <= best.pose.z <= 2 * BOX_HALF_M - 0.01
    result = grasp(cell, SCENE, best.pose, best.width_m, FILING)
    assert result.grasp_success and result.held_object_ids == [0]
    executed = cell.tcp_pose(FILING).a
    assert abs(wrap_gripper_angle(executed - best.pose.a)) < 0.02
    cell.close()


def test_restore_then_rerun_is_bit_identical():
    cell = cell_with_boxes((0.0, 0.0, 0.3), (0.07, 0.03, 0.0))
    before = cell.snapshot()
    qpos0, time0 = cell.data.qpos.copy(), cell.time_s
    first = grasp(cell, SCENE, Pose(0.0, 0.0, 0.015, 0.3), 0.05, FILING)
    after, qvel_after = cell.data.qpos.copy(), cell.data.qvel.copy()
    assert first.grasp_success and not np.array_equal(after, qpos0)
    cell.restore(before)
    assert np.array_equal(cell.data.qpos, qpos0) and cell.time_s == time0
    again = grasp(cell, SCENE, Pose(0.0, 0.0, 0.015, 0.3), 0.05, FILING)
    assert np.array_equal(cell.data.qpos, after) and np.array_equal(cell.data.qvel, qvel_after)
    assert again.durations_s == first.durations_s
    # A snapshot stays valid after a restore, and into= reuses its MjData.
    cell.restore(before)
    reused = cell.snapshot(into=before)
    assert reused.data is before.data and np.array_equal(cell.data.qpos, qpos0)
    cell.close()


def test_look_ahead_keeps_the_first_success_and_restores_between_tries():
    cell = cell_with_boxes((0.0, 0.0, 0.0))
    depth, _ = cell.render(SCENE, color=False)
    good = plan_grasps(cell, SCENE, depth).candidates[0]
    # A first try in empty space fails and moves nothing; the second is the real grasp.
    miss = replace(good, pose=Pose(0.08, 0.04, 0.01, 0.0))
    start = cell.snapshot()
    qpos0 = cell.data.qpos.copy()

    found = look_ahead(cell, [miss, good], execute(cell), max_tries=3, restore=True)
    assert (found.tries, found.success_try, found.candidate) == (2, 1, good)
    assert np.array_equal(cell.data.qpos, qpos0)  # restore=True: as before any try

    kept = look_ahead(cell, [miss, good], execute(cell), max_tries=3)
    kept_qpos = cell.data.qpos.copy()
    assert kept.result.grasp_success and cell.scene_of_objects() == [FILING]
    # The state kept is what executing the chosen candidate from the start gives.
    cell.restore(start)
    grasp(cell, SCENE, good.pose, good.width_m, FILING)
    assert np.array_equal(cell.data.qpos, kept_qpos)

    cell.restore(start)
    none = look_ahead(cell, [miss, miss], execute(cell), max_tries=2)
    assert none.success_try is None and not none.result.grasp_success
    assert cell.scene_of_objects() == [SCENE]
    cell.close()


def corner_xy(half: float, gap: float = 0.001) -> tuple[float, float]:
    length, width, _ = CellConfig().bin_inner_m
    return (length / 2 - half - gap, width / 2 - half - gap)


def test_a_cube_in_a_corner_is_wall_blocked_and_one_beside_a_wall_is_not():
    x, y = corner_xy(BOX_HALF_M)
    cell = cell_with_boxes((x, y, 0.0), (0.0, -y, 0.0), (0.0, 0.0, 0.0))
    depth, _ = cell.render(SCENE, color=False)
    plan = plan_grasps(cell, SCENE, depth)
    assert plan.wall_blocked == (0,)
    assert {c.object_index for c in plan.candidates} == {1, 2}
    assert {c.object_index for c in plan.outside_walls} == {0}
    # The cube against one wall is grasped parallel to it, both pads inside.
    beside = next(c for c in plan.candidates if c.object_index == 1)
    assert abs(np.sin(beside.pose.a)) < 0.1
    cell.close()


def test_a_small_cube_against_a_wall_is_grasped_off_centre():
    # A 20 mm cube 1 mm from the wall: pads centred on it (20 mm wide) would reach to 1 mm of
    # the wall, so the grasp moves away from the wall across the closing direction.
    half = 0.01
    _, y = corner_xy(half)
    cell = cell_with_boxes((0.03, -y, 0.0), half=half)
    depth, _ = cell.render(SCENE, color=False)
    plan = plan_grasps(cell, SCENE, depth)
    assert plan.wall_blocked == ()
    best = plan.best
    assert abs(np.sin(best.pose.a)) < 0.1 and best.width_m == 0.05
    assert 1e-3 < best.pose.y + y <= 0.0061  # off centre, towards the middle
    result = grasp(cell, SCENE, best.pose, best.width_m, FILING)
    assert result.grasp_success
    cell.close()


def test_the_evaluation_oracle_counts_a_wall_blocked_cube_and_gives_up():
    x, y = corner_xy(BOX_HALF_M)
    cell = cell_with_boxes((-x, y, 0.0))
    result = ScenarioResult(Scenario("test", 1, 1))
    attempt = OracleAttempt("heuristic", result)
    assert attempt(cell, np.random.default_rng(0), True, 0) is None
    assert attempt.wall_blocked == {0}
    cell.close()


def candidate_at(x: float, y: float, a: float = 0.3) -> GraspCandidate:
    return GraspCandidate(
        object_index=0,
        pose=Pose(x, y, 0.02, a),
        rotation_index=3,
        primitive_index=1,
        width_m=0.05,
        closing_extent_m=0.04,
        top_z_m=0.04,
        pad_clearance_m=0.01,
        inside_walls=False,
    )


def test_tilted_candidates_lean_the_hand_towards_the_bin_centre_farthest_first():
    planar = [candidate_at(0.09, -0.05), candidate_at(-0.02, 0.04, a=-1.2)]
    tilted = tilted_candidates(planar, (0.025, 0.05, 0.07, 0.086))
    assert tilted and all(not c.pose.is_planar for c in tilted)
    leans = [hand_lean(c.pose) for c in tilted]
    assert min(leans) >= MIN_LEAN
    assert np.all(np.diff(np.round(leans, 1)) <= 0)  # farthest lean first
    for c in tilted:  # the same grasp, only tilted
        source = planar[0] if c.pose.x > 0 else planar[1]
        assert (c.pose.x, c.pose.y, c.pose.z, c.pose.a) == (
            source.pose.x,
            source.pose.y,
            source.pose.z,
            source.pose.a,
        )
        assert c.rotation_index == source.rotation_index
        assert (c.primitive_index, c.width_m) in ((1, 0.05), (0, 0.025))  # or one narrower
    # The finger axes (towards the palm) point from each grasp's quadrant inwards.
    for c in tilted:
        inwards = np.array([-1.0, 1.0]) if c.pose.x > 0 else np.array([1.0, -1.0])
        assert c.pose.rotation_matrix()[:2, 2] @ inwards >= MIN_LEAN
    assert hand_lean(planar[0].pose) == 0.0
    with pytest.raises(ValueError, match="look-ahead"):
        Oracle(1, tilted_tries=5)


def test_only_the_6dof_look_ahead_grasps_a_cube_closer_to_two_walls_than_a_finger_is_thick():
    # 9.5 mm from both walls: no room for a 10 mm finger coming straight down.
    x, y = corner_xy(BOX_HALF_M, gap=0.0095)
    cell = cell_with_boxes((x, -y, 0.0), lateral=True)
    depth, _ = cell.render(SCENE, color=False)
    assert plan_grasps(cell, SCENE, depth).wall_blocked == (0,)
    planar = Oracle(LOOKAHEAD_TRIES).choose(cell, SCENE, depth, execute(cell))
    assert planar.candidate is None
    choice = Oracle(LOOKAHEAD_TRIES, TILTED_TRIES).choose(cell, SCENE, depth, execute(cell))
    assert choice.look_ahead.success_try is not None, choice.look_ahead.tries
    assert not choice.candidate.pose.is_planar and hand_lean(choice.candidate.pose) >= MIN_LEAN
    assert choice.look_ahead.result.grasp_success
    cell.close()


def test_a_fruitless_grasp_is_not_repeated_until_its_object_moves():
    cell = cell_with_boxes((0.0, 0.0, 0.0))
    depth, _ = cell.render(SCENE, color=False)
    oracle = Oracle()
    first = oracle.choose(cell, SCENE, depth).candidate
    # As if that grasp failed without moving anything: the same state comes back.
    second = oracle.choose(cell, SCENE, depth).candidate
    assert (second.object_index, second.rotation_index) != (0, first.rotation_index)
    adr = cell._object_qpos[0]
    cell.data.qpos[adr] += 0.01
    mujoco.mj_forward(cell.model, cell.data)
    depth, _ = cell.render(SCENE, color=False)
    third = oracle.choose(cell, SCENE, depth).candidate
    assert third.rotation_index == first.rotation_index  # it moved: everything is back
    cell.close()


def test_the_oracle_policy_needs_the_cell():
    policy = make_policy("oracle", CellConfig().grasp_widths_m)
    cell = cell_with_boxes((0.0, 0.0, 0.0))
    depth, _ = cell.render(SCENE, color=False)
    bare = Observation(SCENE, depth, None, cell.camera, cell.config.bin, 0)
    with pytest.raises(ValueError, match="ground truth"):
        policy.select(bare, np.random.default_rng(0))
    action = policy.select(
        Observation(SCENE, depth, None, cell.camera, cell.config.bin, 0, cell),
        np.random.default_rng(0),
    )
    assert action.policy == "oracle" and action.gripper_width_m == 0.05
    cell.close()


def test_the_look_ahead_policy_leaves_the_cell_as_it_was_and_its_choice_repeats():
    cell = cell_with_boxes((-0.06, 0.0, 0.2), (0.0, 0.01, -0.4), (0.07, -0.02, 0.9))
    policy = make_policy("oracle_lookahead", cell.config.grasp_widths_m)
    depth, _ = cell.render(SCENE, color=False)
    qpos, time_s = cell.data.qpos.copy(), cell.time_s
    observation = Observation(SCENE, depth, None, cell.camera, cell.config.bin, 0, cell)
    action = policy.select(observation, np.random.default_rng(0))
    assert np.array_equal(cell.data.qpos, qpos) and cell.time_s == time_s
    tried = policy.last_choice.look_ahead
    assert action.policy == "oracle_lookahead" and tried.result.grasp_success
    # Executing the chosen grasp now is the try again, step for step.
    result = grasp(cell, SCENE, action.pose, action.gripper_width_m, FILING)
    assert result.grasp_success and result.durations_s == tried.result.durations_s
    assert result.held_object_ids == tried.result.held_object_ids
    cell.close()


@pytest.mark.parametrize("policy", ["oracle", "oracle_lookahead"])
def test_the_oracle_policies_run_a_tiny_shard(tmp_path, policy):
    path = tmp_path / "oracle.mcap"
    config = CellConfig(num_objects=3, render_color=False)
    summary = run_shard(config, ShardSpec(index=0, attempts=5, seed=1, path=path, policy=policy))
    assert summary.attempts == 5 and summary.flagged_unstable == 0
    # Three objects out of the first bin, then on in the other one.
    assert summary.successes >= 4
    assert summary.episodes >= 2
    log = msg.read_log(path, [msg.ACTION_TOPIC, msg.RESULT_TOPIC])
    actions = [m.data for m in log.messages if m.topic == msg.ACTION_TOPIC]
    assert [a["policy"] for a in actions] == [policy] * 5
    results = [m.data for m in log.messages if m.topic == msg.RESULT_TOPIC]
    assert sum(r["grasp_success"] for r in results) == summary.successes


def test_the_cli_collects_with_the_oracle(tmp_path):
    out = tmp_path / "raw"
    args = ["-n", "3", "-m", "3", "--policy", "oracle", "--out", str(out), "-q"]
    done = subprocess.run(
        [sys.executable, "-m", "sim_collect", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "grasp rate         100.0%" in done.stdout
    log = msg.read_log(out / "shard-0000.mcap", [msg.ACTION_TOPIC])
    assert {m.data["policy"] for m in log.messages} == {"oracle"}
    assert log.metadata["run"]["policy"] == "oracle"
