"""The derivation report of a robot with drives: tau carries friction (sign terms), and
model.json writes and reloads it."""

from __future__ import annotations

import numpy as np
import sympy as sp
from oracles.models import robot_file, robot_from_dict, with_random_drives

from dhdyn.report import derive, load_json, write_json

TOL = 1e-9


def test_report_tau_includes_friction_and_reloads(tmp_path):
    robot = robot_from_dict(with_random_drives(robot_file("polar"), np.random.default_rng(3)))
    derivation = derive(robot.model, constants="symbolic")
    assert derivation.matrices["tau"].has(sp.sign)
    loaded = load_json(write_json(derivation, tmp_path / "model.json"))
    tau = loaded.matrices["tau"]
    rng = np.random.default_rng(4)
    symbols = (*loaded.coordinates, *loaded.rates, *loaded.accelerations)
    values = {sp.Symbol(k, real=True): v for k, v in loaded.constant_values.items()}
    f = sp.lambdify(symbols, tau.xreplace(values), modules="numpy")
    for _ in range(3):
        q, qd, qdd = rng.uniform(-1.0, 1.0, size=(3, robot.dof))
        got = np.asarray(f(*q, *qd, *qdd), dtype=float).reshape(-1)
        np.testing.assert_allclose(got, robot.inverse_dynamics(q, qd, qdd), atol=TOL)
