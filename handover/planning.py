"""Inverse kinematics for the loop's motion goals, planned ahead and spread over cycles.

A solve (:class:`robot.ik.IkSolve`) costs 0.4-2 ms of CPU, as much as half the 2 ms cycle,
so no cycle runs one whole. :class:`MotionPlanner` keeps the solved goals by (flange position,
seed joints) and advances one solve by at most one step per cycle it is given
(:meth:`MotionPlanner.work`): the set-up, or one damped least squares iteration (about 50 us).

- **Ahead**: a goal the chart will need and already knows (:meth:`prepare`: the handover pose
  while the arm waits at home, home while it waits at the handover pose) is solved while the
  arm is at rest, from the joints it rests at. The move then finds it solved (:meth:`take`)
  and starts on the cycle the chart asks for it, exactly as if it had been solved there:
  same seed, same solve, the same joints bit for bit.
- **Spread**: a goal nobody could know (a cue's target follows the tap) is solved after it is
  asked for (:meth:`request`), one step per cycle while the arm holds; its motion starts on
  the cycle after the solve's last step.

Which cycles work is the loop's choice (docs/realtime.md); the planner only counts them, so
an episode's cycles are the same whatever the computer's speed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from robot.ik import IkSolve
from robot.model import UR5eModel

#: Solved goals kept: the ones ahead of the chart, and the last few asked for.
KEEP_SOLVED = 8


class GoalKey(NamedTuple):
    """A goal: the flange position [m, base frame] and the seed joints' bytes [rad]."""

    position_base_m: tuple[float, float, float]
    seed: bytes


class PlanLog(NamedTuple):
    """One solve, for the tests and the benchmark: its goal, the cycle of its last step, and
    the cycle its result was first taken on (-1: not yet)."""

    key: GoalKey
    finished_cycle: int
    taken_cycle: int


def goal_key(position_base_m: tuple[float, float, float], seed_rad: np.ndarray) -> GoalKey:
    """The key of a goal at ``position_base_m`` [m] solved from ``seed_rad`` (6,) [rad]."""
    p = (float(position_base_m[0]), float(position_base_m[1]), float(position_base_m[2]))
    return GoalKey(p, np.asarray(seed_rad, dtype=float).tobytes())


class MotionPlanner:
    """IK of flange positions (orientation ``rotation_base``, 3x3 base frame), by goal."""

    def __init__(self, model: UR5eModel, rotation_base: np.ndarray) -> None:
        self.model = model
        self._rotation = np.asarray(rotation_base, dtype=float)
        self._solving: dict[GoalKey, IkSolve] = {}  # in the order they were asked for
        self._urgent: GoalKey | None = None  # asked for by a move that waits on it
        self._solved: dict[GoalKey, IkSolve] = {}
        self._finished_cycle: dict[GoalKey, int] = {}
        self.log: list[PlanLog] = []
        self.steps = 0  # solve steps taken, all goals

    @property
    def idle(self) -> bool:
        """Nothing to solve."""
        return not self._solving

    @property
    def urgent(self) -> bool:
        """A move waits on a solve."""
        return self._urgent is not None

    def prepare(self, key: GoalKey) -> None:
        """Solve ``key`` ahead (nothing if solved or under way)."""
        if key not in self._solved and key not in self._solving:
            seed = np.frombuffer(key.seed, dtype=float)
            target = pin.SE3(self._rotation, np.asarray(key.position_base_m, dtype=float))
            self._solving[key] = IkSolve(self.model, target, seed)

    def request(self, key: GoalKey) -> None:
        """A move waits on ``key``: solve it first (from now on, a step per working cycle)."""
        self.prepare(key)
        if key in self._solving:
            self._urgent = key

    def ready(self, key: GoalKey, cycle: int) -> bool:
        """``key`` was solved on a cycle before ``cycle``: its result may feed this cycle."""
        finished = self._finished_cycle.get(key)
        return finished is not None and finished < cycle

    def take(self, key: GoalKey, cycle: int) -> np.ndarray:
        """The joints [rad] (6,) of a goal :meth:`ready` on ``cycle``; raises the solve's
        error (robot.errors.UnreachableError) when it has none."""
        solve = self._solved[key]
        for i, entry in enumerate(self.log):
            if entry.key == key and entry.taken_cycle < 0:
                self.log[i] = entry._replace(taken_cycle=cycle)
        return solve.result()

    def work(self, cycle: int) -> bool:
        """Take one step of the most urgent solve on ``cycle``; True if a step was taken."""
        if not self._solving:
            return False
        key = self._urgent if self._urgent is not None else next(iter(self._solving))
        solve = self._solving[key]
        self.steps += 1
        if solve.step():
            del self._solving[key]
            if key == self._urgent:
                self._urgent = None
            self._solved[key] = solve
            self._finished_cycle[key] = cycle
            self.log.append(PlanLog(key, cycle, -1))
            while len(self._solved) > KEEP_SOLVED:
                oldest = next(iter(self._solved))
                del self._solved[oldest]
                del self._finished_cycle[oldest]
        return True
