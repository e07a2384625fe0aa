"""The checks every command makes of its flags and output places before anything runs, and
its one way of printing JSON.

A bad value is a :class:`~handover.errors.UserError` naming the flag, the value and what was
expected, which the CLI prints as one line with exit code 2. ``--seed`` is checked by
argparse itself (:func:`seed`, its ``type``). :func:`json_text` is strict JSON: a number that
is not finite becomes ``null`` (JSON has no NaN, and ``json.dumps`` would write the token).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from handover.errors import UserError

#: The largest seed (numpy's generators take any integer; this bounds a typo's digits).
MAX_SEED = 2**63 - 1


def seed(text: str) -> int:
    """argparse ``type`` of ``--seed``: an integer 0..2**63-1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected an integer >= 0") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"{value}: expected an integer 0..2**63-1")
    return value


def _writable_folder(folder: Path, flag: str, shown: Path) -> None:
    """Create ``folder`` if needed and prove a file can be written in it."""
    for above in (folder, *folder.parents):
        if above.exists():
            if not above.is_dir():
                raise UserError(f"{flag} {shown}: {above} exists and is not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-check-")
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        raise UserError(f"{flag} {shown}: {folder} exists and is not a folder") from None
    except OSError as exc:
        raise UserError(f"{flag} {shown}: cannot write there ({exc.strerror or exc})") from None


def out_folder(path: Path | None, flag: str = "--out") -> None:
    """``path`` (a folder the command writes into) is a folder or can be made one, and
    writable; None (the command's default place) is checked where it is made."""
    if path is None:
        return
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {path}: exists and is not a folder")
    _writable_folder(path, flag, path)


def out_file(path: Path | None, flag: str = "--out") -> None:
    """``path`` (a file the command writes) is not a folder and its folder exists and is
    writable."""
    if path is None:
        return
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder, expected a file name")
    folder = path.parent
    if not folder.is_dir():
        raise UserError(f"{flag} {path}: folder {folder} does not exist")
    _writable_folder(folder, flag, path)


def in_file(path: Path | None, flag: str) -> None:
    """``path`` (a file the command reads) exists and is a file."""
    if path is None:
        return
    if not path.exists():
        raise UserError(f"{flag} {path}: no such file")
    if path.is_dir():
        raise UserError(f"{flag} {path}: is a folder, expected a file")


def finite(value: float, flag: str, low: float, high: float, unit: str = "") -> None:
    """``value`` is a finite number in [low, high]."""
    if not (math.isfinite(value) and low <= value <= high):
        raise UserError(f"{flag} {value}: expected {low:g}..{high:g}{' ' + unit if unit else ''}")


def _strict(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    return value


def json_text(value: Any, indent: int | None = None) -> str:
    """``value`` as strict JSON (non-finite numbers as ``null``), one object, a newline."""
    return json.dumps(_strict(value), indent=indent, allow_nan=False) + "\n"
