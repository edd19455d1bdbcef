"""The small table of operations the recursions are written against.

Kinematics and Newton-Euler are written once, against an ``ops`` object, and run on sympy
expressions (:data:`SYMPY`, for derivations and code generation) or on batched NumPy arrays
(:data:`NUMPY`, for numerics). With NumPy, a scalar is a float or an array of shape (N,), a
vector has shape (3,) or (N, 3), a rotation (3, 3) or (N, 3, 3); constants broadcast against
batches. With sympy, a scalar is an expression, a vector a 3x1 Matrix, a rotation a 3x3 Matrix.
:class:`Ops` is the protocol every table conforms to (the NumPy and sympy tables here, their
dual-number forms :class:`DualSympyOps` and :class:`dhdyn.dynamics.derivatives.DualOps`, the
recording tables of :mod:`dhdyn.dynamics.recording` and the regressor's sparse sympy table).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
import sympy as sp

_LARGE_BATCH = 3 * 64


@runtime_checkable
class Ops(Protocol):
    """The operations a recursion may call on its ``ops`` argument: all of them required.

    Three kinds of value, each in the table's own form:

    scalar
        NumPy: a float or an array of shape (N,) (a batch of N states); sympy: an expression;
        dual tables: a dual number (value and tangents).
    vector
        NumPy: shape (3,) or (N, 3); sympy: a 3x1 Matrix (the recording tables: a ``Vec``).
    rotation
        A 3x3 matrix: NumPy shape (3, 3) or (N, 3, 3); sympy a 3x3 Matrix (recording: a
        ``Mat``). Symmetric inertias (``I`` below) take the same form.

    Batched and unbatched operands mix: an unbatched constant (a link's first moment, its
    inertia, the zero base motion) broadcasts against a batch, and the result is batched
    when any operand is. Sums and differences of two vectors (or scalars) are the values' own
    ``+`` and ``-`` (and ``*`` of two scalars); every other operation goes through the table.

    Optional operations (not members of the protocol; callers fall back when a table lacks
    them): ``times(a, b)`` and ``add(terms)``, the scalar product and sum that
    :func:`dhdyn.dynamics.regressor.body_columns` takes from the regressor's sparse sympy
    table (products by literal zeros and ones skipped) and otherwise computes with ``*`` and
    ``+``. The recording tables also have ``program`` and ``_vec`` (a vector as named
    temporaries), which the straight-line programs use and no recursion does.
    """

    name: str
    """What the table computes on, for messages ("numpy", "sympy", ...)."""

    def sin(self, x: Any) -> Any:
        """sin of a scalar: a scalar."""

    def cos(self, x: Any) -> Any:
        """cos of a scalar: a scalar."""

    def vector(self, x: Any, y: Any, z: Any) -> Any:
        """The vector of three scalars (batched when any of them is)."""

    def matrix(self, rows: Any) -> Any:
        """The rotation of three rows of three scalars each."""

    def zeros(self) -> Any:
        """The zero vector (unbatched: shape (3,) with NumPy)."""

    def scale(self, s: Any, v: Any) -> Any:
        """s v: a scalar times a vector, a vector."""

    def cross(self, a: Any, b: Any) -> Any:
        """a x b of two vectors, a vector."""

    def dot(self, a: Any, b: Any) -> Any:
        """a . b of two vectors, a scalar."""

    def rotate(self, R: Any, v: Any) -> Any:
        """R v of a rotation (or inertia) and a vector, a vector."""

    def rotate_back(self, R: Any, v: Any) -> Any:
        """R^T v of a rotation and a vector, a vector."""

    def compose(self, R1: Any, R2: Any) -> Any:
        """R1 R2 of two rotations, a rotation."""

    def column(self, R: Any, k: int) -> Any:
        """Column k (0, 1 or 2) of a rotation, a vector."""

    def row(self, R: Any, k: int) -> Any:
        """Row k (0, 1 or 2) of a rotation, as a vector."""

    def component(self, v: Any, k: int) -> Any:
        """Component k (0, 1 or 2) of a vector, a scalar."""

    def spin(self, wd: Any, w: Any, v: Any) -> Any:
        """wd x v + w x (w x v) of three vectors, a vector.

        The acceleration of a point at v of a body turning at w with angular acceleration wd
        (relative to a point of the body): the forward recursion's origins, the barycentric
        force's first-moment term.
        """

    def gyroscopic(self, inertia: Any, w: Any) -> Any:
        """w x (I w) of a symmetric inertia I (rotation-shaped) and a vector, a vector."""


class NumpyOps:
    """Batched NumPy arrays.

    Written out component by component: ``np.cross`` and ``np.einsum`` spend more time checking
    and moving axes than computing on 3-vectors, and they dominated single-state calls.
    """

    name = "numpy"
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)

    @staticmethod
    def vector(x, y, z):
        x, y, z = np.broadcast_arrays(x, y, z)
        return np.stack([x, y, z], axis=-1).astype(float, copy=False)

    @staticmethod
    def matrix(rows):
        flat = np.broadcast_arrays(*(entry for row in rows for entry in row))
        out = np.stack(flat, axis=-1).astype(float, copy=False)
        return out.reshape(flat[0].shape + (3, 3))

    @staticmethod
    def zeros():
        return np.zeros(3)

    @staticmethod
    def scale(s, v):
        return np.asarray(s)[..., None] * v

    @staticmethod
    def cross(a, b):
        a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
        b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
        return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)

    @staticmethod
    def dot(a, b):
        return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]

    # matmul has the smaller call overhead, einsum the faster loop over a large stack.
    @staticmethod
    def rotate(R, v):
        """R v."""
        if v.size < _LARGE_BATCH:
            return np.matmul(R, v[..., None])[..., 0]
        return np.einsum("...ij,...j->...i", R, v)

    @staticmethod
    def rotate_back(R, v):
        """R^T v."""
        if v.size < _LARGE_BATCH:
            return np.matmul(v[..., None, :], R)[..., 0, :]
        return np.einsum("...ji,...j->...i", R, v)

    @staticmethod
    def compose(R1, R2):
        return R1 @ R2

    @staticmethod
    def spin(wd, w, v):
        """wd x v + w x (w x v) = wd x v + w (w . v) - v (w . w), in one stack."""
        d0, d1, d2 = wd[..., 0], wd[..., 1], wd[..., 2]
        w0, w1, w2 = w[..., 0], w[..., 1], w[..., 2]
        v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
        wv = w0 * v0 + w1 * v1 + w2 * v2
        ww = w0 * w0 + w1 * w1 + w2 * w2
        return np.stack(
            [
                d1 * v2 - d2 * v1 + w0 * wv - v0 * ww,
                d2 * v0 - d0 * v2 + w1 * wv - v1 * ww,
                d0 * v1 - d1 * v0 + w2 * wv - v2 * ww,
            ],
            axis=-1,
        )

    @staticmethod
    def gyroscopic(inertia, w):
        """w x (I w)."""
        return NumpyOps.cross(w, NumpyOps.rotate(inertia, w))

    @staticmethod
    def column(R, k):
        return R[..., :, k]

    @staticmethod
    def component(v, k):
        return v[..., k]

    @staticmethod
    def row(R, k):
        return R[..., k, :]


class SympyOps:
    """sympy expressions and 3x1 / 3x3 matrices."""

    name = "sympy"
    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)

    @staticmethod
    def vector(x, y, z):
        return sp.Matrix([x, y, z])

    @staticmethod
    def matrix(rows):
        return sp.Matrix(rows)

    @staticmethod
    def zeros():
        return sp.zeros(3, 1)

    @staticmethod
    def scale(s, v):
        return v * s

    @staticmethod
    def cross(a, b):
        return a.cross(b)

    @staticmethod
    def dot(a, b):
        return (a.T * b)[0, 0]

    @staticmethod
    def rotate(R, v):
        return R * v

    @staticmethod
    def rotate_back(R, v):
        return R.T * v

    @staticmethod
    def compose(R1, R2):
        return R1 * R2

    def spin(self, wd, w, v):
        """wd x v + w x (w x v), through this table's ``cross``."""
        return self.cross(wd, v) + self.cross(w, self.cross(w, v))

    def gyroscopic(self, inertia, w):
        """w x (I w), through this table's ``cross`` and ``rotate``."""
        return self.cross(w, self.rotate(inertia, w))

    @staticmethod
    def column(R, k):
        return R[:, k]

    @staticmethod
    def component(v, k):
        return v[k]

    @staticmethod
    def row(R, k):
        return R[k, :].T


NUMPY = NumpyOps()
SYMPY = SympyOps()


class Dual:
    """A sympy scalar with a first-order tangent: value + tangent * eps, eps**2 = 0."""

    __slots__ = ("value", "tangent")

    def __init__(self, value, tangent=0):
        self.value = value
        self.tangent = tangent

    def _parts(self, other):
        return (other.value, other.tangent) if isinstance(other, Dual) else (other, 0)

    def __add__(self, other):
        v, t = self._parts(other)
        return Dual(self.value + v, self.tangent + t)

    __radd__ = __add__

    def __sub__(self, other):
        v, t = self._parts(other)
        return Dual(self.value - v, self.tangent - t)

    def __rsub__(self, other):
        v, t = self._parts(other)
        return Dual(v - self.value, t - self.tangent)

    def __neg__(self):
        return Dual(-self.value, -self.tangent)

    def __mul__(self, other):
        v, t = self._parts(other)
        return Dual(self.value * v, self.tangent * v + self.value * t)

    __rmul__ = __mul__


class DualVector:
    """A 3-vector of sympy expressions with a tangent 3-vector."""

    __slots__ = ("value", "tangent")

    def __init__(self, value, tangent=None):
        self.value = value
        self.tangent = sp.zeros(3, 1) if tangent is None else tangent

    @staticmethod
    def of(v):
        return v if isinstance(v, DualVector) else DualVector(v)

    def __add__(self, other):
        other = DualVector.of(other)
        return DualVector(self.value + other.value, self.tangent + other.tangent)

    __radd__ = __add__

    def __sub__(self, other):
        other = DualVector.of(other)
        return DualVector(self.value - other.value, self.tangent - other.tangent)

    def __rsub__(self, other):
        return DualVector.of(other) - self


class DualSympyOps(SympyOps):
    """sympy ops carrying one directional derivative (forward-mode differentiation).

    Rotations and inertias never depend on rates, so they stay plain matrices; vectors and
    scalars that do carry tangents. Used to get d phi / d qd_j through the same recursion in
    one pass, without sympy's ``diff`` walking shared subexpressions as a tree.
    """

    name = "sympy-dual"

    @staticmethod
    def vector(x, y, z):
        return DualVector(sp.Matrix([x, y, z]))

    @staticmethod
    def zeros():
        return DualVector(sp.zeros(3, 1))

    @staticmethod
    def scale(s, v):
        v = DualVector.of(v)
        if isinstance(s, Dual):
            return DualVector(v.value * s.value, v.tangent * s.value + v.value * s.tangent)
        return DualVector(v.value * s, v.tangent * s)

    @staticmethod
    def cross(a, b):
        a, b = DualVector.of(a), DualVector.of(b)
        return DualVector(
            a.value.cross(b.value), a.tangent.cross(b.value) + a.value.cross(b.tangent)
        )

    @staticmethod
    def dot(a, b):
        a, b = DualVector.of(a), DualVector.of(b)
        return Dual(
            (a.value.T * b.value)[0, 0],
            (a.tangent.T * b.value)[0, 0] + (a.value.T * b.tangent)[0, 0],
        )

    @staticmethod
    def rotate(R, v):
        v = DualVector.of(v)
        return DualVector(R * v.value, R * v.tangent)

    @staticmethod
    def rotate_back(R, v):
        v = DualVector.of(v)
        return DualVector(R.T * v.value, R.T * v.tangent)


SYMPY_DUAL = DualSympyOps()
