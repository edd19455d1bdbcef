"""The regressor Y(q, qd, qdd): Y pi against Newton-Euler, Pinocchio's regressor, sympy's Y.

Pinocchio's joint torque regressor has, per body, (m, m c, I about the joint frame's origin in
the order xx, xy, yy, xz, yz, zz) in the Pinocchio joint frame, which is not the DH frame the
link is given in (tests/oracles/pinocchio_dh.py). The linear map from dhdyn's parameters of a
body to Pinocchio's is found with Pinocchio alone: for random physical bodies, Pinocchio's own
``placement.act(inertia).toDynamicParameters()`` against the parameters of the same bodies in the
DH frame (``Inertia.toDynamicParameters()`` reordered), solved by least squares.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from oracles.models import robot_file, robot_from_dict, with_random_inertials

import dhdyn
from dhdyn.dynamics.regressor import symbolic_regressor

SHIPPED = dhdyn.shipped_models()
TOL = 1e-10  # Y pi and Newton-Euler are the same sums in another order: ~1e-14 observed
PIN_TOL = 1e-9
RIGID_BODY_ONLY = ("drives", "transmission", "springs", "payload", "friction", "identification")
TEST_ROBOTS = ("tree-two-branches.toml", "fixed-hub-tree.toml", "spatial-rpr-modified.toml")
# dhdyn's (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) in Pinocchio's order (xx, xy, yy, xz, yz, zz)
PIN_ORDER = [0, 1, 2, 3, 4, 7, 5, 8, 9, 6]


def states(rng, dof, n=6):
    return rng.uniform(-2.0, 2.0, size=(3, n, dof))


@pytest.mark.parametrize("name", SHIPPED + list(TEST_ROBOTS))
def test_y_pi_is_inverse_dynamics(name, rng):
    """On the file's values and on random inertials, single states and a batch, with a moving
    base: Y @ pi equals inverse_dynamics (and the stacking order is state by state)."""
    for robot in (
        dhdyn.load(name) if name in SHIPPED else robot_from_dict(robot_file(name)),
        robot_from_dict(with_random_inertials(robot_file(name), rng)),
    ):
        pi = robot.parameter_vector()
        n_drives = (
            0
            if robot.model.drives is None
            else 4 * robot.dof
            + 2 * len(robot.model.drives.springs)
            + 4 * len(robot.model.drives.frictions)
        )
        n_bodies = sum(j.body for j in robot.model.joints)
        assert len(robot.parameters) == pi.shape[0] == 10 * n_bodies + n_drives
        q, qd, qdd = states(rng, robot.dof)
        Y = robot.regressor(q, qd, qdd)
        assert Y.shape == (q.shape[0] * robot.dof, pi.shape[0])
        tau = robot.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose((Y @ pi).reshape(tau.shape), tau, atol=TOL)
        np.testing.assert_allclose(robot.regressor(q[0], qd[0], qdd[0]) @ pi, tau[0], atol=TOL)
        base = dhdyn.BaseMotion(
            angular_velocity=rng.normal(size=3),
            angular_acceleration=rng.normal(size=3),
            linear_acceleration=rng.normal(size=3),
        )
        Yb = robot.regressor(q, qd, qdd, base=base)
        tau_b = robot.inverse_dynamics(q, qd, qdd, base=base)
        np.testing.assert_allclose((Yb @ pi).reshape(tau.shape), tau_b, atol=TOL)


def test_parameter_names_and_units_of_a_row():
    robot = dhdyn.load("polar")
    names = robot.parameters
    assert names[:10] == tuple(
        f"{robot.joints[0].name}.{f}"
        for f in ("m", "mx", "my", "mz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
    )
    assert len(set(names)) == len(names)


def test_bad_state_is_a_clear_error():
    robot = dhdyn.load("polar")
    with pytest.raises(ValueError, match=r"qd must have shape \(2,\) or \(N, 2\)"):
        robot.regressor([0.0, 0.1], [0.0], [0.0, 0.0])


# --- Pinocchio ---------------------------------------------------------------------------
def _pin_body_map(pin, placement, rng) -> np.ndarray:
    """T (10 x 10) with pi_pin = T pi_dh for a body whose DH frame sits at ``placement`` in its
    Pinocchio joint frame, from Pinocchio's own inertia transformation."""
    dh, joint = [], []
    for _ in range(14):
        inertia = pin.Inertia.Random()
        dh.append(np.asarray(inertia.toDynamicParameters())[np.argsort(PIN_ORDER)])
        joint.append(np.asarray(placement.act(inertia).toDynamicParameters()))
    T, *_ = np.linalg.lstsq(np.array(dh), np.array(joint), rcond=None)
    return T.T


@pytest.mark.parametrize("name", SHIPPED + list(TEST_ROBOTS))
def test_matches_pinocchio_joint_torque_regressor(name, rng):
    pin = pytest.importorskip("pinocchio")
    from oracles.pinocchio_dh import pinocchio_with_frames

    # the rigid bodies (Pinocchio has no drives); affine couplings through J^T
    data = {k: v for k, v in robot_file(name).items() if k not in RIGID_BODY_ONLY}
    robot = robot_from_dict(with_random_inertials(data, rng))
    model = robot.model
    pm, moving, frames = pinocchio_with_frames(model)
    # A fixed row's link joins its parent's Pinocchio body: its parameters add to that body's.
    T = np.zeros((10 * len(moving), 10 * model.n_joints))
    # One on the base (joint 0, the universe) moves nothing: its columns are zero.
    for k, (jid, placement) in enumerate(frames):
        if jid == 0:
            continue
        b = jid - 1
        T[10 * b : 10 * b + 10, 10 * k : 10 * k + 10] = _pin_body_map(pin, placement, rng)
    # rows without a body (body = false) have no columns in dhdyn's regressor
    T = T[:, [10 * k + i for k, j in enumerate(model.joints) if j.body for i in range(10)]]
    data = pm.createData()
    for q, qd, qdd in zip(*states(rng, robot.dof, n=4), strict=True):
        J = robot.coupling_jacobian(q)[moving]
        Y_pin = pin.computeJointTorqueRegressor(
            pm, data, robot.joint_values(q)[moving], J @ qd, J @ qdd
        )
        np.testing.assert_allclose(
            robot.regressor(q, qd, qdd), J.T @ np.asarray(Y_pin) @ T, atol=PIN_TOL
        )


# --- symbolic ----------------------------------------------------------------------------
def _evaluate(expr: sp.Matrix, robot, q, qd, qdd, substitute_constants: bool) -> np.ndarray:
    from dhdyn.dynamics.symbolic import rate_symbols

    rates, accels = rate_symbols(robot.model)
    values = dict(zip(robot.model.q, q, strict=True))
    values |= dict(zip(rates, qd, strict=True)) | dict(zip(accels, qdd, strict=True))
    if substitute_constants:
        values |= {s: float(v) for s, v in robot.model.constant_values.items()}
    return np.array(expr.xreplace(values).evalf(), dtype=float)


def test_symbolic_y_of_polar(rng):
    robot = dhdyn.load("polar")
    sym = robot.symbolic()
    assert sym.Y.shape == (robot.dof, len(robot.parameters))
    q, qd, qdd = rng.normal(size=(3, robot.dof))
    Y = _evaluate(sym.Y, robot, q, qd, qdd, substitute_constants=True)
    np.testing.assert_allclose(Y, robot.regressor(q, qd, qdd), atol=TOL)
    # the inertial constants never appear in Y: it depends on the geometry only
    inertial = {s for e in robot.model.joints for s in sp.Matrix([e.mass, *e.com]).free_symbols}
    assert not (sym.Y.free_symbols & inertial)


@pytest.mark.parametrize("constants", ["symbolic", "numeric"])
def test_symbolic_y_of_the_coupled_davinci(constants, rng):
    robot = dhdyn.load("davinci-xi")
    Y, Y_rows = symbolic_regressor(robot.model, constants=constants)
    assert Y_rows.shape == (robot.model.n_joints, len(robot.parameters))
    q, qd, qdd = rng.normal(size=(3, robot.dof))
    got = _evaluate(Y, robot, q, qd, qdd, substitute_constants=constants == "symbolic")
    np.testing.assert_allclose(got, robot.regressor(q, qd, qdd), atol=TOL)


@pytest.mark.parametrize("name", ["davinci-xi", "tree-two-branches.toml"])
def test_coupled_chain_with_transmission_drives_springs_payload(name, rng):
    """Couplings, a random transmission q = A m, drives, springs and a payload together: Y pi
    and the base regressor Y_b (K pi) give inverse_dynamics, single and batched."""
    from oracles.models import with_random_drives

    data = with_random_drives(with_random_inertials(robot_file(name), rng), rng, True)
    data["payload"] = {
        "mass": 0.3,
        "com": [0.01, -0.02, 0.05],
        "inertia": [2e-3, 3e-3, 1e-3, 0, 0, 0],
    }
    robot = robot_from_dict(data)
    assert robot.model.drives is not None
    pi = robot.parameter_vector()
    q, qd, qdd = states(rng, robot.dof)
    tau = robot.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose((robot.regressor(q, qd, qdd) @ pi).reshape(tau.shape), tau, atol=TOL)
    base = robot.base_parameters()
    Yb = base.regressor(q, qd, qdd)
    np.testing.assert_allclose((Yb @ base.values()).reshape(tau.shape), tau, atol=1e-9)
