"""Properties of the partition tau = B(q) qdd + C(q, qd) qd + g(q) and of the symbolic model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from oracles.lagrange import LagrangeOracle, evaluate_matrix
from oracles.models import random_davinci_constants, robot_file, robot_from_dict, uncoupled

import dhdyn
from dhdyn.dynamics.symbolic import GRAVITY_SYMBOLS

EXACT_TOL = 1e-9  # identities that hold exactly up to rounding
FD_STEP = 1e-5  # central differences: truncation ~ h^2 |B'''| ~ 1e-10, rounding ~ eps/h ~ 1e-11
FD_TOL = 1e-7
SPD_MIN_EIGENVALUE = 1e-9

PARTITION_MODELS = [
    "polar",
    "planar-2r",
    "puma560",
    "davinci-xi",
    "nonlinear-coupling.toml",
    "fixed-hub-tree.toml",
]
_ROBOTS: dict[str, dhdyn.Robot] = {}


def robot(name: str) -> dhdyn.Robot:
    if name not in _ROBOTS:
        _ROBOTS[name] = robot_from_dict(robot_file(name), source=name)
    return _ROBOTS[name]


def coordinates(name):
    dof = robot(name).dof
    return st.lists(st.floats(-3.0, 3.0), min_size=dof, max_size=dof).map(np.array)


@pytest.mark.parametrize("name", PARTITION_MODELS)
@given(data=st.data())
def test_mass_matrix_symmetric_positive_definite(name, data):
    r = robot(name)
    q = data.draw(coordinates(name))
    B = r.mass_matrix(q)
    np.testing.assert_array_equal(B, B.T)
    assert np.linalg.eigvalsh(B).min() > SPD_MIN_EIGENVALUE


@pytest.mark.parametrize("name", PARTITION_MODELS)
def test_mass_matrix_is_unit_acceleration_newton_euler(name, rng):
    r = robot(name)
    for _ in range(3):
        q, qd = rng.uniform(-2, 2, size=(2, r.dof))
        bias = r.inverse_dynamics(q, qd, np.zeros(r.dof))
        columns = [r.inverse_dynamics(q, qd, e) - bias for e in np.eye(r.dof)]
        # With qd != 0 too: tau is affine in qdd whatever the velocity.
        np.testing.assert_allclose(np.column_stack(columns), r.mass_matrix(q), atol=EXACT_TOL)


@pytest.mark.parametrize("name", ["davinci-xi", "nonlinear-coupling.toml"])
def test_coupled_mass_matrix_is_projected_joint_mass_matrix(name, rng):
    """B_bar(q) = J(q)^T B_joints(q_joint(q)) J(q), B_joints of the same rows all independent."""
    constants = random_davinci_constants(rng) if name == "davinci-xi" else None
    data = robot_file(name)
    coupled = robot_from_dict(data, constants=constants)
    joints = robot_from_dict(uncoupled(data), constants=constants)
    assert joints.dof == coupled.model.n_joints
    for _ in range(4):
        q = rng.uniform(-1.2, 1.2, size=coupled.dof)
        J = coupled.coupling_jacobian(q)
        B_joints = joints.mass_matrix(coupled.joint_values(q))
        np.testing.assert_allclose(coupled.mass_matrix(q), J.T @ B_joints @ J, atol=EXACT_TOL)


def test_nonlinear_coupling_jacobian_is_not_constant(rng):
    """The test robot really exercises J(q) and (dJ/dt) qd."""
    r = robot("nonlinear-coupling.toml")
    q1, q2 = rng.uniform(-1, 1, size=(2, r.dof))
    assert np.abs(r.coupling_jacobian(q1) - r.coupling_jacobian(q2)).max() > 1e-2


def _mass_matrix_derivatives(r, q):
    """dB/dq_k by central differences, shape (dof, dof, dof) with k last."""
    out = np.empty((r.dof, r.dof, r.dof))
    for k, e in enumerate(np.eye(r.dof)):
        out[:, :, k] = (r.mass_matrix(q + FD_STEP * e) - r.mass_matrix(q - FD_STEP * e)) / (
            2 * FD_STEP
        )
    return out


@pytest.mark.parametrize("name", PARTITION_MODELS)
def test_bdot_minus_2c_is_skew_symmetric(name, rng):
    r = robot(name)
    for _ in range(3):
        q, qd = rng.uniform(-1.5, 1.5, size=(2, r.dof))
        Bdot = (r.mass_matrix(q + FD_STEP * qd) - r.mass_matrix(q - FD_STEP * qd)) / (2 * FD_STEP)
        N = Bdot - 2 * r.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N, -N.T, atol=FD_TOL)


@pytest.mark.parametrize("name", PARTITION_MODELS)
def test_coriolis_matrix_is_christoffel(name, rng):
    """C_ij = sum_k Gamma_ijk qd_k, Gamma_ijk = (dB_ij/dq_k + dB_ik/dq_j - dB_jk/dq_i) / 2."""
    r = robot(name)
    q, qd = rng.uniform(-1.5, 1.5, size=(2, r.dof))
    dB = _mass_matrix_derivatives(r, q)
    gamma = 0.5 * (dB + np.einsum("ikj->ijk", dB) - np.einsum("jki->ijk", dB))
    expected = np.einsum("ijk,k->ij", gamma, qd)
    np.testing.assert_allclose(r.coriolis_matrix(q, qd), expected, atol=FD_TOL)


@pytest.mark.parametrize("name", PARTITION_MODELS)
def test_velocity_torques_are_c_qd_and_partition_sums_to_tau(name, rng):
    r = robot(name)
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, r.dof))
        phi = r.velocity_torques(q, qd)
        np.testing.assert_allclose(phi, r.coriolis_matrix(q, qd) @ qd, atol=EXACT_TOL)
        total = r.mass_matrix(q) @ qdd + phi + r.gravity_torques(q)
        np.testing.assert_allclose(total, r.inverse_dynamics(q, qd, qdd), atol=EXACT_TOL)


@pytest.mark.parametrize("name", PARTITION_MODELS)
def test_forward_dynamics_inverts_inverse_dynamics(name, rng):
    r = robot(name)
    q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, 4, r.dof))
    tau = r.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(r.forward_dynamics(q, qd, tau), qdd, atol=1e-8)


@pytest.mark.parametrize("name", ["polar", "puma560", "davinci-xi", "tree-two-branches.toml"])
def test_base_accelerating_upwards_is_gravity(name, rng):
    """Einstein's elevator (ERRATA.md point 4): gravity off, base accelerating at -g."""
    with_gravity = robot_from_dict(robot_file(name))
    g = np.array(with_gravity.gravity)
    assert np.linalg.norm(g) > 0
    weightless = robot_from_dict(robot_file(name), gravity=(0.0, 0.0, 0.0))
    elevator = dhdyn.BaseMotion(linear_acceleration=-g)
    q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, 3, with_gravity.dof))
    np.testing.assert_allclose(
        weightless.inverse_dynamics(q, qd, qdd, base=elevator),
        with_gravity.inverse_dynamics(q, qd, qdd),
        atol=EXACT_TOL,
    )
    assert np.abs(weightless.gravity_torques(q)).max() == 0


def test_base_turning_about_joint_one_axis_adds_to_joint_one(rng):
    """Rotated frame: puma560's joint 1 turns about z_0 through origin 0, along gravity, so a
    base turning about z_0 at (w, wd) is joint 1 moving at qd1 + w, qdd1 + wd."""
    r = dhdyn.load("puma560")
    e1 = np.eye(r.dof)[0]
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, r.dof))
        w, wd = rng.normal(size=2)
        base = dhdyn.BaseMotion(angular_velocity=(0, 0, w), angular_acceleration=(0, 0, wd))
        np.testing.assert_allclose(
            r.inverse_dynamics(q, qd, qdd, base=base),
            r.inverse_dynamics(q, qd + w * e1, qdd + wd * e1),
            atol=EXACT_TOL,
        )


def test_base_angular_velocity_matches_lagrange(rng):
    r = robot("davinci-xi")
    oracle = LagrangeOracle(r.model)
    q, qd, qdd, w0 = rng.uniform(-1.5, 1.5, size=(4, 3))
    base = dhdyn.BaseMotion(angular_velocity=w0)
    expected = oracle.inverse_dynamics(q, qd, qdd, base=(w0, np.zeros(3), np.zeros(3)))
    np.testing.assert_allclose(r.inverse_dynamics(q, qd, qdd, base=base), expected, atol=EXACT_TOL)
    # and it matters: a turning base changes the torques
    assert np.abs(expected - r.inverse_dynamics(q, qd, qdd)).max() > 1e-3


def test_nonlinear_coupling_matches_lagrange(rng):
    r = robot("nonlinear-coupling.toml")
    oracle = LagrangeOracle(r.model)
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, r.dof))
        np.testing.assert_allclose(
            r.inverse_dynamics(q, qd, qdd), oracle.inverse_dynamics(q, qd, qdd), atol=EXACT_TOL
        )
        np.testing.assert_allclose(r.mass_matrix(q), oracle.mass_matrix(q), atol=EXACT_TOL)


# --- symbolic = numeric ------------------------------------------------------------------------
SYMBOLIC_CASES = [
    ("polar", "symbolic", "numeric"),
    ("davinci-xi", "symbolic", "numeric"),
    ("davinci-xi-reduced", "numeric", "symbolic"),
    ("nonlinear-coupling.toml", "symbolic", "numeric"),
    ("nonlinear-coupling.toml", "numeric", "symbolic"),
    ("tree-two-branches.toml", "symbolic", "symbolic"),
    ("spatial-rpr-modified.toml", "numeric", "numeric"),
]


@pytest.fixture(scope="module", params=SYMBOLIC_CASES, ids=lambda c: "-".join(c))
def symbolic_pair(request):
    name, constants, gravity = request.param
    rng = np.random.default_rng(7)
    values = random_davinci_constants(rng) if name == "davinci-xi" else None
    r = robot_from_dict(robot_file(name), constants=values)
    return r, r.symbolic(constants=constants, gravity=gravity), constants


def test_symbolic_equals_numeric(symbolic_pair, rng):
    """tau, B, C, phi, g, tau_joint of the symbolic model, evaluated with the constants (and the
    gravity symbols) substituted, equal the numeric path."""
    r, sym, constants = symbolic_pair
    assert len(sym.constants) == (len(r.model.constants) if constants == "symbolic" else 0)
    consts = {s: float(v) for s, v in sym.subs_constants().items()}
    consts.update(zip(GRAVITY_SYMBOLS, r.gravity, strict=True))
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, r.dof))
        env = {**consts}
        for symbols, values in ((sym.q, q), (sym.qd, qd), (sym.qdd, qdd)):
            env.update(zip(symbols, values, strict=True))
        checks = {
            "tau": r.inverse_dynamics(q, qd, qdd),
            "B": r.mass_matrix(q),
            "C": r.coriolis_matrix(q, qd),
            "phi": r.velocity_torques(q, qd),
            "g": r.gravity_torques(q),
            "tau_joint": r.joint_torques(q, qd, qdd),
        }
        for name, numeric in checks.items():
            value = evaluate_matrix(getattr(sym, name), env)
            np.testing.assert_allclose(
                value.reshape(numeric.shape), numeric, atol=EXACT_TOL, err_msg=name
            )
