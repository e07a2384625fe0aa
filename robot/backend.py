"""The one interface the control loop talks to: :class:`Backend` and its :class:`RobotState`.

The simulated UR5e (:mod:`robot.sim`) implements it; the real arm (ur-rtde) sits behind the
same protocol. A backend runs at a fixed period (2 ms on the UR5e): each cycle the loop
calls ``read()``, decides, ``command_joints()`` / ``set_gripper()``, then ``sync()``.
"""

from __future__ import annotations

import abc
import enum
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol, Self, runtime_checkable

import numpy as np


class GripperState(enum.Enum):
    """What the gripper is doing; CLOSING/OPENING last for the gripper's actuation delay."""

    OPEN = "open"
    CLOSING = "closing"
    CLOSED = "closed"
    OPENING = "opening"


def _frozen(values: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    if (
        isinstance(values, np.ndarray)
        and not values.flags.writeable
        and values.dtype == np.float64
        and values.shape == shape
        and (values.base is None or not values.base.flags.writeable)
    ):
        return values  # already read-only: share it (the sim hands out such arrays)
    arr = np.array(values, dtype=float)  # a copy: the caller's buffer stays theirs
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, slots=True)
class RobotState:
    """One cycle's reading of the robot.

    ``t_s``: backend time [s]; ``q_rad`` / ``dq_rad_s``: actual joint positions [rad] and
    velocities [rad/s] (6,); ``wrench_sensor``: the raw, uncompensated wrist reading
    [fx, fy, fz (N), tx, ty, tz (Nm)] in the sensor frame (the wrench the flange applies to
    the tool side, bias and noise included; NaN when the sensor reports NaN);
    ``gripper``: its state; ``gripper_opening``: 0 closed .. 1 open. Arrays are read-only.
    """

    t_s: float
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    wrench_sensor: np.ndarray
    gripper: GripperState
    gripper_opening: float

    @classmethod
    def unchecked(
        cls,
        t_s: float,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        wrench_sensor: np.ndarray,
        gripper: GripperState,
        gripper_opening: float,
    ) -> RobotState:
        """A state built without checks or copies, for a backend's 500 Hz hot path: the
        arrays must already be read-only float (6,) arrays that nobody writes again."""
        state = object.__new__(cls)
        setattr_ = object.__setattr__
        setattr_(state, "t_s", t_s)
        setattr_(state, "q_rad", q_rad)
        setattr_(state, "dq_rad_s", dq_rad_s)
        setattr_(state, "wrench_sensor", wrench_sensor)
        setattr_(state, "gripper", gripper)
        setattr_(state, "gripper_opening", gripper_opening)
        return state

    def __post_init__(self) -> None:
        for name in ("q_rad", "dq_rad_s", "wrench_sensor"):
            value = getattr(self, name)
            frozen = _frozen(value, (6,), name)
            if frozen is not value:
                object.__setattr__(self, name, frozen)


@runtime_checkable
class Backend(Protocol):
    """A UR5e, real or simulated, driven one fixed period at a time."""

    period_s: float

    def read(self) -> RobotState:
        """The latest state (joints, raw wrist wrench in the sensor frame, gripper).

        A real arm raises :class:`~robot.errors.RobotStopped` when its own controller has
        stopped it (protective stop, program stopped) and
        :class:`~robot.errors.BackendError` when the connection is lost."""
        ...

    def command_joints(self, q_target_rad: np.ndarray) -> None:
        """Set this cycle's joint position target [rad] (6,), like UR's servoJ."""
        ...

    def set_gripper(self, closed: bool) -> None:
        """Ask the gripper to close (True) or open (False); it takes its actuation delay."""
        ...

    def sync(self) -> None:
        """Wait for the next cycle (real arm: waitPeriod; sim: integrate one period)."""
        ...

    def close(self) -> None:
        """Stop and release the connection; safe to call twice. Never opens the gripper."""
        ...

    def __enter__(self) -> Backend: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


class BackendContext(abc.ABC):
    """Base giving a backend ``with`` support: ``__exit__`` calls :meth:`close`."""

    @abc.abstractmethod
    def close(self) -> None:
        """Stop and release the backend; safe to call twice."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
