"""``dhdyn import-urdf ARM.urdf -o ARM.toml``: a URDF file as a readable dhdyn robot file."""

from __future__ import annotations

import argparse
from pathlib import Path

from dhdyn.io.urdf_import import write_robot_file


def register(subparsers):
    parser = subparsers.add_parser(
        "import-urdf",
        help="write a URDF file as a dhdyn robot file (modified DH)",
        description=(
            "Read a URDF (revolute, continuous, prismatic, fixed and mimic joints, inertials,\n"
            "trees, limits) and write it as a robot file: joints whose axes fit DH become DH\n"
            "rows, others a fixed origin transform plus a row; mimic joints become coupled\n"
            "rows. The file is checked by loading it. dhdyn.load('arm.urdf') does the same in\n"
            "Python.\n\n"
            "examples:\n"
            "  dhdyn import-urdf panda.urdf -o panda.toml\n"
            "  dhdyn show panda.toml"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("urdf", help="the URDF file")
    parser.add_argument(
        "-o", "--output", metavar="TOML", help="output file (default: the URDF's name, .toml)"
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    from dhdyn.text import terminal_text

    path = Path(args.output or Path(args.urdf).with_suffix(".toml").name)
    model = write_robot_file(args.urdf, path)  # written only once it loads
    name, shown = terminal_text(model.name), terminal_text(path)
    print(f"{name}: {model.dof} coordinates, {model.n_joints} rows written to {shown}")
    return 0
