"""The model as CasADi functions: ``dhdyn.casadi(robot)``.

Each function is a ``casadi.Function`` of SX graphs built from dhdyn's straight-line programs
(:mod:`dhdyn.dynamics.straightline`, constants substituted): one SX node per temporary, so
CasADi's own automatic differentiation, code generation and IPOPT work on them. The
derivatives are dhdyn's: forward mode through the same programs
(:mod:`dhdyn.dynamics.program_derivatives`), not CasADi's AD (the tests compare the two).

CasADi is an optional extra: ``pip install 'dhdyn[casadi]'``.
"""

from __future__ import annotations

import math
from functools import cached_property

import sympy as sp

from dhdyn.dynamics.program_derivatives import differentiate
from dhdyn.dynamics.regressor import symbolic_regressor
from dhdyn.dynamics.straightline import kinematics_program, programs, setup_for

_UNARY = {
    sp.sin: "sin",
    sp.cos: "cos",
    sp.tan: "tan",
    sp.asin: "asin",
    sp.acos: "acos",
    sp.atan: "atan",
    sp.exp: "exp",
    sp.log: "log",
    sp.tanh: "tanh",
    sp.sign: "sign",
    sp.Abs: "fabs",
}


def _casadi():
    try:
        import casadi
    except ImportError:  # pragma: no cover - the test extra installs it
        raise ImportError(
            "dhdyn.casadi needs CasADi: pip install 'dhdyn[casadi]' (or pip install casadi)"
        ) from None
    return casadi


class SXBuilder:
    """sympy expressions of a program's temporaries and inputs as CasADi SX expressions."""

    def __init__(self, program, inputs: dict):
        self.ca = _casadi()
        self.assignments = program.assignments if program is not None else {}
        self.env = dict(inputs)  # sympy Symbol -> SX
        self.memo: dict = {}

    def __call__(self, expr):
        expr = sp.sympify(expr)
        # definitions first, in program order, for every temporary the expression reads
        self._define(expr)
        return self._sx(expr)

    def _define(self, expr) -> None:
        needed, stack = set(), [s for s in expr.free_symbols if s in self.assignments]
        while stack:
            s = stack.pop()
            if s in needed or s in self.env:
                continue
            needed.add(s)
            stack.extend(t for t in self.assignments[s].free_symbols if t in self.assignments)
        if not needed:
            return
        for s, e in self.assignments.items():  # definitions come after what they read
            if s in needed:
                self.env[s] = self._sx(e)

    def _sx(self, expr):
        if expr in self.memo:
            return self.memo[expr]
        ca = self.ca
        if expr.is_Symbol:
            try:
                out = self.env[expr]
            except KeyError:
                raise ValueError(f"no CasADi input for the symbol {expr}") from None
        elif expr.is_number:
            value = complex(expr)
            if value.imag != 0 or not math.isfinite(value.real):
                raise ValueError(f"{expr} is not a finite real number")
            out = value.real
        elif expr.is_Add:
            args = [self._sx(a) for a in expr.args]
            out = args[0]
            for a in args[1:]:
                out = out + a
        elif expr.is_Mul:
            args = [self._sx(a) for a in expr.args]
            out = args[0]
            for a in args[1:]:
                out = out * a
        elif expr.is_Pow:
            base, exp = expr.args
            b = self._sx(base)
            if exp == sp.Rational(1, 2):
                out = ca.sqrt(b)
            elif exp == -1:
                out = 1 / b
            elif exp.is_Integer:
                out = ca.constpow(b, int(exp))
            else:
                out = b ** self._sx(exp)
        elif expr.func in _UNARY:
            out = getattr(ca, _UNARY[expr.func])(self._sx(expr.args[0]))
        elif expr.func is sp.atan2:
            out = ca.atan2(self._sx(expr.args[0]), self._sx(expr.args[1]))
        else:
            raise ValueError(f"CasADi export: no rule for {expr.func.__name__}")
        self.memo[expr] = out
        return out


class CasadiModel:
    """``casadi.Function`` s of one robot (constants substituted, the file's gravity).

    Built on first access (each takes the time of its straight-line program):

    - ``inverse_dynamics(q, qd, qdd) -> tau``, ``mass_matrix(q) -> B``,
      ``coriolis_matrix(q, qd) -> C``, ``velocity_torques(q, qd) -> phi``,
      ``gravity_torques(q) -> g``, ``forward_dynamics(q, qd, tau) -> qdd``
    - ``inverse_dynamics_derivatives(q, qd, qdd) -> (dtau_dq, dtau_dqd, dtau_dqdd)``,
      ``forward_dynamics_derivatives(q, qd, tau) -> (dqdd_dq, dqdd_dqd, dqdd_dtau)``
    - ``forward_kinematics(q) -> T`` (4 x 4), ``jacobian(q) -> J`` (6 x dof, [v; w])
    - ``regressor(q, qd, qdd) -> Y`` (dof x p, tau = Y @ robot.parameter_vector())

    Vectors are dof x 1 column inputs (``casadi.DM``, NumPy arrays, SX or MX); Coulomb friction
    is ``sign``, as in ``robot.inverse_dynamics``.
    """

    def __init__(self, robot):
        self.ca = _casadi()
        self.robot = robot
        self.model = robot.model
        dof = robot.dof
        ca = self.ca
        self.q = ca.SX.sym("q", dof)
        self.qd = ca.SX.sym("qd", dof)
        self.qdd = ca.SX.sym("qdd", dof)
        self.tau = ca.SX.sym("tau", dof)

    def __repr__(self) -> str:
        return f"<dhdyn CasADi functions of {self.robot.name!r}: {', '.join(self.names)}>"

    names = (
        "inverse_dynamics",
        "mass_matrix",
        "coriolis_matrix",
        "velocity_torques",
        "gravity_torques",
        "forward_dynamics",
        "inverse_dynamics_derivatives",
        "forward_dynamics_derivatives",
        "forward_kinematics",
        "jacobian",
        "regressor",
    )

    # --- the programs -------------------------------------------------------------------------
    @cached_property
    def _setup(self):
        return setup_for(self.model, "numeric")

    def _inputs(self):
        s = self._setup
        env = {}
        for k in range(self.robot.dof):
            env[self.model.q[k]] = self.q[k]
            env[s.qd[k]] = self.qd[k]
            env[s.qdd[k]] = self.qdd[k]
        return env

    def _program(self, name):
        return programs(self.model, constants="numeric", functions=(name,))[name]

    def _sx(self, program, outputs, rows: int, cols: int = 1):
        build = SXBuilder(program, self._inputs())
        entries = [build(e) for e in outputs]
        out = self.ca.SX(rows, cols)
        for k, e in enumerate(entries):  # row-major, as the programs give them
            out[k // cols, k % cols] = e
        return out

    def _function(self, name, args, arg_names, outputs, out_names):
        return self.ca.Function(name, list(args), list(outputs), list(arg_names), list(out_names))

    # --- the functions ------------------------------------------------------------------------
    @cached_property
    def _tau(self):
        program, outputs = self._program("inverse_dynamics")
        return program, outputs, self._sx(program, outputs, self.robot.dof)

    @cached_property
    def inverse_dynamics(self):
        tau = self._tau[2]
        return self._function(
            "inverse_dynamics", (self.q, self.qd, self.qdd), ("q", "qd", "qdd"), (tau,), ("tau",)
        )

    @cached_property
    def _B(self):
        dof = self.robot.dof
        program, outputs = self._program("mass_matrix")
        return self._sx(program, outputs, dof, dof)

    @cached_property
    def mass_matrix(self):
        return self._function("mass_matrix", (self.q,), ("q",), (self._B,), ("B",))

    @cached_property
    def coriolis_matrix(self):
        dof = self.robot.dof
        program, outputs = self._program("coriolis_matrix")
        C = self._sx(program, outputs, dof, dof)
        return self._function("coriolis_matrix", (self.q, self.qd), ("q", "qd"), (C,), ("C",))

    @cached_property
    def velocity_torques(self):
        program, outputs = self._program("velocity_torques")
        phi = self._sx(program, outputs, self.robot.dof)
        return self._function("velocity_torques", (self.q, self.qd), ("q", "qd"), (phi,), ("phi",))

    @cached_property
    def _g(self):
        program, outputs = self._program("gravity_torques")
        return self._sx(program, outputs, self.robot.dof)

    @cached_property
    def gravity_torques(self):
        return self._function("gravity_torques", (self.q,), ("q",), (self._g,), ("g",))

    @cached_property
    def _qdd(self):
        """qdd = B^-1 (tau - ID(q, qd, 0)) as SX (a symbolic solve of the dof x dof system)."""
        bias = self.inverse_dynamics(self.q, self.qd, self.ca.SX.zeros(self.robot.dof))
        return self.ca.solve(self._B, self.tau - bias)

    @cached_property
    def forward_dynamics(self):
        return self._function(
            "forward_dynamics",
            (self.q, self.qd, self.tau),
            ("q", "qd", "tau"),
            (self._qdd,),
            ("qdd",),
        )

    @cached_property
    def _id_derivatives(self):
        """d tau / dq and d tau / dqd by forward mode through the program of tau."""
        program, outputs = self._program("inverse_dynamics")
        dof = self.robot.dof
        inputs = list(self.model.q) + list(self._setup.qd)
        rows = differentiate(program, outputs, inputs)
        dq = [rows[i][k] for i in range(dof) for k in range(dof)]
        dqd = [rows[i][dof + k] for i in range(dof) for k in range(dof)]
        return self._sx(program, dq, dof, dof), self._sx(program, dqd, dof, dof)

    @cached_property
    def inverse_dynamics_derivatives(self):
        dq, dqd = self._id_derivatives
        return self._function(
            "inverse_dynamics_derivatives",
            (self.q, self.qd, self.qdd),
            ("q", "qd", "qdd"),
            (dq, dqd, self._B),
            ("dtau_dq", "dtau_dqd", "dtau_dqdd"),
        )

    @cached_property
    def forward_dynamics_derivatives(self):
        qdd = self._qdd
        dq, dqd, B = self.inverse_dynamics_derivatives(self.q, self.qd, qdd)
        B_inv = self.ca.inv(B)
        return self._function(
            "forward_dynamics_derivatives",
            (self.q, self.qd, self.tau),
            ("q", "qd", "tau"),
            (-B_inv @ dq, -B_inv @ dqd, B_inv),
            ("dqdd_dq", "dqdd_dqd", "dqdd_dtau"),
        )

    @cached_property
    def _kinematics(self):
        program, T, J = kinematics_program(self._setup)
        dof = self.robot.dof
        return self._sx(program, T, 4, 4), self._sx(program, J, 6, dof)

    @cached_property
    def forward_kinematics(self):
        return self._function(
            "forward_kinematics", (self.q,), ("q",), (self._kinematics[0],), ("T",)
        )

    @cached_property
    def jacobian(self):
        return self._function("jacobian", (self.q,), ("q",), (self._kinematics[1],), ("J",))

    @cached_property
    def regressor(self):
        Y, _ = symbolic_regressor(self.model, constants="numeric")
        rows, cols = Y.shape
        Y_sx = self._sx(None, list(Y), rows, cols)
        return self._function(
            "regressor", (self.q, self.qd, self.qdd), ("q", "qd", "qdd"), (Y_sx,), ("Y",)
        )


def casadi_functions(robot) -> CasadiModel:
    """The model of ``robot`` as ``casadi.Function`` s (:class:`CasadiModel`).

    Parameters
    ----------
    robot : dhdyn.Robot

    Returns
    -------
    CasadiModel
        ``f.inverse_dynamics``, ``f.mass_matrix``, ... (built on first access).

    Examples
    --------
    >>> import dhdyn
    >>> f = dhdyn.casadi(dhdyn.load("planar-2r"))  # doctest: +SKIP
    >>> f.inverse_dynamics([0.1, 0.2], [0, 0], [0, 0])  # doctest: +SKIP
    DM([...])
    """
    return CasadiModel(robot)


def write_casadi(robot, out_dir, functions=None) -> list[str]:
    """Write the CasADi functions of ``robot`` into ``out_dir`` (``dhdyn codegen --lang casadi``).

    Per function ``NAME.casadi``: CasADi's serialisation, which ``casadi.Function.load`` reads
    back in Python, MATLAB or C++; and ``casadi_functions.c``, CasADi's C code generation of all
    of them (``casadi.CodeGenerator``). No text of the robot file reaches the files: the names
    are the fixed ones of :class:`CasadiModel`, the constants are numbers.

    Returns
    -------
    list of str
        The file names written.
    """
    from pathlib import Path

    ca = _casadi()
    f = CasadiModel(robot)
    names = tuple(functions) if functions is not None else f.names
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator("casadi_functions.c", {"with_header": True})
    written = []
    for name in names:
        fn = getattr(f, name)
        fn.save(str(out / f"{name}.casadi"))
        gen.add(fn)
        written.append(f"{name}.casadi")
    gen.generate(str(out) + "/")
    written += ["casadi_functions.c", "casadi_functions.h"]
    return written
