"""``dhdyn models``: the shipped robot models."""

from __future__ import annotations

from dhdyn.cli.common import table
from dhdyn.io.robot_file_read import load_model, shipped_models


def register(subparsers):
    parser = subparsers.add_parser(
        "models",
        help="list the shipped robot models",
        description="List the robot models shipped with dhdyn.\n\nexample:\n  dhdyn models",
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
    )
    parser.set_defaults(func=run)


def run(args) -> int:
    rows = []
    for name in shipped_models():
        model = load_model(name)
        text = model.description
        text = text if len(text) <= 72 else text[:69] + "..."
        rows.append((name, model.dof, model.n_joints, len(model.coupled_joints), text))
    print(table(["model", "dof", "DH rows", "coupled", "description"], rows, "lrrrl"))
    return 0
