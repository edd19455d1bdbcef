"""The Newton-Euler recursion against an independent energy-based Euler-Lagrange derivation.

The oracle (tests/oracles/lagrange.py) shares no code with dhdyn: its own DH matrices, its own
expression evaluation, exact derivatives of T - V by automatic differentiation.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import lagrange as lg
from oracles.lagrange import LagrangeOracle
from oracles.models import (
    modified_from_standard,
    random_davinci_constants,
    robot_file,
    robot_from_dict,
)

import dhdyn

ORACLE_TOL = 1e-9  # both sides are exact up to rounding (observed ~1e-14)
POSE_TOL = 1e-12
N_STATES = 3


def random_states(rng, dof, n=N_STATES):
    return [tuple(rng.uniform(-1.5, 1.5, size=(3, dof))) for _ in range(n)]


def assert_matches_oracle(robot, rng, base=None, n=N_STATES):
    oracle = LagrangeOracle(robot.model)
    for q, qd, qdd in random_states(rng, robot.dof, n):
        expected = oracle.inverse_dynamics(q, qd, qdd, base=base)
        motion = None if base is None else dhdyn.BaseMotion(*base)
        tau = robot.inverse_dynamics(q, qd, qdd, base=motion)
        np.testing.assert_allclose(tau, expected, rtol=0, atol=ORACLE_TOL)


@pytest.mark.parametrize("name", ["polar", "planar-2r", "puma560", "davinci-xi-reduced"])
def test_shipped_model_matches_lagrange(name, rng):
    assert_matches_oracle(dhdyn.load(name), rng)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_davinci_random_geometry_and_inertia_matches_lagrange(seed):
    rng = np.random.default_rng(seed)
    robot = dhdyn.load("davinci-xi", constants=random_davinci_constants(rng))
    assert_matches_oracle(robot, rng, n=2)


@pytest.mark.parametrize(
    "file",
    [
        "spatial-rpr-modified.toml",
        "tree-two-branches.toml",
        "fixed-hub-tree.toml",
        "nonlinear-coupling.toml",
    ],
)
@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_test_robots_match_lagrange(file, convention, rng):
    """Modified DH, a tree (two branches off link 1), fixed and prismatic rows, both conventions."""
    data = robot_file(file)
    data["convention"] = convention
    assert_matches_oracle(robot_from_dict(data, source=file), rng)


@pytest.mark.parametrize(
    "name", ["puma560", "davinci-xi", "tree-two-branches.toml", "fixed-hub-tree.toml"]
)
def test_moving_base_matches_lagrange(name, rng):
    """Base angular velocity, angular and linear acceleration: the oracle's base moves in time."""
    robot = robot_from_dict(robot_file(name), source=name)
    base = tuple(rng.normal(size=(3, 3)))
    assert_matches_oracle(robot, rng, base=base, n=2)


def test_oracle_sees_a_wrong_parameter(rng):
    """The comparison is not vacuous: one changed mass is far outside the tolerance."""
    robot = dhdyn.load("puma560")
    oracle = LagrangeOracle(dhdyn.load("puma560", constants={"m3": 4.9}).model)
    q, qd, qdd = random_states(rng, robot.dof, 1)[0]
    diff = robot.inverse_dynamics(q, qd, qdd) - oracle.inverse_dynamics(q, qd, qdd)
    assert np.abs(diff).max() > 1e3 * ORACLE_TOL


def test_oracle_mass_matrix_agrees(rng):
    robot = dhdyn.load("davinci-xi", constants=random_davinci_constants(rng))
    oracle = LagrangeOracle(robot.model)
    q = rng.uniform(-1, 1, size=robot.dof)
    np.testing.assert_allclose(robot.mass_matrix(q), oracle.mass_matrix(q), atol=ORACLE_TOL)


@pytest.mark.parametrize("name", ["puma560", "davinci-xi"])
def test_standard_and_modified_tables_of_one_arm_agree(name, rng):
    """Same physical arm in both conventions: same tool pose, same torques, base moving or not."""
    standard = dhdyn.load(name)
    modified = robot_from_dict(modified_from_standard(standard))
    assert str(modified.model.convention) == "modified"
    base = dhdyn.BaseMotion(*rng.normal(size=(3, 3)))
    for q, qd, qdd in random_states(rng, standard.dof):
        np.testing.assert_allclose(
            modified.forward_kinematics(q), standard.forward_kinematics(q), atol=POSE_TOL
        )
        np.testing.assert_allclose(
            modified.inverse_dynamics(q, qd, qdd),
            standard.inverse_dynamics(q, qd, qdd),
            atol=ORACLE_TOL,
        )
        np.testing.assert_allclose(
            modified.inverse_dynamics(q, qd, qdd, base=base),
            standard.inverse_dynamics(q, qd, qdd, base=base),
            atol=ORACLE_TOL,
        )
        np.testing.assert_allclose(
            modified.mass_matrix(q), standard.mass_matrix(q), atol=ORACLE_TOL
        )


def test_fixed_rows_have_zero_torque_and_carry_their_link(rng):
    """A fixed row's torque is zero, yet its mass loads the joints before it."""
    data = robot_file("tree-two-branches.toml")
    robot = robot_from_dict(data)
    fixed = [i for i, j in enumerate(robot.joints) if str(j.type) == "fixed"]
    q, qd, qdd = random_states(rng, robot.dof, 1)[0]
    assert np.all(robot.joint_torques(q, qd, qdd)[fixed] == 0)
    lighter = robot_file("tree-two-branches.toml")
    lighter["joints"] = [dict(j) for j in lighter["joints"]]
    for i in fixed:
        lighter["joints"][i]["mass"] = "0"
    diff = robot.inverse_dynamics(q, qd, qdd) - robot_from_dict(lighter).inverse_dynamics(
        q, qd, qdd
    )
    assert np.abs(diff).max() > 1e-3


def test_tree_branches_are_independent(rng):
    """Moving only the slide branch exerts no torque on the arm branch (q2) when the arm is at rest
    and gravity is off; the base joint feels both."""
    robot = robot_from_dict(robot_file("tree-two-branches.toml"), gravity=(0.0, 0.0, 0.0))
    q = rng.uniform(-1, 1, size=4)
    qd = np.array([0.0, 0.0, 0.7, -0.4])
    qdd = np.array([0.0, 0.0, 1.3, 0.8])
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert abs(tau[1]) < ORACLE_TOL
    assert abs(tau[0]) > 1e-3


def test_planar_2r_matches_textbook_closed_form(rng):
    """Siciliano et al. eq. 7.82 (two-link planar arm), with the file's numbers: link lengths
    a_i = l_i, centres of mass at l_i / 2 from the joints, I_i = m_i l_i^2 / 12 about them."""
    robot = dhdyn.load("planar-2r")
    c = robot.constants
    a1, m1, m2 = c["l1"], c["m1"], c["m2"]
    r1, r2 = c["l1"] / 2, c["l2"] / 2
    I1, I2 = c["m1"] * c["l1"] ** 2 / 12, c["m2"] * c["l2"] ** 2 / 12
    g = 9.81
    oracle = LagrangeOracle(robot.model)
    for q, qd, qdd in random_states(rng, 2):
        c1, c2, c12, s2 = np.cos(q[0]), np.cos(q[1]), np.cos(q[0] + q[1]), np.sin(q[1])
        b11 = I1 + m1 * r1**2 + I2 + m2 * (a1**2 + r2**2 + 2 * a1 * r2 * c2)
        b12 = I2 + m2 * (r2**2 + a1 * r2 * c2)
        b22 = I2 + m2 * r2**2
        h = -m2 * a1 * r2 * s2
        g1 = (m1 * r1 + m2 * a1) * g * c1 + m2 * r2 * g * c12
        g2 = m2 * r2 * g * c12
        expected = [
            b11 * qdd[0] + b12 * qdd[1] + 2 * h * qd[0] * qd[1] + h * qd[1] ** 2 + g1,
            b12 * qdd[0] + b22 * qdd[1] - h * qd[0] ** 2 + g2,
        ]
        np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd), expected, atol=ORACLE_TOL)
        np.testing.assert_allclose(oracle.inverse_dynamics(q, qd, qdd), expected, atol=ORACLE_TOL)


def test_oracle_derivatives_are_exact():
    """Nested duals: d^2/dx^2 sin(x^2) = 2 cos(x^2) - 4 x^2 sin(x^2), and a mixed partial."""
    x = 0.7
    second = lg.derivative(
        lambda u: lg.derivative(lambda v: lg.sin(v[0] * v[0]), u, [1.0]), [x], [1.0]
    )
    assert second == pytest.approx(2 * np.cos(x**2) - 4 * x**2 * np.sin(x**2), abs=1e-15)
    # d/dy d/dx (asin(x y)) = 1 / sqrt(1 - (xy)^2)^3 at x = 0.3, y = 0.5
    x, y = 0.3, 0.5
    mixed = lg.derivative(
        lambda p: lg.derivative(lambda u: lg.asin(u[0] * u[1]), p, [1.0, 0.0]), [x, y], [0.0, 1.0]
    )
    assert mixed == pytest.approx((1 - (x * y) ** 2) ** -1.5, abs=1e-14)


def _row_inputs(dynamics, q, qd, qdd):
    """The per-row joint values, rates and accelerations of states (N, dof), as lists."""
    qj = dynamics.coupling.values(q)
    qdj = dynamics.coupling.rates(q, qd)
    qddj = dynamics.coupling.accelerations(q, qd, qdd)
    cols = range(dynamics.model.n_joints)
    return [qj[:, i] for i in cols], [qdj[:, i] for i in cols], [qddj[:, i] for i in cols]


@pytest.mark.parametrize(
    "file", ["puma560", "davinci-xi", "spatial-rpr-modified.toml", "tree-two-branches.toml"]
)
@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_barycentric_pass_matches_centre_of_mass_pass(file, convention, rng):
    """rnea (the pass every path runs, inertia about a point on each joint axis) against
    newton_euler (the worked solution's centre-of-mass form, eqs. 7.111-7.112) on NumPy, with
    the base moving, for trees, fixed and prismatic rows in both conventions."""
    from dhdyn.dynamics.newton_euler import newton_euler, numeric_bodies, rnea
    from dhdyn.dynamics.numeric import NumericDynamics
    from dhdyn.model.parameters import numeric_parameters
    from dhdyn.ops import NUMPY

    data = robot_file(file)
    data["convention"] = convention
    model = robot_from_dict(data, source=file).model
    params = numeric_parameters(model)
    dynamics = NumericDynamics(model)
    n = 5
    q, qd, qdd = (rng.uniform(-1.5, 1.5, size=(n, model.dof)) for _ in range(3))
    base = rng.normal(size=(3, n, 3))
    inputs = _row_inputs(dynamics, q, qd, qdd)
    com_form = newton_euler(model, params, *inputs, *base, NUMPY).tau
    barycentric = rnea(model, numeric_bodies(model, params), *inputs, *base, NUMPY)
    for a, b in zip(com_form, barycentric, strict=True):
        np.testing.assert_allclose(np.broadcast_to(b, (n,)), a, rtol=0, atol=ORACLE_TOL)
    assert np.abs(np.stack(com_form)).max() > 1.0  # not a comparison of zeros


def test_barycentric_pass_matches_centre_of_mass_pass_symbolically():
    """The same two passes on sympy expressions (symbolic constants and rates): their
    difference evaluates to zero at random numbers for every symbol."""
    import sympy as sp

    from dhdyn.dynamics.inputs import symbolic_inputs
    from dhdyn.dynamics.newton_euler import (
        BodyParameters,
        newton_euler,
        parameters_about_reference,
        rnea,
    )

    model = robot_from_dict(robot_file("spatial-rpr-modified.toml")).model
    qd = sp.symbols(f"qd0:{model.dof}")
    qdd = sp.symbols(f"qdd0:{model.dof}")
    params, *inputs, ops = symbolic_inputs(model, qd, qdd, gravity=True, substitute=False)
    bodies = []
    for row, (at_parent, pi) in zip(
        params, parameters_about_reference(model, params, ops, sp.Integer(0)), strict=True
    ):
        m, hx, hy, hz, xx, yy, zz, xy, xz, yz = pi
        inertia = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        bodies.append((row, BodyParameters(m, sp.Matrix([hx, hy, hz]), inertia, at_parent)))
    com_form = newton_euler(model, params, *inputs, ops).tau
    barycentric = rnea(model, bodies, *inputs, ops)
    rng = np.random.default_rng(7)
    for a, b in zip(com_form, barycentric, strict=True):
        diff = sp.sympify(a - b)
        values = {s: rng.uniform(0.2, 1.5) for s in diff.free_symbols}
        scale = abs(float(sp.sympify(a).xreplace(values))) + 1.0
        assert abs(float(diff.xreplace(values))) < 1e-9 * scale
