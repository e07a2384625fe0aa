"""The project's exception tree as the application sees it.

``HandoverError`` is the root for everything raised in ``handover/``. The layers below may
not import anything above them, so the leaf layers carry their own roots (``RobotError``,
``PerceptionError``) and ``behaviors/`` raises perception's ``ParameterError`` for its
configuration; :data:`USER_ERRORS` is the tuple the CLI catches to print one line and exit 2
instead of a traceback.
"""

from __future__ import annotations

from perception.errors import PerceptionUserError
from robot.errors import RobotUserError


class HandoverError(Exception):
    """Root of every exception raised by ``handover/`` and ``behaviors/``."""


class UserError(HandoverError):
    """Caused by what the user gave: a file, an argument, a configuration value."""


class ConfigError(UserError, ValueError):
    """A configuration or scenario file is invalid: names the file, the field and the reason."""

    def __init__(self, path: str, field: str, reason: str) -> None:
        self.path = path
        self.field = field
        self.reason = reason
        where = f"{path}: " if path else ""
        super().__init__(f"{where}{field}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:  # pickles across processes
        return type(self), (self.path, self.field, self.reason)


class RecorderClosedError(HandoverError):
    """An episode recorder was written to after it was closed."""


class WriterProcessError(HandoverError):
    """The episode log's writing process failed (its own error message follows)."""


class EpisodeFileError(UserError):
    """A file given as an episode log is missing or is not one."""


USER_ERRORS: tuple[type[BaseException], ...] = (UserError, RobotUserError, PerceptionUserError)
