"""``handover check-robot``: a real UR5e's preflight, before anything moves.

Exit codes: 0 no problem found, 1 problems found (listed), 2 a usage or connection error.
"""

from __future__ import annotations

import argparse
import json
import sys

NAME = "check-robot"
HELP = (
    "check a UR5e before a handover: versions, robot and safety mode, remote control, the "
    "payload set on the controller, the raw wrist wrench at rest and the RTDE rate (moves nothing)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot-ip", required=True, help="the UR5e's IP address or host name")
    parser.add_argument(
        "--seconds",
        type=float,
        default=1.0,
        help="how long to read the wrist sensor at rest (default 1 s)",
    )
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")


def _text(report: dict[str, object]) -> str:
    wrench = report["wrench_at_rest"]
    lines = [
        f"robot {report['robot_ip']}: {report['robot_model']} serial {report['serial_number']}",
        f"  PolyScope {report['polyscope_version']}, controller {report['controller_version']}",
        f"  robot mode {report['robot_mode']}, safety mode {report['safety_mode']}, "
        f"program {report['runtime_state']}, remote control {report['remote_control']}",
        f"  payload on the controller {report['payload_kg']} kg at {report['payload_cog_m']} m "
        f"(configured {report['expected_payload_kg']} kg at {report['expected_payload_cog_m']} m)",
    ]
    if isinstance(wrench, dict):
        lines.append(
            f"  raw wrench at rest: mean {wrench['mean']}, std {wrench['std']} "
            f"({wrench['samples']} samples)"
        )
    lines.append(f"  RTDE: {report['rtde_rate_hz']} Hz of {report['rtde_requested_hz']} Hz")
    if report["emulator_scenario"]:
        lines.append(f"  this is the project's emulator, scenario {report['emulator_scenario']}")
    for note in report["notes"]:  # type: ignore[attr-defined]
        lines.append(f"  note: {note}")
    problems = report["problems"]
    if problems:
        lines.append("PROBLEMS:")
        lines.extend(f"  - {p}" for p in problems)  # type: ignore[attr-defined]
    else:
        lines.append("OK: nothing found that would stop a handover")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from handover.errors import UserError
    from robot.errors import BackendError
    from robot.model import ROBOTIQ_2F85
    from robot.ur_preflight import run_preflight
    from robot.ur_rtde import check_robot_address

    check_robot_address(args.robot_ip)
    if not 0.1 <= args.seconds <= 60.0:
        raise UserError("--seconds: expected 0.1 to 60")
    try:
        report = run_preflight(args.robot_ip, ROBOTIQ_2F85, sample_s=args.seconds).as_dict()
    except BackendError as exc:
        raise UserError(f"cannot check the UR5e at {args.robot_ip}: {exc}") from exc
    if args.json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")
    else:
        sys.stdout.write(_text(report))
    return 0 if report["ok"] else 1
