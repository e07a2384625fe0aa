"""Exceptions of the robot layer (model, backends, compensation, identification, motion).

``robot/`` imports nothing else of the project (see docs/architecture), so its root,
:class:`RobotError`, cannot derive from the application's. ``handover.errors`` ties the
layer roots together for the CLI: every ``RobotError`` the user can cause (a bad
configuration value, an unreachable pose) is a :class:`RobotUserError`.
"""

from __future__ import annotations


class RobotError(Exception):
    """Root of every exception raised by ``robot/``."""


class RobotUserError(RobotError):
    """Caused by what the user gave (a parameter, a file, a pose); the CLI exits 2."""


class ParameterError(RobotUserError, ValueError):
    """A configuration value is out of range or of the wrong type.

    ``field`` names the parameter and ``value`` what was given.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")


class UnreachableError(RobotUserError):
    """Inverse kinematics found no configuration within the joint limits."""


class TrajectoryError(RobotError):
    """Ruckig refused to compute a trajectory (an internal fault, not a user input)."""


class IllConditionedError(RobotUserError):
    """An identification problem is too poorly conditioned to trust its answer."""


class BackendError(RobotError):
    """The robot or its connection failed (not the user's input)."""


class RobotStopped(BackendError):
    """The arm's own controller stopped it: a protective or emergency stop, its program
    stopped, its power or brakes. Not a lost connection (that is a plain BackendError).

    ``kind`` is one of ``protective_stop``, ``emergency_stop``, ``safety`` (another safety
    mode), ``program_stopped``, ``not_running`` (robot mode other than RUNNING); ``reason``
    says what the controller reported. The application ends the episode in its safe stop:
    the arm is already held by the controller, the gripper is not commanded again.
    """

    def __init__(self, kind: str, reason: str) -> None:
        self.kind = kind
        self.reason = reason
        super().__init__(reason)


class MissingExtraError(RobotUserError, ImportError):
    """An optional dependency (an extra such as ``real``) is not installed."""
