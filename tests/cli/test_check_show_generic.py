"""``dhdyn check`` on any file runs the generic checks and says what it checked; ``dhdyn show``
prints every limit and the inertials it read; ``robot.limits`` and ``robot.random_configuration``
(issue 23, item 7)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import dhdyn
from dhdyn.cli.main import main
from dhdyn.io.robot_file_read import MODELS_DIR

ROWS = (
    "mass matrix B symmetric",
    "B positive definite",
    "forward(inverse(qdd)) - qdd",
    "triangle inequality of the principal moments",
)


def test_check_without_rcm_runs_the_generic_checks(capsys):
    assert main(["check", "polar", "--samples", "300"]) == 0
    captured = capsys.readouterr()
    assert "nothing to check" not in captured.out + captured.err
    assert "the generic checks of any robot file only" in captured.err
    for row in ROWS:
        assert row in captured.out
    assert captured.out.count(" ok") >= 4 and "FAILED" not in captured.out


def test_check_flags_the_triangle_inequality_and_explains_it(capsys):
    # PUMA 560 link 3 as published (Corke's table): Izz 0.0125 ... breaks it, B stays PD
    assert main(["check", "puma560", "--samples", "200"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("triangle inequality"))
    assert line.endswith("warning")
    assert "the inertia of joint3 breaks the triangle inequality" in out
    robot = dhdyn.load("puma560")
    I = [float(robot.model.constants[f"I3{k}"]) for k in ("xx", "yy", "zz")]
    assert max(I) > sum(I) - max(I)  # independently: the published moments do break it


def test_check_fails_when_forward_dynamics_does_not_undo_inverse(capsys, monkeypatch):
    original = dhdyn.Robot.forward_dynamics
    monkeypatch.setattr(
        dhdyn.Robot, "forward_dynamics", lambda self, q, qd, tau: original(self, q, qd, tau) * 1.001
    )
    assert main(["check", "polar", "--samples", "100"]) == 1
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("forward(inverse(qdd))"))
    assert line.endswith("FAILED")


def test_show_prints_every_limit_and_the_inertials(capsys):
    assert main(["show", "dvrk-psm"]) == 0
    out = capsys.readouterr().out
    data = tomllib.loads((MODELS_DIR / "dvrk-psm.toml").read_text())
    header = next(x for x in out.splitlines() if x.startswith("coordinate "))
    assert all(w in header for w in ("position", "velocity", "effort"))
    for coord, spec in data["limits"].items():
        line = next(x for x in out.splitlines() if x.split()[:1] == [coord])
        if "effort" in spec:
            assert f"{spec['effort']:g}" in line
        if "velocity" in spec:
            assert f"{spec['velocity']:g}" in line
    assert "inertials" in out
    for joint in data["joints"]:
        if "mass" in joint:
            assert any(
                x.split()[:1] == [joint["name"]] for x in out.split("inertials")[1].splitlines()
            )


def _number(value) -> float:
    """A limit as the file writes it: a number, or a text like ``"-45*pi/180"``."""
    if isinstance(value, str):
        number, _, divisor = value.replace("*pi", "").partition("/")
        return float(number) * np.pi / float(divisor or 1)
    return float(value)


@pytest.mark.parametrize("name", ["dvrk-psm", "puma560", "polar"])
def test_robot_limits_are_the_files_limits(name):
    robot = dhdyn.load(name)
    data = tomllib.loads((MODELS_DIR / f"{name}.toml").read_text())
    limits = robot.limits
    for k, coord in enumerate(robot.coordinates):
        spec = data.get("limits", {}).get(coord, {})
        lo, hi = spec.get("position", (-np.inf, np.inf))
        assert limits.lower[k] == pytest.approx(_number(lo), rel=1e-15)
        assert limits.upper[k] == pytest.approx(_number(hi), rel=1e-15)
        assert limits.velocity[k] == spec.get("velocity", np.inf)
        assert limits.effort[k] == spec.get("effort", np.inf)
    assert all(a.shape == (robot.dof,) for a in limits)


def test_random_configurations_fill_the_limits():
    robot = dhdyn.load("dvrk-psm")
    q = robot.random_configuration(2000, seed=3)
    lim = robot.limits
    assert q.shape == (2000, robot.dof)
    assert np.all(q >= lim.lower) and np.all(q <= lim.upper)
    # uniform: the extremes of 2000 draws are within 1 % of the range of each end
    # (P(miss) = 0.99^2000 ~ 2e-9 per end and coordinate)
    span = lim.upper - lim.lower
    assert np.all(q.min(axis=0) < lim.lower + 0.01 * span)
    assert np.all(q.max(axis=0) > lim.upper - 0.01 * span)
    np.testing.assert_array_equal(q, robot.random_configuration(2000, seed=3))
    assert robot.random_configuration(0).shape == (0, robot.dof)
    free = dhdyn.load("planar-2r").random_configuration(500, seed=0)  # no limits: [-pi, pi]
    assert np.all(np.abs(free) <= np.pi)
    with pytest.raises(ValueError, match="n must be a whole number"):
        robot.random_configuration(-1)


def test_check_reports_a_singular_mass_matrix_as_failed_rows(capsys):
    """abb-irb140 ships without the wrist's inertias: B is singular, which the checks say row
    by row (exit 1) instead of ending in the solver's error."""
    robot = dhdyn.load("abb-irb140")
    q = robot.random_configuration(1, seed=0)[0]
    assert np.linalg.eigvalsh(robot.mass_matrix(q)).min() == 0.0  # independently: singular
    assert main(["check", "abb-irb140", "--samples", "50"]) == 1
    out = capsys.readouterr().out
    rows = {x.split("  ")[0]: x for x in out.splitlines()}
    assert rows["B positive definite: smallest eigenvalue"].endswith("FAILED")
    assert "B singular" in rows["forward(inverse(qdd)) - qdd, relative / cond(B)"]
