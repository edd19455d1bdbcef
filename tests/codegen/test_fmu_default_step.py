"""The FMU's default co-simulation step is accurate on every shipped model (issue 23, item 7):
chosen from the model's stiffness, so that the dVRK PSM's smoothed Coulomb friction (rates of
6000 /s, past the classical Runge-Kutta method's stability limit at 1 ms) runs as
``dhdyn.simulate`` does."""

from __future__ import annotations

import numpy as np
import pytest
from codegen_support import shipped_fmu

import dhdyn
from dhdyn.codegen.fmu import DEFAULT_MAX_STEP, STIFF_FRACTION, default_max_step
from dhdyn.io.robot_file_read import shipped_models

fmpy = pytest.importorskip("fmpy")


def _rk4_amplification(z: complex) -> complex:
    return 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24


@pytest.mark.parametrize("name", shipped_models())
def test_the_default_step_is_stable_on_every_mode(name):
    """|R(h lambda)| < 1 for every eigenvalue of the linearisation at rest, h the default
    step (R the classical Runge-Kutta method's amplification factor), at states the choice
    did not look at."""
    robot = dhdyn.load(name)
    h = default_max_step(robot)
    assert 0 < h <= DEFAULT_MAX_STEP
    for q in robot.random_configuration(3, seed=11):
        if np.linalg.eigvalsh(robot.mass_matrix(q)).min() <= 0:
            continue  # a model without inertias (abb-irb140): no dynamics to integrate
        A, _ = robot.linearize(q, np.zeros(robot.dof), robot.gravity_torques(q))
        lam = np.linalg.eigvals(A)
        stable = lam[lam.real < -1e-9]
        assert np.all(np.abs(_rk4_amplification(h * stable)) < 1.0)
        assert h * np.abs(lam).max() <= 2 * STIFF_FRACTION  # a margin on unseen states


def test_dvrk_psm_fmu_matches_dhdyn_simulate_after_one_second():
    robot = dhdyn.load("dvrk-psm")
    path = shipped_fmu("dvrk-psm")  # as built by export_fmu(robot, path, binary="build")
    q0 = np.zeros(robot.dof)  # the FMU's start; free motion under gravity and friction
    result = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=0.01)
    fmu_q = np.array([result[f"q_{c}"][-1] for c in robot.coordinates])
    # the reference: Radau through the compiled dynamics (the FMU's own build needs a compiler
    # too), tolerances four decades below the bound
    reference = dhdyn.simulate(
        robot, 1.0, q0=q0, method="Radau", rtol=1e-10, atol=1e-10, dt=0.01,
        backend="compiled", max_steps=200_000,
    )  # fmt: skip
    assert reference.t[-1] == pytest.approx(1.0) and result["time"][-1] == pytest.approx(1.0)
    np.testing.assert_allclose(fmu_q, reference.q[-1], rtol=0, atol=1e-6)
    # the former default, 1 ms, is past the stability limit of the friction's fast modes
    old = fmpy.simulate_fmu(
        str(path), stop_time=1.0, output_interval=0.01, start_values={"max_step": 1e-3}
    )
    old_q = np.array([old[f"q_{c}"][-1] for c in robot.coordinates])
    assert not np.abs(old_q - reference.q[-1]).max() < 1e-6


def test_the_default_step_chooses_no_backend(monkeypatch):
    """default_max_step computes on NumPy: a robot's first dynamics call would choose its
    backend, and under the default ("auto", here set) start a compiled build of the whole
    robot in the background that the export never uses (puma560's export took twice the CPU
    with a cold cache)."""
    from dhdyn.codegen import choice

    def chosen(robot):
        raise AssertionError(f"a backend was chosen for {robot.name}")

    monkeypatch.setenv("DHDYN_BACKEND", "auto")
    monkeypatch.setattr(choice, "for_robot", chosen)
    robot = dhdyn.load("dvrk-psm")
    h = default_max_step(robot)
    assert 0 < h < DEFAULT_MAX_STEP  # stiff: its smoothed Coulomb friction (docs/fmu.md)
