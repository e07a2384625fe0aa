"""The controller configuration a test runs with: a :class:`ControllerConfig`, a
``controller.toml`` path, or the defaults.

:func:`controller_config` accepts any of them. A path is read with :mod:`tomllib` into the
same frozen dataclasses ``handover`` loads (``behaviors/`` does not import ``handover/``, whose
:func:`handover.config.load_dataclass` gives the CLI's fuller messages): every table and field
is optional, an unknown one is an error, arrays become tuples, and each dataclass checks its
ranges as always. Errors are :class:`perception.errors.ParameterError` naming the file and the
dotted field (``gate.dwell_s``).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from behaviors.config import ControllerConfig
from perception.errors import ParameterError

#: What a test may give as its configuration: the dataclass, a controller.toml path, or
#: None for the defaults (which equal the shipped ``sim_configs/controller.toml``).
ConfigSource = ControllerConfig | str | os.PathLike[str] | None

_T = TypeVar("_T")


def controller_config(source: ConfigSource = None) -> ControllerConfig:
    """The :class:`ControllerConfig` that ``source`` names (see :data:`ConfigSource`)."""
    if source is None:
        return ControllerConfig()
    if isinstance(source, ControllerConfig):
        return source
    return load_controller_toml(source)


def load_controller_toml(path: str | os.PathLike[str]) -> ControllerConfig:
    """Read a ``controller.toml`` into a :class:`ControllerConfig`. An unknown or out-of-range
    field raises :class:`ParameterError` naming the file and the field; a file that is no
    TOML a ``ValueError`` naming the file; a missing one ``FileNotFoundError``."""
    p = Path(path)
    with p.open("rb") as fh:  # a missing file raises FileNotFoundError, naming it
        try:
            data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{p}: not valid TOML: {exc}") from None
    return _build(ControllerConfig, data, str(p), "")


def _build(cls: type[_T], data: Any, source: str, prefix: str) -> _T:
    where = f"{source}: {prefix or '(top)'}"
    if not isinstance(data, dict):
        raise ParameterError(where, data, "expected a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        dotted = f"{prefix}.{name}" if prefix else name
        spec = fields.get(name)
        if spec is None:
            expected = ", ".join(sorted(fields))
            raise ParameterError(f"{source}: {dotted}", value, f"unknown field ({expected})")
        nested = spec.default_factory
        if dataclasses.is_dataclass(nested) and isinstance(nested, type):
            kwargs[name] = _build(nested, value, source, dotted)
        else:
            kwargs[name] = tuple(value) if isinstance(value, list) else value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        dotted = f"{prefix}.{exc.field}" if prefix and "." not in exc.field else exc.field
        raise ParameterError(f"{source}: {dotted}", exc.value, exc.reason) from None
    except (TypeError, ValueError) as exc:
        raise ParameterError(where, data, str(exc)) from None
