"""Block kernels of the batch functions (dhdyn.codegen.c.block) against the scalar functions.

The compiled module is built with the flags of every ``dhdyn.compile`` (``-O2
-ffp-contract=off``, ``-march=native`` where the compiler takes it: the block loops are
vectorised there). A batch of 13 states runs three blocks of 4 and one state through the
scalar function; each state of it must equal the scalar function's result for that state.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen.c.block import BLOCK
from dhdyn.codegen.compiled import METHODS, compile_robot

DATA = Path(__file__).parents[1] / "data"
N_STATES = 13  # not a multiple of the block: blocks and the scalar remainder
BLOCK_RTOL = 1e-14
"""Brief's bound; with the build's flags the two paths give the same bits (checked too)."""

MODELS = {
    "puma560": "puma560",
    "tree": DATA / "tree-two-branches.toml",  # a tree: branches off link 1
    "modified-dh": DATA / "spatial-rpr-modified.toml",  # sin/cos of offset angles
    "coupled": DATA / "nonlinear-coupling.toml",  # asin of a coordinate inside sin and cos
}


def _states(robot, seed: int):
    rng = np.random.default_rng(seed)
    lower, upper = -np.ones(robot.dof), np.ones(robot.dof)
    for k, name in enumerate(robot.coordinates):
        lim = robot.model.limits.get(name)
        if lim is not None and lim.lower is not None:
            lower[k], upper[k] = lim.lower, lim.upper
    q = rng.uniform(lower, upper, (N_STATES, robot.dof))
    rest = (rng.uniform(-1.0, 1.0, (N_STATES, robot.dof)) for _ in range(2))
    return {"q": q, "qd": next(rest), "qdd": next(rest), "tau": None}


@pytest.mark.parametrize("key", list(MODELS))
def test_block_path_equals_the_scalar_path(key, tmp_path):
    robot = dhdyn.load(MODELS[key])
    fast = compile_robot(robot, cache=tmp_path)
    sources = (fast.build.path / "sources").glob("*.c")
    source = "".join(p.read_text() for p in sources if p.name != "module.c")
    assert N_STATES % BLOCK and N_STATES > 2 * BLOCK
    values = _states(robot, seed=21)
    values["tau"] = fast.inverse_dynamics(values["q"], values["qd"], values["qdd"]) + 0.1
    for name, args in METHODS:
        kernel = "inverse_dynamics" if name == "forward_dynamics" else name  # and B's
        assert f"_{kernel}_block(" in source, f"{key}: no block kernel for {name}"
        batch = getattr(fast._module, f"_batch_{name}")(*(values[a] for a in args))
        if name == "forward_dynamics":
            batch, bad = batch
            assert bad == -1, key
        single = np.array(
            [getattr(fast, name)(*(values[a][k] for a in args)) for k in range(N_STATES)]
        )
        assert batch.shape == single.shape, name
        scale = np.max(np.abs(single))
        np.testing.assert_allclose(
            batch, single, rtol=BLOCK_RTOL, atol=BLOCK_RTOL * scale, err_msg=f"{key} {name}"
        )
        np.testing.assert_array_equal(batch, single, err_msg=f"{key} {name}")


def test_a_singular_state_inside_a_block_is_named(tmp_path):
    """planar-2r with all mass at the tip of link 2: B is singular exactly when q2 = 0. The
    first singular state, inside the third block, is the one named."""
    robot = dhdyn.load("planar-2r", constants={"m1": 0.0, "I2zz": 0.0})
    fast = compile_robot(robot, cache=tmp_path)
    q = np.random.default_rng(22).uniform(0.3, 1.0, (N_STATES, 2))
    first = 2 * BLOCK + 1
    q[[first, first + 2], 1] = 0.0
    zero = np.zeros_like(q)
    _, bad = fast._module._batch_forward_dynamics(q, zero, zero)
    assert bad == first
    with pytest.raises(dhdyn.DhdynError, match=rf"batch index {first}\)"):
        fast.forward_dynamics(q, zero, zero)


def test_large_functions_batch_through_the_scalar_function(monkeypatch):
    """Above BLOCK_MAX_STATEMENTS a function gets no block kernel; its batch loops the scalar one,
    and forward dynamics then solves state by state too."""
    from dhdyn.codegen import c as c_backend
    from dhdyn.codegen.c import block

    cmodel = dhdyn.codegen.collect(dhdyn.load("polar"))
    monkeypatch.setattr(block, "BLOCK_MAX_STATEMENTS", 0)
    source = c_backend.render(cmodel)["polar.c"]
    assert "_block(" not in source
    assert "polar_inverse_dynamics(p, q + k * polar_DOF" in source
