"""The derivation and the worked solution against a hand derivation of the polar (RP) arm.

The reference below is written from scratch with Lagrange's equations: the centres of mass of the
notes' polar manipulator (DH rows (0, theta1, 0, pi/2), (d2, 0, 0, 0); r_{1,C1} = l1 k,
r_{2,C2} = -l2 k) placed by hand, the kinetic and potential energy, and
tau = d/dt dL/dqd - dL/dq. Nothing of dhdyn is used to build it.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import dhdyn
from dhdyn.report import derive

TOL = 1e-10

th, d2, thd, d2d, thdd, d2dd = sp.symbols("theta1 d2 theta1_d d2_d theta1_dd d2_dd", real=True)
l1, l2, m1, m2, I1yy, I2yy = sp.symbols("l1 l2 m1 m2 I1yy I2yy", real=True)
G = sp.Rational(981, 100)  # the polar model's gravity is (0, -9.81, 0): the arm moves in x0-y0


def hand_polar():
    """(tau, R_1, positions of C1 and C2 in frame 0) of the polar arm, by hand."""
    s, c = sp.sin(th), sp.cos(th)
    # Rz(theta1) Rx(pi/2): columns x1, y1, z1 in frame 0; frame 2 is frame 1 moved along z1.
    R1 = sp.Matrix([[c, 0, s], [s, 0, -c], [0, 1, 0]])
    p_c1 = R1 * sp.Matrix([0, 0, l1])
    p_c2 = R1 * sp.Matrix([0, 0, d2 - l2])
    q, qd, qdd = [th, d2], [thd, d2d], [thdd, d2dd]

    def velocity(p):
        return p.jacobian(q) * sp.Matrix(qd)

    # Both links turn about z0 at rate theta1_d: omega in frame i is R1^T (0, 0, theta1_d).
    kinetic = (
        m1 * velocity(p_c1).dot(velocity(p_c1)) / 2
        + m2 * velocity(p_c2).dot(velocity(p_c2)) / 2
        + (I1yy + I2yy) * thd**2 / 2
    )
    potential = G * (m1 * p_c1[1] + m2 * p_c2[1])
    L = kinetic - potential
    tau = []
    for k in range(2):
        dL_dqd = sp.diff(L, qd[k])
        ddt = sum(sp.diff(dL_dqd, q[j]) * qd[j] + sp.diff(dL_dqd, qd[j]) * qdd[j] for j in range(2))
        tau.append(sp.expand(ddt - sp.diff(L, q[k])))
    return sp.Matrix(tau), R1, p_c1, p_c2


def is_zero(expr) -> bool:
    # every angle is theta1 alone, so an expanded zero is exactly 0
    return sp.expand(expr) == 0 or sp.simplify(expr) == 0


def test_tau_matches_lagrange(polar_derivation):
    tau_hand = hand_polar()[0]
    for k in range(2):
        assert is_zero(polar_derivation.matrices["tau"][k] - tau_hand[k]), k
        assert is_zero(polar_derivation.steps[k].tau - tau_hand[k]), k


def test_closed_forms_of_the_polar_arm(polar_derivation):
    """Textbook closed forms: B_11 = I + m1 l1^2 + m2 (d2 - l2)^2, B_22 = m2, g_2 = -m2 g cos."""
    m = polar_derivation.matrices
    assert is_zero(m["B"][0, 0] - (I1yy + I2yy + m1 * l1**2 + m2 * (d2 - l2) ** 2))
    assert m["B"][0, 1] == 0 and m["B"][1, 0] == 0 and m["B"][1, 1] == m2
    assert is_zero(m["g"][0] - G * (m1 * l1 + m2 * (d2 - l2)) * sp.sin(th))
    assert is_zero(m["g"][1] + G * m2 * sp.cos(th))
    # Coriolis (2 m2 (d2 - l2) d2_d theta1_d) and centrifugal (-m2 (d2 - l2) theta1_d^2) terms
    assert is_zero(m["phi"][0] - 2 * m2 * (d2 - l2) * d2d * thd)
    assert is_zero(m["phi"][1] + m2 * (d2 - l2) * thd**2)


def test_worked_solution_kinematics(polar_derivation):
    _, R1, _, p_c2 = hand_polar()
    link1, link2 = polar_derivation.steps
    omega = R1.T * sp.Matrix([0, 0, thd])  # the rotation about z0, seen in frame 1 (= frame 2)
    omegadot = R1.T * sp.Matrix([0, 0, thdd])
    for link in (link1, link2):
        assert link.vectors["omega"] == omega
        assert link.vectors["omegadot"] == omegadot
    # p-ddot_C2: second time derivative of the hand position, minus gravity, in frame 2
    q, qd, qdd = sp.Matrix([th, d2]), sp.Matrix([thd, d2d]), sp.Matrix([thdd, d2dd])
    v = p_c2.jacobian(q) * qd
    a = v.jacobian(q) * qd + v.jacobian(qd) * qdd
    pdd_c2 = R1.T * (a - sp.Matrix([0, -G, 0]))
    assert all(is_zero(e) for e in link2.vectors["pdd_com"] - pdd_c2)
    # the last link carries only itself: f_2 = m2 p-ddot_C2, and the prismatic force is f_2 . z
    assert all(is_zero(e) for e in link2.vectors["f"] - m2 * pdd_c2)
    # joint i moves along / about z_{i-1}: z_1 is (0, 0, 1) in frame 2 (R_2^1 = I), z_0 is
    # R_1^T k in frame 1
    assert is_zero(link2.tau - link2.vectors["f"].dot(sp.Matrix([0, 0, 1])))
    assert is_zero(link1.tau - link1.vectors["mu"].dot(R1.T * sp.Matrix([0, 0, 1])))


def test_display_forms_equal_the_raw_derivation(planar_derivation, rng):
    """Simplified entries of planar-2r equal the unsimplified derivation at random points."""
    dyn = planar_derivation.dynamics
    symbols = [*dyn.q, *dyn.qd, *dyn.qdd, *dyn.constants]
    for name in ("B", "C", "phi", "g", "tau"):
        raw = getattr(dyn, name)
        shown = planar_derivation.matrices[name]
        for _ in range(3):
            point = dict(zip(symbols, rng.uniform(-2.0, 2.0, len(symbols)), strict=True))
            diff = np.array((raw - shown).xreplace(point), dtype=float)
            assert np.max(np.abs(diff)) < TOL, name


def test_textbook_mass_matrix_of_planar_2r(planar_derivation):
    """The display form finds B_22 = I2zz + m2 lc2^2 with lc2 = l2/2 (planar-2r's COM)."""
    B = planar_derivation.matrices["B"]
    names = {s.name: s for s in B.free_symbols}
    expected = names["I2zz"] + names["m2"] * names["l2"] ** 2 / 4
    assert sp.expand(B[1, 1] - expected) == 0
    assert B[0, 1] == B[1, 0]


def test_numeric_constants_have_no_symbols_but_the_state():
    d = derive(dhdyn.load("polar").model, constants="numeric")
    allowed = {str(s) for s in (*d.dynamics.q, *d.dynamics.qd, *d.dynamics.qdd)}
    for matrix in d.matrices.values():
        assert {str(s) for s in matrix.free_symbols} <= allowed
    assert d.constant_names == ()


def test_unknown_constants_mode_is_an_error():
    with pytest.raises(ValueError, match="constants must be one of"):
        derive(dhdyn.load("polar").model, constants="exact")
