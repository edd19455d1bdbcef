"""Simulation against physics: energy, equilibrium, closed-loop error dynamics, the RCM."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import moves_mass

import dhdyn
from dhdyn.errors import CompilerError, DhdynError, SimulationError
from dhdyn.simulation import ComputedTorque, GravityCompensation, PDGravity, Quintic, Sinusoid
from dhdyn.simulation.integrate import NumpyForwardDynamics

ENERGY_DRIFT = 1e-6  # relative, over 5 s at DOP853 rtol 1e-10
REST_TOL = 1e-9
TRACKING_TOL = 1e-6
RCM_TOL = 1e-9
FD_TOL = 1e-9
TIGHT = {"method": "DOP853", "rtol": 1e-10, "atol": 1e-12}

Q0 = np.array([0.3, -0.2, 0.05])


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("davinci-xi")


def test_fused_forward_dynamics_matches_the_robot(shipped_robot, rng):
    # one batched pass (B columns + bias, gravity as a base acceleration) against B^-1 (tau - b)
    fd = NumpyForwardDynamics(shipped_robot)
    if not moves_mass(shipped_robot):  # B singular: both refuse, with the same clear error
        q, qd, tau = rng.uniform(-0.5, 0.5, size=(3, shipped_robot.dof))
        for call in (fd, shipped_robot.forward_dynamics):
            with pytest.raises(DhdynError, match="mass matrix is not positive definite"):
                call(q, qd, tau)
        return
    for _ in range(3):
        q, qd, tau = rng.uniform(-0.5, 0.5, size=(3, shipped_robot.dof))
        expected = shipped_robot.forward_dynamics(q, qd, tau)
        np.testing.assert_allclose(fd(q, qd, tau), expected, rtol=FD_TOL, atol=FD_TOL)


def test_free_motion_conserves_energy_over_5_s():
    # gravity off: a prismatic insertion under gravity falls without bound; spinning keeps
    # the motion bounded and exercises the Coriolis and centrifugal terms
    robot = dhdyn.load("davinci-xi", gravity=(0.0, 0.0, 0.0))
    res = dhdyn.simulate(robot, 5.0, q0=Q0, qd0=[0.5, -0.4, 0.0], backend="numpy", dt=0.05, **TIGHT)
    assert res.status == "success" and res.t[-1] == pytest.approx(5.0)
    assert np.ptp(res.q[:, 0]) > 1.0  # it really moved
    drift = np.abs(res.energy - res.energy[0]).max() / abs(res.energy[0])
    assert drift < ENERGY_DRIFT
    np.testing.assert_array_equal(res.work, 0.0)
    assert res.rcm_error.max() < RCM_TOL


def test_free_motion_under_gravity_conserves_energy_over_5_s(robot):
    # The case with gravity on: the insertion slides out along the shaft without a
    # stop (it falls over 100 m in 5 s), which takes thousands of steps: the compiled path.
    res = dhdyn.simulate(
        robot, 5.0, q0=Q0, qd0=[0.5, -0.4, 0.0], backend="compiled", dt=0.05, **TIGHT
    )
    assert res.status == "success" and res.t[-1] == pytest.approx(5.0)
    assert np.ptp(res.potential) > 100.0  # J: it really fell
    drift = np.abs(res.energy - res.energy[0]).max() / np.abs(res.energy).max()
    assert drift < ENERGY_DRIFT
    assert res.rcm_error.max() < RCM_TOL


def test_free_fall_conserves_kinetic_plus_potential(robot):
    res = dhdyn.simulate(robot, 0.3, q0=Q0, backend="numpy", dt=0.02, **TIGHT)
    assert np.ptp(res.potential) > 0.1  # J: it fell
    drift = np.abs(res.energy - res.energy[0]).max() / abs(res.energy[0])
    assert drift < ENERGY_DRIFT


def test_energy_balance_with_a_controller(robot):
    # E(t) - E(0) = work of tau, integrated with the state
    ref = Sinusoid(Q0, [0.2, 0.15, 0.03], frequency=1.0)
    res = dhdyn.simulate(robot, 0.15, PDGravity(robot, ref), dt=0.01, rtol=1e-9, atol=1e-11)
    assert np.abs(res.work).max() > 0.01
    assert np.abs(res.energy_balance_error).max() < ENERGY_DRIFT * np.abs(res.energy).max()


def test_gravity_compensation_keeps_the_arm_at_rest(robot):
    res = dhdyn.simulate(robot, 1.0, GravityCompensation(robot), q0=Q0, dt=0.1)
    np.testing.assert_allclose(res.q, np.broadcast_to(Q0, res.q.shape), atol=REST_TOL)
    np.testing.assert_allclose(res.qd, 0.0, atol=REST_TOL)
    np.testing.assert_allclose(res.tau, robot.gravity_torques(res.q), atol=REST_TOL)


def test_computed_torque_tracks_a_quintic(robot):
    ref = Quintic([0.0, 0.0, 0.0], [0.4, 0.3, 0.1], duration=0.3)
    res = dhdyn.simulate(robot, 0.35, ComputedTorque(robot, ref), dt=0.01)
    assert res.q_ref is not None and res.controller == "computed-torque"
    assert np.abs(res.tracking_error).max() < TRACKING_TOL
    np.testing.assert_allclose(res.q[-1], [0.4, 0.3, 0.1], atol=TRACKING_TOL)
    assert np.abs(res.rcm_error).max() < RCM_TOL


def test_computed_torque_error_decays_as_a_critically_damped_oscillator(robot):
    # e'' + 2 wn e' + wn^2 e = 0 with e(0) = e0, e'(0) = 0: e(t) = e0 (1 + wn t) exp(-wn t)
    wn = 10.0
    ref = Quintic(Q0, Q0 + [0.2, 0.1, 0.05], duration=0.3)
    e0 = np.array([0.01, -0.02, 0.005])
    ctl = ComputedTorque(robot, ref, kp=wn**2, kd=2 * wn)
    res = dhdyn.simulate(robot, 0.3, ctl, q0=Q0 - e0, dt=0.02)
    expected = np.outer((1 + wn * res.t) * np.exp(-wn * res.t), e0)
    np.testing.assert_allclose(res.tracking_error, expected, atol=TRACKING_TOL)


def test_rk4_converges_to_the_adaptive_solution_at_order_4(robot):
    t_final = 0.2
    exact = dhdyn.simulate(robot, t_final, q0=Q0, qd0=[1.0, 0.5, 0.1], dt=0.05, **TIGHT)
    errors = []
    for dt in (0.02, 0.01):
        res = dhdyn.simulate(robot, t_final, q0=Q0, qd0=[1.0, 0.5, 0.1], method="rk4", dt=dt)
        assert res.nfev == 4 * round(t_final / dt)
        errors.append(np.abs(res.q[-1] - exact.q[-1]).max())
    order = np.log2(errors[0] / errors[1])
    assert 3.5 < order < 4.6, (errors, order)


def test_rcm_holds_along_a_simulated_trajectory(robot):
    # free motion from a moving start: all three coordinates sweep
    res = dhdyn.simulate(robot, 0.3, q0=Q0, qd0=[2.0, 1.0, 0.3], dt=0.01)
    assert np.ptp(res.q, axis=0).min() > 0.05
    assert res.rcm_error.shape == res.t.shape
    assert res.rcm_error.max() < RCM_TOL


def test_joint_limits_are_recorded_or_stop_the_run(robot):
    # falling from rest, theta2 swings past its upper limit (1 rad) within 0.3 s
    res = dhdyn.simulate(robot, 0.3, q0=Q0, dt=0.01)
    assert res.status == "success"
    assert [(c, side) for _, c, side in res.limit_events] == [("theta2", "upper")]
    stopped = dhdyn.simulate(robot, 0.3, q0=Q0, dt=0.01, on_joint_limit="stop")
    assert (
        stopped.status == "joint-limit" and "theta2 reached its position limit" in stopped.message
    )
    assert stopped.q[-1, 1] == pytest.approx(1.0, abs=1e-6)
    assert stopped.t[-1] < 0.3 and np.all(np.diff(stopped.t) > 0)
    assert [(c, side) for _, c, side in stopped.limit_events] == [("theta2", "upper")]
    assert stopped.limit_events[0][0] == stopped.t[-1]


def test_torques_saturate_at_the_effort_limits(robot):
    ctl = PDGravity(robot, q_desired=[1.0, 0.5, 0.2], kp=1e4, kd=100.0)
    res = dhdyn.simulate(robot, 0.02, ctl, q0=np.zeros(3), method="rk4", dt=0.005)
    effort = np.array([30.0, 30.0, 40.0])
    assert np.all(np.abs(res.tau) <= effort + 1e-12)
    assert np.any(np.isclose(np.abs(res.tau), effort))
    free = dhdyn.simulate(robot, 0.01, ctl, q0=np.zeros(3), dt=0.01, saturation="none")
    assert np.abs(free.tau[0]).max() > 100.0


def test_a_plain_function_is_a_controller_and_progress_is_reported(robot):
    seen = []

    def hold_still(t, q, qd):
        return robot.gravity_torques(q)

    res = dhdyn.simulate(robot, 0.1, hold_still, q0=Q0, progress=lambda f, t: seen.append(f))
    assert res.controller == "hold_still"
    assert seen and seen[-1] == pytest.approx(1.0) and seen == sorted(seen)


# --- backends ------------------------------------------------------------------------------
class _FakeCompiled:
    def __init__(self, robot, scale=1.0):
        self.robot, self.scale = robot, scale

    def forward_dynamics(self, q, qd, tau):
        return self.scale * self.robot.forward_dynamics(q, qd, tau)


def test_compiled_backend_is_used_when_it_builds(robot, monkeypatch):
    monkeypatch.setattr(robot, "compile", lambda **kw: _FakeCompiled(robot))
    a = dhdyn.simulate(robot, 0.1, q0=Q0, backend="compiled")
    b = dhdyn.simulate(robot, 0.1, q0=Q0, backend="numpy")
    assert (a.backend, b.backend) == ("compiled", "numpy")
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)


def test_auto_backend_falls_back_to_numpy(robot, monkeypatch):
    def broken(**kw):
        raise CompilerError("no C compiler found")

    monkeypatch.setattr(robot, "compile", broken)
    res = dhdyn.simulate(robot, 0.05, q0=Q0, backend="auto")
    assert res.backend == "numpy" and "no C compiler found" in res.message
    with pytest.raises(CompilerError, match="no C compiler found"):
        dhdyn.simulate(robot, 0.05, q0=Q0, backend="compiled")
    monkeypatch.setattr(robot, "compile", lambda **kw: _FakeCompiled(robot, scale=2.0))
    res = dhdyn.simulate(robot, 0.05, q0=Q0, backend="auto")
    assert res.backend == "numpy" and "disagrees" in res.message


def test_compiled_backend_missing_module_is_a_compiler_error(robot, monkeypatch):
    def missing(**kw):
        raise ImportError("No module named 'dhdyn.codegen'")

    monkeypatch.setattr(robot, "compile", missing)
    with pytest.raises(CompilerError, match="compiled backend is not available"):
        dhdyn.simulate(robot, 0.05, backend="compiled")


# --- bad inputs ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"q0": [0.0, 0.0]}, r"q0 must have shape \(3,\); got shape \(2,\)"),
        ({"q0": [0.0, np.nan, 0.0]}, r"q0 contains NaN or inf \(at index 1\)"),
        ({"qd0": [0.0, 0.0, np.inf]}, r"qd0 contains NaN or inf \(at index 2\)"),
        ({"qd0": "fast"}, "qd0 must be an array of 3 numbers"),
        ({"method": "euler"}, "method must be one of"),
        ({"dt": -0.1}, "dt must be a positive"),
        ({"saturation": "soft"}, "saturation must be one of"),
        ({"on_joint_limit": "bounce"}, "on_joint_limit must be one of"),
        ({"backend": "gpu"}, "backend must be one of"),
    ],
)
def test_bad_options_raise_before_integrating(robot, kwargs, message):
    with pytest.raises(SimulationError, match=message) as info:
        dhdyn.simulate(robot, 0.1, **kwargs)
    assert info.value.result is not None and len(info.value.result.t) == 0


def test_bad_t_final_and_controller(robot):
    with pytest.raises(SimulationError, match="t_final must be a positive"):
        dhdyn.simulate(robot, -1.0)
    with pytest.raises(SimulationError, match="controller must be a callable"):
        dhdyn.simulate(robot, 0.1, controller=[0.0, 0.0, 0.0])


T_FAIL = 0.05


def _fails_late(kind):
    def controller(t, q, qd):
        if t < T_FAIL:
            return np.zeros(3)
        if kind == "shape":
            return np.zeros(2)
        if kind == "nan":
            return np.array([0.0, np.nan, 0.0])
        if kind == "text":
            return "torque"
        raise RuntimeError("sensor timeout")

    return controller


@pytest.mark.parametrize("method", ["RK45", "rk4"])
@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("shape", r"returned shape \(2,\), not \(3,\)"),
        ("nan", "returned NaN or inf"),
        ("text", "returned 'torque', not numbers"),
        ("raise", "raised RuntimeError: sensor timeout"),
    ],
)
def test_a_failing_controller_ends_the_run_and_keeps_the_partial_result(
    robot, method, kind, message
):
    with pytest.raises(SimulationError, match=message) as info:
        dhdyn.simulate(robot, 0.2, _fails_late(kind), q0=Q0, method=method, dt=0.01)
    err = info.value
    t_fail = float(str(err).split("stopped at t = ")[1].split(" s")[0])
    assert T_FAIL <= t_fail < T_FAIL + 0.02
    assert "integrator step" in str(err)
    res = err.result
    assert res.status == "failed"
    assert 0.03 <= res.t[-1] <= t_fail and res.q.shape == (len(res.t), 3)
    assert np.all(np.isfinite(res.q))


def test_a_controller_failing_at_once_gives_an_empty_result(robot):
    with pytest.raises(SimulationError, match=r"at t = 0 s \(integrator step 0\)") as info:
        dhdyn.simulate(robot, 0.1, lambda t, q, qd: None)
    assert len(info.value.result.t) == 1  # the initial state
