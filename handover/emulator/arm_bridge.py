"""The emulated controller's robot: the project's simulated UR5e and the scenario's person.

:class:`EmulatedWorld` builds the same world as the in-process simulation
(:func:`handover.episode.run_episode`): the simulator and the person draw from generators
spawned from the scenario's seed, the arm starts at the home pose, the object sits in the
open gripper, and :class:`handover.episode.SimWorld` applies the person's forces, the
scenario's sensor faults and the ground truth. One :meth:`step` is one controller tick
(2 ms): the servo target of this tick, then one period of the simulator.

What differs from the in-process episode is what the person can see. There the person
starts acting when the controller's chart enters ``transport`` or ``present``; here, as a
real person, from the robot's motion: ``transport`` begins at the first change of the servo
target once the object is held, ``present`` at the first tick after that on which the target
stands still at the scenario's handover pose. Deterministic: the same seed and the same
commands on the same ticks give the same world, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from handover.episode import home_configuration, pick_position
from handover.loop import rotation_from_rpy
from handover.world.scenario import Phase, Scenario
from handover.world.sim_world import build_sim_world
from robot.backend import RobotState
from robot.model import ROBOTIQ_2F85, UR5eModel

#: How far the commanded flange may be from the handover pose for "arrived" [m].
ARRIVED_TOLERANCE_M = 0.01

#: Called with (event name, fields) for the ground-truth log.
TruthSink = Callable[[str, dict[str, Any]], None]


class EmulatedWorld:
    """One scenario's simulated UR5e, object and person, stepped tick by tick."""

    def __init__(self, scenario: Scenario, sink: TruthSink | None = None) -> None:
        self.scenario = scenario
        self._sink = sink or (lambda name, fields: None)
        self.model = UR5eModel(tool=ROBOTIQ_2F85)
        rotation = rotation_from_rpy(scenario.handover.orientation_rpy)
        self.q_home_rad = home_configuration(self.model, rotation, pick_position(scenario))
        self.world = build_sim_world(scenario, self.model, self.q_home_rad)
        self.sim = self.world.sim
        self.period_s = self.sim.period_s
        self._handover_m = np.array(scenario.handover.position_m, dtype=float)
        self._kinematics = self.model.model.createData()
        self._target = np.array(self.q_home_rad, dtype=float)
        self._previous_target = self._target
        self.phase: str | None = None  # None, "transport" or "present"
        self.phase_start_s: dict[str, float] = {}
        self._truth: dict[str, Any] | None = None
        self._faults_logged = 0
        self.take_start_s: float | None = None  # the current grab's take start (truth)
        self.gripper_closed_cmd: bool | None = None
        self._pending_gripper: bool | None = None

    # --- what the controller reads -----------------------------------------------------

    @property
    def t_s(self) -> float:
        """World time since the scenario was loaded [s]."""
        return self.sim.steps * self.period_s

    def state(self) -> RobotState:
        """The simulated arm now: joints, raw wrist wrench (sensor frame), gripper."""
        return self.sim.read()

    @property
    def target_rad(self) -> np.ndarray:
        """The servo target of the last tick [rad] (6,)."""
        return self._target

    @property
    def object_between_fingers(self) -> bool:
        return self.sim.truth.object_between_fingers

    def flange_pose(self, q_rad: np.ndarray) -> pin.SE3:
        """The flange pose in the base frame at ``q_rad``."""
        model = self.model.model
        pin.forwardKinematics(model, self._kinematics, q_rad)
        return pin.updateFramePlacement(model, self._kinematics, self.model.flange_frame_id)

    # --- what the controller does ------------------------------------------------------

    def command_gripper(self, closed: bool) -> None:
        """Close (True) or open (False) the fingers from the next tick on."""
        self._pending_gripper = bool(closed)

    def step(self, q_target_rad: np.ndarray) -> None:
        """One tick: servo towards ``q_target_rad`` [rad] (6,), the person acts, one period."""
        sim = self.sim
        t = self.t_s
        if self._pending_gripper is not None:
            closed, self._pending_gripper = self._pending_gripper, None
            if closed != self.gripper_closed_cmd:
                self.gripper_closed_cmd = closed
                sim.set_gripper(closed)
                self._sink(
                    "gripper_command",
                    {"t": t, "closed": closed, "take_start_s": self.take_start_s},
                )
        self._previous_target = self._target
        self._target = np.array(q_target_rad, dtype=float)
        self._target.setflags(write=False)
        sim.command_joints(self._target)  # every tick, as the in-process loop commands
        started = self._observe_phase(t)
        truth = self.world.truth(t)
        self.world.act(t, sim.read().q_rad, started)
        self._log_truth(t, truth)
        sim.sync()

    # --- internals ---------------------------------------------------------------------

    def _observe_phase(self, t: float) -> Phase | None:
        """The phase a person sees starting on this tick (see the module docstring)."""
        moved = self._target.tobytes() != self._previous_target.tobytes()
        started: Phase | None = None
        if self.phase is None:
            if moved and self.sim.truth.object_attached:
                started = "transport"
        elif self.phase == "transport" and not moved:
            position = self.flange_pose(self._target).translation
            if float(np.linalg.norm(position - self._handover_m)) <= ARRIVED_TOLERANCE_M:
                started = "present"
        if started is not None:
            self.phase = started
            self.phase_start_s[started] = t
            self._sink("phase_started", {"t": t, "phase": started})
        return started

    def _log_truth(self, t: float, truth: dict[str, Any] | None) -> None:
        if truth is not None and truth is not self._truth:
            self._truth = truth
            self.take_start_s = truth.get("take_start_s")
            self._sink("truth", {"t": t, **truth})
        injected = self.world.faults.injected
        while self._faults_logged < len(injected):
            self._sink("sensor_fault", dict(injected[self._faults_logged]))
            self._faults_logged += 1
