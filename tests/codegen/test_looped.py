"""The single call of ``rnea_derivatives`` in loops (dhdyn.codegen.c.looped), where the
straight-line body would be long: the same derivatives as the NumPy dual-number path
(tests/dynamics/test_derivatives.py checks it against finite differences and Pinocchio) and
as the straight-line block kernels of the same build's batches, on chains of every kind of
row it takes (standard and modified DH, revolute and prismatic rows, offsets), and the
looped ``forward_dynamics_derivatives`` (B, the bias and d tau / dqd from the recursion at
qdd = 0, d tau / dq after the solve for qdd) as well. The thresholds are lowered to 0 for
the shipped arms; by default the 12-joint random chain of the benchmarks runs both in loops,
the panda its forward dynamics' derivatives alone."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.models import robot_file, robot_from_dict, with_random_inertials

import dhdyn
from dhdyn.codegen import c as c_backend
from dhdyn.codegen import collect
from dhdyn.codegen.compiled import compile_robot

FUNCTIONS = ("rnea_derivatives",)
TOL = 1e-10  # against the NumPy path, relative to the largest entry
ROUNDING = 1e-12  # against the block kernels: the same sums in another order


def _robot(name, rng):
    if name == "panda (random inertials)":
        return robot_from_dict(with_random_inertials(robot_file("panda"), rng))
    return dhdyn.load(name)


def _close(got, want, tol, what):
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=0, atol=tol * scale, err_msg=what)


def _looped_calls(robot) -> tuple[bool, bool]:
    """Whether the single calls of rnea_derivatives and of forward_dynamics_derivatives in
    ``robot``'s generated C run the recorded steps."""
    cmodel = collect(robot, "numeric", functions=(*dhdyn.codegen.EXPRESSION_FUNCTIONS, *FUNCTIONS))
    text = c_backend.render(cmodel)[f"{cmodel.prefix}.c"]
    out = []
    for name, ret in (("rnea_derivatives", "void"), ("forward_dynamics_derivatives", "int")):
        start = text.index(f"{ret} {cmodel.prefix}_{name}(const")
        out.append("_rnea_derivatives_row0(K[0]" in text[start : text.index("\n}\n", start)])
    return tuple(out)


@pytest.mark.parametrize("name", ["puma560", "stanford", "polar", "panda (random inertials)"])
def test_the_looped_call_equals_the_numpy_path_and_the_block_kernels(
    name, tmp_path, rng, monkeypatch
):
    """puma560: standard DH with offsets; stanford and polar: a prismatic row among
    revolute ones (two kinds of row step); the panda with random inertias: modified DH."""
    monkeypatch.setattr(c_backend, "LOOPED_OPERATIONS", 0)
    monkeypatch.setattr(c_backend, "LOOPED_FDD_OPERATIONS", 0)
    robot = _robot(name, rng)
    assert _looped_calls(robot) == (True, True)
    fast = compile_robot(robot, cache=tmp_path, functions=FUNCTIONS)
    n = 9  # two blocks of the SIMD width and a remainder
    q, qd, qdd = rng.uniform(-1.5, 1.5, size=(3, n, robot.dof))
    singles = _check_calls(
        fast.rnea_derivatives, (q, qd, qdd), robot.inverse_dynamics_derivatives(q, qd, qdd),
        (f"{name} dtau/dq", f"{name} dtau/dqd", f"{name} B"), ROUNDING,
    )  # fmt: skip
    for _, _, B in singles:
        assert np.array_equal(B, B.T), "B is symmetric to the last bit"
    tau = robot.inverse_dynamics(q, qd, qdd)
    want = robot.forward_dynamics_derivatives(q, qd, tau)
    _check_calls(
        fast.forward_dynamics_derivatives, (q, qd, tau), want,
        (f"{name} dqdd/dq", f"{name} dqdd/dqd", f"{name} B^-1"), 1e-11,
    )  # fmt: skip


def _check_calls(call, states, want, what, rounding):
    """Each single call of ``call`` (a three-part method) against the NumPy path's ``want``
    (to TOL) and against the batch of all the ``states`` (to ``rounding``); the single calls'
    results."""
    batch = call(*states)
    singles = []
    for k in range(len(states[0])):
        single = call(*(s[k] for s in states))
        for part, label in enumerate(what):
            _close(single[part], want[part][k], TOL, f"{label} against NumPy")
            _close(single[part], batch[part][k], rounding, f"{label} against the batch")
        singles.append(single)
    return singles


def test_the_default_thresholds(tmp_path):
    """The 12-joint random chain's straight line has 12,774 operations (benchmarks/
    DERIVATIVES.md), the panda's 5,382, puma560's 3,682: both calls in loops for the chain,
    the forward dynamics' alone for the panda (its Pinocchio check,
    tests/codegen/test_derivative_codegen.py, is then of the looped one), none for puma560."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    try:
        from chains import random_chain
    finally:
        sys.path.pop(0)
    assert _looped_calls(random_chain(12, seed=12, folder=tmp_path)) == (True, True)
    assert _looped_calls(dhdyn.load("panda")) == (False, True)
    assert _looped_calls(dhdyn.load("puma560")) == (False, False)


def test_a_looped_source_is_cut_into_units(monkeypatch):
    """The steps' definitions (``static PREFIX_NOINLINE void``) are functions the build's
    split into translation units reads (dhdyn.codegen.compiled_units): a looped source is cut
    into units that define each once, not compiled whole on one core."""
    from dhdyn.codegen import compiled_units

    robot = dhdyn.load("panda")  # its forward dynamics' derivatives run in loops
    cmodel = collect(robot, "numeric", functions=(*dhdyn.codegen.EXPRESSION_FUNCTIONS, *FUNCTIONS))
    text = c_backend.render(cmodel)["panda.c"]
    assert "static panda_NOINLINE void panda_rnea_derivatives_row0(" in text
    monkeypatch.setattr(compiled_units, "SPLIT_BYTES", 0)  # the panda's file is short
    units = compiled_units.split_source(text, 2)
    assert len(units) == 2
    for step in ("row0", "joint", "column0", "column1", "accelerate"):
        name = f"panda_rnea_derivatives_{step}("
        starts = [line for u in units for line in u.split("\n") if name in line and "{" not in line]
        definitions = [line for line in starts if not line.endswith(";")]
        assert len(definitions) == 1, (step, starts)
