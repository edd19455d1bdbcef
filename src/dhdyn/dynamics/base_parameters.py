"""Base parameters: the combinations of the standard parameters that the torques determine.

Some standard parameters never move a joint (a base link's mass), others only act in fixed
combinations (a point mass on a joint axis moves as well with either link). The regressor then
has dependent columns; the base parameters are the largest set of independent combinations,

    pi_b = pi_I + beta pi_D,        tau = Y_b pi_b,   Y_b = Y[:, I]

with I the independent columns of Y, D the others (their columns are Y_D = Y_I beta) and the
unidentifiable columns (zero) dropped. Found numerically (Gautier 1990): the regressor stacked
over random states, columns scaled to unit norm, the rank from a QR factorisation with column
pivoting; the independent columns are then chosen in a preferred order (base to tip, per body
the inertia first, then m c, then m: the order in which the classical regrouping rules keep
them, so that a tip-side link's mass joins its parent's, as in Khalil and Dombre, section 14.5);
beta by least squares, checked on a second set of random states.

Readable expressions: every entry of beta is a function of the geometry only, of fixed length
dimension (an inertia per mass is a length squared). Each is fitted as a polynomial of exactly that
degree in the robot's length constants times a polynomial of degree 2 in the sines and cosines of
its angle constants, over random geometries near the file's; a fit that reproduces every sample
with small rational coefficients becomes a sympy expression in the constants, any other stays a
number.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
from dataclasses import dataclass, field
from fractions import Fraction
from functools import cached_property

import numpy as np
import scipy.linalg
import sympy as sp

from dhdyn.dynamics.regressor import NumericRegressor, body_rows, parameter_values
from dhdyn.errors import DhdynError
from dhdyn.model.inertial import BODY_FIELDS
from dhdyn.model.parameters import NumericCoupling
from dhdyn.model.robot_model import RobotModel

RANK_TOL = 1e-8  # |R_kk| / |R_00| of the unit-norm columns below which a column is dependent
FIT_TOL = 1e-9  # relative error at which a fitted coefficient counts as exact
# Preference within a body: inertia, first moments, mass (see the module text).
_BODY_PREFERENCE = (4, 5, 6, 7, 8, 9, 1, 2, 3, 0)
_LENGTH_DEGREE = {"m": 0, "mx": 1, "my": 1, "mz": 1}  # inertia entries: 2


def random_states(model: RobotModel, n: int, rng: np.random.Generator):
    """(q, qd, qdd), each of shape (n, dof): positions in [-pi, pi], rates and accelerations
    standard normal. Only the rank matters here, not whether the states are reachable."""
    dof = model.dof
    return (
        rng.uniform(-np.pi, np.pi, size=(n, dof)),
        rng.normal(size=(n, dof)),
        rng.normal(size=(n, dof)),
    )


def stacked_regressor(evaluate, model, n_states, rng) -> np.ndarray:
    q, qd, qdd = random_states(model, n_states, rng)
    Y = evaluate(q, qd, qdd)
    return Y.reshape(-1, Y.shape[-1])


def _preference_order(n_params: int, n_bodies: int) -> list[int]:
    """Columns in the order they are kept: base to tip, per body :data:`_BODY_PREFERENCE`, then
    the drives' (a rotor inertia regroups into its link's inertia about the axis, as in
    Khalil and Dombre's ZZR1 = ZZ1 + Ia1)."""
    bodies = [10 * b + k for b in range(n_bodies) for k in _BODY_PREFERENCE]
    return bodies + list(range(10 * n_bodies, n_params))


def independent_columns(W: np.ndarray, order=None) -> tuple[list[int], int]:
    """The independent columns of W, chosen greedily in ``order``, and the numerical rank.

    The rank comes from a column-pivoted QR of W with unit-norm columns; the choice from an
    unpivoted QR of the columns in ``order`` (a column whose |R_kk| is below the tolerance is in
    the span of those before it). Should the two disagree (near-dependent columns), the pivoted
    choice is used.
    """
    norms = np.linalg.norm(W, axis=0)
    scale = norms.max() if norms.size else 1.0
    live = np.flatnonzero(norms > RANK_TOL * scale)
    if live.size == 0:
        return [], 0
    Wn = W[:, live] / norms[live]
    _, R, piv = scipy.linalg.qr(Wn, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > RANK_TOL * d[0]))
    if order is None:
        order = range(W.shape[1])
    ordered = [int(k) for k in order if k in set(live.tolist())]
    position = {int(k): i for i, k in enumerate(live)}
    _, R2 = scipy.linalg.qr(Wn[:, [position[k] for k in ordered]], mode="economic")
    d2 = np.abs(np.diag(R2))
    chosen = [k for k, v in zip(ordered, d2, strict=False) if v > RANK_TOL * d[0]]
    if len(chosen) != rank:
        chosen = sorted(int(live[k]) for k in piv[:rank])
    return sorted(chosen), rank


@dataclass(frozen=True)
class BaseParameters:
    """The base parameters of a robot: pi_b = K pi, tau = Y_b(q, qd, qdd) pi_b.

    Attributes
    ----------
    names : tuple of str
        One per base parameter: the name of the standard parameter it is built on
        (``<row>.<field>``), with ``R`` appended when others are regrouped into it.
    independent : tuple of int
        Indices (into ``robot.parameters``) of the columns of Y kept: Y_b = Y[:, independent].
    combination : ndarray, shape (b, p)
        K: pi_b = K @ pi. Row k has 1 at ``independent[k]`` and beta at the regrouped ones.
    unidentifiable : tuple of int
        Indices of the standard parameters that do not act on the torques at all.
    parameter_names : tuple of str
        The standard parameters' names (``robot.parameters``).
    """

    names: tuple[str, ...]
    independent: tuple[int, ...]
    combination: np.ndarray
    unidentifiable: tuple[int, ...]
    parameter_names: tuple[str, ...]
    _model: RobotModel = field(repr=False, compare=False)
    _evaluate: object = field(repr=False, compare=False)

    @property
    def count(self) -> int:
        return len(self.names)

    def values(self, pi=None) -> np.ndarray:
        """pi_b = K pi, shape (b,); ``pi`` defaults to the robot file's standard parameters."""
        if pi is None:
            pi = parameter_values(self._model)
        return self.combination @ np.asarray(pi, dtype=float)

    def regressor(self, q, qd, qdd, base=None) -> np.ndarray:
        """Y_b, shape (dof, b) or (N * dof, b) (stacked as ``robot.regressor``)."""
        return self._evaluate(q, qd, qdd, base)[:, list(self.independent)]

    @cached_property
    def expressions(self) -> tuple[sp.Expr, ...]:
        """pi_b as sympy expressions in the standard parameters' symbols (named as
        ``parameter_names``) and, where a coefficient was recognised, the model's constants."""
        coefficients = _readable_coefficients(self)
        symbols = [sp.Symbol(name, real=True) for name in self.parameter_names]
        out = []
        for k, row in enumerate(self.combination):
            terms = []
            for j in np.flatnonzero(row):
                if j == self.independent[k]:
                    c = sp.Integer(1)
                else:
                    c = coefficients.get((k, int(j)), sp.Float(row[j], 15))
                terms.append(c * symbols[j])
            out.append(sp.Add(*terms))
        return tuple(out)

    def __str__(self) -> str:
        lines = [f"{self.count} base parameters:"]
        lines += [f"  {n} = {e}" for n, e in zip(self.names, self.expressions, strict=True)]
        return "\n".join(lines)


def base_parameters(
    robot, n_states: int | None = None, seed: int = 0, evaluate=None
) -> BaseParameters:
    """The base parameters of ``robot`` (see the module text).

    Parameters
    ----------
    robot : dhdyn.Robot
    n_states : int, optional
        Random states stacked (default: enough for 4 rows per standard parameter).
    seed : int
        Seed of the random states (the result does not depend on it for a generic draw).

    Returns
    -------
    BaseParameters

    Raises
    ------
    dhdyn.DhdynError
        When the dependencies found on one set of states do not hold on another.
    """
    model = robot.model
    if evaluate is None:

        def evaluate(q, qd, qdd, base=None):
            return robot.regressor(q, qd, qdd, base=base).reshape(-1, len(robot.parameters))

    names = robot.parameters
    p = len(names)
    n_states = n_states or max(10, -(-4 * p // max(model.dof, 1)))
    rng = np.random.default_rng(seed)
    W = stacked_regressor(evaluate, model, n_states, rng)
    with _one_blas_thread():  # a few hundred columns: BLAS threads only spin
        independent, rank = independent_columns(W, _preference_order(p, len(body_rows(model))))
        dependent = [k for k in range(p) if k not in independent]
        beta = _solve_dependencies(W, independent, dependent)
    check = stacked_regressor(evaluate, model, n_states, rng)
    scale = max(np.abs(check).max(), 1.0)
    residual = check[:, dependent] - check[:, independent] @ beta
    if dependent and np.abs(residual).max() > 1e-7 * scale:
        raise DhdynError(
            f"{model.name}: the regressor's column dependencies differ between two sets of "
            f"random states (residual {np.abs(residual).max():.2e}); the rank is ill-determined"
        )
    beta[np.abs(beta) < 1e-11] = 0.0
    K = np.zeros((rank, p))
    for k, j in enumerate(independent):
        K[k, j] = 1.0
    K[:, dependent] = beta
    unidentifiable = tuple(j for j in dependent if not beta[:, dependent.index(j)].any())
    base_names = tuple(
        names[j] + ("R" if np.count_nonzero(K[k]) > 1 else "") for k, j in enumerate(independent)
    )
    return BaseParameters(
        names=base_names,
        independent=tuple(independent),
        combination=K,
        unidentifiable=unidentifiable,
        parameter_names=tuple(names),
        _model=model,
        _evaluate=evaluate,
    )


def _solve_dependencies(W, independent, dependent) -> np.ndarray:
    if not dependent:
        return np.zeros((len(independent), 0))
    if not independent:
        return np.zeros((0, len(dependent)))
    # QR-based least squares (gelsy): W_I has full column rank by construction
    beta, *_ = scipy.linalg.lstsq(W[:, independent], W[:, dependent], lapack_driver="gelsy")
    return beta


# --- readable coefficients -----------------------------------------------------------------
def _geometry_constants(model: RobotModel) -> tuple[list[str], list[str]]:
    """(length constants, angle constants) the DH entries use: a constant inside a sine or
    cosine of an entry is an angle, any other one a length."""
    symbols = {s: name for name, s in model.constant_symbols.items()}
    angles, lengths = set(), set()
    for joint in model.joints:
        for entry in (joint.d, joint.theta, joint.a, joint.alpha):
            for node in sp.preorder_traversal(entry):
                if isinstance(node, sp.sin | sp.cos | sp.tan):
                    angles |= {symbols[s] for s in node.free_symbols if s in symbols}
            if entry in (joint.theta, joint.alpha):
                angles |= {symbols[s] for s in entry.free_symbols if s in symbols}
    for joint in model.joints:
        for entry in (joint.d, joint.a):
            lengths |= {symbols[s] for s in entry.free_symbols if s in symbols} - angles
    order = list(model.constants)
    return sorted(lengths, key=order.index), sorted(angles, key=order.index)


def _trig_monomials(angles, values):
    """Products of degree <= 2 in sin and cos of the angles (cos^2 left out: 1 - sin^2)."""
    factors = [("1", sp.Integer(1), lambda v: 1.0)]  # v: constant name -> values per sample
    single = []
    for a in angles:
        s = sp.Symbol(a, real=True)
        single.append((f"s{a}", sp.sin(s), lambda v, a=a: np.sin(v[a])))
        single.append((f"c{a}", sp.cos(s), lambda v, a=a: np.cos(v[a])))
    out = list(factors) + single
    for (n1, e1, f1), (n2, e2, f2) in itertools.combinations_with_replacement(single, 2):
        if n1 == n2 and n1.startswith("c"):
            continue
        out.append((n1 + n2, e1 * e2, lambda v, f1=f1, f2=f2: f1(v) * f2(v)))
    return out


def _length_monomials(lengths, degree):
    out = []
    for combo in itertools.combinations_with_replacement(lengths, degree):
        expr = sp.Mul(*(sp.Symbol(c, real=True) for c in combo))
        out.append((expr, lambda v, combo=combo: np.prod([v[c] for c in combo], axis=0)))
    return out


def _degree(name: str) -> int | None:
    """Length dimension of a body parameter (m: 0, m c: 1, inertia: 2); None for a drive's."""
    field = name.rsplit(".", 1)[-1]
    if field not in BODY_FIELDS:
        return None
    return _LENGTH_DEGREE.get(field, 2)


def _readable_coefficients(base: BaseParameters) -> dict[tuple[int, int], sp.Expr]:
    """Coefficients of K recognised as expressions in the model's constants."""
    model = base._model
    lengths, angles = _geometry_constants(model)
    K = base.combination
    entries = [
        (k, int(j))
        for k in range(K.shape[0])
        for j in np.flatnonzero(K[k])
        if int(j) != base.independent[k]
    ]
    if not entries:
        return {}
    # beta at random geometries near the file's (zero constants stay zero: they are structure)
    rng = np.random.default_rng(1)
    nominal = dict(model.constants)
    geometric = [c for c in lengths + angles if nominal[c] != 0.0]
    n_samples = 48
    samples, betas = [], []
    independent = list(base.independent)
    dependent = [j for j in range(K.shape[1]) if j not in independent]
    n_states = max(10, -(-2 * K.shape[0] // max(model.dof, 1)) + 2)
    drawn, states = [], []
    for s in range(n_samples + 1):
        values = dict(nominal)
        if s:
            for c in geometric:
                values[c] = nominal[c] * rng.uniform(0.7, 1.3)
        drawn.append(values)
        states.append(random_states(model, n_states, rng))
    with _one_blas_thread():  # small solves: BLAS threads only spin (a loaded machine: 8x slower)
        for values, W in zip(drawn, _sampled_regressors(model, drawn, states), strict=True):
            beta = _solve_dependencies(W, independent, dependent)
            residual = W[:, dependent] - W[:, independent] @ beta
            if np.abs(residual).max() > 1e-8 * max(np.abs(W).max(), 1.0):
                return {}  # another structure away from the file's geometry: keep numbers
            samples.append(values)
            betas.append(beta)
    names = base.parameter_names
    samples = {c: np.array([v[c] for v in samples]) for c in nominal}
    out: dict[tuple[int, int], sp.Expr] = {}
    trig = _trig_monomials([a for a in angles if a in geometric], None)
    for k, j in entries:
        d_kept, d_grouped = _degree(names[independent[k]]), _degree(names[j])
        # a drive's parameter (rotor inertia of a revolute or prismatic axis, friction): try all
        degrees = [d_kept - d_grouped] if None not in (d_kept, d_grouped) else [0, 1, 2]
        target = np.array([b[k, dependent.index(j)] for b in betas])
        expr = None
        for degree in degrees:
            expr = _fit(target, samples, [c for c in lengths if c in geometric], trig, degree)
            if expr is not None:
                break
        if expr is not None:
            out[(k, j)] = expr
    return out


def _one_blas_thread():
    """A context in which BLAS runs on one thread (``threadpoolctl``, of the ``identify``
    extra; without it BLAS keeps its setting): the solves here are a few dozen columns."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _with_constants(model: RobotModel, values: dict) -> RobotModel:
    changed = dataclasses.replace(
        model,
        constants=values,
        exact_constants={**model.exact_constants, **{c: sp.Float(values[c]) for c in values}},
    )
    # the coupling is in the constants' symbols, the same for every value: derive it once
    changed.__dict__["coupling"] = model.coupling
    return changed


def _sampled_regressors(model: RobotModel, drawn: list[dict], states: list) -> list[np.ndarray]:
    """The stacked regressor W (states * dof, p) of each geometry ``drawn[k]`` at its
    ``states[k]``: in one batch, the DH entries as arrays over the states (the recursion
    broadcasts them), where the geometry changes nothing else (no fixed row given by a
    transform; coupling and drives the same at every sample); else one evaluation per sample."""

    def one_by_one():
        out = []
        for values, (q, qd, qdd) in zip(drawn, states, strict=True):
            Y = NumericRegressor(_with_constants(model, values)).regressor(q, qd, qdd)
            out.append(Y.reshape(-1, Y.shape[-1]))
        return out

    if any(joint.origin is not None for joint in model.joints):
        return one_by_one()
    evaluator = NumericRegressor(model)
    other = NumericRegressor(_with_constants(model, drawn[-1]))
    coupling = evaluator.coupling
    if not (
        coupling.is_affine
        and _same_numbers(coupling, other.coupling, but=("offset",))
        and _same_numbers(evaluator.drives, other.drives)
    ):
        return one_by_one()
    counts = [len(q) for q, _, _ in states]
    # joint offsets in the coupling (q_joint = J q + offset) may read the geometry: per state
    offsets = [NumericCoupling(_with_constants(model, values)).offset for values in drawn]
    coupling.offset = np.repeat(np.array(offsets), counts, axis=0)
    symbols = set(model.constant_symbols.values())
    rows = []
    for joint, row in zip(model.joints, evaluator.params, strict=True):
        fields = {}
        for name in ("d", "theta", "a", "alpha"):
            entry = getattr(joint, name)
            if getattr(row, name) is None or not (entry.free_symbols & symbols):
                continue
            per_sample = [
                float(entry.xreplace({model.constant_symbols[c]: v for c, v in values.items()}))
                for values in drawn
            ]
            fields[name] = np.repeat(per_sample, counts)
        rows.append(dataclasses.replace(row, **fields) if fields else row)
    evaluator.params = tuple(rows)
    q, qd, qdd = (np.concatenate([s[k] for s in states]) for k in range(3))
    Y = evaluator.regressor(q, qd, qdd)
    bounds = np.cumsum([0, *counts])
    return [Y[a:b].reshape(-1, Y.shape[-1]) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def _same_numbers(a, b, but=()) -> bool:
    """Whether two numeric evaluators (coupling, drives) hold the same arrays (but ``but``)."""
    if a is None or b is None:
        return a is None and b is None
    for key in (set(vars(a)) | set(vars(b))) - set(but):
        x, y = vars(a).get(key), vars(b).get(key)
        if callable(x) or callable(y) or not _equal(x, y):
            return False  # a lambdified coupling is not compared: one evaluation per sample
    return True


def _equal(x, y) -> bool:
    """Equal numbers (to rounding: the constants of a sample are Floats, the file's exact)."""
    try:
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return x.shape == y.shape and bool(np.allclose(x, y, rtol=1e-12, atol=0.0))
    except (TypeError, ValueError):
        try:
            return bool(x == y)
        except Exception:  # noqa: BLE001 - anything not comparable counts as different
            return False


def _fit(target, samples, lengths, trig, degree):
    """A sympy expression reproducing ``target`` over ``samples``, or None."""
    if degree < 0:
        return None
    basis = [
        (le * te, lambda v, lf=lf, tf=tf: lf(v) * tf(v))
        for le, lf in _length_monomials(lengths, degree)
        for _, te, tf in trig
    ]
    n = len(target)
    if not basis:
        return None
    A = np.column_stack([np.broadcast_to(f(samples), (n,)) for _, f in basis])
    weights, *_ = np.linalg.lstsq(A, target, rcond=None)
    scale = max(np.abs(target).max(), 1e-300)
    if np.abs(A @ weights - target).max() > FIT_TOL * scale * 1e3:
        return None
    exact = []
    for w in weights:
        frac = Fraction(float(w)).limit_denominator(24)
        exact.append(frac if abs(float(frac) - w) < 1e-7 * max(1.0, abs(w)) else None)
    if any(f is None for f in exact):
        return None
    rounded = np.array([float(f) for f in exact])
    if np.abs(A @ rounded - target).max() > FIT_TOL * scale:
        return None
    return sp.Add(
        *(
            sp.Rational(f.numerator, f.denominator) * e
            for f, (e, _) in zip(exact, basis, strict=True)
        )
    )
