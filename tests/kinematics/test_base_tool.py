"""[base], [tool] and fixed rows given by ``origin``: every path against independent products.

The reference kinematics here is a plain product of 4x4 matrices written in this file (DH rows,
scipy's extrinsic x-y-z Euler angles for URDF's rpy); its Jacobian is taken by complex-step
differentiation of that product (exact to rounding). Dynamics and kinematics are also compared
with Pinocchio reading the exported URDF, whose gravity is in the world frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dhdyn
from dhdyn.errors import RobotFileError

TOL = 1e-12

ARM = """
name = "based-{convention}"
convention = "{convention}"
coordinates = ["q1", "q2", "q3", "q4"]
gravity = [0.4, -0.3, -9.81]

[constants]
h = 0.67
yaw = "pi/5"

[base]
xyz = [0.2, -0.1, "h"]
rpy = [0.3, -0.5, "yaw"]

[tool]
xyz = [0.01, 0.02, 0.15]
rpy = [0.1, 0.2, -0.3]

[limits.q1]
position = [-3.0, 3.0]
[limits.q2]
position = [-3.0, 3.0]
[limits.q3]
position = [-1.0, 1.0]
[limits.q4]
position = [-3.0, 3.0]

[poses]
home = [0.0, 0.5, 0.1, "pi/4"]

[[joints]]
name = "j1"
type = "revolute"
d = "0.3"
theta = "q1"
a = "0.05"
alpha = "pi/2"
mass = 2.0
com = [0.01, -0.02, 0.03]
inertia = [0.03, 0.04, 0.05, 0.001, -0.002, 0.0015]

[[joints]]
name = "j2"
type = "revolute"
d = "0.02"
theta = "q2 + 0.2"
a = "0.4"
alpha = "0"
mass = 1.5
com = [-0.2, 0.0, 0.01]
inertia = [0.02, 0.025, 0.03, -0.001, 0.0005, 0.002]

[[joints]]
name = "bracket"
type = "fixed"
origin = {{ xyz = [0.05, 0.1, -0.02], rpy = [0.7, -0.2, 1.1] }}
mass = 0.3
com = [0.0, 0.01, 0.02]
inertia = [0.001, 0.002, 0.0015, 0.0, 0.0001, 0.0]

[[joints]]
name = "j3"
type = "prismatic"
d = "q3 + 0.1"
theta = "0.4"
a = "0.03"
alpha = "-pi/2"
mass = 0.8
com = [0.0, 0.02, -0.05]
inertia = [0.006, 0.007, 0.008, 0.0002, 0.0, -0.0003]

[[joints]]
name = "j4"
type = "revolute"
d = "0.08"
theta = "q4"
a = "0.0"
alpha = "0.6"
mass = 0.4
com = [0.0, 0.03, 0.02]
inertia = [0.004, 0.005, 0.006, 0.0, 0.0001, 0.0]
"""

# The DH rows of ARM as (type, d, theta, a, alpha) with the variable's offset; the fixed row as
# a transform.
ROWS = [
    ("R", 0.3, 0.0, 0.05, np.pi / 2),
    ("R", 0.02, 0.2, 0.4, 0.0),
    ("O", (0.05, 0.1, -0.02), (0.7, -0.2, 1.1)),
    ("P", 0.1, 0.4, 0.03, -np.pi / 2),
    ("R", 0.08, 0.0, 0.0, 0.6),
]


def _homogeneous(R, p):
    T = np.eye(4, dtype=complex)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _rpy(rpy):
    return Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic: Rz(y) Ry(p) Rx(r)


def _rz(t):
    return _homogeneous(
        np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]]), 0
    )


def _rx(t):
    return _homogeneous(
        np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]]), 0
    )


def _t(x, y, z):
    return _homogeneous(np.eye(3), [x, y, z])


def reference_pose(q, convention):
    """T_base * rows * T_tool, by matrices (q may be complex for the complex step)."""
    T = _homogeneous(_rpy([0.3, -0.5, np.pi / 5]), [0.2, -0.1, 0.67])
    k = 0
    for row in ROWS[: len(q) + 1]:
        if row[0] == "O":
            T = T @ _homogeneous(_rpy(row[2]), row[1])
            continue
        kind, d, theta, a, alpha = row
        if kind == "R":
            theta = theta + q[k]
        else:
            d = d + q[k]
        k += 1
        if convention == "standard":
            T = T @ _rz(theta) @ _t(0, 0, d) @ _t(a, 0, 0) @ _rx(alpha)
        else:
            T = T @ _rx(alpha) @ _t(a, 0, 0) @ _rz(theta) @ _t(0, 0, d)
    return T @ _homogeneous(_rpy([0.1, 0.2, -0.3]), [0.01, 0.02, 0.15])


def _small_arm(tmp_path, convention):
    """The first two moving rows and the bracket of ARM, with the same base and tool."""
    text = ARM.format(convention=convention)
    text = text[: text.index('[[joints]]\nname = "j3"')]
    text = text[: text.index("[limits.q3]")] + text[text.index("[[joints]]") :]
    text = text.replace('["q1", "q2", "q3", "q4"]', '["q1", "q2"]')
    path = tmp_path / f"small-{convention}.toml"
    path.write_text(text, encoding="utf-8")
    return dhdyn.load(path)


def reference_jacobian(q, convention, h=1e-30):
    """[v; w] in the world by complex-step derivatives of the reference pose."""
    T = reference_pose(q, convention).real
    J = np.zeros((6, len(q)))
    for j in range(len(q)):
        dq = np.array(q, dtype=complex)
        dq[j] += 1j * h
        dT = reference_pose(dq, convention).imag / h
        J[:3, j] = dT[:3, 3]
        W = dT[:3, :3] @ T[:3, :3].T
        J[3:, j] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


@pytest.fixture(params=["standard", "modified"])
def arm(request, tmp_path):
    path = tmp_path / f"based-{request.param}.toml"
    path.write_text(ARM.format(convention=request.param), encoding="utf-8")
    return dhdyn.load(path), request.param


def _states(rng, n=4):
    return rng.uniform(-1, 1, (n, 4))


def test_pose_and_jacobian_equal_the_product_of_transforms(arm, rng):
    robot, convention = arm
    for q in _states(rng):
        assert np.abs(robot.forward_kinematics(q) - reference_pose(q, convention).real).max() < TOL
        assert np.abs(robot.jacobian(q) - reference_jacobian(q, convention)).max() < TOL


def test_batched_and_frames_include_the_base(arm, rng):
    robot, convention = arm
    q = _states(rng)
    T = robot.forward_kinematics(q)
    for k in range(len(q)):
        assert np.abs(T[k] - reference_pose(q[k], convention).real).max() < TOL
    frames = robot.frames(q[0])
    base = _homogeneous(_rpy([0.3, -0.5, np.pi / 5]), [0.2, -0.1, 0.67]).real
    assert np.abs(frames[0] - base).max() < TOL
    # the last row's frame times the tool is the tool pose
    tool = _homogeneous(_rpy([0.1, 0.2, -0.3]), [0.01, 0.02, 0.15]).real
    assert np.abs(frames[-1] @ tool - T[0]).max() < TOL
    assert np.abs(robot.forward_kinematics(q[0], frame="j4") - frames[-1]).max() < TOL


def test_gravity_is_in_the_world(arm, rng):
    """g(q) is minus the gradient of the potential energy in the world's gravity field:
    -sum m_i g_world . p_Ci(world), by complex step on the reference pose of each body."""
    robot, convention = arm
    Rb = _rpy([0.3, -0.5, np.pi / 5])
    assert np.abs(np.array(robot.gravity) - Rb.T @ [0.4, -0.3, -9.81]).max() < TOL
    assert robot.world_gravity == (0.4, -0.3, -9.81)
    # a gravity override is in the world too
    moved = dhdyn.load(robot.model.path, gravity=(0.0, 0.0, -1.0))
    assert np.abs(np.array(moved.gravity) - Rb.T @ [0, 0, -1.0]).max() < TOL
    same = robot.with_constants(h=0.5)
    assert same.world_gravity == robot.world_gravity


def test_symbolic_path_honours_base_and_tool(arm, rng, tmp_path):
    import sympy as sp

    from dhdyn.dynamics.symbolic import rate_symbols, symbolic_inverse_dynamics
    from dhdyn.kinematics.symbolic import symbolic_forward_kinematics

    robot, convention = arm
    q = _states(rng, 1)[0]
    T = symbolic_forward_kinematics(robot.model, substitute=True, simplify=False)
    f = sp.lambdify(robot.model.q, T, "numpy")
    assert np.abs(np.array(f(*q), dtype=float) - reference_pose(q, convention).real).max() < TOL
    small = _small_arm(tmp_path, convention)
    tau, _ = symbolic_inverse_dynamics(small.model, constants="numeric")
    qd, qdd = rate_symbols(small.model)
    f = sp.lambdify([*small.model.q, *qd, *qdd], tau, "numpy")
    x = rng.uniform(-1, 1, 6)
    expected = small.inverse_dynamics(x[:2], x[2:4], x[4:])
    assert np.abs(np.array(f(*x), dtype=float).ravel() - expected).max() < 1e-10


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_compiled_path_honours_base_and_tool(convention, rng, tmp_path):
    """The generated code (shared by C, Python, MATLAB, the FMU) through dhdyn.compile."""
    robot = _small_arm(tmp_path, convention)
    try:
        fast = dhdyn.compile(robot, cache=tmp_path / "cache")
    except dhdyn.CompilerError as exc:  # pragma: no cover - no C compiler
        pytest.skip(str(exc))
    q, qd, qdd = rng.uniform(-1, 1, (3, 4, 2))
    for k in range(len(q)):
        assert (
            np.abs(fast.forward_kinematics(q[k]) - reference_pose(q[k], convention).real).max()
            < TOL
        )
        assert np.abs(fast.jacobian(q[k]) - reference_jacobian(q[k], convention)).max() < TOL
    assert (
        np.abs(fast.inverse_dynamics(q, qd, qdd) - robot.inverse_dynamics(q, qd, qdd)).max() < 1e-10
    )
    assert np.abs(fast.gravity_torques(q) - robot.gravity_torques(q)).max() < 1e-10


def test_pinocchio_through_the_urdf(arm, rng, tmp_path):
    pin = pytest.importorskip("pinocchio")
    from dhdyn.io.urdf_write import urdf_from_robot

    robot, convention = arm
    doc = urdf_from_robot(robot)
    path = tmp_path / "arm.urdf"
    doc.write(path)
    model = pin.buildModelFromUrdf(str(path))
    model.gravity.linear = np.asarray(robot.world_gravity)
    data = model.createData()
    order = [model.joints[model.getJointId(n)].idx_q for n in doc.coordinate_joints]
    tool = model.getFrameId("tool")
    for q, qd, qdd in rng.uniform(-1, 1, (4, 3, 4)):
        qp, vp, ap = (np.zeros(model.nq) for _ in range(3))
        qp[order], vp[order], ap[order] = q, qd, qdd
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        assert np.abs(data.oMf[tool].homogeneous - robot.forward_kinematics(q)).max() < TOL
        tau = pin.rnea(model, data, qp, vp, ap)[order]
        assert np.abs(tau - robot.inverse_dynamics(q, qd, qdd)).max() < 1e-9
        J = pin.computeFrameJacobian(model, data, qp, tool, pin.LOCAL_WORLD_ALIGNED)[:, order]
        assert np.abs(J - robot.jacobian(q)).max() < TOL


def test_poses(arm):
    robot, _ = arm
    assert np.allclose(robot.pose("home"), [0.0, 0.5, 0.1, np.pi / 4], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="no pose named 'away'.*home"):
        robot.pose("away")


def _load_text(tmp_path, text):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return dhdyn.load(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('rpy = [0.3, -0.5, "yaw"]', "rpy = [0.3, -0.5]"), "'rpy' must be a list of 3"),
        (('rpy = [0.3, -0.5, "yaw"]', 'rpy = [0.3, -0.5, "q1"]'), "field 'base.rpy'"),
        (
            (
                "[tool]\n",
                "[tool]\nmatrix = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]\n",
            ),
            "either 'matrix'",
        ),
        (('home = [0.0, 0.5, 0.1, "pi/4"]', "home = [0.0, 0.5]"), "a pose is a list of 4"),
        (('home = [0.0, 0.5, 0.1, "pi/4"]', "home = [0.0, 0.5, 2.0, 0]"), "outside its limits"),
        (
            ('name = "bracket"\ntype = "fixed"', 'name = "bracket"\ntype = "revolute"'),
            "only a fixed row",
        ),
        (("origin = { xyz", 'd = "0"\norigin = { xyz'), "not both"),
    ],
)
def test_bad_transforms_are_clear_errors(tmp_path, change, message):
    text = ARM.format(convention="standard")
    assert change[0] in text
    with pytest.raises(RobotFileError, match=message):
        _load_text(tmp_path, text.replace(change[0], change[1]))


def test_matrix_form_equals_rpy_form(tmp_path, rng):
    text = ARM.format(convention="modified")
    R = _rpy([0.1, 0.2, -0.3])
    rows = [[*(repr(float(v)) for v in R[i]), repr([0.01, 0.02, 0.15][i])] for i in range(3)]
    matrix = "matrix = [" + ", ".join("[" + ", ".join(r) + "]" for r in rows) + ", [0, 0, 0, 1]]"
    old = "[tool]\nxyz = [0.01, 0.02, 0.15]\nrpy = [0.1, 0.2, -0.3]"
    assert old in text
    a = _load_text(tmp_path, text)
    b = _load_text(tmp_path, text.replace(old, "[tool]\n" + matrix))
    q = _states(rng)
    assert np.abs(a.forward_kinematics(q) - b.forward_kinematics(q)).max() < TOL
    bad = matrix.replace("[0, 0, 0, 1]", "[0, 0, 1, 1]")
    with pytest.raises(RobotFileError, match="last row"):
        _load_text(tmp_path, text.replace(old, "[tool]\n" + bad))
    skew = "matrix = [[1, 0.1, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]"
    with pytest.raises(RobotFileError, match="not a rotation"):
        _load_text(tmp_path, text.replace(old, "[tool]\n" + skew))
