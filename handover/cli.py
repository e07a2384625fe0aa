"""The ``handover`` command: one subcommand per module in :mod:`handover.commands`.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` and imports its heavy dependencies (torch, pinocchio) inside ``run``
so that ``handover --help`` stays fast. A user error (bad file, bad argument, bad value)
becomes one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from handover.errors import USER_ERRORS

#: Command modules, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "sim_check",
    "calibrate",
    "dataset",
    "compare",
    "train",
    "classify",
    "replay",
    "tune",
    "view",
    "ur_emulator",
    "check_robot",
    "bench",
)


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line and exits 2 (argparse's own code)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="handover",
        description="Robot-to-human handover controller for a UR5e, driven by its wrist "
        "force-torque sensor: the simulated demo, gesture models, calibration, tuning.",
        epilog="Each command has its own --help. User errors exit with code 2.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for module_name in COMMANDS:
        try:
            module = importlib.import_module(f"handover.commands.{module_name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"handover.commands.{module_name}":
                continue  # command not built yet
            raise
        cmd = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args._run(args))
    except USER_ERRORS as exc:
        sys.stderr.write(f"handover {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"handover {args.command}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
