"""Base parameters: the count of the PUMA 560 (36, as SymPyBotics finds), Y_b pi_b = tau,
and expressions in the constants that hold at other geometries than the file's."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from oracles.models import robot_file, robot_from_dict, with_random_inertials

import dhdyn

TOL = 1e-9


def states(rng, dof, n=6):
    return rng.uniform(-2.0, 2.0, size=(3, n, dof))


@pytest.mark.parametrize("name", dhdyn.shipped_models())
def test_base_regressor_reproduces_tau(name, rng):
    """For random standard parameters (not the file's), Y_b (K pi) = Y pi = tau."""
    robot = robot_from_dict(with_random_inertials(robot_file(name), rng))
    base = robot.base_parameters()
    pi = robot.parameter_vector()
    q, qd, qdd = states(rng, robot.dof)
    tau = robot.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(
        (base.regressor(q, qd, qdd) @ base.values(pi)).reshape(tau.shape), tau, atol=TOL
    )
    K = base.combination
    assert K.shape == (base.count, len(robot.parameters))
    np.testing.assert_array_equal(K[:, list(base.independent)], np.eye(base.count))
    assert np.linalg.matrix_rank(robot.regressor(*states(rng, robot.dof, 40))) == base.count


def test_puma560_has_36_base_parameters():
    """SymPyBotics (and Gautier and Khalil) find 36 for the PUMA 560 without drives: the count
    depends on the geometry alone, not on the inertial values."""
    robot = dhdyn.load("puma560")
    base = robot.base_parameters()
    assert base.count == 36
    names = robot.parameters
    unidentifiable = {names[j] for j in base.unidentifiable}
    # the base link turns about its own axis only; the last link's mass moves nothing alone
    assert {"joint1.m", "joint1.mx", "joint1.Ixx"} <= unidentifiable
    assert robot.base_parameters(seed=7).count == 36


@pytest.mark.parametrize("name", ["planar-2r", "puma560"])
def test_expressions_hold_at_another_geometry(name, rng):
    """The expressions, fitted near the file's geometry, give K of a robot with other lengths."""
    robot = dhdyn.load(name)
    base = robot.base_parameters()
    exprs = base.expressions
    constants = {str(s) for e in exprs for s in e.free_symbols} & set(robot.constants)
    assert constants  # lengths appear as symbols (a2**2*joint2.m, ...)
    other = robot.with_constants(**{c: robot.constants[c] * 1.37 for c in constants})
    K_other = other.base_parameters().combination
    symbols = [sp.Symbol(n, real=True) for n in base.parameter_names]
    subs = {sp.Symbol(c, real=True): other.constants[c] for c in constants}
    for k, e in enumerate(exprs):
        row = [float(e.xreplace(subs).coeff(s)) for s in symbols]
        np.testing.assert_allclose(row, K_other[k], atol=1e-9)


def test_planar_2r_regroups_as_by_hand():
    """pi_1 is about origin 1, at joint 2: the first moment about joint 1 is m1 c1 + l1 m1, and
    link 2's mass acts there as a point mass too (Khalil and Dombre's regrouping); neither mass
    is seen alone."""
    robot = dhdyn.load("planar-2r")
    base = robot.base_parameters()
    by_name = dict(zip(base.names, base.expressions, strict=True))
    l1 = sp.Symbol("l1", real=True)
    m1, mx1, m2 = (sp.Symbol(n, real=True) for n in ("joint1.m", "joint1.mx", "joint2.m"))
    assert sp.expand(by_name["joint1.mxR"] - (mx1 + l1 * m1 + l1 * m2)) == 0
    assert base.count == 6


def test_puma560_drives_rotor_inertias_regroup_as_khalils_rules():
    """With motors: 4 drive parameters per joint. Joint 1's axis is vertical and joint 2's is
    perpendicular to it, so each rotor inertia only adds to its link's inertia about the axis
    (ZZR1 = ZZ1 + Ia1, ZZR2 = ZZ2 + Ia2, Khalil and Dombre); the others, and all friction and
    offset terms, are identifiable: 36 + 24 - 2 = 58."""
    robot = dhdyn.load("puma560-drives")
    base = robot.base_parameters()
    assert base.count == 58
    by_name = dict(zip(base.names, base.expressions, strict=True))
    for kept, rotor in (("joint1.IyyR", "q1.rotor_inertia"), ("joint2.IzzR", "q2.rotor_inertia")):
        assert by_name[kept].coeff(sp.Symbol(rotor, real=True)) == 1
    for k in range(3, 7):
        assert f"q{k}.rotor_inertia" in base.names


def test_dvrk_psm_count_explained():
    """dvrk-psm (the Classic PSM as WPI's tree of parallelogram bars, the instrument without
    link inertia as in WPI's model): 17 rigid, 53 with drives and friction.

    Rigid body (``robot.rigid_body()``, 8 bodies: the fixed helper rows and the instrument's
    rows carry none):

    - yaw turns about a fixed horizontal axis (alpha_1 = pi/2, gravity along -z_0): Izz about it
      and the two first moments gravity acts on (3);
    - the bars turning with the pitch (back, top, bottom) regroup into the back bar's 7 (a link
      behind a perpendicular revolute axis keeps 7: XX - YY, XY, XZ, YZ, ZZ, MX, MY); the two
      front bodies (WPI's L22 and L23) keep their orientation (angle -pitch on the back bar), so
      their inertia joins yaw's and each one's mass acts through one first moment (1 + 1); the
      insertion stage on the back bar and the tool carriage translate: 4 (m and m c of the
      stage with what it carries) and 1 (the carriage's total mass).
      3 + 7 + 1 + 1 + 4 + 1 = 17.

    With the drives (7 actuators through the cable transmission, 4 parameters each, and the roll
    spring's 2): the rotor inertias of yaw and pitch join their links' inertia about the axis
    (ZZR = ZZ + Ia, as on the PUMA), the spring's K * rest is a constant torque like the roll
    actuator's offset: 17 + 28 - 2 + 2 - 1 = 44. The three friction directions (each blade, the
    jaw's opening) add 4 each, but a constant effort along a combination of the disks is one of
    the disks' offsets: 44 + 12 - 3 = 53.
    """
    import collections

    robot = dhdyn.load("dvrk-psm")
    rigid = robot.rigid_body().base_parameters()
    per_body = collections.Counter(name.split(".")[0] for name in rigid.names)
    assert per_body == {
        "yaw": 3,
        "pitch_back": 7,
        "pitch_front": 1,
        "pitch_front2": 1,
        "main_insertion": 4,
        "pitch_end": 1,
    }
    assert rigid.count == 17
    base = robot.base_parameters()
    assert base.count == 53
    kept = set(base.names)
    assert {"m1.rotor_inertia", "m2.rotor_inertia", "roll.stiffness_rest"}.isdisjoint(kept)
    assert {"friction.blade1.offset", "friction.jaw.offset"}.isdisjoint(kept)
    assert {"roll.stiffness", "m3.rotor_inertia", "friction.jaw.viscous"} <= kept


def test_independent_columns_follow_the_preferred_order(rng):
    """Exact dependencies are found whatever the column scales, and among equivalent choices
    the columns earlier in the preferred order are kept."""
    from dhdyn.dynamics.base_parameters import independent_columns

    W = rng.normal(size=(40, 5))
    W[:, 3] = 1e3 * (W[:, 0] + 2 * W[:, 1])  # a large column in the span of 0 and 1
    W[:, 4] = 0.0  # acts on nothing
    W[:, 2] *= 1e-4  # a small but independent one
    assert independent_columns(W) == ([0, 1, 2], 3)
    assert independent_columns(W, order=[3, 1, 0, 2, 4]) == ([1, 2, 3], 3)


@pytest.mark.parametrize("name", ["puma560", "davinci-xi"])
def test_count_does_not_depend_on_the_frames(name, tmp_path):
    """The same arm through the URDF export and import (other frames: modified DH by common
    normals, fixed links as origin rows, the parallelogram as mimic joints) has as many base
    parameters: they are a property of the mechanism."""
    import warnings

    from dhdyn.io.urdf_write import urdf_from_robot

    robot = dhdyn.load(name)
    path = tmp_path / f"{name}.urdf"
    urdf_from_robot(robot).write(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the PUMA's published inertias warn on reload
        again = dhdyn.load(str(path))
    assert again.model.n_joints > robot.model.n_joints  # other rows, other frames
    assert again.base_parameters().count == robot.base_parameters().count


@pytest.mark.parametrize("name", ["dvrk-psm", "puma560-drives", "planar-2r"])
def test_sampled_geometries_in_one_batch_equal_one_regressor_each(name, rng, monkeypatch):
    """The readable coefficients' regressors at many geometries, evaluated as one batch (DH
    entries and coupling offsets as arrays over the states), equal a NumericRegressor built
    for each geometry."""
    from dhdyn.dynamics import base_parameters as bp
    from dhdyn.dynamics.regressor import NumericRegressor

    model = dhdyn.load(name).model
    lengths, angles = bp._geometry_constants(model)
    drawn = []
    for _ in range(5):
        values = dict(model.constants)
        for c in lengths + angles:
            values[c] = values[c] * rng.uniform(0.7, 1.3)
        drawn.append(values)
    states = [bp.random_states(model, 4, rng) for _ in drawn]
    built = []
    monkeypatch.setattr(bp, "NumericRegressor", lambda m: built.append(m) or NumericRegressor(m))
    got = bp._sampled_regressors(model, drawn, states)
    assert len(built) == 2  # one batch (and one geometry to compare with), not one per sample
    for values, (q, qd, qdd), W in zip(drawn, states, got, strict=True):
        want = NumericRegressor(bp._with_constants(model, values)).regressor(q, qd, qdd)
        np.testing.assert_allclose(W, want.reshape(-1, want.shape[-1]), rtol=1e-12, atol=1e-12)
