"""``handover ur-emulator``: a UR e-Series controller on loopback, around the simulated UR5e."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

NAME = "ur-emulator"
HELP = (
    "emulate a UR5e's controller (dashboard, RTDE, script ports, Robotiq socket) on one "
    "address, driving the simulated arm and the scenario's person: ur-rtde connects to it"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="the address to listen on (default 127.0.0.1; ur-rtde uses fixed ports, so "
        "several emulators need several addresses: 127.0.0.2, 127.0.0.3, ...)",
    )
    parser.add_argument(
        "--scenario",
        default="cooperative",
        metavar="NAME|FILE",
        help="the scenario whose person and object the arm meets (default: cooperative); "
        "reported as the loaded program /programs/handover-emulator/NAME.urp",
    )
    parser.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for the ground-truth log truth.jsonl (default: runs/<time>-ur-emulator-...)",
    )
    parser.add_argument(
        "--inject",
        action="append",
        default=[],
        metavar="KIND@ANCHOR+S",
        help="schedule an event: KIND protective_stop, program_stop or network_loss; ANCHOR "
        "load, grasp, transport or present; S seconds after it (repeatable)",
    )
    parser.add_argument(
        "--powered-off",
        action="store_true",
        help="start powered off (robot mode POWER_OFF) instead of RUNNING",
    )
    parser.add_argument(
        "--local-control",
        action="store_true",
        help="report local control (is in remote control: false)",
    )
    parser.add_argument(
        "--polyscope",
        default="5.21.0.0",
        metavar="X.Y.Z.B",
        help="the controller and PolyScope version to report (default 5.21.0.0)",
    )
    parser.add_argument(
        "--free-run",
        action="store_true",
        help="keep the 500 Hz clock even while a client streams servoJ, as a real "
        "controller does (default: one tick per servo command then, never faster than the "
        "wall clock, so that a loaded computer's stalls never reach the arm)",
    )
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the emulator's clock under SCHED_FIFO at priority N (Linux; default: off)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="stop after S seconds (default: run until interrupted)",
    )


def run(args: argparse.Namespace) -> int:
    from handover.emulator.controller import Identity, Injection
    from handover.emulator.emulator import EmulatorConfig, UrEmulator
    from handover.episode import make_out_dir
    from handover.errors import UserError
    from handover.world.scenario import load_scenario

    try:
        injections = tuple(Injection.parse(text) for text in args.inject)
    except ValueError as exc:
        raise UserError(f"--inject {exc}") from None
    parts = args.polyscope.split(".")
    if len(parts) != 4 or not all(p.isdigit() for p in parts):
        raise UserError(f"--polyscope {args.polyscope!r}: expected four numbers, e.g. 5.21.0.0")
    if not 0 <= args.realtime_priority <= 99:
        raise UserError("--realtime-priority: expected 0 (off) to 99")
    name = load_scenario(args.scenario).name  # a bad scenario fails before anything listens
    out = make_out_dir(args.out, f"ur-emulator-{name}")
    version = (int(parts[0]), int(parts[1]), int(parts[2]), int(parts[3]))
    config = EmulatorConfig(
        host=args.host,
        scenario=args.scenario,
        seed=args.seed,
        out_dir=out,
        powered=not args.powered_off,
        remote_control=not args.local_control,
        identity=Identity(controller_version=version),
        injections=injections,
        realtime_priority=args.realtime_priority,
        lockstep=not args.free_run,
    )
    emulator = UrEmulator(config)
    try:
        emulator.start()
    except OSError as exc:
        emulator.close()
        raise UserError(f"{exc} (another emulator or program on that address?)") from None
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    sys.stderr.write(f"{emulator.describe()}\nready (Ctrl-C to stop)\n")
    sys.stderr.flush()
    try:
        done.wait(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        emulator.close()
    sys.stderr.write(f"stopped; ground truth in {emulator.truth_path}\n")
    return 0
