"""Ruckig trajectories stepped at the control rate stay inside their kinematic limits."""

import numpy as np
import pytest

from sim_collect.motion import KinematicLimits, OnlineTrajectory

DT = 0.002
LIMITS = KinematicLimits.cartesian(("translation",) * 3 + ("rotation",), 0.32)


def run(traj: OnlineTrajectory, max_steps: int = 20000) -> np.ndarray:
    """Step until done; returns (T, 3, dofs) position, velocity, acceleration samples."""
    samples = [(traj.position, traj.velocity, traj.acceleration)]
    for _ in range(max_steps):
        done = traj.step()
        samples.append((traj.position, traj.velocity, traj.acceleration))
        if done:
            break
    else:
        pytest.fail("trajectory did not finish")
    return np.array(samples)


@pytest.mark.parametrize("seed", range(20))
def test_random_motions_respect_limits_and_reach_target(seed):
    rng = np.random.default_rng(seed)
    traj = OnlineTrajectory(rng.uniform(-0.3, 0.3, 4), DT)
    target = rng.uniform(-0.3, 0.3, 4)
    samples = run_moving(traj, target)
    pos, vel, acc = samples[:, 0], samples[:, 1], samples[:, 2]
    tol = 1e-6
    assert np.all(np.abs(vel) <= np.array(LIMITS.velocity) + tol)
    assert np.all(np.abs(acc) <= np.array(LIMITS.acceleration) + tol)
    jerk = np.diff(acc, axis=0) / DT
    assert np.all(np.abs(jerk) <= np.array(LIMITS.jerk) * (1 + 1e-6) + tol)
    np.testing.assert_allclose(pos[-1], target, atol=1e-9)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-9)


def run_moving(traj, target):
    traj.move_to(target, LIMITS)
    return run(traj)


@pytest.mark.parametrize("seed", range(5))
def test_brake_stops_within_limits(seed):
    rng = np.random.default_rng(100 + seed)
    traj = OnlineTrajectory(np.zeros(4), DT)
    traj.move_to(rng.uniform(0.2, 0.4, 4), LIMITS)
    for _ in range(int(rng.integers(20, 80))):
        traj.step()
    assert np.any(np.abs(traj.velocity) > 0.05)
    traj.brake(LIMITS)
    samples = run(traj)
    acc = samples[:, 2]
    assert np.all(np.abs(acc) <= np.array(LIMITS.acceleration) + 1e-6)
    assert np.all(np.abs(np.diff(acc, axis=0) / DT) <= np.array(LIMITS.jerk) * (1 + 1e-6) + 1e-6)
    np.testing.assert_allclose(samples[-1, 1], 0.0, atol=1e-9)


def test_capped_velocity_limits_only_the_given_dofs():
    capped = LIMITS.with_max_velocity(0.1, (2,))
    assert capped.velocity[2] == 0.1
    assert capped.velocity[:2] == LIMITS.velocity[:2]
