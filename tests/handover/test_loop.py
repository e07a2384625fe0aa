"""The control loop itself, driven cycle by cycle by a scripted backend.

The backend is a plain :class:`robot.backend.Backend`: a perfect servo (the joints are the last
command), a gripper that reports closed a few cycles after the command, and a raw wrench that
is the carried load's wrench at the current joints (from the robot model), a little noise (a
live sensor never repeats a reading: the safety rules fault on a frozen one) and what a test
scripts: an extra force, a NaN. Everything else is the shipped stack: the wrist compensator,
the gesture detector, the controller and its chart. The tests check the stage order, when the
sensing requests of a decision take effect, the NaN path, an exception in a stage and a
motion fault.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from behaviors.controller import ControllerInputs, ControllerOutputs
from behaviors.states import ChartState
from handover.episode import HOME_POSITION_M, HOME_SEED_RAD, build_loop, load_controller_config
from handover.loop import HandoverLoop
from handover.record.cycle import CycleRecord
from robot.backend import BackendContext, GripperState, RobotState
from robot.compensation import WristCompensator
from robot.errors import TrajectoryError
from robot.ik import solve_ik
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel

HANDOVER_M = (0.45, -0.35, 0.35)
ROTATION = np.asarray(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0))
OBJECT = InertialParams.solid_cube(0.5, (0.0, 0.0, 0.06), 0.08)
#: Cycles from the gripper's close command to its report of closed.
CLOSING_CYCLES = 10
#: The scripted sensor's white noise [N, Nm].
NOISE = 0.01


class ScriptedArm(BackendContext):
    """A UR5e that holds whatever it is commanded and reads the wrench of what it carries.

    ``payload``: what the closed gripper holds. ``extra_raw(k)`` adds a raw wrench (6,) at
    cycle ``k`` [N, Nm], sensor frame (NaN for a faulty reading)."""

    period_s = 0.002

    def __init__(
        self, model: UR5eModel, q0: np.ndarray, payload: InertialParams | None = OBJECT
    ) -> None:
        self.k = 0
        self.q = np.array(q0, dtype=float)
        self.extra_raw: Callable[[int], np.ndarray | None] = lambda k: None
        self.gripper_commands: list[tuple[int, bool]] = []
        self.joint_commands: list[np.ndarray] = []
        self._closed_at: int | None = None
        self._rng = np.random.default_rng(7)
        self._loads = {
            closed: WristCompensator(
                model,
                np.zeros(6),
                ROBOTIQ_2F85.combined(payload) if closed and payload else ROBOTIQ_2F85,
            )
            for closed in (False, True)
        }

    @property
    def gripper(self) -> GripperState:
        closed = self._closed_at is not None and self.k >= self._closed_at + CLOSING_CYCLES
        return GripperState.CLOSED if closed else GripperState.OPEN

    def read(self) -> RobotState:
        zeros = np.zeros(6)
        closed = self.gripper is GripperState.CLOSED
        load, _ = self._loads[closed].load_wrench_sensor(self.q, zeros, zeros)
        raw = load + self._rng.normal(0.0, NOISE, 6)
        extra = self.extra_raw(self.k)
        if extra is not None:
            raw = raw + extra
        return RobotState(self.k * self.period_s, self.q, zeros, raw, self.gripper, 0.0)

    def command_joints(self, q_target_rad: np.ndarray) -> None:
        self.joint_commands.append(np.array(q_target_rad))
        self.q = np.array(q_target_rad, dtype=float)

    def set_gripper(self, closed: bool) -> None:
        self.gripper_commands.append((self.k, bool(closed)))
        if closed and self._closed_at is None:
            self._closed_at = self.k

    def sync(self) -> None:
        self.k += 1

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def model() -> UR5eModel:
    return UR5eModel(tool=ROBOTIQ_2F85)


def make_loop(
    model: UR5eModel, payload: InertialParams | None = OBJECT
) -> tuple[HandoverLoop, ScriptedArm]:
    q_home = solve_ik(model, pin.SE3(ROTATION, np.array(HOME_POSITION_M)), HOME_SEED_RAD)
    arm = ScriptedArm(model, q_home, payload)
    loop = build_loop(arm, model, load_controller_config(None), HANDOVER_M, ROTATION)
    for _ in range(20):  # start-up: zero the sensor at rest
        loop.observe()
        arm.sync()
    loop.zero_sensor()
    return loop, arm


def run(loop: HandoverLoop, arm: ScriptedArm, cycles: int) -> list[CycleRecord]:
    records = []
    for _ in range(cycles):
        records.append(loop.cycle())
        arm.sync()
    return records


def run_until(loop: HandoverLoop, arm: ScriptedArm, state: ChartState) -> None:
    for _ in range(2000):
        loop.cycle()
        arm.sync()
        if loop.controller.state is state:
            return
    raise AssertionError(f"never reached {state}; in {loop.controller.state}")


def spy(obj: Any, name: str, calls: list[str]) -> None:
    """Record each call of ``obj.name`` in ``calls`` (the call itself goes through)."""
    method = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        calls.append(name)
        return method(*args, **kwargs)

    setattr(obj, name, wrapper)


def test_a_cycle_runs_its_stages_in_the_documented_order(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)  # past acquire: the detector reads the contact
    calls: list[str] = []
    spy(arm, "read", calls)
    for stage in (
        "_apply_sensing_requests",
        "_compensate",
        "_estimate_load",
        "_detect",
        "_decide",
        "_move",
        "_command",
        "_record",
    ):
        spy(loop, stage, calls)
    loop.cycle()
    # The transport's decision asked for the object's load: applied before this reading.
    assert calls == [
        "read",
        "_apply_sensing_requests",
        "_compensate",
        "_estimate_load",
        "_detect",
        "_decide",
        "_move",
        "_command",
        "_record",
    ]
    arm.sync()
    calls.clear()
    loop.cycle()
    assert calls == [
        "read",
        "_compensate",
        "_estimate_load",
        "_detect",
        "_decide",
        "_move",
        "_command",
        "_record",
    ]


def test_the_decision_sees_the_held_mass_of_this_cycles_force(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run(loop, arm, 5)
    seen: list[float] = []
    step = loop.controller.step

    def decide(inputs: ControllerInputs) -> ControllerOutputs:
        seen.append(inputs.held_mass_kg)
        return step(inputs)

    loop.controller.step = decide  # type: ignore[method-assign]
    before = loop.held.object_mass_kg
    # The person lifts with 2 N: the raw reading (the flange's wrench on the tool) drops by it.
    lift_sensor = np.r_[loop.compensator.rotation_base_sensor.T @ [0.0, 0.0, 2.0], 0.0, 0.0, 0.0]
    arm.extra_raw = lambda k: -lift_sensor
    record = run(loop, arm, 1)[0]
    assert record.force_contact_base_n[2] == pytest.approx(2.0, abs=5 * NOISE)
    assert seen == [loop.held.object_mass_kg] == [record.held_mass_kg]
    assert seen[0] < before  # lifted this very cycle


def test_a_re_zero_request_takes_effect_on_the_next_reading(model: UR5eModel) -> None:
    loop, arm = make_loop(model, payload=None)  # the gripper closes on nothing
    offset = np.array([0.0, 0.0, 1.5, 0.0, 0.0, 0.0])  # a bias shift after zeroing
    arm.extra_raw = lambda k: offset
    run(loop, arm, 20)
    step = loop.controller.step
    asked = {"k": arm.k}

    def decide(inputs: ControllerInputs) -> ControllerOutputs:
        out = step(inputs)
        return out._replace(rezero_bias=True) if arm.k == asked["k"] else out

    loop.controller.step = decide  # type: ignore[method-assign]
    asking, after = run(loop, arm, 2)
    assert asking.wrench_contact_sensor[2] == pytest.approx(-1.5, abs=5 * NOISE)  # the old bias
    assert after.wrench_contact_sensor == pytest.approx(np.zeros(6), abs=5 * NOISE)


def test_the_objects_load_is_modelled_from_the_cycle_after_the_decision(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    compensator = loop.compensator
    assert isinstance(compensator, WristCompensator)
    loads = []
    for _ in range(400):
        record = loop.cycle()
        arm.sync()
        loads.append(compensator.load.mass_kg)
        if record.chart_state is ChartState.TRANSPORT:
            break
    assert loop.last_outputs is not None and loop.last_outputs.load_changed == "with_object"
    # Compensated under the gripper alone up to the decision, then with the object: the
    # request is applied before the next reading (not on the cycle that changed state).
    assert loads[-1] == pytest.approx(ROBOTIQ_2F85.mass_kg)
    nxt = run(loop, arm, 1)[0]
    assert compensator.load.mass_kg == pytest.approx(ROBOTIQ_2F85.mass_kg + 0.5, abs=0.02)
    assert loop.grasp is not None and loop.grasp.mass_kg == pytest.approx(0.5, abs=0.02)
    assert np.linalg.norm(nxt.force_contact_base_n) < 0.3  # the carried object is no contact


def test_a_nan_reading_is_not_compensated_nor_detected_and_faults(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)
    calls: list[str] = []
    spy(loop.compensator, "update", calls)
    spy(loop.detector, "push", calls)
    mass = loop.held.object_mass_kg
    nan_at = arm.k
    arm.extra_raw = lambda k: np.full(6, np.nan) if k == nan_at else None
    record = run(loop, arm, 1)[0]
    assert calls == []
    assert np.all(np.isnan(record.wrench_contact_sensor))
    assert record.held_mass_kg == mass  # the estimate keeps its value
    assert record.chart_state is ChartState.FAULT
    assert loop.last_outputs is not None and loop.last_outputs.fault_reason is not None
    assert loop.last_outputs.fault_reason.startswith("non_finite: raw wrench")
    run(loop, arm, 200)
    assert [closed for _, closed in arm.gripper_commands] == [True]  # never opened
    assert loop.trajectory.goal_rad is None and loop.trajectory.done  # braked to a stop


def test_an_exception_in_a_stage_faults_keeps_the_gripper_closed_and_stops_the_arm(
    model: UR5eModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)
    run(loop, arm, 200)  # moving towards the handover pose
    moving = np.abs(arm.joint_commands[-1] - arm.joint_commands[-2]).max()
    assert moving > 0.0

    def broken(*args: Any) -> None:
        raise RuntimeError("estimator broke")

    monkeypatch.setattr(loop, "_estimate_load", broken)
    record = run(loop, arm, 1)[0]
    assert record.chart_state is ChartState.FAULT
    assert loop.last_outputs is not None
    assert loop.last_outputs.fault_reason == "RuntimeError: estimator broke"
    assert loop.last_outputs.gripper_cmd_closed is True
    records = run(loop, arm, 750)  # 1.5 s: braking from the motion's speed
    assert all(r.gripper_cmd_closed for r in records)
    assert [closed for _, closed in arm.gripper_commands] == [True]
    assert np.array_equal(arm.joint_commands[-1], arm.joint_commands[-2])  # at rest
    assert loop.trajectory.done and loop.trajectory.goal_rad is None  # stopped, goal dropped
    stopped_m = model.flange_pose(arm.joint_commands[-1]).translation
    assert np.linalg.norm(stopped_m - HANDOVER_M) > 0.05  # short of the handover pose
    assert loop.controller.state is ChartState.FAULT


def test_a_refused_trajectory_faults_in_the_same_cycle(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)
    run(loop, arm, 10)
    held_q = arm.joint_commands[-1]

    def refuse() -> Any:
        raise TrajectoryError("ruckig failed with Result.Error")

    loop.trajectory.step = refuse  # type: ignore[method-assign]
    record = run(loop, arm, 1)[0]
    assert record.chart_state is ChartState.FAULT
    assert loop.last_outputs is not None and loop.last_outputs.gripper_cmd_closed is True
    assert loop.last_outputs.fault_reason == "motion: ruckig failed with Result.Error"
    np.testing.assert_array_equal(arm.joint_commands[-1], held_q)  # the last command stands
    np.testing.assert_array_equal(record.q_cmd_rad, held_q)


def test_a_stop_request_brakes_the_arm_to_rest_and_keeps_the_object(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)
    run(loop, arm, 200)  # moving towards the handover pose
    loop.request_stop("protective stop")
    record = run(loop, arm, 1)[0]
    assert record.chart_state is ChartState.STOPPED
    assert loop.last_outputs is not None and loop.last_outputs.stop_reason == "protective stop"
    records = run(loop, arm, 750)  # 1.5 s: braking from the motion's speed
    commands = arm.joint_commands
    steps = [float(np.abs(b - a).max()) for a, b in zip(commands, commands[1:], strict=False)]
    braking = steps[-751:]
    assert braking[0] > 0.0 and braking[-1] == 0.0  # a Ruckig stop: it slows, then holds
    assert all(r.gripper_cmd_closed for r in records)
    assert [closed for _, closed in arm.gripper_commands] == [True]  # never opened
    assert loop.trajectory.done and loop.trajectory.goal_rad is None
    assert loop.controller.state is ChartState.STOPPED


def test_one_late_cycle_is_ridden_out_two_in_a_row_stop(model: UR5eModel) -> None:
    loop, arm = make_loop(model)
    run_until(loop, arm, ChartState.TRANSPORT)
    run(loop, arm, 50)
    for _ in range(3):
        record = loop.cycle(cycle_overrun=True)
        arm.sync()
        assert record.chart_state is None and loop.controller.state is ChartState.TRANSPORT
        run(loop, arm, 1)
    # Ridden out: the trajectory goes on one sample per cycle, no jump after a late one.
    commands = arm.joint_commands[-8:]
    steps = [float(np.abs(b - a).max()) for a, b in zip(commands, commands[1:], strict=False)]
    assert min(steps) > 0.0  # still moving
    assert max(abs(b - a) for a, b in zip(steps, steps[1:], strict=False)) < 0.1 * min(steps)
    loop.cycle(cycle_overrun=True)
    arm.sync()
    record = loop.cycle(cycle_overrun=True)
    arm.sync()
    assert record.chart_state is ChartState.STOPPED and record.gripper_cmd_closed
    assert loop.last_outputs is not None
    assert loop.last_outputs.stop_reason == "overrun: 2 late cycles in a row"
