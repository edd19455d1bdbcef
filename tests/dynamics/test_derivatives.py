"""Analytical derivatives of the dynamics against central finite differences of the NumPy path
and against Pinocchio's computeRNEADerivatives / computeABADerivatives.

The derivatives come from forward-mode dual numbers through the Newton-Euler recursion
(dhdyn.dynamics.derivatives); the finite differences below call the plain NumPy dynamics
(NumericDynamics, DHDYN_BACKEND=numpy in conftest) and are independent of it.
"""

from __future__ import annotations

import numpy as np
import pytest
from oracles import differences
from oracles.models import (
    moves_mass,
    random_davinci_constants,
    robot_file,
    robot_from_dict,
    with_random_drives,
)

import dhdyn

SHIPPED = dhdyn.shipped_models()
FD_RTOL = 1e-6
# five-point central differences: truncation ~h^4 f^(5) / 30, rounding ~eps |f| / h (the
# forward dynamics of the arms with light wrists have |qdd| 1e3 times their derivatives)
STEP = 1e-4
N_STATES = 3


def central(f, x, h=STEP):
    """d f / d x by five-point central differences (:func:`oracles.differences.central`)."""
    return differences.central(f, x, h)


def assert_close(actual, expected, rtol=FD_RTOL, what=""):
    """Relative to the size of the matrix of each state (an entry near zero has no relative
    error of its own); all-zero matrices (massless arms) must be zero to 1e-9."""
    scale = np.maximum(np.abs(expected).max(axis=(-2, -1), keepdims=True), 1e-3)
    err = np.abs(actual - expected) / scale
    assert err.max() <= rtol, f"{what}: relative error {err.max():.2e}"


def states(robot, rng, n=N_STATES):
    q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, n, robot.dof))
    return q, qd, 2.0 * qdd


def id_function(robot, coulomb="sign", base=None):
    """tau(q, qd, qdd) of the NumPy path with either Coulomb shape."""
    dyn = robot.numeric_dynamics

    def tau(q, qd, qdd):
        w0, wd0, a0 = base if base is not None else (None, None, None)
        out = dyn.rigid_inverse_dynamics(q, qd, qdd, w0, wd0, a0)
        if dyn.drives is not None:
            out = out + dyn.drives.torques(q, qd, qdd, coulomb)
        return out

    return tau


def check_inverse_dynamics(robot, rng, coulomb="sign", base=None, rate_scale=1.0):
    q, qd, qdd = states(robot, rng)
    qd = rate_scale * qd
    tau = id_function(robot, coulomb, base)
    kwargs = {} if base is None else {"base": dhdyn.BaseMotion(*base)}
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd, coulomb=coulomb, **kwargs)
    assert dq.shape == dqd.shape == dqdd.shape == (N_STATES, robot.dof, robot.dof)
    assert_close(dq, central(lambda x: tau(x, qd, qdd), q), what=f"{robot.name} dtau/dq")
    h = STEP * min(1.0, rate_scale)
    assert_close(dqd, central(lambda x: tau(q, x, qdd), qd, h), what=f"{robot.name} dtau/dqd")
    assert_close(dqdd, central(lambda x: tau(q, qd, x), qdd), what=f"{robot.name} dtau/dqdd")


@pytest.mark.parametrize("name", SHIPPED)
def test_inverse_dynamics_derivatives_match_finite_differences(name, rng):
    check_inverse_dynamics(dhdyn.load(name), rng)


@pytest.mark.parametrize("name", [n for n in SHIPPED if dhdyn.load(n).model.drives is not None])
def test_smooth_coulomb_derivatives(name, rng):
    """The smooth Coulomb model's slope (1 - tanh^2) / width enters d tau / dqd; rates near the
    width so that the slope is large."""
    robot = dhdyn.load(name)
    width = robot.numeric_dynamics.drives.coulomb_width.max()
    check_inverse_dynamics(robot, rng, coulomb="smooth", rate_scale=3 * width)


@pytest.mark.parametrize(
    "name",
    ["nonlinear-coupling.toml", "tree-two-branches.toml", "fixed-hub-tree.toml", "scara.toml"],
)
def test_test_models(name, rng):
    """A nonlinear coupling (J depends on q), trees and fixed rows."""
    check_inverse_dynamics(robot_from_dict(robot_file(name)), rng)


def test_random_drives_and_transmission(rng):
    """Random drives, a dense transmission and a spring on a coupled arm."""
    data = with_random_drives(robot_file("davinci-xi"), rng)
    robot = robot_from_dict(data, constants=random_davinci_constants(rng))
    check_inverse_dynamics(robot, rng, "sign")
    check_inverse_dynamics(robot, rng, "smooth", rate_scale=0.03)


def test_base_motion(rng):
    """Base angular velocity and acceleration and a linear acceleration, batched per state."""
    robot = dhdyn.load("puma560")
    base = tuple(rng.uniform(-1.0, 1.0, size=(N_STATES, 3)) for _ in range(3))
    check_inverse_dynamics(robot, rng, base=base)


def test_payload(rng):
    robot = dhdyn.load("panda").with_payload(
        mass=1.5, com=(0.01, 0.02, 0.08), inertia=(0.01, 0.02, 0.03, 0.001, 0.002, 0.003)
    )
    check_inverse_dynamics(robot, rng)


@pytest.mark.parametrize("name", [n for n in SHIPPED if dhdyn.load(n).model.drives is not None])
def test_actuator_space(name, rng):
    """d tau_m / d(m, md, mdd) of actuator_torques(A m, A md, A mdd), by differences in m."""
    robot = dhdyn.load(name)
    A = robot.coordinates_from_actuators
    q, qd, qdd = states(robot, rng)
    m, md, mdd = (x @ np.linalg.inv(A).T for x in (q, qd, qdd))

    def tau_m(m, md, mdd):
        return robot.actuator_torques(m @ A.T, md @ A.T, mdd @ A.T)

    dm, dmd, dmdd = robot.inverse_dynamics_derivatives(q, qd, qdd, space="actuators")
    assert_close(dm, central(lambda x: tau_m(x, md, mdd), m), what="dtau_m/dm")
    assert_close(dmd, central(lambda x: tau_m(m, x, mdd), md), what="dtau_m/dmd")
    assert_close(dmdd, central(lambda x: tau_m(m, md, x), mdd), what="dtau_m/dmdd")

    tau = robot.inverse_dynamics(q, qd, qdd)
    tm = robot.actuator_torques(q, qd, qdd)

    def mdd_of(m, md, tm):
        return robot.forward_dynamics(m @ A.T, md @ A.T, tm @ np.linalg.inv(A)) @ np.linalg.inv(A).T

    fm, fmd, ftm = robot.forward_dynamics_derivatives(q, qd, tau, space="actuators")
    assert_close(fm, central(lambda x: mdd_of(x, md, tm), m), what="dmdd/dm")
    assert_close(fmd, central(lambda x: mdd_of(m, x, tm), md), what="dmdd/dmd")
    assert_close(ftm, central(lambda x: mdd_of(m, md, x), tm), what="dmdd/dtau_m")


@pytest.mark.parametrize("name", [n for n in SHIPPED if moves_mass(dhdyn.load(n))])
def test_forward_dynamics_derivatives_match_finite_differences(name, rng):
    robot = dhdyn.load(name)
    q, qd, _ = states(robot, rng)
    tau = 5.0 * rng.uniform(-1.0, 1.0, size=q.shape)
    fd = robot.forward_dynamics  # sign Coulomb, the NumPy path
    dq, dqd, dtau = robot.forward_dynamics_derivatives(q, qd, tau)
    assert_close(dq, central(lambda x: fd(x, qd, tau), q), what=f"{name} dqdd/dq")
    assert_close(dqd, central(lambda x: fd(q, x, tau), qd), what=f"{name} dqdd/dqd")
    assert_close(dtau, central(lambda x: fd(q, qd, x), tau), what=f"{name} dqdd/dtau")


def test_single_state_shapes_and_consistency(rng):
    robot = dhdyn.load("puma560")
    q, qd, qdd = (x[0] for x in states(robot, rng))
    dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd)
    assert dq.shape == dqd.shape == dqdd.shape == (6, 6)
    np.testing.assert_allclose(dqdd, robot.mass_matrix(q), atol=1e-12)
    # d tau / dqd of the rigid body is C + (d C / dqd) qd: phi = C qd is quadratic, so
    # dphi/dqd qd = 2 phi (Euler's theorem for homogeneous functions of degree 2)
    np.testing.assert_allclose(dqd @ qd, 2 * robot.velocity_torques(q, qd), atol=1e-10)


def test_bad_arguments():
    robot = dhdyn.load("puma560-drives")
    z = np.zeros(6)
    with pytest.raises(ValueError, match="coulomb must be one of"):
        robot.inverse_dynamics_derivatives(z, z, z, coulomb="tanh")
    with pytest.raises(ValueError, match="space must be 'coordinates' or 'actuators'"):
        robot.forward_dynamics_derivatives(z, z, z, space="motors")
    with pytest.raises(ValueError, match=r"qd must have shape \(6,\) or \(N, 6\)"):
        robot.inverse_dynamics_derivatives(z, np.zeros(5), z)
    with pytest.raises(ValueError, match="qdd contains NaN"):
        robot.inverse_dynamics_derivatives(z, z, [np.nan] * 6)


# --- Pinocchio ---------------------------------------------------------------------------------
PIN_TOL = 1e-9


@pytest.mark.parametrize("name", ["puma560", "panda", "ur10", "stanford", "planar-2r", "polar"])
def test_pinocchio_rnea_and_aba_derivatives(name, rng):
    pin = pytest.importorskip("pinocchio")
    from oracles.pinocchio_dh import pinocchio_from_dh

    robot = dhdyn.load(name)
    pm, moving = pinocchio_from_dh(robot.model)
    assert moving == list(range(robot.dof))
    data = pm.createData()
    for q, qd, qdd in zip(*states(robot, rng), strict=True):
        qj = robot.joint_values(q)  # shipped offsets: q_joint = q + offset, J = 1
        dq_pin, dv_pin, da_pin = (
            np.array(m) for m in pin.computeRNEADerivatives(pm, data, qj, qd, qdd)
        )
        dq, dqd, dqdd = robot.inverse_dynamics_derivatives(q, qd, qdd)
        scale = max(1.0, np.abs(dq_pin).max(), np.abs(dv_pin).max())
        np.testing.assert_allclose(dq, dq_pin, atol=PIN_TOL * scale)
        np.testing.assert_allclose(dqd, dv_pin, atol=PIN_TOL * scale)
        da_pin = np.triu(da_pin) + np.triu(da_pin, 1).T  # Pinocchio fills the upper triangle
        np.testing.assert_allclose(dqdd, da_pin, atol=PIN_TOL * scale)
        tau = 5.0 * rng.uniform(-1.0, 1.0, size=robot.dof)
        fq_pin, fv_pin, ft_pin = (
            np.array(m) for m in pin.computeABADerivatives(pm, data, qj, qd, tau)
        )
        fq, fqd, ftau = robot.forward_dynamics_derivatives(q, qd, tau)
        ft_pin = np.triu(ft_pin) + np.triu(ft_pin, 1).T
        scale = max(1.0, np.abs(fq_pin).max(), np.abs(fv_pin).max(), np.abs(ft_pin).max())
        np.testing.assert_allclose(fq, fq_pin, atol=PIN_TOL * scale)
        np.testing.assert_allclose(fqd, fv_pin, atol=PIN_TOL * scale)
        np.testing.assert_allclose(ftau, ft_pin, atol=PIN_TOL * scale)


def test_pinocchio_coupled_davinci(rng):
    """The parallelogram's affine coupling: d tau / dq = J^T (d tau_joint / d q_joint) J."""
    pin = pytest.importorskip("pinocchio")
    from oracles.pinocchio_dh import pinocchio_from_dh

    robot = robot_from_dict(robot_file("davinci-xi"), constants=random_davinci_constants(rng))
    pm, moving = pinocchio_from_dh(robot.model)
    data = pm.createData()
    for q, qd, qdd in zip(*states(robot, rng), strict=True):
        J = robot.coupling_jacobian(q)[moving]
        qj = robot.joint_values(q)[moving]
        dq_pin, dv_pin, _ = pin.computeRNEADerivatives(pm, data, qj, J @ qd, J @ qdd)
        dq, dqd, _ = robot.inverse_dynamics_derivatives(q, qd, qdd)
        np.testing.assert_allclose(dq, J.T @ dq_pin @ J, atol=PIN_TOL)
        np.testing.assert_allclose(dqd, J.T @ dv_pin @ J, atol=PIN_TOL)
