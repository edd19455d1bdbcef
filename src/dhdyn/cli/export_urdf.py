"""``dhdyn export-urdf MODEL -o MODEL.urdf``: the robot as a URDF file (links, joints, mimics)."""

from __future__ import annotations

import argparse
from pathlib import Path

from dhdyn.cli.common import (
    add_constants_option,
    add_model_argument,
    default_file,
    note_replacing,
    parse_constants,
    table,
)
from dhdyn.io.urdf_write import DEFAULT_EFFORT, DEFAULT_VELOCITY, urdf_from_robot
from dhdyn.robot import load
from dhdyn.text import terminal_text


def register(subparsers):
    parser = subparsers.add_parser(
        "export-urdf",
        help="write a model as a URDF file (for Pinocchio, ROS tools)",
        description=(
            "Write a model as URDF: one link per DH row with its inertial, one joint per row\n"
            "(origin from the DH table), a massless link <row>_frame at each DH frame, and\n"
            "coupled rows as <mimic> joints of the row that carries their coordinate.\n"
            f"Missing effort / velocity limits are written as {DEFAULT_EFFORT:g} / "
            f"{DEFAULT_VELOCITY:g}; a revolute\ncoordinate without position limits becomes a "
            "continuous joint.\n\n"
            "examples:\n"
            "  dhdyn export-urdf davinci-xi -o davinci-xi.urdf\n"
            "  dhdyn export-urdf puma560 --set d3=0.16 -o puma.urdf"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    add_constants_option(parser)
    parser.add_argument(
        "-o", "--output", metavar="URDF", help="output file (default: MODEL.urdf, in this folder)"
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    robot = load(args.model, constants=parse_constants(args.set))
    doc = urdf_from_robot(robot)
    path = args.output or default_file(robot.name, ".urdf")
    note_replacing(path)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    doc.write(path)
    print(f"{terminal_text(robot.name)}: URDF written to {terminal_text(path)}")
    rows = list(zip(robot.coordinates, doc.coordinate_joints, strict=True))
    print(table(["coordinate", "URDF joint"], rows))
    if doc.mimics:
        mimic_rows = [
            (n, m.joint, f"{m.multiplier:g}", f"{m.offset:.6g}") for n, m in doc.mimics.items()
        ]
        print("\nmimic joints (value = multiplier * joint + offset):")
        print(table(["joint", "follows", "multiplier", "offset"], mimic_rows, "lllr"))
    if doc.notes:
        grouped: dict[str, list[str]] = {}
        for note in doc.notes:
            joint, _, what = note.partition(": ")
            grouped.setdefault(what, []).append(joint)
        print("\ndefaults written where the robot file gives none:")
        for what, joints in grouped.items():
            print(f"  {terminal_text(what)}: {terminal_text(', '.join(joints))}")
    return 0
