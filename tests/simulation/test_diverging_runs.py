"""Runs that diverge end (issue 9, class 8): a step cap for the adaptive integrators, a finite
state check for rk4, and SimulationError with the partial result either way."""

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import SimulationError


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("planar-2r")


def pumping(t, q, qd):
    """Positive velocity feedback: energy grows without bound, the steps shrink."""
    return 100.0 * qd * np.abs(qd) ** 2


def test_diverging_rk45_run_stops_at_the_step_cap(robot):
    with pytest.raises(SimulationError, match=r"took 40 steps \(max_steps\)") as info:
        dhdyn.simulate(robot, 5.0, pumping, q0=[0.1, 0.2], qd0=[1.0, 1.0], max_steps=40)
    result = info.value.result
    assert result.status == "failed" and 0 < result.t.shape[0] < 501
    assert np.all(np.isfinite(result.q))


def test_default_step_cap_is_set_from_the_samples(robot):
    res = dhdyn.simulate(robot, 0.2, None, q0=[0.1, 0.2])  # a smooth run is far below it
    assert res.status == "success"
    with pytest.raises(SimulationError, match="max_steps must be at least 1"):
        dhdyn.simulate(robot, 0.2, None, max_steps=0)


@pytest.mark.parametrize("method", ["rk4", "RK45"])
def test_overflowing_state_is_a_simulation_error_on_numpy(robot, method):
    """qd0 = 1e200 overflows the velocity terms: no bare scipy 'must not contain infs'."""
    with pytest.raises(SimulationError, match="overflow|no longer finite") as info:
        dhdyn.simulate(robot, 1.0, None, qd0=[1e200, 1e200], method=method, backend="numpy")
    assert info.value.result is not None


def test_rk4_state_going_infinite_is_a_simulation_error(robot):
    def kick(t, q, qd):
        return np.full(2, 1e300) if t > 0.05 else np.zeros(2)

    with pytest.raises(SimulationError, match="overflow|no longer finite") as info:
        dhdyn.simulate(robot, 1.0, kick, method="rk4", dt=0.01, saturation="none")
    assert info.value.result.t.shape[0] >= 5


def test_too_many_samples_is_refused_before_allocating(robot):
    with pytest.raises(SimulationError, match="samples; the limit is"):
        dhdyn.simulate(robot, 1e9, None, dt=1e-6)


def test_forward_dynamics_overflow_is_a_dhdyn_error(robot):
    with pytest.raises(dhdyn.DhdynError, match="overflow at this state"):
        robot.forward_dynamics([0.1, 0.2], [1e200, 1e200], [0.0, 0.0])
