"""Typed, validated configuration: TOML files into frozen dataclasses.

:func:`load_toml` reads a file; :func:`from_mapping` turns a mapping into a (nested) frozen
dataclass, checking every field against the dataclass's type hints before the robot moves.
Any problem raises :class:`~handover.errors.ConfigError` naming the file, the dotted field
path (``taker.actions[2].force_n``) and what was expected. Range checks live in each
dataclass's ``__post_init__`` (raising ``ValueError`` or a layer's ``ParameterError``) and are
reported the same way.

A file is checked before it is parsed (missing, a folder, unreadable, larger than
:data:`MAX_FILE_B`, not UTF-8 text, TOML syntax), and every number after: a float must be
finite (TOML allows ``nan`` and ``inf``); a field whose dataclass field has
``metadata={"allow_inf": True}`` may be infinite (a limit that can be "none"), never NaN.

Supported field types: ``bool``, ``int``, ``float`` (ints accepted), ``str``, ``Literal[...]``,
``tuple[float, ...]`` / ``tuple[float, float, float]``, nested dataclasses, ``tuple[D, ...]``
of dataclasses (TOML arrays of tables), ``X | None``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from handover.errors import ConfigError

T = TypeVar("T")

#: The repository's configuration folder (``sim_configs/`` beside the packages).
SIM_CONFIGS = Path(__file__).resolve().parent.parent / "sim_configs"


class FieldError(ValueError):
    """A range error on one field of a configuration dataclass, raised in ``__post_init__``;
    :func:`from_mapping` reports it with the file and the dotted path."""

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field}: {reason}")

    def __reduce__(self) -> tuple[type, tuple[object, ...]]:  # pickles across processes
        return type(self), (self.field, self.value, self.reason)


#: The largest configuration or scenario file read [bytes] (the shipped ones are a few KB).
MAX_FILE_B = 1_000_000


def read_text_file(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of ``path``; ConfigError (naming the file) if it is missing, a folder,
    unreadable, larger than :data:`MAX_FILE_B` or not UTF-8 text."""
    p = Path(path)
    try:
        if p.is_dir():
            raise ConfigError(str(p), "(file)", f"is a folder, expected a {what}")
        with p.open("rb") as fh:
            data = fh.read(MAX_FILE_B + 1)
    except FileNotFoundError:
        raise ConfigError(str(p), "(file)", "no such file") from None
    except OSError as exc:
        raise ConfigError(str(p), "(file)", f"cannot read: {exc.strerror or exc}") from None
    if len(data) > MAX_FILE_B:
        raise ConfigError(str(p), "(file)", f"larger than {MAX_FILE_B} bytes: not a {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(
            str(p),
            f"(line {line})",
            f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
            f"expected a {what}",
        ) from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing, unreadable or malformed file raises ConfigError naming it
    (the line and column of a syntax error)."""
    text = read_text_file(path, "TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "(syntax)", str(exc)) from None


def load_dataclass(cls: type[T], path: str | Path, section: str | None = None) -> T:
    """Load ``path`` (optionally only its ``[section]``) into the frozen dataclass ``cls``."""
    data: Any = load_toml(path)
    if section is not None:
        if section not in data:
            return from_mapping(cls, {}, source=str(path), prefix=section)
        data = data[section]
    return from_mapping(cls, data, source=str(path), prefix=section or "")


def from_mapping(cls: type[T], data: Any, source: str = "", prefix: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; errors name ``source`` and the field path."""
    if not isinstance(data, Mapping):
        raise ConfigError(source, prefix or "(top)", f"expected a table, got {_kind(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            source,
            _join(prefix, unknown[0]),
            f"unknown field (expected one of: {', '.join(sorted(fields))})",
        )
    kwargs: dict[str, Any] = {}
    for name, field in fields.items():
        path = _join(prefix, name)
        if name not in data:
            no_default = (
                field.default is dataclasses.MISSING
                and field.default_factory is dataclasses.MISSING
            )
            if no_default:
                raise ConfigError(source, path, "missing required field")
            continue
        allow_inf = bool(field.metadata.get("allow_inf", False))
        kwargs[name] = _convert(hints[name], data[name], source, path, allow_inf)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        field_name = getattr(exc, "field", None)
        reason = getattr(exc, "reason", None) or str(exc)
        value = getattr(exc, "value", None)
        if field_name is not None:
            shown = f"{reason} (got {value!r})" if value is not None else reason
            raise ConfigError(source, _join(prefix, str(field_name)), shown) from None
        raise ConfigError(source, prefix or "(top)", reason) from None


def _convert(tp: Any, value: Any, source: str, path: str, allow_inf: bool = False) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        non_none = [a for a in args if a is not type(None)]
        if value is None and len(non_none) < len(args):
            return None
        if len(non_none) == 1:
            return _convert(non_none[0], value, source, path, allow_inf)
        for candidate in non_none:
            try:
                return _convert(candidate, value, source, path, allow_inf)
            except ConfigError:
                continue
        raise ConfigError(source, path, f"expected {tp}, got {_kind(value)}")
    if origin is typing.Literal:
        if value not in args:
            allowed = " | ".join(repr(a) for a in args)
            raise ConfigError(source, path, f"expected one of {allowed}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        return from_mapping(tp, value, source, path)  # type: ignore[arg-type]
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(source, path, f"expected an array, got {_kind(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, source, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(
                source, path, f"expected an array of {len(args)} values, got {len(value)}"
            )
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, source, f"{path}[{i}]") for i, (a, v) in pairs)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, path, f"expected true or false, got {_kind(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(source, path, f"expected a number, got {_kind(value)}")
        number = float(value)
        if math.isnan(number) or (math.isinf(number) and not allow_inf):
            raise ConfigError(source, path, f"expected a finite number, got {value!r}")
        return number
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, path, f"expected an integer, got {_kind(value)}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(source, path, f"expected a string, got {_kind(value)}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"config field {path}: unsupported type {tp!r}")


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, int | float):
        return f"number {value!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, Mapping):
        return "a table"
    return type(value).__name__


def to_toml_value(value: Any) -> str:
    """Format a scalar, tuple or string as a TOML value (for files the product writes)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(to_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")
