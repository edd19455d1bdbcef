"""The symbolic model: the Newton-Euler recursion run on sympy expressions.

The expressions are built by the same recursion as the numeric path
(:mod:`dhdyn.dynamics.newton_euler`), with subexpressions shared as Python objects, and are never
blindly expanded or simplified: that is what keeps ``davinci-xi`` with all 54 constants symbolic
down to seconds. :meth:`SymbolicDynamics.simplified` gives display forms.

Partition (course notes, "Implementation in matlab/simulink"):
    tau_0 = NE(qd = 0, qdd, no gravity)      B = d tau_0 / d qdd
    phi   = NE(qd, qdd = 0, no gravity)      C = (1/2) d phi / d qd  (the Christoffel C)
    g     = NE(qd = 0, qdd = 0, gravity)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import sympy as sp
from sympy.core.parameters import distribute

from dhdyn.dynamics import summary
from dhdyn.dynamics.drives import symbolic_drive_terms
from dhdyn.dynamics.inputs import (  # noqa: F401 - re-exported
    GRAVITY_SYMBOLS,
    exact_gravity,
    rate_symbols,
    symbolic_inputs,
)
from dhdyn.dynamics.newton_euler import NewtonEulerTrace, newton_euler
from dhdyn.dynamics.program_derivatives import differentiate
from dhdyn.dynamics.regressor import symbolic_regressor
from dhdyn.dynamics.shared_matrix import SharedMatrix
from dhdyn.dynamics.straightline import programs
from dhdyn.model.robot_model import RobotModel
from dhdyn.simplify import display_matrix

CONSTANT_MODES = ("symbolic", "numeric")


@dataclass
class SymbolicDynamics:
    """Equations of motion B(q) qdd + C(q, qd) qd + g(q) + friction(qd) = tau as sympy matrices.

    With drives (``[drives]``, ``[transmission]``, ``[springs]``), B includes the reflected
    rotor inertia, g the springs, and ``friction`` holds A^-T (Fv md + Fc sign(md) + Fo).

    tau, B, C, phi, g and tau_joint are :class:`~dhdyn.dynamics.straightline.SharedMatrix`:
    the straight-line programs of :mod:`dhdyn.dynamics.straightline`, recorded on first use
    (``timings`` holds the seconds of each), in their CSE'd form. They index, substitute,
    print and lambdify like sympy matrices; ``sym.B.expanded()`` is the sympy Matrix of
    expression trees (the trees of a long chain take much longer than the program).

    Attributes
    ----------
    q, qd, qdd : sympy.Matrix, shape (dof, 1)
        Coordinate, rate and acceleration symbols.
    tau : SharedMatrix, shape (dof, 1)
        Generalized forces J^T tau_joint.
    B : SharedMatrix, shape (dof, dof)
    C : SharedMatrix, shape (dof, dof)
    phi : SharedMatrix, shape (dof, 1)
        C qd.
    g : SharedMatrix, shape (dof, 1)
    tau_joint : SharedMatrix, shape (joints, 1)
        Torque of every DH row.
    friction : sympy.Matrix, shape (dof, 1)
        Friction on the coordinates (zeros without drives), with ``sign`` Coulomb terms.
    constants : tuple of sympy.Symbol
        The constants left symbolic (empty when substituted).
    Y : sympy.Matrix, shape (dof, p)
        The regressor, tau = Y pi (:mod:`dhdyn.dynamics.regressor`); derived on first use.
    dtau_dq, dtau_dqd : sympy.Matrix, shape (dof, dof)
        d tau / dq and d tau / dqd (d tau / dqdd is B), derived on first use.
    """

    model: RobotModel
    q: sp.Matrix
    qd: sp.Matrix
    qdd: sp.Matrix
    tau: SharedMatrix
    B: SharedMatrix
    C: SharedMatrix
    phi: SharedMatrix
    g: SharedMatrix
    tau_joint: SharedMatrix
    constants: tuple
    timings: dict = field(default_factory=dict)
    constants_mode: str = "symbolic"
    gravity_mode: str = "numeric"
    friction: sp.Matrix | None = None

    @cached_property
    def Y(self) -> sp.Matrix:  # noqa: N802 - the notes' name
        return symbolic_regressor(self.model, self.constants_mode, self.gravity_mode)[0]

    @cached_property
    def _tau_derivatives(self) -> tuple[sp.Matrix, sp.Matrix]:
        dof = self.model.dof
        substitute = self.constants_mode == "numeric"
        program, tau = programs(
            self.model, self.constants_mode, self.gravity_mode, ("inverse_dynamics",)
        )["inverse_dynamics"]
        with distribute(not substitute):
            rows = differentiate(program, tau, list(self.q) + list(self.qd))
            flat = program.expand([e for row in rows for e in row])
        full = sp.Matrix(dof, 2 * dof, flat)
        return full[:, :dof], full[:, dof:]

    @property
    def dtau_dq(self) -> sp.Matrix:
        """d tau / dq, (dof, dof): forward mode through the program of tau
        (:mod:`dhdyn.dynamics.program_derivatives`); d tau / dqdd is ``B``."""
        return self._tau_derivatives[0]

    @property
    def dtau_dqd(self) -> sp.Matrix:
        """d tau / dqd, (dof, dof) (``sign`` Coulomb friction is flat in it)."""
        return self._tau_derivatives[1]

    def __getattribute__(self, name):
        # tau, B, C, phi, g, tau_joint: their programs are recorded on first use
        value = object.__getattribute__(self, name)
        if type(value) is SharedMatrix:
            value._ready()
        return value

    def __repr__(self) -> str:
        return summary.short_repr(self)

    def _repr_markdown_(self) -> str:
        """Sizes and the small entries, bounded (a few kB, well under a second)."""
        return summary.markdown(self)

    def simplified(self, name: str) -> sp.Matrix:
        """A display form of ``tau``, ``B``, ``C``, ``phi`` or ``g``.

        Entry by entry, the smaller of the derived expression and its expanded, trigonometrically
        recombined form (:func:`dhdyn.simplify.display_form`); large entries stay as
        derived.
        """
        if name not in ("tau", "B", "C", "phi", "g", "tau_joint", "friction"):
            raise ValueError(f"no symbolic quantity {name!r}; use tau, B, C, phi, g or tau_joint")
        value = getattr(self, name)
        return display_matrix(value.expanded() if hasattr(value, "expanded") else value)

    def subs_constants(self) -> dict:
        """Substitution dict from the constants to the model's values."""
        return dict(self.model.constant_values)


def symbolic_trace(
    model: RobotModel,
    qd,
    qdd,
    gravity: bool | sp.Matrix,
    substitute: bool,
    direction: int | None = None,
) -> NewtonEulerTrace:
    """One symbolic Newton-Euler pass; qd and qdd are sequences of expressions (or zeros).

    With ``direction = j`` the pass also carries d/d qd_j of everything (dual numbers): the
    torques come back as :class:`~dhdyn.ops.Dual` with the derivative in ``.tangent``.
    """
    return newton_euler(model, *symbolic_inputs(model, qd, qdd, gravity, substitute, direction))


def symbolic_inverse_dynamics(
    model: RobotModel, constants: str = "symbolic", gravity: str = "numeric"
) -> tuple[sp.Matrix, sp.Matrix]:
    """tau alone, one Newton-Euler pass, in the symbols of :func:`rate_symbols`.

    Returns
    -------
    tau : sympy.Matrix, shape (dof, 1)
        Generalized forces J^T tau_joint.
    tau_joint : sympy.Matrix, shape (joints, 1)
    """
    substitute = constants == "numeric"
    g_in = sp.Matrix(GRAVITY_SYMBOLS) if gravity == "symbolic" else True
    qd, qdd = rate_symbols(model)
    J = model.coupling.J.xreplace(model.constant_values) if substitute else model.coupling.J
    tau_joint = sp.Matrix(symbolic_trace(model, qd, qdd, gravity=g_in, substitute=substitute).tau)
    tau = J.T * tau_joint
    drives = symbolic_drive_terms(model, model.q, qd, qdd, substitute)
    if drives is not None:  # rotor inertia, friction (sign(md) Coulomb) and springs
        tau = tau + drives[0] + drives[1] + drives[2]
    return tau, tau_joint


KEYS = {
    "inverse_dynamics": "tau",
    "mass_matrix": "B",
    "coriolis_matrix": "C",
    "velocity_torques": "phi",
    "gravity_torques": "g",
}
"""The straight-line function of each quantity of :class:`SymbolicDynamics`."""


def symbolic_dynamics(
    model: RobotModel, constants: str = "symbolic", gravity: str = "numeric"
) -> SymbolicDynamics:
    """Derive tau, B, C, phi, g symbolically.

    Parameters
    ----------
    model : RobotModel
    constants : {"symbolic", "numeric"}
        Keep the constants as symbols or substitute the model's values.
    gravity : {"numeric", "symbolic"}
        The model's gravity vector, or the symbols ``gravity_x, gravity_y, gravity_z``
        (:data:`GRAVITY_SYMBOLS`), e.g. for generated code with gravity as a parameter.

    Returns
    -------
    SymbolicDynamics
    """

    if constants not in CONSTANT_MODES:
        raise ValueError(f"constants must be one of {CONSTANT_MODES}, not {constants!r}")
    if gravity not in ("numeric", "symbolic"):
        raise ValueError(f"gravity must be 'numeric' or 'symbolic', not {gravity!r}")
    substitute = constants == "numeric"
    qd, qdd = rate_symbols(model)
    dof = model.dof
    # One straight-line program per quantity (dhdyn.dynamics.straightline: the same ones the
    # code generators print), recorded on first use and handed back in that CSE'd form.
    timings: dict = {}
    built: dict = {}

    def program_of(name):
        if name not in built:
            built[name] = programs(model, constants, gravity, (name,))[name]
            timings[KEYS[name]] = built[name][0].seconds
        return built[name]

    def tau_joint():
        program = program_of("inverse_dynamics")[0]
        return program, program.tau_joint

    out = {}
    for name, key in KEYS.items():
        shape = (dof, dof) if key in ("B", "C") else (dof, 1)
        out[key] = SharedMatrix(lambda name=name: program_of(name), shape, substitute)
    out["tau_joint"] = SharedMatrix(tau_joint, (model.n_joints, 1), substitute)
    tau, B, C, phi, g = out["tau"], out["B"], out["C"], out["phi"], out["g"]
    tau_joint = out["tau_joint"]
    friction = sp.zeros(dof, 1)
    drives = symbolic_drive_terms(model, model.q, qd, qdd, substitute)
    if drives is not None:  # friction is its own term (in tau, not in phi = C qd)
        friction = drives[1]

    consts = () if substitute else tuple(model.constant_symbols[k] for k in model.constants)
    return SymbolicDynamics(
        model=model,
        q=sp.Matrix(model.q),
        qd=sp.Matrix(qd),
        qdd=sp.Matrix(qdd),
        tau=tau,
        B=B,
        C=C,
        phi=phi,
        g=g,
        tau_joint=tau_joint,
        constants=consts,
        timings=timings,
        constants_mode=constants,
        gravity_mode=gravity,
        friction=friction,
    )
