"""``dhdyn codegen MODEL --lang c|python|matlab -o DIR``: generated code and its cost."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dhdyn.cli.common import (
    add_constants_option,
    add_model_argument,
    note_replacing,
    parse_constants,
    progress,
    table,
)
from dhdyn.robot import load
from dhdyn.text import terminal_text

COLUMNS = ("adds", "mults", "divs", "trig", "other", "total")


def register(subparsers):
    from dhdyn.codegen import OPTIONAL_FUNCTIONS, languages

    parser = subparsers.add_parser(
        "codegen",
        help="generate C, Python/NumPy or MATLAB/Octave code of a model's dynamics",
        description=(
            "Generate the kinematics and dynamics of a model (inverse dynamics, B, C, phi, g,\n"
            "forward kinematics, Jacobian, forward dynamics) as source code, print the\n"
            "operation count of each generated function and store it in DIR/opcounts.json.\n\n"
            "examples:\n"
            "  dhdyn codegen davinci-xi --lang c -o build/davinci\n"
            "  dhdyn codegen puma560 --lang python -o gen --constants numeric\n"
            "  dhdyn codegen polar --lang matlab -o matlab/polar --set m2=1.2\n"
            "  dhdyn codegen puma560 --lang c -o build/puma --extra regressor"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_model_argument(parser)
    parser.add_argument(
        "--lang",
        required=True,
        choices=[*languages(), "casadi"],
        help="target language (casadi: serialised casadi.Functions and CasADi's C, "
        "docs/derivatives.md)",
    )
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--constants",
        choices=("symbolic", "numeric"),
        default=None,
        help="constants as parameters of the code (default) or their values baked in "
        "(always, for casadi)",
    )
    parser.add_argument(
        "--extra",
        action="append",
        default=[],
        choices=OPTIONAL_FUNCTIONS,
        help="also generate this function: regressor (Y with tau = Y pi, docs/identification.md), "
        "dtau_dq, dtau_dqd (derivatives of tau, docs/derivatives.md), rnea_derivatives (the "
        "two and B stacked, from one pass), forward_dynamics_derivatives (d qdd / dq, "
        "d qdd / dqd, B^-1 stacked, from the forward dynamics and rnea_derivatives, which it "
        "brings; written wherever rnea_derivatives is)",
    )
    add_constants_option(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    from dhdyn.codegen import EXPRESSION_FUNCTIONS, collect, generate
    from dhdyn.codegen.common import DERIVED_ROW, composed_functions

    robot = load(args.model, constants=parse_constants(args.set))
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output {terminal_text(out)} exists and is not a folder")
    if args.lang == "casadi":
        return _run_casadi(robot, args, out)
    args.constants = args.constants or "symbolic"
    with progress(
        f"deriving and simplifying {terminal_text(robot.name)} ({args.constants} constants)"
    ):
        functions = EXPRESSION_FUNCTIONS + tuple(dict.fromkeys(args.extra))
        cmodel = collect(robot, constants=args.constants, functions=functions)
    files = generate(robot, args.lang, model=cmodel)
    counts = cmodel.operation_counts()
    note_replacing(*(out / name for name in [*files, "opcounts.json"]))
    out.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (out / name).write_text(text, encoding="utf-8")
    record = {
        "model": robot.name,
        "language": args.lang,
        "constants": args.constants,
        "functions": counts,  # per state
        "per_parameter_set": cmodel.derived_count.as_dict(),  # the derived constants
    }
    (out / "opcounts.json").write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    rows = [(name, *(c[k] for k in COLUMNS)) for name, c in counts.items()]
    if cmodel.derived:
        rows.append((DERIVED_ROW, *(record["per_parameter_set"][k] for k in COLUMNS)))
    print(
        f"{terminal_text(robot.name)}: {len(files)} {args.lang} file(s) written to "
        f"{terminal_text(out)}"
    )
    print()
    print(table(("function", *COLUMNS), rows, "l" + "r" * len(COLUMNS)))
    print()
    print("forward_dynamics = mass_matrix + inverse_dynamics(qdd = 0) + a Cholesky solve")
    if composed_functions(cmodel):
        print(
            "forward_dynamics_derivatives = forward_dynamics + rnea_derivatives at its qdd + "
            "solves with the same Cholesky factor"
        )
    if cmodel.derived:
        print(
            f"counts per state; '{DERIVED_ROW}': the {len(cmodel.derived)} derived constants "
            "(what reads only the constants), computed once per parameter set"
        )
    print(f"operation counts also in {out / 'opcounts.json'}")
    return 0


def _run_casadi(robot, args, out: Path) -> int:
    """``--lang casadi``: the functions of ``dhdyn.casadi(robot)``, constants substituted."""
    from dhdyn.casadi_functions import CasadiModel, write_casadi

    if args.constants == "symbolic":
        raise ValueError("--lang casadi bakes the constants in: use --constants numeric")
    if args.extra:
        raise ValueError("--lang casadi always writes the regressor: drop --extra")
    note_replacing(out / "casadi_functions.c")
    with progress(f"building the CasADi functions of {robot.name}"):
        files = write_casadi(robot, out)
    print(f"{robot.name}: {len(files)} casadi file(s) written to {out}")
    print(", ".join(CasadiModel.names))
    print("load one with casadi.Function.load(path); casadi_functions.c is CasADi's C of all")
    return 0
