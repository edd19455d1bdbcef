"""Forward kinematics and Jacobians against independent computations."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import dhdyn
from dhdyn.io.robot_file_read import model_from_dict
from dhdyn.kinematics.symbolic import symbolic_frames
from dhdyn.robot import Robot

FK_TOL = 1e-12
FD_STEP = 1e-6
FD_TOL = 1e-7


def dh_standard(d, theta, a, alpha):
    """Rz(theta) Tz(d) Tx(a) Rx(alpha), multiplied out from elementary transforms."""
    return rot_z(theta) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)


def dh_modified(d, theta, a, alpha):
    return rot_x(alpha) @ trans(a, 0, 0) @ rot_z(theta) @ trans(0, 0, d)


def rot_z(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def rot_x(t):
    c, s = np.cos(t), np.sin(t)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def trans(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def independent_fk(robot, q):
    """Product of DH matrices with the entries evaluated straight from the file's expressions."""
    model = robot.model
    subs = {**model.constant_values, **dict(zip(model.q, q, strict=True))}
    dh = dh_standard if model.convention.value == "standard" else dh_modified
    frames = []
    for joint in model.joints:
        entries = [float(getattr(joint, f).subs(subs)) for f in ("d", "theta", "a", "alpha")]
        parent = np.eye(4) if joint.parent < 0 else frames[joint.parent]
        frames.append(parent @ dh(*entries))
    return frames


def file_transform(robot, key):
    """The file's [base] or [tool] (xyz, rpy form) as a 4x4, by scipy's extrinsic xyz Euler
    angles (URDF's rpy); the identity when the file has none."""
    import tomllib

    from scipy.spatial.transform import Rotation

    from dhdyn.model.expressions import parse_expression

    table = tomllib.loads(open(robot.model.path, encoding="utf-8").read()).get(key, {})
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler(
        "xyz", [float(parse_expression(v, {})) for v in table.get("rpy", [0, 0, 0])]
    ).as_matrix()
    T[:3, 3] = [float(parse_expression(v, {})) for v in table.get("xyz", [0, 0, 0])]
    return T


def test_fk_is_the_product_of_dh_matrices(shipped_robot, rng):
    base, tool = file_transform(shipped_robot, "base"), file_transform(shipped_robot, "tool")
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, shipped_robot.dof)
        expected = [base @ T for T in independent_fk(shipped_robot, q)]
        np.testing.assert_allclose(shipped_robot.frames(q)[1:], expected, atol=FK_TOL)
        np.testing.assert_allclose(
            shipped_robot.forward_kinematics(q), expected[-1] @ tool, atol=FK_TOL
        )


def test_batched_fk_equals_single(shipped_robot, rng):
    q = rng.uniform(-1.0, 1.0, (7, shipped_robot.dof))
    batch = shipped_robot.frames(q)
    assert batch.shape == (7, shipped_robot.model.n_joints + 1, 4, 4)
    for k in range(7):
        np.testing.assert_allclose(batch[k], shipped_robot.frames(q[k]), atol=FK_TOL)
    assert shipped_robot.forward_kinematics(q).shape == (7, 4, 4)
    assert shipped_robot.jacobian(q).shape == (7, 6, shipped_robot.dof)


def test_jacobian_matches_finite_differences_of_fk(shipped_robot, rng):
    """Linear part dp/dq; angular part the vee of dR/dq R^T (no cross products involved)."""
    robot = shipped_robot
    q = rng.uniform(-1.0, 1.0, robot.dof)
    J = robot.jacobian(q)
    T = robot.forward_kinematics(q)
    for k in range(robot.dof):
        dq = np.zeros(robot.dof)
        dq[k] = FD_STEP
        Tp, Tm = robot.forward_kinematics(q + dq), robot.forward_kinematics(q - dq)
        dp = (Tp[:3, 3] - Tm[:3, 3]) / (2 * FD_STEP)
        W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * FD_STEP) @ T[:3, :3].T
        w = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(J[:3, k], dp, atol=FD_TOL)
        np.testing.assert_allclose(J[3:, k], w, atol=FD_TOL)


def test_symbolic_frames_equal_numeric(rng):
    robot = dhdyn.load("davinci-xi")
    q = rng.uniform(-1.0, 1.0, 3)
    subs = {**robot.model.constant_values, **dict(zip(robot.model.q, q, strict=True))}
    for T_sym, T_num in zip(symbolic_frames(robot.model), robot.frames(q)[1:], strict=True):
        np.testing.assert_allclose(
            np.array(T_sym.xreplace(subs).evalf(), dtype=float), T_num, atol=FK_TOL
        )


def _arm(convention, rows):
    return {
        "name": f"arm-{convention}",
        "convention": convention,
        "coordinates": ["q1", "q2", "q3"],
        "joints": [
            {"name": f"j{i}", "type": t, "d": d, "theta": th, "a": a, "alpha": al}
            for i, (t, d, th, a, al) in enumerate(rows, 1)
        ],
    }


@given(
    geometry=st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9),
    q=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
)
def test_standard_and_modified_dh_of_one_arm_give_one_tool_pose(geometry, q):
    """Craig's rows carry (a, alpha) of the previous standard row; a final fixed row the last."""
    d1, d2, a1, a2, a3, al1, al2, al3, off = geometry
    standard = _arm(
        "standard",
        [
            ("revolute", str(d1), "q1", str(a1), str(al1)),
            ("prismatic", f"q2 + {d2}", str(off), str(a2), str(al2)),
            ("revolute", "0", f"q3 + {off}", str(a3), str(al3)),
        ],
    )
    modified = _arm(
        "modified",
        [
            ("revolute", str(d1), "q1", "0", "0"),
            ("prismatic", f"q2 + {d2}", str(off), str(a1), str(al1)),
            ("revolute", "0", f"q3 + {off}", str(a2), str(al2)),
            ("fixed", "0", "0", str(a3), str(al3)),
        ],
    )
    T_std = Robot(model_from_dict(standard)).forward_kinematics(q)
    T_mod = Robot(model_from_dict(modified)).forward_kinematics(q)
    np.testing.assert_allclose(T_std, T_mod, atol=FK_TOL)


def test_frame_selection_and_errors():
    robot = dhdyn.load("puma560")
    q = np.zeros(6)
    np.testing.assert_allclose(robot.forward_kinematics(q, frame="joint3"), robot.frames(q)[3])
    with pytest.raises(ValueError, match="no joint named 'joint9'"):
        robot.forward_kinematics(q, frame="joint9")
    with pytest.raises(ValueError, match=r"frame index 6 out of range for 6 rows"):
        robot.jacobian(q, frame=6)
    with pytest.raises(ValueError, match=r"q must have shape \(6,\) or \(N, 6\); got shape \(5,\)"):
        robot.forward_kinematics(np.zeros(5))
    with pytest.raises(ValueError, match=r"q contains NaN or inf \(at index 2\)"):
        robot.frames([0, 0, np.nan, 0, 0, 0])


def test_the_numeric_kinematics_of_a_robot(shipped_robot, rng):
    """``robot.numeric_kinematics``: its frames in frame 0 are the product of the DH matrices,
    its base and tool the file's, its one-pass pose the file's base @ chain @ tool and its
    Jacobian the finite differences of that pose; built alone it gives the same numbers."""
    from dhdyn.kinematics.forward import NumericKinematics

    robot = shipped_robot
    kin = robot.numeric_kinematics
    assert kin is robot.numeric_kinematics  # made once
    base, tool = file_transform(robot, "base"), file_transform(robot, "tool")
    for pair, T in zip(kin.base_tool, (base, tool), strict=True):
        got = np.eye(4) if pair is None else np.block([[pair[0], pair[1][:, None]], [0, 0, 0, 1]])
        np.testing.assert_allclose(got, T, atol=FK_TOL)
    q = rng.uniform(-1.0, 1.0, (3, robot.dof))
    world = kin.world(q)
    R, p, J = kin.pose_jacobian(q)
    assert R.shape == (3, 3, 3) and p.shape == (3, 3) and J.shape == (3, 6, robot.dof)
    alone = NumericKinematics(robot.model).pose_jacobian(q)
    for k in range(3):
        chain = independent_fk(robot, q[k])
        for (Ri, pi), Ti in zip(world, chain, strict=True):
            np.testing.assert_allclose(np.broadcast_to(Ri, (3, 3, 3))[k], Ti[:3, :3], atol=FK_TOL)
            np.testing.assert_allclose(np.broadcast_to(pi, (3, 3))[k], Ti[:3, 3], atol=FK_TOL)
        T = base @ chain[-1] @ tool
        np.testing.assert_allclose(R[k], T[:3, :3], atol=FK_TOL)
        np.testing.assert_allclose(p[k], T[:3, 3], atol=FK_TOL)
        for j in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[j] = FD_STEP
            Tp = base @ independent_fk(robot, q[k] + dq)[-1] @ tool
            Tm = base @ independent_fk(robot, q[k] - dq)[-1] @ tool
            W = (Tp[:3, :3] - Tm[:3, :3]) / (2 * FD_STEP) @ T[:3, :3].T
            np.testing.assert_allclose(J[k, :3, j], (Tp - Tm)[:3, 3] / (2 * FD_STEP), atol=FD_TOL)
            np.testing.assert_allclose(J[k, 3:, j], [W[2, 1], W[0, 2], W[1, 0]], atol=FD_TOL)
    for mine, theirs in zip((R, p, J), alone, strict=True):
        np.testing.assert_allclose(mine, theirs, atol=FK_TOL)
    with pytest.raises(AttributeError):
        robot.numeric_kinematics = kin  # read-only
    with pytest.raises(AttributeError):
        robot.numeric_dynamics = robot.numeric_dynamics
