"""Generated code, the compiled path and the FMU of a robot with a transmission, drives,
Coulomb friction, a spring and a payload, against the NumPy path (itself checked against the
Lagrangian oracle in tests/dynamics/test_drives.py)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from codegen_support import ATOL, RTOL, random_states, reference
from oracles.models import robot_file, robot_from_dict, with_random_drives
from test_python import run_module

import dhdyn
from dhdyn.codegen import collect
from dhdyn.codegen import python as python_backend

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")


def drives_robot(width: float = 0.01) -> dhdyn.Robot:
    data = with_random_drives(robot_file("polar"), np.random.default_rng(5))
    for table in data["drives"].values():
        table["coulomb_width"] = width
    data["payload"] = {"mass": 0.3, "com": [0.01, 0.0, 0.02], "inertia": [1e-3] * 3 + [0] * 3}
    return robot_from_dict(data)


@pytest.mark.parametrize("constants", ["symbolic", "numeric"])
def test_generated_python_matches_numpy(constants, tmp_path):
    robot = drives_robot()
    cmodel = collect(robot, constants=constants)
    states = random_states(robot, seed=31)
    got = run_module(tmp_path, cmodel.prefix, python_backend.render(cmodel), states)
    for key, value in reference(robot, *states).items():
        np.testing.assert_allclose(got[key], value, rtol=RTOL, atol=ATOL, err_msg=key)


@needs_gcc
def test_compiled_matches_numpy(tmp_path, monkeypatch):
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path))
    robot = drives_robot()
    fast = dhdyn.compile(robot)
    q, qd, qdd, tau = random_states(robot, seed=32)
    for name, args in (
        ("inverse_dynamics", (q, qd, qdd)),
        ("mass_matrix", (q,)),
        ("gravity_torques", (q,)),
        ("forward_dynamics", (q, qd, tau)),
    ):
        np.testing.assert_allclose(
            getattr(fast, name)(*args), getattr(robot, name)(*args), rtol=RTOL, atol=ATOL
        )


@needs_gcc
def test_fmu_smooths_coulomb_as_the_simulator_does(tmp_path):
    """Co-simulation of the FMU (RK4, 1 ms steps) equals dhdyn.simulate, both with
    tanh(md / coulomb_width) for sign(md)."""
    fmpy = pytest.importorskip("fmpy")
    from dhdyn.codegen.fmu import export_fmu

    robot = drives_robot(width=0.05)
    path = tmp_path / "drives.fmu"
    export_fmu(robot, path)
    q0, qd0 = [0.8, 0.5], [0.0, 0.0]  # from rest: the rates pass through zero
    start = {f"q_{c}": v for c, v in zip(robot.coordinates, q0, strict=True)}
    start |= {f"qd_{c}": v for c, v in zip(robot.coordinates, qd0, strict=True)}
    result = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=0.01, start_values=start)
    got = np.column_stack([result[f"{s}_{c}"] for s in ("q", "qd") for c in robot.coordinates])
    res = dhdyn.simulate(robot, 1.0, q0=q0, qd0=qd0, dt=0.01, method="DOP853", rtol=1e-11)
    expected = np.hstack([res.q, res.qd])
    # observed 4e-8; the FMU with the exact sign instead differs by 1.3e-3
    np.testing.assert_allclose(got, expected, atol=1e-6)
    assert res.dissipated[-1] > 1.0


@needs_gcc
def test_rigid_body_and_payload_variants_compile_to_their_own_code(tmp_path, monkeypatch):
    """The same file's robot, its rigid_body() and a with_payload() copy must not share a
    cached derivation or build."""
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path))
    robot = dhdyn.load("puma560-drives")
    variants = (robot, robot.rigid_body(), robot.with_payload(mass=2.0, com=[0, 0, 0.1]))
    q, qd, qdd, _ = random_states(robot, seed=33)
    for variant in variants:
        fast = dhdyn.compile(variant)
        np.testing.assert_allclose(
            fast.inverse_dynamics(q, qd, qdd),
            variant.inverse_dynamics(q, qd, qdd),
            rtol=RTOL,
            atol=ATOL,
        )
