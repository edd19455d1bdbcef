"""``out=`` on the compiled methods: the allocating call's numbers, written where they are told.

Every method of a compiled build takes ``out=`` (an array; a tuple of three for the three-output
methods) and returns it; a single state is written by the C fast path itself, anything else
through the fallback and the C batches. The allocating calls are checked against the NumPy path
in test_compiled.py and test_derivative_codegen.py; here ``out=`` must give the same bits.
"""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import compiled_robot
from dhdyn.codegen.compiled import compile_robot
from dhdyn.dynamics.catalogue import ENTRIES

FUNCTIONS = ("regressor", "dtau_dq", "dtau_dqd")  # with them: every optional method
N_BATCH = 7
# every method of a build with FUNCTIONS: the catalogue's and the derivatives' other name
METHODS = (*ENTRIES, "inverse_dynamics_derivatives")
THREE = ("rnea_derivatives", "inverse_dynamics_derivatives", "forward_dynamics_derivatives")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("dhdyn-cache")


@pytest.fixture(scope="module")
def puma(cache):
    return compile_robot(dhdyn.load("puma560"), cache=cache, functions=FUNCTIONS)


@pytest.fixture(scope="module")
def psm(cache):
    """Drives and a coupling matrix (the parallelogram): more joints than coordinates."""
    return compile_robot(dhdyn.load("dvrk-psm"), cache=cache, functions=FUNCTIONS)


def inputs(fast, name, rng, n=None):
    shape = (fast.dof,) if n is None else (n, fast.dof)
    entry = ENTRIES.get(name, ENTRIES["rnea_derivatives"])
    return [rng.uniform(-1.0, 1.0, shape) for _ in entry.inputs]


def nan_like(result):
    """Arrays of the result's shapes filled with NaN: an entry left unwritten shows."""
    if isinstance(result, tuple):
        return tuple(np.full(r.shape, np.nan) for r in result)
    return np.full(result.shape, np.nan)


def assert_same(got, expected):
    if isinstance(expected, tuple):
        assert isinstance(got, tuple) and len(got) == len(expected)
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_array_equal(g, e)
    else:
        np.testing.assert_array_equal(got, expected)


def test_the_methods_tested_are_those_of_the_build(puma):
    built = [n for n, _ in compiled_robot.METHODS] + list(compiled_robot.OPTIONAL_METHODS)
    assert set(METHODS) == {*built, "inverse_dynamics_derivatives"}
    assert all(callable(getattr(puma, n)) for n in METHODS)
    assert puma.mass_matrix.__doc__.startswith("mass_matrix(q, *, out=None) -> B")


@pytest.mark.parametrize("n", [None, N_BATCH], ids=["single", "batch"])
@pytest.mark.parametrize("name", METHODS)
def test_out_is_the_allocating_call(puma, name, n, rng):
    method = getattr(puma, name)
    args = inputs(puma, name, rng, n)
    expected = method(*args)
    out = nan_like(expected)
    assert method(*args, out=out) is out  # the object given, the tuple too
    assert_same(out, expected)
    if n is None:  # lists of floats: the C fast path's too; keywords: the fallback's
        again = nan_like(expected)
        assert method(*(list(a) for a in args), out=again) is again
        assert_same(again, expected)
        named = nan_like(expected)
        entry = ENTRIES.get(name, ENTRIES["rnea_derivatives"])
        assert method(**dict(zip(entry.inputs, args, strict=True)), out=named) is named
        assert_same(named, expected)


@pytest.mark.parametrize("name", ["inverse_dynamics", "mass_matrix", "jacobian", *THREE])
def test_out_on_a_model_with_drives_and_coupling(psm, name, rng):
    method = getattr(psm, name)
    for n in (None, N_BATCH):
        args = inputs(psm, name, rng, n)
        expected = method(*args)
        out = nan_like(expected)
        assert method(*args, out=out) is out
        assert_same(out, expected)


def test_the_regressor_batch_writes_its_stacked_rows(puma, rng):
    args = inputs(puma, "regressor", rng, N_BATCH)
    out = np.empty((N_BATCH * puma.dof, len(puma.robot.parameters)))
    assert puma.regressor(*args, out=out) is out
    np.testing.assert_array_equal(out, puma.regressor(*args))


@pytest.mark.parametrize("name", THREE)
def test_three_outputs_from_a_list_one_array_or_the_views_a_call_returned(puma, name, rng):
    method = getattr(puma, name)
    args = inputs(puma, name, rng)
    expected = method(*args)
    given = list(nan_like(expected))
    got = method(*args, out=given)  # a list: a tuple of the same arrays
    assert isinstance(got, tuple) and all(g is a for g, a in zip(got, given, strict=True))
    assert_same(got, expected)
    whole = np.full((3, puma.dof, puma.dof), np.nan)  # three blocks of one array, in order
    parts = tuple(whole)
    assert method(*args, out=parts) is parts
    assert_same(parts, expected)
    reused = method(*inputs(puma, name, rng))  # the views of one array a call returned
    assert method(*args, out=reused) is reused
    assert_same(reused, expected)
    backwards = tuple(whole[::-1])  # one array, the blocks in the other order
    assert method(*args, out=backwards) is backwards
    assert_same(backwards, expected)


def test_a_single_state_with_out_never_reaches_python(puma, cache, rng):
    """The fast path writes out itself: with the fallbacks replaced by a refusal, the calls
    that the C takes still work."""

    def refuse(*args, **kwargs):
        raise AssertionError("the fallback was called")

    puma._module._set_fallbacks((refuse,) * len(ENTRIES))  # one per compiled function
    try:
        for name in METHODS:
            method = getattr(puma, name)
            args = inputs(puma, name, rng)
            expected = method(*args)  # the allocating single state: C alone too
            out = nan_like(expected)
            assert method(*args, out=out) is out
            assert_same(out, expected)
        with pytest.raises(AssertionError, match="fallback was called"):
            puma.inverse_dynamics(*inputs(puma, "inverse_dynamics", rng), out=np.empty(5))
    finally:  # the same module (loaded once per process), its fallbacks set again
        compile_robot(puma.robot, cache=cache, functions=FUNCTIONS)
    with pytest.raises(ValueError, match="out of the compiled inverse_dynamics"):
        puma.inverse_dynamics(*inputs(puma, "inverse_dynamics", rng), out=np.empty(5))


def unaligned(shape):
    """A writeable float64 array one byte off its allocation's alignment."""
    raw = np.zeros(int(np.prod(shape)) * 8 + 1, np.uint8)
    out = raw[1:].view(np.float64).reshape(shape)
    assert not out.flags.aligned
    return out


def read_only(shape):
    out = np.empty(shape)
    out.flags.writeable = False
    return out


NEED = r"a C-contiguous, aligned, writeable float64 ndarray of shape "


@pytest.mark.parametrize(
    ("make", "got"),
    [
        (lambda dof: np.empty(dof - 1), r"got an array of shape \(5,\), dtype float64$"),
        (lambda dof: np.empty((1, dof)), r"got an array of shape \(1, 6\)"),
        (lambda dof: np.empty(dof, np.float32), r"got an array of shape \(6,\), dtype float32$"),
        (lambda dof: np.empty(dof, ">f8"), r"dtype >f8$"),
        (lambda dof: np.empty(2 * dof)[::2], r"dtype float64, not C-contiguous$"),
        (unaligned, r"dtype float64, not aligned$"),
        (read_only, r"dtype float64, read-only$"),
        (lambda dof: [0.0] * dof, r"got an object of type list$"),
    ],
)
def test_an_out_the_c_cannot_write_is_named(puma, make, got, rng):
    args = inputs(puma, "inverse_dynamics", rng)
    match = rf"puma560: out of the compiled inverse_dynamics must be {NEED}\(6,\).*{got}"
    with pytest.raises(ValueError, match=match):
        puma.inverse_dynamics(*args, out=make(puma.dof))


class Tagged(np.ndarray):
    """A subclass of ndarray: the fallback writes it (the C fast path takes exact arrays)."""


def test_a_subclass_of_ndarray_is_written_through_the_fallback(puma, rng):
    args = inputs(puma, "inverse_dynamics", rng)
    out = np.full(puma.dof, np.nan).view(Tagged)
    assert puma.inverse_dynamics(*args, out=out) is out
    np.testing.assert_array_equal(out, puma.inverse_dynamics(*args))


def test_an_out_of_the_wrong_shape_for_a_batch_or_its_layout(puma, rng):
    args = inputs(puma, "mass_matrix", rng, N_BATCH)
    with pytest.raises(ValueError, match=rf"mass_matrix must be {NEED}\(7, 6, 6\).*\(6, 6\)"):
        puma.mass_matrix(*args, out=np.empty((6, 6)))
    with pytest.raises(ValueError, match=r"not C-contiguous"):  # Fortran order
        puma.mass_matrix(args[0][0], out=np.empty((6, 6), order="F"))
    p = len(puma.robot.parameters)
    batch = inputs(puma, "regressor", rng, N_BATCH)
    with pytest.raises(ValueError, match=rf"regressor must be {NEED}\(42, {p}\).*\(7, 6, {p}\)"):
        puma.regressor(*batch, out=np.empty((N_BATCH, 6, p)))


def test_an_out_over_an_input_is_refused(puma, rng):
    q, qd, qdd = inputs(puma, "inverse_dynamics", rng)
    with pytest.raises(ValueError, match=r"inverse_dynamics.*sharing memory with qd$"):
        puma.inverse_dynamics(q, qd, qdd, out=qd)
    both = np.concatenate([q, q])  # out over half of q: a pointer range, not the same array
    with pytest.raises(ValueError, match=r"sharing memory with q$"):
        puma.inverse_dynamics(both[3:9], qd, qdd, out=both[:6])
    beside = np.concatenate([q, q])  # side by side in one buffer: no overlap, written
    got = puma.inverse_dynamics(beside[:6], qd, qdd, out=beside[6:])
    np.testing.assert_array_equal(got, puma.inverse_dynamics(q, qd, qdd))
    Q = rng.uniform(-1.0, 1.0, (N_BATCH, puma.dof))
    with pytest.raises(ValueError, match=r"velocity_torques.*sharing memory with q$"):
        puma.velocity_torques(Q, Q * 2, out=Q)
    parts = tuple(np.empty((6, 6)) for _ in range(3))
    inside = np.empty((6, 6))
    with pytest.raises(ValueError, match=r"out\[2\] of the compiled rnea_derivatives.*qdd$"):
        puma.rnea_derivatives(q, qd, inside[1], out=(*parts[:2], inside))


@pytest.mark.parametrize("name", THREE)
def test_three_outputs_refusals(puma, name, rng):
    method = getattr(puma, name)
    args = inputs(puma, name, rng)
    a, b, c = (np.empty((6, 6)) for _ in range(3))
    tuple_of = rf"out of the compiled {name.replace('inverse_dynamics', 'rnea')}"
    for out, got in [
        ((a, b), "got a tuple of 2"),
        ([a, b, c, a], "got a list of 4"),
        (np.empty((3, 6, 6)), "got an object of type ndarray"),
    ]:
        with pytest.raises(ValueError, match=rf"{tuple_of} must be a tuple of 3 arrays.*{got}$"):
            method(*args, out=out)
    with pytest.raises(ValueError, match=r"out\[1\] .*shape \(6, 6\).*shape \(6, 5\)"):
        method(*args, out=(a, np.empty((6, 5)), c))
    with pytest.raises(ValueError, match=r"out\[2\] .*read-only"):
        method(*args, out=(a, b, read_only((6, 6))))
    with pytest.raises(ValueError, match=r"out\[2\] .*sharing memory with out\[0\]$"):
        method(*args, out=(a, b, a))
    batch = inputs(puma, name, rng, N_BATCH)
    with pytest.raises(ValueError, match=r"out\[0\] .*shape \(7, 6, 6\).*shape \(6, 6\)"):
        method(*batch, out=(a, b, c))


def test_the_numpy_only_keywords_are_still_refused(puma, rng):
    args = inputs(puma, "inverse_dynamics", rng)
    with pytest.raises(ValueError, match="compiled inverse_dynamics has no 'base' argument"):
        puma.inverse_dynamics(*args, base=dhdyn.BaseMotion(), out=np.empty(puma.dof))
    with pytest.raises(ValueError, match="compiled jacobian has no 'frame' argument"):
        puma.jacobian(args[0], frame=0, out=np.empty((6, puma.dof)))


def test_out_none_allocates(puma, rng):
    args = inputs(puma, "rnea_derivatives", rng)
    assert_same(puma.rnea_derivatives(*args, out=None), puma.rnea_derivatives(*args))
    np.testing.assert_array_equal(puma.mass_matrix(args[0], out=None), puma.mass_matrix(args[0]))


@pytest.mark.parametrize("n", [None, N_BATCH], ids=["single", "batch"])
@pytest.mark.parametrize("name", ["inverse_dynamics", "regressor", *THREE])
def test_nan_with_out_is_named(puma, name, n, rng):
    method = getattr(puma, name)
    args = inputs(puma, name, rng, n)
    out = nan_like(method(*args))
    args[1][..., 2] = np.nan
    second = ENTRIES.get(name, ENTRIES["rnea_derivatives"]).inputs[1]
    with pytest.raises(ValueError, match=rf"{second} contains NaN or inf"):
        method(*args, out=out)


@pytest.mark.parametrize("name", ["inverse_dynamics", "regressor", *THREE])
def test_a_batch_split_over_threads_writes_out(monkeypatch, puma, name, rng):
    """Slices on a thread pool (PARALLEL_MIN_STATES made small), each writing its rows of
    out: the serial call's numbers."""
    method = getattr(puma, name)
    n = 403  # 3 slices of whole blocks, the last with a remainder
    args = inputs(puma, name, rng, n)
    monkeypatch.setenv("DHDYN_THREADS", "1")
    serial = method(*args)
    monkeypatch.setattr(compiled_robot, "PARALLEL_MIN_STATES", 64)
    monkeypatch.setenv("DHDYN_THREADS", "3")
    out = nan_like(serial)
    assert method(*args, out=out) is out
    assert_same(out, serial)


def test_a_singular_mass_matrix_with_out_is_the_error_without(cache):
    """planar-2r with all mass at the tip of link 2: B is singular exactly when q2 = 0."""
    robot = dhdyn.load("planar-2r", constants={"m1": 0.0, "I2zz": 0.0})
    fast = compile_robot(robot, cache=cache, functions=FUNCTIONS)
    q, zero = np.array([0.4, 0.0]), np.zeros(2)
    with pytest.raises(dhdyn.DhdynError, match="not positive definite at this state$"):
        fast.forward_dynamics(q, zero, zero, out=np.empty(2))
    parts = tuple(np.empty((2, 2)) for _ in range(3))
    with pytest.raises(dhdyn.DhdynError, match="not positive definite at this state$"):
        fast.forward_dynamics_derivatives(q, zero, zero, out=parts)
    Q = np.array([[0.4, 0.5], [0.4, 0.0]])
    with pytest.raises(dhdyn.DhdynError, match=r"batch index 1\)"):
        fast.forward_dynamics(Q, 0 * Q, 0 * Q, out=np.empty((2, 2)))
    with pytest.raises(dhdyn.DhdynError, match=r"batch index 1\)"):
        parts = [np.empty((2, 2, 2)) for _ in range(3)]
        fast.forward_dynamics_derivatives(Q, 0 * Q, 0 * Q, out=parts)


def test_three_outputs_computed_on_the_heap(monkeypatch, tmp_path, rng):
    """A model of more than 36 coordinates computes the parts given out= on the heap, not
    the stack: built here with that bound at one double (-DDHDYN_PARTS_STACK=1)."""
    from dhdyn.codegen import compiled

    level = compiled.optimisation_level
    monkeypatch.setattr(
        compiled, "optimisation_level", lambda path: (*level(path), "-DDHDYN_PARTS_STACK=1")
    )
    fast = compile_robot(dhdyn.load("polar"), cache=tmp_path, functions=FUNCTIONS)
    for name in ("rnea_derivatives", "forward_dynamics_derivatives"):
        args = inputs(fast, name, rng)
        expected = getattr(fast, name)(*args)
        out = nan_like(expected)
        assert getattr(fast, name)(*args, out=out) is out
        assert_same(out, expected)
