"""Straight-line Python for one state: the fast path that needs no C compiler.

The robot's own straight-line program (:func:`dhdyn.codegen.common.collect`, the derivation the
C build prints too) printed as plain Python on floats: one assignment per temporary, ``math``
functions, no arrays until the result. One state given as a float64 array of shape (dof,) (or a
list of floats) runs that code; anything else (a batch, other types, NaN or inf, a base motion)
goes to the robot's NumPy path, which checks it and gives the same errors. The code is made in
memory and never written to disk, so nothing from a cache is run.

Every name in the printed code is made here (``q_0``, ``t12_``, ...); numbers are printed
with ``repr``; nothing from the robot file reaches the text but through sympy's printer of
numbers and symbols that this module names.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from dhdyn.codegen.common import EXPRESSION_FUNCTIONS, CodegenModel, collect
from dhdyn.dynamics.catalogue import CATALOGUE, ENTRIES

METHODS = tuple(e.name for e in CATALOGUE if e.single_state and e.program != "composed")
"""The generated functions used for single states (forward dynamics is built from two)."""


class _Printer(PythonCodePrinter):
    def __init__(self, names):
        super().__init__({"fully_qualified_modules": True, "strict": False, "order": "none"})
        self._names = dict(names)

    def _print_Symbol(self, expr):
        return self._names.get(expr, expr.name)

    def _print_Float(self, expr):
        return repr(float(expr))

    def _print_Rational(self, expr):
        return repr(float(expr))

    def _print_Integer(self, expr):
        return repr(float(expr))

    def _print_Pow(self, expr, rational=False):
        base, exp = expr.base, expr.exp
        b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Pow"])
        if exp.is_Integer:
            if exp == 2:
                return f"{b}*{b}" if base.is_Symbol else f"({b})**2"
            if exp == -1:
                return f"1.0/{b}"
            if exp < 0:
                return f"1.0/{b}**{-int(exp)}"
            return f"{b}**{int(exp)}"
        if exp == sp.S.Half:
            return f"math.sqrt({self._print(base)})"
        return f"{b}**{self.parenthesize(exp, sp.printing.precedence.PRECEDENCE['Pow'])}"


def source(cmodel: CodegenModel) -> str:
    """The Python text of the single-state functions of a collected (numeric) model."""
    lines = ["import math", ""]
    for name in METHODS:
        function = cmodel.with_derived_inlined(cmodel.functions[name])
        names = {}
        params = []
        for arg in function.arguments:
            for i, s in enumerate(arg.symbols):
                names[s] = f"{arg.name}_{i}"
            params.append(arg.name)
        for k, sym in enumerate(cmodel.gravity_symbols):
            names[sym] = f"({float(cmodel.gravity[k])!r})"
        for const, sym in cmodel.constant_symbols.items():
            names[sym] = f"({float(cmodel.constants[const])!r})"
        printer = _Printer(names)
        lines.append(f"def {name}({', '.join(params)}):")
        for arg in function.arguments:
            unpacked = ", ".join(f"{arg.name}_{i}" for i in range(len(arg.symbols)))
            lines.append(f"    {unpacked}, = {arg.name}")
        for sym, expr in function.temporaries:
            lines.append(f"    {sym.name} = {printer.doprint(expr)}")
        outputs = ", ".join(printer.doprint(e) for e in function.outputs)
        lines.append(f"    return [{outputs}]")
        lines.append("")
    return "\n".join(lines) + "\n"


def _cholesky_solve(B, b, n):
    """x with B x = b for a symmetric positive definite B (a flat row-major list), or None."""
    L = [0.0] * (n * n)
    for j in range(n):
        s = B[j * n + j]
        for k in range(j):
            s -= L[j * n + k] * L[j * n + k]
        if not s > 0.0:
            return None
        d = math.sqrt(s)
        L[j * n + j] = d
        for i in range(j + 1, n):
            s = B[i * n + j]
            for k in range(j):
                s -= L[i * n + k] * L[j * n + k]
            L[i * n + j] = s / d
    y = list(b)
    for i in range(n):
        s = y[i]
        for k in range(i):
            s -= L[i * n + k] * y[k]
        y[i] = s / L[i * n + i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k * n + i] * y[k]
        y[i] = s / L[i * n + i]
    return y


class ScalarRobot:
    """The dynamics methods of a robot, single states on straight-line Python.

    Made by :func:`build`. Same signatures, shapes and errors as the robot's own methods:
    ``inverse_dynamics(q, qd, qdd)``, ``mass_matrix(q)``, ``coriolis_matrix(q, qd)``,
    ``velocity_torques(q, qd)``, ``gravity_torques(q)``, ``forward_dynamics(q, qd, tau)``;
    (dof,) in, (dof,) or (dof, dof) out; batches go to the NumPy path.

    Attributes
    ----------
    robot : Robot
        The robot whose NumPy path takes every input the straight-line code does not.
    text : str
        The generated Python.
    """

    build = None  # not a cache entry

    def __init__(self, robot, text: str):
        self.robot = robot
        self.text = text
        namespace: dict = {}
        exec(compile(text, f"<dhdyn straight-line {robot.name}>", "exec"), namespace)  # noqa: S102 -- text made by source() above
        self._code = {name: namespace[name] for name in METHODS}
        numpy_path = _numpy_methods(robot)
        dof = robot.dof
        ndarray, float64, shape, asarray = np.ndarray, np.dtype(np.float64), (dof,), np.array

        def single(x):
            """The floats of one state, or None when the NumPy path must take it."""
            if type(x) is ndarray:
                if x.shape != shape or x.dtype != float64:
                    return None
                return x.tolist()
            if type(x) is list and len(x) == dof and all(type(v) is float for v in x):
                return x
            return None

        def vector(name):
            code, slow = self._code[name], numpy_path[name]

            def method(*states):
                values = [single(x) for x in states]
                if None in values or len(states) != code.__code__.co_argcount:
                    return slow(*states)
                total = sum(sum(v) for v in values)
                if total - total != 0.0:  # NaN or inf: the NumPy path names it
                    return slow(*states)
                return asarray(code(*values))

            method.__name__ = name
            return method

        def matrix(name):
            code, slow = self._code[name], numpy_path[name]

            def method(*states):
                values = [single(x) for x in states]
                if None in values or len(states) != code.__code__.co_argcount:
                    return slow(*states)
                total = sum(sum(v) for v in values)
                if total - total != 0.0:
                    return slow(*states)
                return asarray(code(*values)).reshape(dof, dof)

            method.__name__ = name
            return method

        for name in METHODS:  # a vector (dof,) or a matrix (dof, dof) per state
            setattr(self, name, (vector if len(ENTRIES[name].shape) == 1 else matrix)(name))
        tau_code, B_code = self._code["inverse_dynamics"], self._code["mass_matrix"]
        slow_fd = numpy_path["forward_dynamics"]
        zeros = [0.0] * dof

        def forward_dynamics(q, qd, tau):
            values = [single(q), single(qd), single(tau)]
            if None in values:
                return slow_fd(q, qd, tau)
            total = sum(sum(v) for v in values)
            if total - total != 0.0:
                return slow_fd(q, qd, tau)
            q, qd, tau = values
            h = tau_code(q, qd, zeros)  # phi + g + friction: tau at zero acceleration
            qdd = _cholesky_solve(B_code(q), [t - x for t, x in zip(tau, h, strict=True)], dof)
            if qdd is None:  # not positive definite: the NumPy path says so
                return slow_fd(q, qd, tau)
            return asarray(qdd)

        self.forward_dynamics = forward_dynamics

    @property
    def name(self) -> str:
        return self.robot.name

    def __repr__(self) -> str:
        return f"<ScalarRobot '{self.name}': straight-line Python for single states>"


def _numpy_methods(robot) -> dict:
    """The robot's own checked methods; ``robot`` must be kept on its NumPy path (made so by
    :mod:`dhdyn.codegen.choice`, which gives every build a robot of its own)."""
    return {name: getattr(robot, name) for name in (*METHODS, "forward_dynamics")}


def build(robot) -> ScalarRobot:
    """Derive ``robot``'s straight-line program (shared with the C build) and make its
    single-state Python. ``robot`` must be on its NumPy path (``DHDYN_BACKEND=numpy``, or a
    robot of :func:`dhdyn.codegen.choice.numpy_robot`): it checks what the code does not take."""
    cmodel = collect(robot, "numeric", functions=EXPRESSION_FUNCTIONS)
    return ScalarRobot(robot, source(cmodel))
