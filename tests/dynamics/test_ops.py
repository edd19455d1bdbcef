"""The operations tables against the protocol of ``dhdyn.ops.Ops`` and against each other.

``spin`` and ``gyroscopic`` (what the barycentric backward pass and the forward recursion
call) are checked against ``np.cross`` / sympy's ``cross`` written out, in the unbatched and
batched shapes the protocol names; the dual-number tables' tangents against central finite
differences of the plain NumPy table.
"""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import sympy as sp

from dhdyn.dynamics.derivatives import DUAL, Dual
from dhdyn.dynamics.program import Program
from dhdyn.dynamics.recording import DualRecordingOps, Mat, RecordingOps, Vec
from dhdyn.dynamics.regressor import SparseSympyOps
from dhdyn.ops import NUMPY, SYMPY, SYMPY_DUAL, NumpyOps, Ops

TABLES = {
    "numpy": lambda: NUMPY,
    "sympy": lambda: SYMPY,
    "sympy-dual": lambda: SYMPY_DUAL,
    "numpy-dual": lambda: DUAL,
    "recording": lambda: RecordingOps(Program()),
    "dual-recording": lambda: DualRecordingOps(Program()),
    "sparse-sympy": lambda: SparseSympyOps(),
}
METHODS = sorted(n for n, v in vars(Ops).items() if inspect.isfunction(v) and n[0] != "_")


@pytest.mark.parametrize("table", TABLES)
def test_every_table_has_every_required_operation(table):
    ops = TABLES[table]()
    assert isinstance(ops, Ops)
    assert [name for name in METHODS if not callable(getattr(ops, name, None))] == []
    assert isinstance(ops.name, str)


def test_the_protocol_names_the_operations_and_refuses_a_table_without_one():
    assert set(Ops.__annotations__) == {"name"}
    assert {"spin", "gyroscopic", "cross", "rotate", "rotate_back", "dot", "scale"} <= set(METHODS)
    members = {k: getattr(NumpyOps, k) for k in [*METHODS, "name"]}
    assert isinstance(type("Whole", (), members)(), Ops)
    del members["gyroscopic"]
    assert not isinstance(type("Stripped", (), members)(), Ops)


def _spin_ref(wd, w, v):
    return np.cross(wd, v) + np.cross(w, np.cross(w, v))


def _gyro_ref(inertia, w):
    return np.cross(w, np.einsum("...ij,...j->...i", inertia, w))


def _symmetric(rng, lead=()):
    A = rng.normal(size=lead + (3, 3))
    return A + np.swapaxes(A, -1, -2)


@pytest.mark.parametrize(
    "shapes",
    [((), (), ()), ((5,), (5,), (5,)), ((), (5,), ()), ((5,), (), (5,)), ((), (), (5,))],
    ids=["unbatched", "batched", "w batched", "wd and v batched", "v batched"],
)
def test_numpy_spin_matches_cross_products(shapes, rng):
    wd, w, v = (rng.normal(size=lead + (3,)) for lead in shapes)
    out = NUMPY.spin(wd, w, v)
    expected = _spin_ref(wd, w, v)
    assert out.shape == expected.shape
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "shapes", [((), ()), ((), (5,)), ((5,), (5,))], ids=["unbatched", "w batched", "batched"]
)
def test_numpy_gyroscopic_matches_cross_products(shapes, rng):
    inertia = _symmetric(rng, shapes[0])
    w = rng.normal(size=shapes[1] + (3,))
    out = NUMPY.gyroscopic(inertia, w)
    expected = _gyro_ref(inertia, w)
    assert out.shape == expected.shape
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    assert np.abs(expected).max() > 0.1


def test_dual_spin_and_gyroscopic_tangents_match_finite_differences(rng):
    """Along K = 2 directions, each of wd, w, v moving (shape (K, N, 3) tangents)."""
    n, K, h = 4, 2, 1e-6
    values = [rng.normal(size=(n, 3)) for _ in range(3)]
    tangents = [rng.normal(size=(K, n, 3)) for _ in range(3)]
    inertia = _symmetric(rng)
    out = DUAL.spin(*(Dual(v, t) for v, t in zip(values, tangents, strict=True)))
    gyro = DUAL.gyroscopic(inertia, Dual(values[1], tangents[1]))
    np.testing.assert_allclose(out.value, NUMPY.spin(*values), rtol=0, atol=1e-12)
    for k in range(K):
        plus = [v + h * t[k] for v, t in zip(values, tangents, strict=True)]
        minus = [v - h * t[k] for v, t in zip(values, tangents, strict=True)]
        fd = (NUMPY.spin(*plus) - NUMPY.spin(*minus)) / (2 * h)
        np.testing.assert_allclose(out.tangent[k], fd, rtol=0, atol=1e-7)
        fd = (NUMPY.gyroscopic(inertia, plus[1]) - NUMPY.gyroscopic(inertia, minus[1])) / (2 * h)
        np.testing.assert_allclose(gyro.tangent[k], fd, rtol=0, atol=1e-7)


def _symbols(prefix):
    return sp.Matrix(sp.symbols(f"{prefix}0:3", real=True))


@pytest.mark.parametrize("full", [True, False], ids=["full inertia", "sparse inertia"])
def test_sympy_and_recording_tables_agree_with_cross_products(full):
    """SympyOps and RecordingOps (whose ``spin`` shares w^ w^ and whose ``gyroscopic`` is
    written from products of w's components) expand to sympy's own cross products."""
    wd, w, v = _symbols("wd"), _symbols("w"), _symbols("v")
    xx, yy, zz, xy, xz, yz = sp.symbols("xx yy zz xy xz yz", real=True)
    if not full:
        xz = sp.Integer(0)
    inertia = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    spin = wd.cross(v) + w.cross(w.cross(v))
    gyro = w.cross(inertia * w)
    assert sp.expand(SYMPY.spin(wd, w, v) - spin) == sp.zeros(3, 1)
    assert sp.expand(SYMPY.gyroscopic(inertia, w) - gyro) == sp.zeros(3, 1)
    program = Program()
    ops = RecordingOps(program)
    recorded = Mat(inertia[i, j] for i in range(3) for j in range(3))
    for out, expected in (
        (ops.spin(Vec(wd), Vec(w), Vec(v)), spin),
        (ops.gyroscopic(recorded, Vec(w)), gyro),
    ):
        expanded = sp.Matrix(program.expand(list(out)))
        assert sp.expand(expanded - expected) == sp.zeros(3, 1)
