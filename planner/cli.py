"""The ``spacebed`` command line.

Exit codes: 0 ok, 1 infeasible plan or failed check, 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Callable, Sequence

from dynamics.params import RigParams, RobotParams, newton_to_kgf
from dynamics.robot import dual_arm_urdf, space_robot

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class InputError(ValueError):
    """Bad user input: the command exits with code 2 and prints the message."""


def _summary(_: argparse.Namespace) -> int:
    robot_params, rig = RobotParams(), RigParams()
    arm = robot_params.arm
    robot = space_robot(robot_params)
    model = robot.model
    print("spacebed default robot and rig")
    print(f"  space robot: {model.nq} configuration / {model.nv} velocity coordinates "
          f"(free-flyer base + {len(robot.arm_joint_names)} arm joints)")
    print(f"  base: {robot_params.base.mass_kg:.1f} kg")
    print(f"  per arm: {arm.mass_kg:.2f} kg, {arm.length_m:.2f} m "
          f"(links {', '.join(f'{l:.2f}' for l in arm.link_lengths_m)} m; "
          f"counterbalance {arm.counterbalance_mass_kg:.2f} kg at {arm.counterbalance_offset_m:.2f} m behind J5)")
    print("  DD limits per joint (J1..J6): torque "
          + ", ".join(f"{t:g}" for t in arm.torque_limits_Nm) + " N·m; speed "
          + ", ".join(f"{s:g}" for s in arm.speed_limits_rad_s) + " rad/s")
    g = rig.gravity_m_s2
    for gimbal, mass in (("J3", arm.lumped_mass_at_j3_kg), ("J5", arm.lumped_mass_at_j5_kg)):
        tension = mass * g
        print(f"  wire at {gimbal}: constant tension {tension:.2f} N ({newton_to_kgf(tension):.2f} kgf); "
              f"sensor range {rig.wires.sensor_min_N:.1f}..{rig.wires.sensor_max_N:.1f} N")
    print(f"  rig: suspension height {rig.suspension_height_m:.2f} m, controllers at "
          f"{rig.sample_period_s * 1e3:.0f} ms, tension loop {rig.tension_loop.natural_frequency_hz:.1f} Hz")
    return EXIT_OK


def _export_urdf(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(dual_arm_urdf(RobotParams()))
    tmp.replace(out)
    print(f"wrote {out}")
    return EXIT_OK


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spacebed", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    commands: dict[str, tuple[str, Callable[[argparse.Namespace], int]]] = {
        "summary": ("print the default robot and rig", _summary),
        "export-urdf": ("write the default dual-arm robot as URDF", _export_urdf),
    }
    for name, (help_text, handler) in commands.items():
        p = sub.add_parser(name, help=help_text)
        p.set_defaults(handler=handler)
        if name == "export-urdf":
            p.add_argument("--out", required=True, help="URDF file to write")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        return args.handler(args)
    except InputError as error:
        print(f"spacebed: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
