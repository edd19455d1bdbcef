"""The model as JAX functions: ``dhdyn.jax(robot)``.

Each function evaluates one of dhdyn's straight-line programs (constants substituted, the file's
gravity) with ``jax.numpy`` operations, and is wrapped in ``jax.jit``: the program is walked
once per input shape, while JAX traces it, and never again. The functions take one state (arrays
of shape (dof,)) or a batch (..., dof), and compose with ``jax.vmap``, ``jax.grad`` and
``jax.jacfwd``. The derivatives are dhdyn's own (forward mode through the program of tau,
:mod:`dhdyn.dynamics.program_derivatives`), not JAX's AD (the tests compare the two).

JAX computes in float32 unless told otherwise: ``jax.config.update("jax_enable_x64", True)``
before calling gives the double precision of the NumPy path. JAX is an optional extra:
``pip install 'dhdyn[jax]'``.
"""

from __future__ import annotations

from functools import cached_property

import sympy as sp

from dhdyn.dynamics.program_derivatives import differentiate
from dhdyn.dynamics.straightline import kinematics_program, programs, setup_for

_UNARY = {
    sp.sin: "sin",
    sp.cos: "cos",
    sp.tan: "tan",
    sp.asin: "arcsin",
    sp.acos: "arccos",
    sp.atan: "arctan",
    sp.exp: "exp",
    sp.log: "log",
    sp.tanh: "tanh",
    sp.sign: "sign",
    sp.Abs: "abs",
}


def _jax():
    try:
        import jax
    except ImportError:  # pragma: no cover - the test extra installs it
        raise ImportError(
            "dhdyn.jax needs JAX: pip install 'dhdyn[jax]' (or pip install jax)"
        ) from None
    return jax


class ProgramEvaluator:
    """Outputs of a straight-line program evaluated with ``jax.numpy`` (or any module with the
    same names: ``numpy`` works too).

    ``inputs`` maps each input symbol to (argument index, component): the symbol reads
    ``args[index][..., component]``.
    """

    def __init__(self, program, outputs, inputs: dict, xp):
        self.xp = xp
        self.inputs = dict(inputs)
        self.outputs = [sp.sympify(e) for e in outputs]
        assignments = program.assignments if program is not None else {}
        needed = set()
        stack = [s for e in self.outputs for s in e.free_symbols if s in assignments]
        while stack:
            s = stack.pop()
            if s in needed:
                continue
            needed.add(s)
            stack.extend(t for t in assignments[s].free_symbols if t in assignments)
        # definitions come after what they read
        self.steps = [(s, e) for s, e in assignments.items() if s in needed]
        for e in [*self.outputs, *(e for _, e in self.steps)]:
            for s in e.free_symbols:
                if s not in assignments and s not in self.inputs:
                    raise ValueError(f"no input for the symbol {s}")

    def __call__(self, *args) -> list:
        env = {s: args[a][..., k] for s, (a, k) in self.inputs.items()}
        memo: dict = {}
        for s, e in self.steps:
            env[s] = self._value(e, env, memo)
        return [self._value(e, env, memo) for e in self.outputs]

    def _value(self, expr, env, memo):
        if expr in memo:
            return memo[expr]
        xp = self.xp
        if expr.is_Symbol:
            out = env[expr]
        elif expr.is_number:
            out = float(expr)
        elif expr.is_Add:
            out = self._value(expr.args[0], env, memo)
            for a in expr.args[1:]:
                out = out + self._value(a, env, memo)
        elif expr.is_Mul:
            out = self._value(expr.args[0], env, memo)
            for a in expr.args[1:]:
                out = out * self._value(a, env, memo)
        elif expr.is_Pow:
            base, exp = expr.args
            b = self._value(base, env, memo)
            if exp == sp.Rational(1, 2):
                out = xp.sqrt(b)
            elif exp.is_Integer and exp > 0:
                out = b
                for _ in range(int(exp) - 1):
                    out = out * b
            elif exp == -1:
                out = 1.0 / b
            else:
                out = b ** self._value(exp, env, memo)
        elif expr.func in _UNARY:
            out = getattr(xp, _UNARY[expr.func])(self._value(expr.args[0], env, memo))
        elif expr.func is sp.atan2:
            out = xp.arctan2(
                self._value(expr.args[0], env, memo), self._value(expr.args[1], env, memo)
            )
        else:
            raise ValueError(f"JAX export: no rule for {expr.func.__name__}")
        memo[expr] = out
        return out


class JaxModel:
    """Jitted JAX functions of one robot (constants substituted, the file's gravity).

    Built on first access: ``inverse_dynamics(q, qd, qdd)``, ``mass_matrix(q)``,
    ``coriolis_matrix(q, qd)``, ``velocity_torques(q, qd)``, ``gravity_torques(q)``,
    ``forward_dynamics(q, qd, tau)``, ``inverse_dynamics_derivatives(q, qd, qdd)`` ->
    (dtau_dq, dtau_dqd, dtau_dqdd), ``forward_dynamics_derivatives(q, qd, tau)`` ->
    (dqdd_dq, dqdd_dqd, dqdd_dtau), ``forward_kinematics(q)`` (4, 4) and ``jacobian(q)``
    (6, dof). States have shape (dof,) or (..., dof); Coulomb friction is ``sign``.
    """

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
    )

    def __init__(self, robot):
        self.jax = _jax()
        self.jnp = self.jax.numpy
        self.robot = robot
        self.model = robot.model

    def __repr__(self) -> str:
        return f"<dhdyn JAX functions of {self.robot.name!r}: {', '.join(self.names)}>"

    @cached_property
    def _setup(self):
        return setup_for(self.model, "numeric")

    def _inputs(self, names):
        """Input symbols of the arguments ``names`` (of q, qd, qdd)."""
        s = self._setup
        symbols = {"q": self.model.q, "qd": s.qd, "qdd": s.qdd}
        return {sym: (a, k) for a, n in enumerate(names) for k, sym in enumerate(symbols[n])}

    def _program(self, name):
        return programs(self.model, constants="numeric", functions=(name,))[name]

    def _evaluator(self, program, outputs, names, shape):
        evaluate = ProgramEvaluator(program, outputs, self._inputs(names), self.jnp)
        jnp = self.jnp

        def fn(*args):
            args = [jnp.asarray(a) for a in args]
            values = evaluate(*args)
            batch = jnp.broadcast_shapes(*(a.shape[:-1] for a in args))
            values = [jnp.broadcast_to(v, batch) for v in values]
            return jnp.stack(values, axis=-1).reshape(batch + shape)

        return fn

    def _plain(self, name, names, shape):
        program, outputs = self._program(name)
        return self._evaluator(program, outputs, names, shape)

    @cached_property
    def _raw(self):
        dof = self.robot.dof
        return {
            "inverse_dynamics": self._plain("inverse_dynamics", ("q", "qd", "qdd"), (dof,)),
            "mass_matrix": self._plain("mass_matrix", ("q",), (dof, dof)),
            "gravity_torques": self._plain("gravity_torques", ("q",), (dof,)),
        }

    @cached_property
    def inverse_dynamics(self):
        return self.jax.jit(self._raw["inverse_dynamics"])

    @cached_property
    def mass_matrix(self):
        return self.jax.jit(self._raw["mass_matrix"])

    @cached_property
    def gravity_torques(self):
        return self.jax.jit(self._raw["gravity_torques"])

    @cached_property
    def coriolis_matrix(self):
        dof = self.robot.dof
        return self.jax.jit(self._plain("coriolis_matrix", ("q", "qd"), (dof, dof)))

    @cached_property
    def velocity_torques(self):
        return self.jax.jit(self._plain("velocity_torques", ("q", "qd"), (self.robot.dof,)))

    def _qdd(self, q, qd, tau):
        tau_fn, B_fn = self._raw["inverse_dynamics"], self._raw["mass_matrix"]
        bias = tau_fn(q, qd, self.jnp.zeros_like(qd))
        return self.jnp.linalg.solve(B_fn(q), (tau - bias)[..., None])[..., 0]

    @cached_property
    def forward_dynamics(self):
        jnp = self.jnp

        def fn(q, qd, tau):
            q, qd, tau = jnp.broadcast_arrays(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau))
            return self._qdd(q, qd, tau)

        return self.jax.jit(fn)

    @cached_property
    def _derivatives(self):
        dof = self.robot.dof
        program, outputs = self._program("inverse_dynamics")
        rows = differentiate(program, outputs, list(self.model.q) + list(self._setup.qd))
        flat = [rows[i][k] for i in range(dof) for k in range(2 * dof)]
        return self._evaluator(program, flat, ("q", "qd", "qdd"), (dof, 2 * dof))

    def _id_derivatives(self, q, qd, qdd):
        dof = self.robot.dof
        both = self._derivatives(q, qd, qdd)
        return both[..., :dof], both[..., dof:], self._raw["mass_matrix"](q)

    @cached_property
    def inverse_dynamics_derivatives(self):
        jnp = self.jnp

        def fn(q, qd, qdd):
            q, qd, qdd = jnp.broadcast_arrays(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(qdd))
            return self._id_derivatives(q, qd, qdd)

        return self.jax.jit(fn)

    @cached_property
    def forward_dynamics_derivatives(self):
        jnp = self.jnp

        def fn(q, qd, tau):
            q, qd, tau = jnp.broadcast_arrays(jnp.asarray(q), jnp.asarray(qd), jnp.asarray(tau))
            qdd = self._qdd(q, qd, tau)
            dq, dqd, B = self._id_derivatives(q, qd, qdd)
            B_inv = jnp.linalg.inv(B)
            return -B_inv @ dq, -B_inv @ dqd, B_inv

        return self.jax.jit(fn)

    @cached_property
    def _kinematics(self):
        program, T, J = kinematics_program(self._setup)
        dof = self.robot.dof
        return (
            self._evaluator(program, T, ("q",), (4, 4)),
            self._evaluator(program, J, ("q",), (6, dof)),
        )

    @cached_property
    def forward_kinematics(self):
        return self.jax.jit(self._kinematics[0])

    @cached_property
    def jacobian(self):
        return self.jax.jit(self._kinematics[1])


def jax_functions(robot) -> JaxModel:
    """The model of ``robot`` as jitted JAX functions (:class:`JaxModel`).

    Parameters
    ----------
    robot : dhdyn.Robot

    Returns
    -------
    JaxModel
        ``f.inverse_dynamics``, ``f.mass_matrix``, ... (built on first access).
    """
    return JaxModel(robot)
