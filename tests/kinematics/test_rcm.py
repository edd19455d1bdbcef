"""The da Vinci Xi remote centre of motion and its equivalence with the reduced table DH*."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

import dhdyn
from dhdyn.kinematics.rcm import (
    is_trig_zero,
    pose_difference,
    rcm_error,
    symbolic_pose_difference,
    symbolic_rcm_residual,
)

RCM_TOL = 1e-12

geometry = st.fixed_dictionaries(
    {
        "e": st.floats(0.02, 0.5),
        "b": st.floats(0.05, 0.6),
        "sigma": st.floats(-0.8, 0.8),
        "gamma": st.floats(0.05, 1.4),
    }
)
joints = st.tuples(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi), st.floats(-0.3, 0.3))


@given(geometry=geometry, q=joints)
def test_rcm_holds_for_random_geometry(geometry, q):
    robot = dhdyn.load("davinci-xi", constants=geometry)
    assert rcm_error(robot, np.array(q)) < RCM_TOL


@given(geometry=geometry, q=joints)
def test_constrained_chain_equals_reduced_model(geometry, q):
    robot = dhdyn.load("davinci-xi", constants=geometry)
    reduced = dhdyn.load("davinci-xi-reduced")
    eq = pose_difference(robot, reduced, np.array([q]))
    assert eq.max_position_error < RCM_TOL
    assert eq.max_rotation_error < RCM_TOL


def test_the_rcm_is_not_trivially_satisfied():
    """Break the parallelogram (link 3 longer than e): the numeric and symbolic checks fail."""
    import tomllib

    from dhdyn.io.robot_file_read import model_from_dict, resolve_model_path
    from dhdyn.robot import Robot

    data = tomllib.loads(resolve_model_path("davinci-xi").read_text())
    data["joints"][2]["a"] = "1.1*e"
    broken = Robot(model_from_dict(data))
    q = np.array([0.3, -0.4, 0.05])
    assert rcm_error(broken, q) > 1e-3
    assert not all(e == 0 for e in symbolic_rcm_residual(broken.model))


def test_symbolic_proofs():
    model = dhdyn.load("davinci-xi").model
    assert all(e == 0 for e in symbolic_rcm_residual(model))
    diff = symbolic_pose_difference(model, dhdyn.load("davinci-xi-reduced").model)
    assert all(e == 0 for e in diff)


def test_trig_zero_decides_correctly():
    x, y, b = sp.symbols("x y b")
    assert is_trig_zero(sp.sin(x + y) - sp.sin(x) * sp.cos(y) - sp.cos(x) * sp.sin(y))
    assert is_trig_zero(b * (sp.sin(x) ** 4 - sp.cos(x) ** 4 - sp.sin(x) ** 2 + sp.cos(x) ** 2))
    assert not is_trig_zero(sp.sin(x) * sp.cos(y))
    assert not is_trig_zero(sp.sin(x) ** 2 - sp.cos(x) ** 2)


def test_rcm_needs_an_rcm():
    with pytest.raises(ValueError, match=r"puma560 declares no remote centre of motion"):
        rcm_error(dhdyn.load("puma560"), np.zeros(6))
