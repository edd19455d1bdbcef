"""Inverse kinematics: closed forms against the robots' own forward kinematics, the numeric
solver's convergence, statuses, and manipulability against the Robotics Toolbox."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import DhdynError, RobotFileError
from dhdyn.kinematics.ik import Bounds, IKStatus, closed_form_for, psm_branches, psm_forward

# The dVRK PSM with the Large Needle Driver as published (sawIntuitiveResearchKit PSM.json and
# LARGE_NEEDLE_DRIVER_400006.json, modified DH), the tooltip offset as [tool].
PSM = """
name = "published-psm"
convention = "modified"
coordinates = ["yaw", "pitch", "insertion", "roll", "wrist_pitch", "wrist_yaw"]

[ik]
closed_form = "dvrk-psm"

[tool]
matrix = [[0, -1, 0, 0], [0, 0, 1, 0.0102], [-1, 0, 0, 0], [0, 0, 0, 1]]

[limits.yaw]
position = [-1.588, 1.588]
[limits.pitch]
position = [-0.925025, 0.925025]
[limits.insertion]
position = [0.0, 0.24]
[limits.roll]
position = [-3.1, 3.1]
[limits.wrist_pitch]
position = [-1.39626, 1.39626]
[limits.wrist_yaw]
position = [-1.39626, 1.39626]

[[joints]]
type = "revolute"
alpha = "pi/2"
a = 0
theta = "yaw + pi/2"
d = 0
[[joints]]
type = "revolute"
alpha = "-pi/2"
a = 0
theta = "pitch - pi/2"
d = 0
[[joints]]
type = "prismatic"
alpha = "pi/2"
a = 0
theta = 0
d = "insertion - 0.4318"
[[joints]]
type = "revolute"
alpha = 0
a = 0
theta = "roll"
d = 0.4162
[[joints]]
type = "revolute"
alpha = "-pi/2"
a = 0
theta = "wrist_pitch - pi/2"
d = 0
[[joints]]
type = "revolute"
alpha = "-pi/2"
a = 0.0091
theta = "wrist_yaw - pi/2"
d = 0
"""
N_CLOSED = 10_000


def _random_q(robot, n, rng):
    b = Bounds.of(robot)
    return rng.uniform(b.sample_lower, b.sample_upper, (n, robot.dof))


def _angle_close(a, b, tol):
    d = np.abs(a - b)
    return np.minimum(d, np.abs(d - 2 * np.pi)) < tol


def test_xi_closed_form_every_branch(rng):
    robot = dhdyn.load("davinci-xi")
    q = _random_q(robot, N_CLOSED, rng)
    T = robot.forward_kinematics(q)
    branches, status = robot.inverse_kinematics(T, all_solutions=True)
    assert branches.shape == (N_CLOSED, 4, 3)
    tips = robot.forward_kinematics(branches.reshape(-1, 3))[:, :3, 3].reshape(N_CLOSED, 4, 3)
    assert np.abs(tips - T[:, None, :3, 3]).max() < 1e-10
    # the configuration the target came from is one of the branches, and is converged
    match = np.all(_angle_close(branches, q[:, None, :], 1e-8), axis=2)
    assert match.any(axis=1).all()
    assert (status[match] == IKStatus.CONVERGED).all()
    # one solution: the converged branch nearest q0
    q1, st = robot.inverse_kinematics(T[0], q0=q[0])
    assert st == IKStatus.CONVERGED and np.allclose(q1, q[0], atol=1e-8)


def test_xi_refuses_the_rcm():
    robot = dhdyn.load("davinci-xi")
    with pytest.raises(DhdynError, match="remote centre of motion"):
        robot.inverse_kinematics(np.zeros(3))


def test_psm_closed_form_every_branch(rng, tmp_path):
    path = tmp_path / "published-psm.toml"
    path.write_text(PSM, encoding="utf-8")
    robot = dhdyn.load(path)
    q = _random_q(robot, N_CLOSED, rng)
    T = robot.forward_kinematics(q)
    # the robot file (dhdyn's DH machinery) and the closed form's own product agree
    assert np.abs(psm_forward(q) - T).max() < 1e-12
    # the robot file is the published PSM and declares the form (its name plays no part)
    assert closed_form_for(robot) is not None
    branches = psm_branches(T)
    finite = np.isfinite(branches).all(axis=2)
    assert finite.sum(axis=1).min() >= 4
    reached = robot.forward_kinematics(branches[finite])
    target = np.repeat(T[:, None], 8, axis=1)[finite]
    assert np.abs(reached - target).max() < 1e-10
    match = np.all(_angle_close(np.nan_to_num(branches), q[:, None, :], 1e-7), axis=2)
    assert match.any(axis=1).all()
    q1, st = robot.inverse_kinematics(T[:50], q0=q[0])
    assert (st == IKStatus.CONVERGED).all()
    assert np.abs(robot.forward_kinematics(q1) - T[:50]).max() < 1e-10
    with pytest.raises(DhdynError, match="remote centre"):
        robot.inverse_kinematics(np.eye(4))


@pytest.mark.parametrize("name", ["panda", "puma560"])
def test_numeric_solver_converges_from_a_neutral_start(name, rng):
    robot = dhdyn.load(name)
    q = _random_q(robot, 600, rng)
    T = robot.forward_kinematics(q)
    sol, status = robot.inverse_kinematics(T)
    converged = status == IKStatus.CONVERGED
    assert converged.mean() >= 0.99
    assert np.abs(robot.forward_kinematics(sol[converged]) - T[converged]).max() < 1e-9
    b = Bounds.of(robot)
    assert np.all((sol[converged] >= b.lower) & (sol[converged] <= b.upper))


def test_position_only_and_statuses(rng):
    robot = dhdyn.load("panda")
    q = _random_q(robot, 50, rng)
    p = robot.forward_kinematics(q)[:, :3, 3]
    sol, status = robot.inverse_kinematics(p)  # positions: position only
    assert (status == IKStatus.CONVERGED).mean() >= 0.98
    ok = status == IKStatus.CONVERGED
    assert np.abs(robot.forward_kinematics(sol[ok])[:, :3, 3] - p[ok]).max() < 1e-9
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.0]
    q1, st = robot.inverse_kinematics(far, restarts=2)
    assert st == IKStatus.NOT_CONVERGED and q1.shape == (7,)  # the solver's word, not the target's
    with pytest.raises(ValueError, match="position_only=True"):
        robot.inverse_kinematics(p[0], position_only=False)
    with pytest.raises(ValueError, match="shape"):
        robot.inverse_kinematics(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="closed form"):
        robot.inverse_kinematics(far, all_solutions=True)


def test_limits_status(tmp_path):
    """A pose reached only outside the joint limits says so."""
    robot = dhdyn.load("planar-2r")
    text = open(robot.model.path, encoding="utf-8").read()
    assert "position = [-3.0, 3.0]" in text
    path = tmp_path / "limited.toml"
    path.write_text(text.replace("position = [-3.0, 3.0]", "position = [-0.1, 0.1]"), "utf-8")
    limited = dhdyn.load(path)
    target = limited.forward_kinematics([1.5, 0.3])[:3, 3]
    q, st = limited.inverse_kinematics(target, restarts=5)
    assert st == IKStatus.LIMITS
    assert np.abs(limited.forward_kinematics(q)[:3, 3] - target).max() < 1e-9


def test_manipulability_equals_the_toolbox(rng):
    rtb = pytest.importorskip("roboticstoolbox")
    ours, theirs = dhdyn.load("panda"), rtb.models.DH.Panda()
    for q in rng.uniform(-1, 1, (3, 7)):
        for axes in ("all", "trans", "rot"):
            assert (
                abs(ours.manipulability(q, axes=axes) - theirs.manipulability(q, axes=axes)) < 1e-12
            )
    assert ours.manipulability(np.zeros((2, 7))).shape == (2,)


def test_compiled_kinematics_solve_the_same(rng, tmp_path):
    robot = dhdyn.load("planar-2r")
    try:
        fast = dhdyn.compile(robot, cache=tmp_path)
    except dhdyn.CompilerError as exc:  # pragma: no cover - no C compiler
        pytest.skip(str(exc))
    q = rng.uniform(-2, 2, (20, 2))
    p = robot.forward_kinematics(q)[:, :3, 3]
    a, sa = robot.inverse_kinematics(p)
    b, sb = robot.inverse_kinematics(p, kinematics=fast)
    assert (sa == sb).all() and np.abs(a - b).max() < 1e-9


def test_shipped_psm_closed_form_every_branch(rng):
    """The shipped dvrk-psm (a tree of parallelogram bars, seven coordinates with the jaw):
    its tool pose is the published DH's, so the closed form fits it; the jaw keeps q0's."""
    robot = dhdyn.load("dvrk-psm")
    q = _random_q(robot, N_CLOSED, rng)
    T = robot.forward_kinematics(q)
    branches, status = robot.inverse_kinematics(T, q0=q, all_solutions=True)
    finite = np.isfinite(branches).all(axis=2)
    assert finite.all()
    reached = robot.forward_kinematics(branches[finite])
    assert np.abs(reached - np.repeat(T[:, None], 8, axis=1)[finite]).max() < 1e-10
    match = np.all(_angle_close(branches, q[:, None, :], 1e-7), axis=2)
    assert match.any(axis=1).all()
    assert (status[match] == IKStatus.CONVERGED).all()
    with pytest.raises(DhdynError, match="remote centre"):
        robot.inverse_kinematics(np.eye(4))


@pytest.mark.parametrize("name", ["panda", "puma560", "stanford", "dvrk-psm", "davinci-xi"])
def test_solver_kinematics_equal_the_robots(name, rng):
    """The solver's own fast kinematics (ChainKinematics) against the robot's methods."""
    from dhdyn.kinematics.ik import ChainKinematics

    robot = dhdyn.load(name)
    q = rng.uniform(-1, 1, (6, robot.dof))
    R, p, J = ChainKinematics(robot.numeric_kinematics)(q)
    T = robot.forward_kinematics(q)
    assert np.abs(R - T[:, :3, :3]).max() < 1e-14
    assert np.abs(p - T[:, :3, 3]).max() < 1e-14
    assert np.abs(J - robot.jacobian(q)).max() < 1e-14


def test_solver_kinematics_with_base_tool_and_origin_rows(rng, tmp_path):
    from test_base_tool import ARM

    from dhdyn.kinematics.ik import ChainKinematics

    for convention in ("standard", "modified"):
        path = tmp_path / f"arm-{convention}.toml"
        path.write_text(ARM.format(convention=convention), encoding="utf-8")
        robot = dhdyn.load(path)
        q = rng.uniform(-1, 1, (6, robot.dof))
        R, p, J = ChainKinematics(robot.numeric_kinematics)(q)
        T = robot.forward_kinematics(q)
        assert np.abs(R - T[:, :3, :3]).max() < 1e-14
        assert np.abs(p - T[:, :3, 3]).max() < 1e-14
        assert np.abs(J - robot.jacobian(q)).max() < 1e-14


# --- the closed form a robot file declares ([ik] closed_form) ---------------------------------
def test_every_declared_closed_form_of_a_shipped_file_fits_it(rng):
    """A shipped file's [ik] closed_form reproduces its own forward kinematics (the fit checks it
    at random configurations): the declared form is used, and its branches reach the targets."""
    declared = {}
    for name in dhdyn.shipped_models():
        robot = dhdyn.load(name)
        if robot.model.ik_closed_form is not None:
            declared[name] = robot.model.ik_closed_form
            assert closed_form_for(robot) is not None, name
            q = _random_q(robot, 20, rng)
            T = robot.forward_kinematics(q)
            sol, status = robot.inverse_kinematics(T, method="closed-form", q0=q)
            assert (status == IKStatus.CONVERGED).all(), name
            assert np.abs(robot.forward_kinematics(sol)[:, :3, 3] - T[:, :3, 3]).max() < 1e-9
    assert declared == {
        "davinci-xi": "davinci-xi",
        "davinci-xi-reduced": "davinci-xi",
        "dvrk-psm": "dvrk-psm",
        "dvrk-psm-identified": "dvrk-psm",
    }


def test_a_closed_form_is_declared_not_looked_up_by_name(tmp_path, rng):
    """The shipped PSM under its own name but without [ik] gets the numeric solver only; a
    declared form that does not reproduce the robot's kinematics is not used, and says why."""
    text = Path(dhdyn.load("dvrk-psm").model.path).read_text(encoding="utf-8")
    start = text.index("[ik]")
    undeclared = text[:start] + text[text.index("\n\n", start) + 2 :]
    path = tmp_path / "dvrk-psm.toml"
    path.write_text(undeclared, encoding="utf-8")
    robot = dhdyn.load(path)
    assert robot.name == "dvrk-psm" and robot.model.ik_closed_form is None
    assert closed_form_for(robot) is None
    T = robot.forward_kinematics(_random_q(robot, 1, rng)[0])
    with pytest.raises(ValueError, match=r"declares none \(\[ik\] closed_form"):
        robot.inverse_kinematics(T, method="closed-form")
    panda = Path(dhdyn.load("panda").model.path).read_text(encoding="utf-8")
    path = tmp_path / "panda-psm.toml"
    path.write_text(panda + '\n[ik]\nclosed_form = "dvrk-psm"\n', encoding="utf-8")
    robot = dhdyn.load(path)
    assert robot.model.ik_closed_form == "dvrk-psm" and closed_form_for(robot) is None
    T = robot.forward_kinematics(_random_q(robot, 1, rng)[0])
    with pytest.raises(ValueError, match="does not reproduce its kinematics"):
        robot.inverse_kinematics(T, method="closed-form")
    q, status = robot.inverse_kinematics(T)
    assert status == IKStatus.CONVERGED  # auto: the numeric solver


@pytest.mark.parametrize(
    ("table", "field", "message"),
    [
        ('[ik]\nclosed_form = "puma"\n', "ik.closed_form", "one of davinci-xi, dvrk-psm"),
        ("[ik]\nclosed_form = 3\n", "ik.closed_form", "not 3"),
        ('[ik]\nsolver = "x"\n', "ik", "unknown key"),
        ('ik = "dvrk-psm"\n', "ik", "must be a table"),
    ],
)
def test_a_malformed_ik_table_is_refused_with_its_place(tmp_path, table, field, message):
    text = Path(dhdyn.load("planar-2r").model.path).read_text(encoding="utf-8")
    if not table.startswith("["):  # a plain key goes before the first table
        text = table + text
    else:
        text = text + "\n" + table
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(RobotFileError, match=message) as info:
        dhdyn.load(path)
    assert info.value.field == field and "bad.toml" in str(info.value)


def test_the_declarable_names_are_the_solvers():
    """The names a robot file may declare (the model layer's list) are the forms solved here."""
    from dhdyn.kinematics.ik import CLOSED_FORMS
    from dhdyn.model.robot_model import IK_CLOSED_FORMS

    assert set(IK_CLOSED_FORMS) == set(CLOSED_FORMS)
    assert all(form.name == name for name, form in CLOSED_FORMS.items())
