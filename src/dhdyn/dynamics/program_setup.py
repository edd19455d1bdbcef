"""What every straight-line program of one model starts from (:class:`Setup`).

The rate symbols and gravity shared by the programs of :mod:`dhdyn.dynamics.straightline`,
:mod:`dhdyn.dynamics.mass_matrix_program` and :mod:`dhdyn.dynamics.rnea_derivatives_program`,
the joint coupling and the body parameters named in a program, the timing of each build and
the progress lines.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import sympy as sp
from sympy.core.parameters import distribute

from dhdyn.dynamics.inputs import GRAVITY_SYMBOLS, exact_gravity, rate_symbols
from dhdyn.dynamics.newton_euler import BodyParameters, parameters_about_reference
from dhdyn.dynamics.program import Program
from dhdyn.dynamics.recording import Vec, inertia_matrix
from dhdyn.model.parameters import symbolic_parameters
from dhdyn.model.robot_model import RobotModel
from dhdyn.ops import SympyOps


@dataclass
class Setup:
    """What every program of one model starts from."""

    model: RobotModel
    substitute: bool
    gravity: sp.Matrix
    qd: tuple
    qdd: tuple
    timings: dict = field(default_factory=dict)
    progress: Callable[[str], None] | None = None


def joint_coupling(setup: Setup, program: Program, qd=None):
    """Joint values, J (joints x dof) and (dJ/dt) qd, their entries named in ``program``."""
    model = setup.model
    coupling = model.coupling
    subs = model.constant_values if setup.substitute else {}
    values = coupling.values.xreplace(subs) if subs else coupling.values
    J = coupling.J.xreplace(subs) if subs else coupling.J
    rates = dict(zip(coupling.qd, setup.qd if qd is None else qd, strict=True))
    Jdot_qd = coupling.Jdot_qd.xreplace(rates)
    Jdot_qd = Jdot_qd.xreplace(subs) if subs else Jdot_qd
    with distribute(True):
        values = program.bind_matrix(values)
        J = program.bind_matrix(J)
    return values, J, program.bind_matrix(Jdot_qd)


def is_identity(J: sp.Matrix) -> bool:
    return J.rows == J.cols and all(
        J[i, j] == (1 if i == j else 0) for i in range(J.rows) for j in range(J.cols)
    )


def report(setup: Setup, what: str, temporaries: int) -> None:
    if setup.progress is not None:
        setup.progress(f"{setup.model.name}: {what} ({temporaries} temporaries)")


def setup_for(
    model: RobotModel,
    constants: str = "symbolic",
    gravity: str = "numeric",
    progress: Callable[[str], None] | None = None,
) -> Setup:
    """The shared inputs of the programs: the rate symbols and gravity (numbers of the model,
    or the symbols ``gravity_x, gravity_y, gravity_z``)."""
    qd, qdd = rate_symbols(model)
    g = sp.Matrix(GRAVITY_SYMBOLS) if gravity == "symbolic" else exact_gravity(model)
    return Setup(model, constants == "numeric", g, qd, qdd, progress=progress)


def timed(setup: Setup, key: str, build: Callable[[], tuple]):
    """``build()``, its seconds in ``setup.timings[key]`` and in the program's ``seconds``."""
    t0 = time.perf_counter()
    out = build()
    setup.timings[key] = out[0].seconds = time.perf_counter() - t0
    return out


def body_parameters(
    model: RobotModel, program: Program, substitute: bool, fold: Callable | None = None
):
    """Per row: the row's parameters and its :class:`BodyParameters` (named in ``program``:
    with symbolic constants these temporaries read only constants), from the standard
    parameters about Q of :func:`dhdyn.dynamics.newton_euler.parameters_about_reference`
    (the numeric path's are :func:`dhdyn.dynamics.newton_euler.numeric_bodies`); ``fold``,
    when given, maps each parameter's expression before it is named."""
    params = symbolic_parameters(model, substitute=substitute)
    about = parameters_about_reference(model, params, SympyOps(), sp.Integer(0))
    out = []
    for row, (at_parent, pi) in zip(params, about, strict=True):
        m, hx, hy, hz, xx, yy, zz, xy, xz, yz = (
            program.bind(v if fold is None else fold(v)) for v in pi
        )
        inertia = inertia_matrix((xx, yy, zz, xy, xz, yz))
        out.append((row, BodyParameters(m, Vec((hx, hy, hz)), inertia, at_parent)))
    return out
