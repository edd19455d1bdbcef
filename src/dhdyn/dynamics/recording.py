"""The operations table that records: every operation of a recursion named in a program.

:class:`RecordingOps` runs the recursions of :mod:`dhdyn.dynamics.newton_euler` (and the
passes of :mod:`dhdyn.dynamics.straightline` and :mod:`dhdyn.dynamics.mass_matrix_program`)
on sympy scalars, binding each result as a temporary of a
:class:`~dhdyn.dynamics.program.Program`; :class:`DualRecordingOps` does the same in
forward mode (one derivative pass per coordinate, for C). Vectors are :class:`Vec`, rotations
and inertias :class:`Mat`. Both are tables of the protocol :class:`dhdyn.ops.Ops`; the
backward pass they record, :func:`dhdyn.dynamics.newton_euler.rnea`, is the one the NumPy path
runs too.
"""

from __future__ import annotations

import sympy as sp
from sympy.core.basic import _args_sortkey
from sympy.core.parameters import distribute

from dhdyn.dynamics.program import Program
from dhdyn.ops import Dual, DualVector, SympyOps

_SYMBOLS = frozenset({sp.Symbol, sp.Dummy})
_ZERO, _ONE = sp.S.Zero, sp.S.One


def _signed(x):
    """(rational, symbol or None) of a symbol, a rational, or a rational times a symbol;
    None for anything else."""
    cls = x.__class__
    if cls in _SYMBOLS:
        return (_ONE, x) if x.is_commutative else None
    if x.is_Rational:
        return (x, None)
    if cls is sp.Mul and len(x.args) == 2:
        c, y = x.args
        if c.is_Rational and y.__class__ in _SYMBOLS and y.is_commutative:
            return (c, y)
    return None


def _mul(a, b):
    """``sp.Mul(a, b)``. Most products the recursions record are of two temporaries, of a
    temporary and a rational (-1 among them) or zero: their canonical product is made
    directly, without ``Mul.flatten``'s search for powers to combine (anything else goes to
    sympy)."""
    sa, sb = _signed(a), _signed(b)
    if sa is None or sb is None or (sa[1] is not None and sa[1] == sb[1]):
        return sp.Mul(a, b)
    coeff = sa[0] * sb[0]
    factors = [f for f in (sa[1], sb[1]) if f is not None]
    if coeff is _ZERO:
        if any(f.is_finite is False for f in factors):
            return sp.Mul(a, b)
        return _ZERO
    if not factors:
        return coeff
    factors.sort(key=_args_sortkey)
    if coeff is not _ONE:
        factors.insert(0, coeff)
    elif len(factors) == 1:
        return factors[0]
    return sp.Mul._from_args(factors, True)


def _term(x):
    """What ``Add.flatten`` collects ``x`` under (its factors without a rational in front),
    or None where ``x`` is neither a symbol nor a product of commutative factors led by
    anything but a number other than a rational."""
    cls = x.__class__
    if cls in _SYMBOLS:
        return (x,) if x.is_commutative else None
    if cls is sp.Mul and x.is_commutative:
        args = x.args
        if args[0].is_Rational:
            return args[1:]
        if not args[0].is_Number:
            return args
    return None


def _add(*terms):
    """``sp.Add(*terms)``: where, with nested sums opened and zeros dropped, the terms are
    symbols or products of them (each with a rational or no number in front) and no two are
    alike, their canonical sum is made directly (``Add.flatten`` would look for like terms
    and find none); anything else goes to sympy."""
    flat = []
    for t in terms:
        if t.__class__ is sp.Add:
            flat.extend(t.args)
        elif t is not _ZERO:
            flat.append(t)
    if len(flat) < 2:
        return flat[0] if flat else _ZERO
    keys = set()
    for t in flat:
        key = _term(t)
        if key is None or key in keys:
            return sp.Add(*terms)
        keys.add(key)
    flat.sort(key=_args_sortkey)
    return sp.Add._from_args(flat, True)


class Vec(tuple):
    """A 3-vector of sympy scalars: a tuple with + and - (sympy's Matrix arithmetic costs
    three times more than the scalar operations it performs)."""

    __slots__ = ()

    def __add__(self, other):
        return Vec(_add(a, b) for a, b in zip(self, other, strict=True))

    __radd__ = __add__

    def __sub__(self, other):
        return Vec(_add(a, -b) for a, b in zip(self, other, strict=True))

    def __rsub__(self, other):
        return Vec(_add(b, -a) for a, b in zip(self, other, strict=True))

    def __neg__(self):
        return Vec(-a for a in self)


class Mat:
    """A 3x3 matrix of sympy scalars, indexed ``M[i, j]`` like a sympy Matrix."""

    __slots__ = ("entries",)

    def __init__(self, entries):
        self.entries = tuple(entries)

    def __getitem__(self, index):
        i, j = index
        return self.entries[3 * i + j]


ZERO = Vec((sp.Integer(0),) * 3)


def _is_zero(v) -> bool:
    return all(e == 0 for e in v)


def inertia_matrix(entries) -> Mat:
    """The symmetric :class:`Mat` of six inertia entries (xx, yy, zz, xy, xz, yz)."""
    xx, yy, zz, xy, xz, yz = entries
    return Mat((xx, xy, xz, xy, yy, yz, xz, yz, zz))


class RecordingOps(SympyOps):
    """The sympy ops table with every operand and result named in ``program``: a sum of
    vectors made between two operations (omega_p + qd z) is computed once, where it is first
    used, and reused by every later operation. Vectors are :class:`Vec`, rotations
    :class:`Mat` (sympy matrices are read too)."""

    name = "sympy-recording"

    def __init__(self, program: Program):
        self.program = program

    def _vec(self, v) -> Vec:
        bind = self.program.bind
        return Vec(bind(e) for e in v)

    def _trig(self, f, x):
        key = (f, x)
        out = self.program.trig.get(key)
        if out is None:
            # sympy loops on cos(-(a + b)) with distribution off; switching it clears
            # sympy's cache, so once per angle
            with distribute(True):
                out = self.program.trig[key] = self.program.bind(f(x))
        return out

    def spin(self, wd, w, v):
        """wd x v + w x (w x v) as U v, U = wd^ + w^ w^ = wd^ + w w^T - (w.w) 1 formed once
        per (w, wd) and shared by every vector it turns (the link's r and its first moment
        h: 15 operations for each instead of 30, and fewer where v has zeros)."""
        w0, w1, w2 = self._vec(w)
        d0, d1, d2 = self._vec(wd)
        key = (w0, w1, w2, d0, d1, d2)
        U = self.program.spin.get(key)
        if U is None:
            s0, s1, s2, p01, p02, p12 = self._products((w0, w1, w2))
            U = self.program.spin[key] = (
                (-(s1 + s2), p01 - d2, p02 + d1),
                (p01 + d2, -(s0 + s2), p12 - d0),
                (p02 - d1, p12 + d0, -(s0 + s1)),
            )
        v = self._vec(v)
        bind = self.program.bind
        return self._vec(
            _add(*(_mul(bind(U[i][j]), v[j]) for j in range(3) if v[j] != 0)) for i in range(3)
        )

    def _products(self, w):
        """w0^2, w1^2, w2^2, w0 w1, w0 w2, w1 w2, named once (spin and gyroscopic share
        them)."""
        w0, w1, w2 = w
        bind = self.program.bind
        return (
            bind(w0 * w0),
            bind(w1 * w1),
            bind(w2 * w2),
            bind(w0 * w1),
            bind(w0 * w2),
            bind(w1 * w2),
        )

    def gyroscopic(self, inertia, w):
        """w x (I w) for a symmetric I from the products of w's components: (I_zz - I_yy)
        w1 w2 + I_xz w0 w1 - I_xy w0 w2 + I_yz (w1^2 - w2^2) and its cyclic forms (the
        differences of inertias are constants; the products are those of :meth:`spin`). A
        full I keeps w x (I w): it costs less there."""
        xx, yy, zz = inertia[0, 0], inertia[1, 1], inertia[2, 2]
        xy, xz, yz = inertia[0, 1], inertia[0, 2], inertia[1, 2]
        if all(e != 0 for e in (xy, xz, yz)):
            return self.cross(w, self.rotate(inertia, w))
        s0, s1, s2, p01, p02, p12 = self._products(self._vec(w))
        bind = self.program.bind
        return self._vec(
            (
                bind(zz - yy) * p12 + xz * p01 - xy * p02 + yz * bind(s1 - s2),
                bind(xx - zz) * p02 + xy * p12 - yz * p01 + xz * bind(s2 - s0),
                bind(yy - xx) * p01 + yz * p02 - xz * p12 + xy * bind(s0 - s1),
            )
        )

    def sin(self, x):
        return self._trig(sp.sin, x)

    def cos(self, x):
        return self._trig(sp.cos, x)

    def vector(self, x, y, z):
        return self._vec((x, y, z))

    def matrix(self, rows):
        bind = self.program.bind
        return Mat(bind(e) for row in rows for e in row)

    def zeros(self):
        return ZERO

    def scale(self, s, v):
        s = self.program.bind(s)
        return self._vec(_mul(s, e) for e in self._vec(v))

    def cross(self, a, b):
        a0, a1, a2 = self._vec(a)
        b0, b1, b2 = self._vec(b)
        M, A = _mul, _add
        return self._vec(
            (
                A(M(a1, b2), -M(a2, b1)),
                A(M(a2, b0), -M(a0, b2)),
                A(M(a0, b1), -M(a1, b0)),
            )
        )

    def dot(self, a, b):
        a, b = self._vec(a), self._vec(b)
        return self.program.bind(_add(*(_mul(x, y) for x, y in zip(a, b, strict=True))))

    def rotate(self, R, v):
        v0, v1, v2 = self._vec(v)
        M, A = _mul, _add
        return self._vec(A(M(R[i, 0], v0), M(R[i, 1], v1), M(R[i, 2], v2)) for i in range(3))

    def rotate_back(self, R, v):
        v0, v1, v2 = self._vec(v)
        M, A = _mul, _add
        return self._vec(A(M(R[0, i], v0), M(R[1, i], v1), M(R[2, i], v2)) for i in range(3))

    def compose(self, R1, R2):
        M, A, bind = _mul, _add, self.program.bind
        return Mat(
            bind(A(*(M(R1[i, k], R2[k, j]) for k in range(3)))) for i in range(3) for j in range(3)
        )

    def column(self, R, k):
        return Vec((R[0, k], R[1, k], R[2, k]))

    def row(self, R, k):
        return Vec((R[k, 0], R[k, 1], R[k, 2]))


class DualRecordingOps(RecordingOps):
    """Forward-mode derivative ops (as :class:`~dhdyn.ops.DualSympyOps`) recorded in
    ``program``: vectors are :class:`~dhdyn.ops.DualVector` of :class:`Vec`, scalars
    :class:`~dhdyn.ops.Dual`; rotations and inertias never depend on rates and stay plain."""

    name = "sympy-dual-recording"

    def _d(self, v) -> DualVector:
        if isinstance(v, DualVector):
            return DualVector(self._vec(v.value), self._vec(v.tangent))
        return DualVector(self._vec(v), ZERO)

    def _s(self, x) -> Dual:
        if isinstance(x, Dual):
            return Dual(self.program.bind(x.value), self.program.bind(x.tangent))
        return Dual(self.program.bind(x), sp.Integer(0))

    def vector(self, x, y, z):
        return DualVector(super().vector(x, y, z), ZERO)

    def zeros(self):
        return DualVector(ZERO, ZERO)

    def scale(self, s, v):
        s, v = self._s(s), self._d(v)
        plain = RecordingOps.scale
        tangent = plain(self, s.value, v.tangent) if not _is_zero(v.tangent) else ZERO
        if s.tangent != 0:
            tangent = tangent + plain(self, s.tangent, v.value)
        return DualVector(plain(self, s.value, v.value), tangent)

    def cross(self, a, b):
        a, b = self._d(a), self._d(b)
        plain = RecordingOps.cross
        tangent = ZERO
        if not _is_zero(a.tangent):
            tangent = tangent + plain(self, a.tangent, b.value)
        if not _is_zero(b.tangent):
            tangent = tangent + plain(self, a.value, b.tangent)
        return DualVector(plain(self, a.value, b.value), tangent)

    def dot(self, a, b):
        a, b = self._d(a), self._d(b)
        plain = RecordingOps.dot
        tangent = sp.Integer(0)
        if not _is_zero(a.tangent):
            tangent += plain(self, a.tangent, b.value)
        if not _is_zero(b.tangent):
            tangent += plain(self, a.value, b.tangent)
        return Dual(plain(self, a.value, b.value), self.program.bind(tangent))

    def rotate(self, R, v):
        v = self._d(v)
        plain = RecordingOps.rotate
        return DualVector(plain(self, R, v.value), plain(self, R, v.tangent))

    def spin(self, wd, w, v):
        """wd x v + w x (w x v) by the dual cross products (the shared U of
        :meth:`RecordingOps.spin` has no tangent form)."""
        return self.cross(wd, v) + self.cross(w, self.cross(w, v))

    def gyroscopic(self, inertia, w):
        """w x (I w) by the dual cross product and rotation."""
        return self.cross(w, self.rotate(inertia, w))

    def rotate_back(self, R, v):
        v = self._d(v)
        plain = RecordingOps.rotate_back
        return DualVector(plain(self, R, v.value), plain(self, R, v.tangent))
