"""Ruckig joint trajectories: limits, re-targeting mid-motion, smooth stop, hold and resume."""

from __future__ import annotations

import numpy as np
import pytest

from robot.errors import ParameterError
from robot.trajectory import JointTrajectory, MotionLimits

Q_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
LIMITS = MotionLimits(0.5, 1.0, 5.0)
SLACK = 1.0 + 1e-6


def _run(traj: JointTrajectory, max_steps: int) -> list:
    samples = []
    for _ in range(max_steps):
        samples.append(traj.step())
        if traj.done:
            break
    return samples


def _assert_within_limits(samples: list, limits: MotionLimits) -> None:
    v_max, a_max, _ = limits.per_joint()
    dq = np.array([s.dq_rad_s for s in samples])
    ddq = np.array([s.ddq_rad_s2 for s in samples])
    assert np.all(np.abs(dq) <= v_max * SLACK)
    assert np.all(np.abs(ddq) <= a_max * SLACK)


def test_trajectory_reaches_goal_within_limits() -> None:
    traj = JointTrajectory(Q_HOME, LIMITS)
    goal = Q_HOME + np.array([0.6, -0.3, 0.4, 0.2, -0.5, 1.0])
    traj.set_target(goal)
    samples = _run(traj, 5000)
    assert traj.done
    np.testing.assert_allclose(samples[-1].q_rad, goal, atol=1e-9)
    _assert_within_limits(samples, LIMITS)
    assert max(np.max(np.abs(s.dq_rad_s)) for s in samples) > 0.9 * 0.5  # it used the limit


def test_retarget_mid_motion_is_continuous_and_within_limits() -> None:
    traj = JointTrajectory(Q_HOME, LIMITS)
    traj.set_target(Q_HOME + 1.0)
    samples = [traj.step() for _ in range(400)]  # 0.8 s: moving fast
    assert np.max(np.abs(samples[-1].dq_rad_s)) > 0.3
    new_goal = Q_HOME - np.array([0.5, 0.2, 0.3, 0.1, 0.4, 0.6])  # reverse direction
    traj.set_target(new_goal)
    samples += _run(traj, 5000)
    assert traj.done
    np.testing.assert_allclose(samples[-1].q_rad, new_goal, atol=1e-9)
    _assert_within_limits(samples, LIMITS)
    # Continuity across the switch: acceleration changes by at most jerk * dt per cycle.
    ddq = np.array([s.ddq_rad_s2 for s in samples])
    assert np.max(np.abs(np.diff(ddq, axis=0))) <= 5.0 * 0.002 * SLACK


def test_stop_brakes_smoothly_to_rest_without_overshooting_the_limits() -> None:
    traj = JointTrajectory(Q_HOME, LIMITS)
    traj.set_target(Q_HOME + 2.0)
    moving = [traj.step() for _ in range(500)]
    traj.stop()
    braking = _run(traj, 5000)
    assert traj.done and traj.goal_rad is None
    assert np.all(braking[-1].dq_rad_s == 0.0)
    _assert_within_limits(moving + braking, LIMITS)
    ddq = np.array([s.ddq_rad_s2 for s in moving + braking])
    assert np.max(np.abs(np.diff(ddq, axis=0))) <= 5.0 * 0.002 * SLACK
    # Braking from 0.5 rad/s at 1 rad/s^2 takes well under a second, and stays short of the goal.
    assert len(braking) < 500
    assert np.all(braking[-1].q_rad < Q_HOME + 2.0)
    # At rest the command stays put.
    np.testing.assert_array_equal(traj.step().q_rad, braking[-1].q_rad)


def test_hold_then_resume_reaches_the_kept_goal() -> None:
    traj = JointTrajectory(Q_HOME, LIMITS)
    goal = Q_HOME + 0.8
    traj.set_target(goal)
    for _ in range(300):
        traj.step()
    traj.hold()
    _run(traj, 5000)
    assert traj.done and traj.holding
    traj.resume()
    samples = _run(traj, 5000)
    np.testing.assert_allclose(samples[-1].q_rad, goal, atol=1e-9)
    assert not traj.holding


def test_goal_with_arrival_velocity_ends_at_rest() -> None:
    traj = JointTrajectory(Q_HOME, LIMITS)
    traj.set_target(Q_HOME + 0.5, np.full(6, 0.2))
    samples = _run(traj, 5000)
    assert traj.done
    assert np.all(samples[-1].dq_rad_s == 0.0)
    _assert_within_limits(samples, LIMITS)


def test_bad_limits_and_goals_name_the_field() -> None:
    with pytest.raises(ParameterError, match="max_velocity_rad_s"):
        MotionLimits(max_velocity_rad_s=-1.0)
    with pytest.raises(ParameterError, match="max_velocity_rad_s"):
        MotionLimits(max_velocity_rad_s=4.0)  # above the datasheet's 3.14 rad/s
    with pytest.raises(ParameterError, match="max_jerk_rad_s3"):
        MotionLimits(max_jerk_rad_s3=(1.0, 2.0))
    traj = JointTrajectory(Q_HOME, LIMITS, q_min_rad=np.full(6, -6.0), q_max_rad=np.full(6, 6.0))
    with pytest.raises(ParameterError, match="q_goal_rad"):
        traj.set_target(np.full(6, 7.0))
    with pytest.raises(ParameterError, match="dq_goal_rad_s"):
        traj.set_target(Q_HOME, np.full(6, 1.0))
