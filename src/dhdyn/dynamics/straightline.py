"""Straight-line dynamics: the recursions recorded as one temporary per link quantity.

The symbolic recursions of :mod:`dhdyn.dynamics.newton_euler` build each link's quantities
from its parent's. Run on plain sympy expressions, every torque becomes one expression tree
holding the whole chain: fine for the six joints of a textbook arm, but the trees (and the time
to simplify, differentiate or CSE them) grow much faster than the joints. Here the same
recursions run on :class:`RecordingOps`, which names the result of every operation (each
link's rotation, angular velocity and acceleration, linear acceleration, force, moment) as a
temporary of a :class:`Program`: each definition is a few operations on earlier temporaries,
identical definitions are shared (hash-consing), and numbers fold where they are made (a zero
DH angle drops its terms). The cost of the code is then linear in the joints for tau, g and
phi, and quadratic for the mass matrix (a composite-rigid-body pass, :func:`mass_matrix_program`)
and the Coriolis matrix (:func:`coriolis_program`), recorded in one of two ways: one
forward-mode derivative pass of the Newton-Euler recursion per coordinate, which folds a kind
geometry's zeros in the DH frames, or (1/2) d tau / d qd of the analytical derivatives'
recursion in frame 0 (:mod:`dhdyn.dynamics.rnea_derivatives_program`), a smaller constant
per entry; each model keeps the one of fewer operations.

A :class:`Program` is a DAG; :meth:`Program.expand` rebuilds ordinary sympy expressions from it
(shared subexpressions stay shared as Python objects), which is what ``robot.symbolic()`` returns.

The pieces: :mod:`dhdyn.dynamics.program` (the :class:`Program`),
:mod:`dhdyn.dynamics.recording` (the recording operations), :mod:`dhdyn.dynamics.shared_matrix`
(the :class:`SharedMatrix` ``robot.symbolic()`` returns), :mod:`dhdyn.dynamics.program_setup`
(what every program starts from, the body parameters among it) and
:mod:`dhdyn.dynamics.mass_matrix_program` (B); this module holds the Newton-Euler programs
(tau, g, phi, C), the forward-mode reference of d tau / dq and d tau / dqd
(:func:`forward_mode_derivatives`), the pose and Jacobian, and :func:`programs`, which builds
those asked for. The names of the pieces are importable from
here too. The backward pass these programs record, :func:`~dhdyn.dynamics.newton_euler.rnea`
(barycentric: each link's inertia about a point on its joint axis), is the one the NumPy path
runs (:mod:`dhdyn.dynamics.newton_euler`); here only its body parameters are bound into the
program (:func:`body_parameters`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import sympy as sp
from sympy.core.parameters import distribute

from dhdyn.dynamics import catalogue
from dhdyn.dynamics.drives import symbolic_drive_terms
from dhdyn.dynamics.inputs import rate_symbols
from dhdyn.dynamics.mass_matrix_program import mass_matrix_program
from dhdyn.dynamics.newton_euler import BodyParameters, rnea
from dhdyn.dynamics.program import MAX_TEMPORARIES, Program
from dhdyn.dynamics.program_derivatives import differentiate
from dhdyn.dynamics.program_setup import (
    Setup,
    body_parameters,
    is_identity,
    joint_coupling,
    report,
    setup_for,
    timed,
)
from dhdyn.dynamics.recording import (
    ZERO,
    DualRecordingOps,
    Mat,
    RecordingOps,
    Vec,
)
from dhdyn.dynamics.rnea_derivatives_program import coriolis_from_derivatives
from dhdyn.dynamics.shared_matrix import SharedMatrix
from dhdyn.kinematics.dh import row_transform
from dhdyn.kinematics.forward import tool_kinematics
from dhdyn.model.parameters import symbolic_base_tool, symbolic_parameters
from dhdyn.model.robot_model import RobotModel
from dhdyn.ops import Dual, DualVector

__all__ = [
    "CORIOLIS_METHODS",
    "FUNCTIONS",
    "MAX_TEMPORARIES",
    "TANGENTS_MAX_DOF",
    "BodyParameters",
    "DualRecordingOps",
    "Mat",
    "Program",
    "RecordingOps",
    "Setup",
    "SharedMatrix",
    "Vec",
    "ZERO",
    "body_parameters",
    "coriolis_program",
    "estimate_temporaries",
    "forward_mode_derivatives",
    "inverse_dynamics_program",
    "kinematics_program",
    "mass_matrix_program",
    "programs",
    "rnea",
    "setup_for",
    "timed",
]

CORIOLIS_METHODS = ("fewer", "tangents", "derivatives")
"""The ways :func:`coriolis_program` records C."""

TANGENTS_MAX_DOF = 16
"""Up to this many coordinates :func:`coriolis_program` records C both ways and keeps the
one of fewer operations; above it the derivatives alone. Of the chains measured (random
geometry; twists of 0 and +-pi/2 with half the lengths zero; planar), the tangents took fewer
operations on some up to 12 joints, the derivatives 20 % to 70 % fewer at 16 joints on all
and more above; the tangents' recording was most of a long chain's code generation."""

FUNCTIONS = catalogue.STRAIGHT_LINE
"""The functions :func:`programs` derives (the entries of
:data:`dhdyn.dynamics.catalogue.CATALOGUE` whose program is ``straight-line``)."""


def _project(program: Program, J: sp.Matrix, tau_joint) -> list[sp.Expr]:
    """J^T tau_joint, entry by entry (a coupling J of ones and zeros costs nothing)."""
    out = []
    for k in range(J.cols):
        out.append(sp.Add(*(J[i, k] * tau_joint[i] for i in range(J.rows) if J[i, k] != 0)))
    return out


def inverse_dynamics_program(
    setup: Setup, qd=None, qdd=None, gravity: bool = True, program: Program | None = None
) -> tuple[Program, list[sp.Expr]]:
    """tau = J^T tau_joint of one Newton-Euler pass (qd, qdd default to the rate symbols; a
    list of zeros drops their terms); returns the program and the dof outputs."""
    model = setup.model
    program = program or Program()
    ops = RecordingOps(program)
    qd = setup.qd if qd is None else qd
    qdd = setup.qdd if qdd is None else qdd
    values, J, Jdot_qd = joint_coupling(setup, program, qd)
    qd_joint = program.bind_matrix(J * sp.Matrix(qd))
    qdd_joint = program.bind_matrix(J * sp.Matrix(qdd) + Jdot_qd)
    bodies = body_parameters(model, program, setup.substitute)
    g = -Vec(setup.gravity) if gravity else ZERO
    tau = rnea(model, bodies, list(values), list(qd_joint), list(qdd_joint), ZERO, ZERO, g, ops)
    program.tau_joint = [sp.Integer(0) if t == 0 else t for t in tau]
    return program, _project(program, J, tau)


def coriolis_program(setup: Setup, method: str = "fewer") -> tuple[Program, list[sp.Expr]]:
    """C(q, qd) of the Christoffel symbols, recorded in one of two ways.

    Parameters
    ----------
    setup : Setup
    method : {"fewer", "tangents", "derivatives"}
        ``"tangents"``: column j is (1/2) d phi / d qd_j, one forward-mode derivative pass
        of the Newton-Euler recursion per coordinate, in the DH frames (a kind geometry's
        zeros and ones fold: puma560's is 1413 operations with numeric constants, against
        2055 the other way). ``"derivatives"``: (1/2) d tau / d qd by the analytical
        recursion of Carpentier and Mansard in frame 0
        (:func:`dhdyn.dynamics.rnea_derivatives_program.coriolis_from_derivatives`): about
        400 operations per row and 15 to 20 per entry, against the tangents' 150 per entry
        of a random-geometry chain. ``"fewer"``: up to
        :data:`TANGENTS_MAX_DOF` coordinates both, keeping the one of fewer operations
        (:meth:`Program.operations`; a tie keeps the tangents; the tangents' recording stops
        at the column where it passes the derivatives' count), above it the derivatives.

    Returns
    -------
    program : Program
    C : list of sympy.Expr, length dof * dof
        Row-major: entry ``i * dof + j`` is C_ij.
    """
    if method not in CORIOLIS_METHODS:
        raise ValueError(f"method must be one of {', '.join(CORIOLIS_METHODS)}, not {method!r}")
    if method == "derivatives" or (method == "fewer" and setup.model.dof > TANGENTS_MAX_DOF):
        return coriolis_from_derivatives(setup)
    if method == "tangents":
        return _tangents_coriolis(setup)
    derivatives = coriolis_from_derivatives(setup)
    tangents = _tangents_coriolis(setup, budget=derivatives[0].operations(derivatives[1]).total)
    return derivatives if tangents is None else tangents


def _tangents_coriolis(setup: Setup, budget: int | None = None) -> tuple[Program, list] | None:
    """C(q, qd) of the Christoffel symbols, row-major: column j is (1/2) d phi / d qd_j,
    one forward-mode derivative pass per coordinate (the value parts are shared). With a
    ``budget``, None as soon as the columns so far take more operations than that (their
    count only grows with the columns)."""
    model = setup.model
    program = Program()
    ops = DualRecordingOps(program)
    values, J, _ = joint_coupling(setup, program)
    coupling = model.coupling
    subs = model.constant_values if setup.substitute else {}
    rates = dict(zip(coupling.qd, setup.qd, strict=True))
    bodies = body_parameters(model, program, setup.substitute)
    qd_joint = program.bind_matrix(J * sp.Matrix(setup.qd))
    Jdot_qd = coupling.Jdot_qd.xreplace(rates)
    Jdot_qd = program.bind_matrix(Jdot_qd.xreplace(subs) if subs else Jdot_qd)
    zero = DualVector(ZERO, ZERO)
    columns = []
    spent, counted = 0, set()
    for j in range(model.dof):
        dJdot = coupling.Jdot_qd.diff(coupling.qd[j]).xreplace(rates)
        dJdot = program.bind_matrix(dJdot.xreplace(subs) if subs else dJdot)
        qdj = [Dual(v, J[i, j]) for i, v in enumerate(qd_joint)]
        qddj = [Dual(v, dJdot[i]) for i, v in enumerate(Jdot_qd)]
        tau = rnea(model, bodies, list(values), qdj, qddj, zero, zero, zero, ops)
        tangent = [t.tangent if isinstance(t, Dual) else 0 for t in tau]
        columns.append([e / 2 for e in _project(program, J, tangent)])
        report(setup, f"C column {j + 1}/{model.dof}", len(program.assignments))
        if budget is not None:
            spent += program.operations(columns[-1], counted).total
            if spent > budget:
                return None
    dof = model.dof
    return program, [columns[j][i] for i in range(dof) for j in range(dof)]


def forward_mode_derivatives(
    model: RobotModel, constants: str = "symbolic", gravity: str = "symbolic"
) -> tuple[Program, list[sp.Expr], list[sp.Expr]]:
    """The reference: d tau / dq and d tau / dqd as the forward-mode tangents of tau's own
    program (:func:`dhdyn.dynamics.program_derivatives.differentiate`), drive terms included;
    outputs as :func:`dhdyn.dynamics.rnea_derivatives_program.rnea_derivatives_program`,
    which is tested against it."""
    dof = model.dof
    qd, _ = rate_symbols(model)
    program, tau = programs(model, constants, gravity, ("inverse_dynamics",))["inverse_dynamics"]
    with distribute(constants != "numeric"):
        rows = differentiate(program, tau, list(model.q) + list(qd))
    dq = [rows[i][k] for i in range(dof) for k in range(dof)]
    dqd = [rows[i][dof + k] for i in range(dof) for k in range(dof)]
    return program, dq, dqd


def kinematics_program(setup: Setup) -> tuple[Program, list, list]:
    """Pose (4x4, row-major) and geometric Jacobian (6 x dof, [v; w], row-major) of the tool in
    the world (the last frame in frame 0 without ``[base]`` and ``[tool]``), with every
    frame's pose a temporary."""
    model = setup.model
    program = Program()
    ops = RecordingOps(program)
    values, J, _ = joint_coupling(setup, program)
    params = symbolic_parameters(model, substitute=setup.substitute)
    world = []
    for i, (joint, row) in enumerate(zip(model.joints, params, strict=True)):
        R, p = row_transform(row, values[i], model.convention, ops)
        if joint.parent >= 0:
            Rp, pp = world[joint.parent]
            R, p = ops.compose(Rp, R), ops._vec(pp + ops.rotate(Rp, p))
        world.append((R, p))
    base, tool = symbolic_base_tool(model, substitute=setup.substitute)
    (R, p), columns = tool_kinematics(model, world, base, tool, ops)
    p = ops._vec(p)
    T = sp.eye(4)
    for a in range(3):
        T[a, 3] = p[a]
        for b in range(3):
            T[a, b] = program.bind(R[a, b])
    Jg = sp.zeros(6, model.n_joints)
    for i, (v, w) in enumerate(columns):
        for a in range(3):
            Jg[a, i] = program.bind(v[a])
            Jg[3 + a, i] = program.bind(w[a])
    Jq = Jg * J if not is_identity(J) else Jg
    return program, list(T), list(Jq)


def estimate_temporaries(model: RobotModel, functions: Sequence[str]) -> int:
    """A rough upper bound on the temporaries the programs of ``functions`` record: about 60
    per row and pass for tau, g and phi, 30 per pair of rows for B; for C 150 per row and one
    per pair of rows by the derivatives, and up to :data:`TANGENTS_MAX_DOF` coordinates twice
    tau's per coordinate by the tangents as well (counted on random geometry; zeros and shared
    definitions only lower it)."""
    n, dof = model.n_joints, model.dof
    coriolis = 150 * n + n * n + (120 * n * (dof + 1) if dof <= TANGENTS_MAX_DOF else 0)
    per = {
        "inverse_dynamics": 60 * n,
        "gravity_torques": 60 * n,
        "velocity_torques": 60 * n,
        "coriolis_matrix": coriolis,
        "mass_matrix": 30 * n * n + 60 * n,
        "forward_kinematics": 40 * n,
        "jacobian": 40 * n,
    }
    return sum(per.get(f, 0) for f in functions)


def programs(
    model: RobotModel,
    constants: str = "symbolic",
    gravity: str = "numeric",
    functions: Sequence[str] = FUNCTIONS,
    progress: Callable[[str], None] | None = None,
) -> dict[str, tuple[Program, list]]:
    """The straight-line program and outputs of each of ``functions`` (:data:`FUNCTIONS`).

    Parameters
    ----------
    model : RobotModel
    constants : {"symbolic", "numeric"}
        Constants as symbols, or their values substituted (zeros and ones fold).
    gravity : {"numeric", "symbolic"}
        The model's gravity in frame 0, or the symbols ``gravity_x, gravity_y, gravity_z``.
    functions : sequence of str
    progress : callable, optional
        Called with a line of text per function and per column of B and C.

    Returns
    -------
    dict of str to (Program, list of sympy.Expr)
        Outputs row-major: tau, phi, g (dof); B, C (dof * dof); T (16); J (6 * dof).

    Raises
    ------
    ValueError
        When the estimated size exceeds :data:`MAX_TEMPORARIES`.
    """
    numeric = constants == "numeric"
    setup = setup_for(model, constants, gravity=gravity, progress=progress)
    estimate = estimate_temporaries(model, functions)
    if estimate > MAX_TEMPORARIES:
        raise ValueError(
            f"{model.name}: generating {', '.join(functions)} would take about {estimate} "
            f"temporaries (limit {MAX_TEMPORARIES}); generate fewer functions at once"
        )
    zeros = [sp.Integer(0)] * model.dof
    builders = {
        "inverse_dynamics": lambda: inverse_dynamics_program(setup),
        "gravity_torques": lambda: inverse_dynamics_program(setup, zeros, zeros),
        "velocity_torques": lambda: inverse_dynamics_program(setup, qdd=zeros, gravity=False),
        "mass_matrix": lambda: mass_matrix_program(setup),
        "coriolis_matrix": lambda: coriolis_program(setup),
    }
    out = {}
    drives = _drive_terms(model, numeric, setup)
    # With numeric constants, Number * Add would distribute (2*(x + y) -> 2*x + 2*y), which
    # multiplies the terms of every sum that meets a constant: keep the factored forms.
    with distribute(not numeric):
        for name in functions:
            if name in builders:
                out[name] = timed(setup, name, builders[name])
            elif name not in out:  # the pose and the Jacobian share one program
                program, T, J = timed(setup, name, lambda: kinematics_program(setup))
                out["forward_kinematics"] = (program, T)
                out["jacobian"] = (program, J)
            if progress is not None:
                progress(f"{model.name}: {name} derived")
    if drives is not None:
        for name, terms in drives.items():
            if name in out:
                program, outputs = out[name]
                out[name] = (program, [e + t for e, t in zip(outputs, terms, strict=True)])
    return out


def _drive_terms(model, numeric: bool, setup) -> dict | None:
    """What ``[drives]``, ``[transmission]`` and ``[springs]`` add to each function, as in
    :func:`dhdyn.dynamics.symbolic.symbolic_dynamics`: tau gains rotor inertia, friction and
    springs, B the reflected rotor inertia, g the springs; phi and C stay rigid-body."""
    zeros = [sp.Integer(0)] * model.dof
    full = symbolic_drive_terms(model, model.q, setup.qd, setup.qdd, numeric)
    if full is None:
        return None
    rotor, friction, springs = full
    B = sp.Matrix(rotor).jacobian(sp.Matrix(setup.qdd))
    return {
        "inverse_dynamics": list(rotor + friction + springs),
        "mass_matrix": list(B),
        "gravity_torques": list(symbolic_drive_terms(model, model.q, zeros, zeros, numeric)[2]),
    }
