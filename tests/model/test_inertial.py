"""Standard parameters <-> (mass, centre of mass, inertia about it), against Pinocchio."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from oracles.models import random_inertia

from dhdyn.model.inertial import (
    inertial_from_parameters,
    parameters_from_inertial,
    pseudo_inertia,
)

TOL = 1e-12
PIN_ORDER = [0, 1, 2, 3, 4, 6, 9, 5, 7, 8]  # Pinocchio (xx, xy, yy, xz, yz, zz) -> dhdyn's


def _random_body(rng):
    return rng.uniform(0.1, 5.0), rng.uniform(-0.3, 0.3, size=3), np.array(random_inertia(rng, 0.1))


def test_matches_pinocchio_dynamic_parameters(rng):
    pin = pytest.importorskip("pinocchio")
    for _ in range(5):
        m, c, inertia = _random_body(rng)
        xx, yy, zz, xy, xz, yz = inertia
        tensor = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        expected = np.asarray(pin.Inertia(m, c, tensor).toDynamicParameters())[PIN_ORDER]
        np.testing.assert_allclose(parameters_from_inertial(m, c, inertia), expected, atol=TOL)


def test_round_trip_batched_and_symbolic(rng):
    bodies = [_random_body(rng) for _ in range(4)]
    m = np.array([b[0] for b in bodies])
    c = np.array([b[1] for b in bodies])
    inertia = np.array([b[2] for b in bodies])
    pi = parameters_from_inertial(m, c, inertia)
    assert pi.shape == (4, 10)
    m2, c2, i2 = inertial_from_parameters(pi)
    np.testing.assert_allclose(m2, m, atol=TOL)
    np.testing.assert_allclose(c2, c, atol=TOL)
    np.testing.assert_allclose(i2, inertia, atol=TOL)
    ms, cs, Is = sp.symbols("m cx:z I:6")[0], sp.symbols("cx:z"), sp.symbols("I:6")
    back = inertial_from_parameters(parameters_from_inertial(ms, cs, Is))
    assert sp.simplify(back[0] - ms) == 0
    assert all(sp.simplify(a - b) == 0 for a, b in zip(back[1] + back[2], cs + Is, strict=True))


def test_pseudo_inertia_is_psd_for_a_physical_body_only(rng):
    m, c, inertia = _random_body(rng)
    pi = parameters_from_inertial(m, c, inertia)
    assert np.linalg.eigvalsh(pseudo_inertia(pi)).min() > 0
    bad = pi.copy()
    bad[4] = -1.0  # Ixx about the origin negative: no mass distribution has it
    assert np.linalg.eigvalsh(pseudo_inertia(bad)).min() < 0
    assert pseudo_inertia(tuple(sp.symbols("p:10"))).shape == (4, 4)


def test_massless_body():
    m, c, inertia = inertial_from_parameters(np.zeros(10))
    assert m == 0 and not c.any() and not inertia.any()
    with pytest.raises(ValueError, match="nonzero first moment"):
        inertial_from_parameters([0.0, 0.1] + [0.0] * 8)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 10\)"):
        inertial_from_parameters(np.zeros(9))
