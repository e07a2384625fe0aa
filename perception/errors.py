"""Exceptions of the perception layer (touch data, datasets, features, models, detector).

``perception/`` imports nothing else of the project, so its root, :class:`PerceptionError`,
stands beside ``robot.errors.RobotError``; ``handover.errors`` ties them together for the CLI.
``behaviors/``, which sits on perception/, raises :class:`ParameterError` for its own
configuration too.
"""

from __future__ import annotations


class PerceptionError(Exception):
    """Root of every exception raised by ``perception/``."""


class PerceptionUserError(PerceptionError):
    """Caused by what the user gave (a file, an argument); the CLI exits 2."""


class RecordingError(PerceptionUserError, ValueError):
    """A recording file is malformed. Names the file, and where known the line and column."""

    def __init__(
        self, path: str, reason: str, line: int | None = None, column: str | None = None
    ) -> None:
        self.path = path
        self.line = line
        self.column = column
        self.reason = reason
        where = str(path)
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column!r}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:  # pickles across processes
        return type(self), (self.path, self.reason, self.line, self.column)


class ModelFileError(PerceptionUserError):
    """A model file is missing, truncated, corrupt or of another format version."""


class ParameterError(PerceptionUserError, ValueError):
    """A parameter is out of range: names the field and the value."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {value!r}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:  # pickles across processes
        return type(self), (self.field, self.value, self.reason)
