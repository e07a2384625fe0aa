"""The simulated world around the control loop: the simulated UR5e's payload, the person, the
scheduled sensor faults, and the ground truth each cycle's record carries.

:class:`SimWorld` is the :class:`~handover.drive.World` of a simulated episode: before the
cycle's record is made it gives the truth at that instant (:meth:`SimWorld.truth`); after the
cycle it acts for the coming period (:meth:`SimWorld.after_cycle`: the person's phases and
forces, the faults). Only the judge and the record read the truth, never the controller.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from behaviors.states import ChartState
from handover.record.cycle import CycleRecord
from handover.world.person import PersonTruth, SimulatedPerson
from handover.world.scenario import FaultSpec, Phase, Scenario, away_from_robot
from handover.world.sim_params import load_sim_params
from robot.model import InertialParams, UR5eModel
from robot.sim.backend import SimUR5e

#: The simulated object is a uniform solid cube of this side, for its inertia [m].
PAYLOAD_CUBE_SIDE_M = 0.08
#: The scenario phase (a person's timeline starts from it) the chart enters with each state.
_PHASE_OF_STATE: dict[ChartState, Phase] = {
    ChartState.TRANSPORT: "transport",
    ChartState.PRESENT: "present",
}


def payload_truth(scenario: Scenario) -> InertialParams:
    """The simulated object's inertial parameters: the scenario's mass and COM, a solid cube
    (:data:`PAYLOAD_CUBE_SIDE_M`) for the inertia."""
    payload = scenario.payload
    return InertialParams.solid_cube(payload.mass_kg, payload.com_m, PAYLOAD_CUBE_SIDE_M)


def episode_rngs(scenario: Scenario) -> tuple[np.random.Generator, np.random.Generator]:
    """The simulator's and the person's generators, spawned from the scenario's seed."""
    sim_rng, person_rng = np.random.default_rng(scenario.seed).spawn(2)
    return sim_rng, person_rng


def build_sim_world(scenario: Scenario, model: UR5eModel, q_start_rad: np.ndarray) -> SimWorld:
    """The simulated UR5e (at ``q_start_rad``, carrying the scenario's object as its truth),
    the scenario's person and its fault schedule: the world of one episode, whether the loop
    runs in-process (:func:`handover.episode.run_episode`) or through the UR emulator."""
    params = load_sim_params(overrides=scenario.sensor)
    sim_rng, person_rng = episode_rngs(scenario)
    sim = SimUR5e(params, payload_truth(scenario), sim_rng, q_start_rad)
    away = away_from_robot(scenario.handover.position_m, "handover.position_m")
    person = SimulatedPerson(scenario.taker, person_rng, scenario.payload.mass_kg, away)
    return SimWorld(sim, model, person, FaultSchedule(scenario.faults))


class FaultSchedule:
    """Injects the scenario's sensor faults at their phase times."""

    def __init__(self, faults: tuple[FaultSpec, ...]) -> None:
        self._pending = sorted(faults, key=lambda f: f.at_s)
        self.injected: list[dict[str, Any]] = []

    def step(self, t_s: float, phase_start: dict[str, float], sim: SimUR5e) -> None:
        if not self._pending:  # the usual case: skip copying the (empty) list every cycle
            return
        for fault in list(self._pending):
            start = phase_start.get(fault.phase)
            if start is not None and t_s >= start + fault.at_s - 1e-9:
                sim.inject_sensor_fault(fault.kind, fault.duration_s, fault.magnitude)
                self.injected.append({"t": round(t_s, 4), "kind": fault.kind})
                self._pending.remove(fault)


class SimWorld:
    """The simulated world around the loop: the person's contacts, the scheduled sensor
    faults and the ground truth each cycle records (``/truth``)."""

    def __init__(
        self, sim: SimUR5e, model: UR5eModel, person: SimulatedPerson, faults: FaultSchedule
    ) -> None:
        self.sim = sim
        self.model = model
        self.person = person
        self.faults = faults
        self.phase_start: dict[str, float] = {}
        self._touching = False
        # Own kinematics data (one frame's placement instead of all frames': ~2 us instead of
        # ~6 us), and a bound method made once instead of a new closure every cycle (speed).
        self._kinematics = model.model.createData()
        self._q_rad = np.zeros(6)
        self._rotation = self._rotation_base_sensor
        self._truth_key: tuple[Any, ...] | None = None
        self._truth: dict[str, Any] = {}
        self._person_truth: tuple[float, PersonTruth] | None = None  # (t_s, the last truth())

    def _rotation_base_sensor(self) -> np.ndarray:
        """The sensor's (= flange's) orientation in the base frame (3, 3) at this cycle's q:
        the numbers of :meth:`UR5eModel.flange_pose`, bit for bit.

        Column-major like Pinocchio's own (Eigen's) matrices, on purpose: ``rotation.T @ v``
        rounds differently for a C-ordered copy, and the person's forces would change in the
        last bits (the tapper episode's readings did)."""
        model, data = self.model.model, self._kinematics
        pin.forwardKinematics(model, data, self._q_rad)
        placement = pin.updateFramePlacement(model, data, self.model.flange_frame_id)
        return placement.rotation.copy(order="F")  # a copy: the view would outlive placement

    def truth(self, t_s: float) -> dict[str, Any]:
        """The ground truth at ``t_s`` [s]: the person's actions and grip, and the object's
        state. One dict while nothing changes (read-only for every reader: the recorder, the
        tracker, the tuner's observer): no new dict a cycle, and the writer's pickle of a
        batch stores it once."""
        person = self.person.truth(t_s)
        self._person_truth = (t_s, person)
        st = self.sim.truth
        key = (person, st.object_attached, st.object_taken, st.object_dropped)
        if key != self._truth_key:  # most cycles: the same truth as the last one
            self._truth_key = key
            self._truth = {
                "grab_active": person.grab_active,
                "holding": person.holding,
                "take_start_s": person.take_start_s,
                "actions": list(person.actions),
                "object_attached": st.object_attached,
                "object_taken": st.object_taken,
                "object_dropped": st.object_dropped,
            }
        return self._truth

    def after_cycle(self, record: CycleRecord) -> None:
        """Act for the coming period after the loop's cycle: the phase its chart state starts,
        the faults, the person's forces (:meth:`act`)."""
        state = record.chart_state
        phase = _PHASE_OF_STATE.get(state) if state is not None else None
        self.act(record.t_s, record.q_rad, phase)

    def act(self, t_s: float, q_rad: np.ndarray, phase_started: Phase | None = None) -> None:
        """Act for the period after ``t_s`` [s] with the arm at ``q_rad`` [rad]: start the
        person's ``phase_started`` (if any), inject due faults, apply the person's forces."""
        sim, person, t = self.sim, self.person, t_s
        if phase_started is not None:
            person.phase_started(phase_started, t)
            self.phase_start.setdefault(phase_started, t)
        self.faults.step(t, self.phase_start, sim)
        # The person's truth at t, as the record has it (it changes only in their step).
        known = self._person_truth
        truth = known[1] if known is not None and known[0] == t else person.truth(t)
        sim.set_person_holding(truth.holding)
        self._q_rad = q_rad
        forces, points = person.step(t, self._rotation)
        if forces.shape[0]:
            sim.apply_contact(forces, points)
            self._touching = True
        elif self._touching:
            sim.clear_contact()
            self._touching = False
        if sim.truth.object_taken:
            person.object_taken()
