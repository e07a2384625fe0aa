"""Inverse kinematics: reachable poses near and far from the seed, unreachable ones refused."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robot.errors import UnreachableError
from robot.ik import solve_ik
from robot.model import UR5eModel

Q_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


@pytest.fixture(scope="module")
def ur5e() -> UR5eModel:
    return UR5eModel()


def test_ik_reaches_sampled_reachable_poses_near_the_seed(ur5e: UR5eModel) -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        q_true = rng.uniform(-math.pi, math.pi, 6)
        # Away from the elbow (q3 = 0) and wrist (q5 = 0) singularities, where branches meet.
        q_true[[2, 4]] = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.3, 2.8, 2)
        target = ur5e.flange_pose(q_true)
        seed = q_true + rng.normal(0.0, 0.05, 6)
        q = solve_ik(ur5e, target, seed)
        error = pin.log6(ur5e.flange_pose(q).actInv(target)).vector
        assert np.linalg.norm(error[:3]) < 1e-4
        assert np.all(q >= ur5e.q_min_rad) and np.all(q <= ur5e.q_max_rad)
        np.testing.assert_allclose(q, q_true, atol=1e-3)  # the nearest solution


def test_ik_finds_a_solution_from_a_distant_seed(ur5e: UR5eModel) -> None:
    q_true = np.array([0.4, -1.2, 1.5, -1.8, -1.4, 0.3])
    target = ur5e.frame_pose(q_true, ur5e.tcp_frame_id)
    q = solve_ik(ur5e, target, np.zeros(6), frame_id=ur5e.tcp_frame_id)
    error = pin.log6(ur5e.frame_pose(q, ur5e.tcp_frame_id).actInv(target)).vector
    assert np.linalg.norm(error) < 1e-4


def test_ik_refuses_unreachable_poses(ur5e: UR5eModel) -> None:
    far = pin.SE3(np.eye(3), np.array([1.3, 0.0, 0.3]))  # beyond any stretch of the links
    with pytest.raises(UnreachableError, match=r"1\.300, 0\.000, 0\.300.*residual"):
        solve_ik(ur5e, far, Q_HOME)
    # Within the links' length, yet unreachable: with the flange on joint 1's axis and its z up,
    # the wrist centre (d6 below it) would sit on that axis, but a UR's wrist centre always
    # stays d4 = 0.133 m away from it.
    flipped = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, 0.0), np.array([0.0, 0.0, 0.05]))
    with pytest.raises(UnreachableError, match=r"0\.000, 0\.000, 0\.050.*residual"):
        solve_ik(ur5e, flipped, Q_HOME)
