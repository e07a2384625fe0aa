"""``handover calibrate``: identify the wrist sensor's bias and the load it carries.

In simulation (the only backend here) the arm grasps an object of ``--payload-mass`` kg, moves
with Ruckig through ``--poses`` well-spread rest poses inside the joint limits, averages the raw
reading at each and identifies bias, mass and centre of mass of *everything on the sensor*
(gripper + object together: what the compensator needs). It then checks the result on a
validation motion without contact: ``residual_rms_n`` is the RMS of the compensated force
magnitude there. ``--out FILE`` writes the result as TOML for a robot's set-up.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

NAME = "calibrate"
HELP = "identify the wrist sensor bias and the payload (gripper + object) in simulation"

#: Heaviest object accepted [kg]: with the 0.9 kg gripper it stays inside the UR5e's 5 kg
#: payload and the sensor's 50 N range.
MAX_OBJECT_MASS_KG = 4.0
MAX_POSES = 64
#: Home pose: tool pointing down in front of the base [rad].
HOME_RAD = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
#: Offsets [rad] of the validation motion's via pose from home (joints 1-6).
VALIDATION_OFFSET_RAD = (0.8, 0.4, -0.5, 0.7, 0.6, 1.2)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--payload-mass",
        type=float,
        default=0.5,
        metavar="M",
        help=f"mass of the simulated object in the gripper [kg], 0..{MAX_OBJECT_MASS_KG:g} "
        "(default 0.5)",
    )
    parser.add_argument(
        "--poses", type=int, default=8, metavar="N", help="number of rest poses, >= 4 (default 8)"
    )
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="random seed")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument(
        "--out", type=Path, default=None, metavar="FILE", help="write the result as TOML"
    )


def _check_args(args: argparse.Namespace) -> None:
    from handover.errors import UserError

    mass = args.payload_mass
    if not (math.isfinite(mass) and 0.0 <= mass <= MAX_OBJECT_MASS_KG):
        raise UserError(f"--payload-mass {mass}: expected a mass in [0, {MAX_OBJECT_MASS_KG:g}] kg")
    if not 4 <= args.poses <= MAX_POSES:
        raise UserError(
            f"--poses {args.poses}: expected 4..{MAX_POSES} poses "
            "(identification needs at least 4 orientations)"
        )
    if args.out is not None and not args.out.parent.is_dir():
        raise UserError(f"--out {args.out}: no such directory {args.out.parent}")


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    import numpy as np

    from handover.world.sim_params import load_sim_params
    from robot.backend import GripperState
    from robot.compensation import JointAccelerationEstimator, WristCompensator
    from robot.identification import calibrate_payload, move_to
    from robot.model import InertialParams, UR5eModel
    from robot.sim import SimUR5e
    from robot.trajectory import JointTrajectory, MotionLimits

    rng = np.random.default_rng(args.seed)
    object_rng, sim_rng = rng.spawn(2)
    # The object sits between the fingers, 0.13-0.17 m out, a few mm off the axis.
    com = (*object_rng.uniform(-0.01, 0.01, 2), object_rng.uniform(0.13, 0.17))
    side = 0.06  # [m] a small box
    inertia = args.payload_mass * side**2 / 6.0
    payload = InertialParams(
        float(args.payload_mass),
        (float(com[0]), float(com[1]), float(com[2])),
        (inertia, inertia, inertia, 0.0, 0.0, 0.0),
    )
    home = np.array(HOME_RAD)
    params = load_sim_params()
    sim = SimUR5e(params, payload, sim_rng, home)
    sim.set_gripper(True)
    while sim.read().gripper is not GripperState.CLOSED:
        sim.command_joints(home)
        sim.sync()

    model = UR5eModel()
    limits = MotionLimits()

    def progress(i: int, n: int) -> None:
        sys.stderr.write(f"calibrate: pose {i}/{n} (sim time {sim.read().t_s:.1f} s)\n")

    estimate = calibrate_payload(sim, model, args.poses, limits, progress=progress)

    # Validation: home -> via pose -> home without contact, compensated with the estimate.
    sys.stderr.write("calibrate: validation motion\n")
    compensator = WristCompensator(model, estimate.bias, estimate.to_inertial_params())
    accel = JointAccelerationEstimator(dt_s=sim.period_s)
    move_to(sim, home, limits)
    magnitudes = []
    for goal in (home + np.array(VALIDATION_OFFSET_RAD), home):
        trajectory = JointTrajectory(sim.read().q_rad, limits, dt_s=sim.period_s)
        trajectory.set_target(goal)
        while not trajectory.done:
            sim.command_joints(trajectory.step().q_rad)
            sim.sync()
            s = sim.read()
            ddq = accel.update(s.dq_rad_s)
            contact = compensator.update(s.q_rad, s.dq_rad_s, ddq, s.wrench_sensor)
            magnitudes.append(contact.force_norm_n)
    residual_rms = float(np.sqrt(np.mean(np.square(magnitudes))))

    true_load = sim.truth.tool.combined(sim.truth.payload)
    result: dict[str, Any] = {
        "identified": "gripper+object",
        "mass_kg": estimate.mass_kg,
        "com_m": [float(c) for c in estimate.com_m],
        "bias": [float(b) for b in estimate.bias],
        "residual_rms_n": residual_rms,
        "fit_residual_rms_n": estimate.residual_rms_n,
        "condition_number": estimate.condition_number,
        "poses": args.poses,
        "seed": args.seed,
        "object_mass_kg": estimate.mass_kg - model.tool.mass_kg,
        "true_mass_kg": true_load.mass_kg,
        "true_com_m": [float(c) for c in true_load.com_m],
        "true_bias": [float(b) for b in sim.truth.bias_sensor],
        "true_object_mass_kg": payload.mass_kg,
        "mass_error_g": 1000.0 * (estimate.mass_kg - true_load.mass_kg),
        "com_error_mm": 1000.0 * float(np.linalg.norm(estimate.com_m - np.array(true_load.com_m))),
    }
    if args.out is not None:
        _write_toml(args.out, result)
        sys.stderr.write(f"calibrate: wrote {args.out}\n")
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    else:
        c = result["com_m"]
        sys.stdout.write(
            f"load on the sensor (gripper + object): {result['mass_kg']:.4f} kg "
            f"(true {result['true_mass_kg']:.4f} kg), centre of mass "
            f"[{c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f}] m (error {result['com_error_mm']:.2f} mm)\n"
            f"bias [N, Nm]: {' '.join(f'{b:+.3f}' for b in result['bias'])}\n"
            f"condition number {result['condition_number']:.2f}; compensated force RMS over "
            f"the validation motion {residual_rms:.3f} N\n"
        )
    return 0


def _write_toml(path: Path, result: dict[str, Any]) -> None:
    from handover.config import to_toml_value
    from handover.errors import UserError

    keys = ("mass_kg", "com_m", "bias", "condition_number", "residual_rms_n")
    lines = [
        "# Written by `handover calibrate` (simulation, seed "
        f"{result['seed']}, {result['poses']} poses).",
        "# Everything on the wrist sensor (gripper + object): mass [kg], centre of mass [m] in",
        "# the flange frame, sensor bias [N, Nm] in the sensor frame.",
        "[payload]",
        *(f"{key} = {to_toml_value(result[key])}" for key in keys),
    ]
    try:
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"--out {path}: cannot write: {exc.strerror}") from None
