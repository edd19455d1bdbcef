"""The Python side of a compiled model: :class:`CompiledRobot`, its method tables, its batches.

A :class:`CompiledRobot` wraps the extension module that :func:`dhdyn.codegen.compiled.
compile_robot` built: a single state goes straight to C (into ``out=`` where it is given and the
C can write it); a batch (N, dof), or an ``out`` to explain, is validated here and computed in
one C call, split over threads from :data:`PARALLEL_MIN_STATES` states on. The
tables of the methods (:data:`METHODS`, :data:`OPTIONAL_METHODS`) are the order of the
extension's fallback table. :mod:`dhdyn.codegen.compiled` re-exports these names.
"""

from __future__ import annotations

import concurrent.futures
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dhdyn.codegen.compiled_units import available_cores
from dhdyn.dynamics.catalogue import CATALOGUE, ENTRIES
from dhdyn.errors import DhdynError
from dhdyn.lazy import lazy_module
from dhdyn.states import check_batch as _check_batch
from dhdyn.states import check_states

# start-up: the C generator's block kernels (and sympy's printers), for threaded batches only
block = lazy_module("dhdyn.codegen.c.block")

# (method, its state arguments), in the order of the extension's fallback table
METHODS = tuple((e.name, e.inputs) for e in CATALOGUE if not e.optional)

# Methods built on request (dhdyn.compile(robot, functions=...)), after METHODS in the fallbacks:
# the regressor, d tau / dq and d tau / dqd (docs/derivatives.md), rnea_derivatives, the
# three of inverse_dynamics_derivatives stacked from one pass (added to a build with both),
# and forward_dynamics_derivatives, composed from it (added to a build with rnea_derivatives)
OPTIONAL_METHODS = {e.name: e.inputs for e in CATALOGUE if e.optional}


@dataclass(frozen=True)
class BuildInfo:
    """Where a compiled model came from: its cache entry and whether this call built it."""

    path: Path
    key: str
    built: bool
    seconds: float


PARALLEL_MIN_STATES = 8192
"""Batches at least this large are split over the cores (the C batch releases the GIL). A
split costs about 120 us here (handing a slice to a pool thread and waking it); puma560's
batched inverse dynamics (0.045 us per state) gains from 8000 states on, its Coriolis matrix
from 4000."""

_POOLS: dict[int, concurrent.futures.ThreadPoolExecutor] = {}


def batch_threads() -> int:
    """Threads a large batch is split over: ``$DHDYN_THREADS``, else the cores available."""
    text = os.environ.get("DHDYN_THREADS", "").strip()
    if text:
        try:
            threads = int(text)
        except ValueError:
            raise ValueError(f"DHDYN_THREADS must be a whole number, not {text!r}") from None
        if threads < 1:
            raise ValueError(f"DHDYN_THREADS must be at least 1, not {threads}")
        return threads
    return available_cores()


def _run_batch(batch, arrays: list[np.ndarray], returns_index: bool, out=None):
    """One C batch call, or one per contiguous slice of rows on a thread pool.

    The generated functions are pure (no globals, no allocation), so slices can run at once;
    the extension releases the GIL while the C loop runs. Each slice is whole blocks of
    states for the block kernels (:mod:`dhdyn.codegen.c.block`). ``out``, when given, is the
    C-contiguous float64 array of the batch's output shape (N, ...) that the C writes.
    """
    n = arrays[0].shape[0]
    threads = min(batch_threads(), n // (PARALLEL_MIN_STATES // 2) or 1)  # >= 4096 each
    if n < PARALLEL_MIN_STATES or threads < 2:
        return batch(*arrays) if out is None else batch(*arrays, out)
    pool = _POOLS.get(threads)
    if pool is None:  # the calling thread runs the first slice itself
        pool = _POOLS[threads] = concurrent.futures.ThreadPoolExecutor(max_workers=threads - 1)
    # whole blocks of states per thread (PREFIX_BLOCK): only the last slice has a remainder
    blocks = -(-n // block.BLOCK)
    bounds = np.minimum(np.linspace(0, blocks, threads + 1).astype(int) * block.BLOCK, n)
    slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    # the threads write their slices of one output array (the C takes it after the inputs)
    if out is None:
        empty = batch(*(a[:0] for a in arrays))
        out = np.empty((n, *(empty[0] if returns_index else empty).shape[1:]))

    def run(sl):
        return batch(*(a[sl] for a in arrays), out[sl])

    others = [pool.submit(run, sl) for sl in slices[1:]]
    results = [run(slices[0]), *(f.result() for f in others)]
    if any(r is None for r in results):  # NaN or inf in a slice
        return None
    if not returns_index:
        return out
    bad = next((sl.start + r[1] for sl, r in zip(slices, results, strict=True) if r[1] >= 0), -1)
    return out, bad


def _out_problem(out, shape: tuple[int, ...], inputs: dict) -> str | None:
    """What keeps ``out`` from being written as a result of ``shape`` (``"an array of shape
    (6,), dtype float32"``), or None: the C writes an ndarray of native float64, C-contiguous,
    aligned and writeable, sharing no memory with an input (``inputs``: name -> the value
    given)."""
    if not isinstance(out, np.ndarray):
        return f"an object of type {type(out).__name__}"
    flaws = [
        text
        for text, flaw in (
            ("not C-contiguous", not out.flags.c_contiguous),
            ("not aligned", not out.flags.aligned),
            ("read-only", not out.flags.writeable),
        )
        if flaw
    ]
    shared = [a for a, v in inputs.items() if np.may_share_memory(out, v)]
    if shared:
        flaws.append(f"sharing memory with {', '.join(shared)}")
    if out.shape == shape and out.dtype == np.float64 and not flaws:
        return None
    return ", ".join([f"an array of shape {out.shape}", f"dtype {out.dtype}", *flaws])


def _checked_out(out, name: str, model: str, shape: tuple[int, ...], parts: int, inputs: dict):
    """``out`` of one call, checked: an array of ``shape``, or for a method of ``parts`` > 1
    outputs a tuple of that many (from a tuple or list). Raises ValueError naming the method,
    the shape it writes and what ``out`` is."""
    need = f"a C-contiguous, aligned, writeable float64 ndarray of shape {shape}"
    if parts == 1:
        problem = _out_problem(out, shape, inputs)
        if problem is not None:
            raise ValueError(
                f"{model}: out of the compiled {name} must be {need} sharing no memory with "
                f"the inputs; got {problem}"
            )
        return out
    if not isinstance(out, (tuple, list)) or len(out) != parts:
        got = f"an object of type {type(out).__name__}"
        if isinstance(out, (tuple, list)):
            got = f"a {type(out).__name__} of {len(out)}"
        raise ValueError(
            f"{model}: out of the compiled {name} must be a tuple of {parts} arrays, each {need}; "
            f"got {got}"
        )
    for k, part in enumerate(out):
        others = {f"out[{j}]": o for j, o in enumerate(out[:k])}
        problem = _out_problem(part, shape, {**inputs, **others})
        if problem is not None:
            raise ValueError(
                f"{model}: out[{k}] of the compiled {name} must be {need} sharing no memory with "
                f"the inputs or the other outputs; got {problem}"
            )
    return tuple(out)


def _fallback(module, name: str, args: tuple[str, ...], dof: int, model: str, p: int):
    """The validating path of one method: any input the C fast path does not take."""
    batch = getattr(module, f"_batch_{name}")
    entry = ENTRIES[name]
    numpy_only = entry.numpy_keyword
    state_shape = entry.sizes(dof, p)  # of one state's output, as the C batch writes it
    part_shape = (state_shape[0] // entry.parts, *state_shape[1:])  # each of a tuple's

    def method(*values, out=None, **named):
        if numpy_only is not None and numpy_only in named:
            raise ValueError(
                f"the compiled {name} has no '{numpy_only}' argument; "
                f"use the NumPy path (robot.{name}) for it"
            )
        if len(values) > len(args):
            raise TypeError(f"{name}() takes {len(args)} arguments ({', '.join(args)})")
        bound = dict(zip(args, values, strict=False))
        for key, value in named.items():
            if key not in args or key in bound:
                raise TypeError(f"{name}() got an unexpected or repeated argument '{key}'")
            bound[key] = value
        missing = [a for a in args if a not in bound]
        if missing:
            raise TypeError(f"{name}() missing argument(s): {', '.join(missing)}")
        # NaN and inf: found by the C batch, without the GIL (None), then named here
        checked = {a: check_states(a, bound[a], dof, finite=False) for a in args}
        sizes = {a.shape[0] for a, b in checked.values() if b}
        if len(sizes) == 1 and all(b for _, b in checked.values()):  # nothing to broadcast
            arrays, batched = [a for a, _ in checked.values()], True
        elif sizes:
            arrays, batched = _check_batch(checked)
        else:  # single states: nothing to broadcast
            arrays, batched = [a for a, _ in checked.values()], False
        # the C side reads aligned, C-contiguous native doubles: copy anything else
        arrays = [np.require(a, np.float64, ("C_CONTIGUOUS", "ALIGNED")) for a in arrays]
        n = len(arrays[0])
        target = given = None
        if out is not None:
            shape = part_shape
            if batched:
                rows = (n * part_shape[0], *part_shape[1:]) if entry.batch_rows else None
                shape = rows or (n, *part_shape)
            given = _checked_out(out, name, model, shape, entry.parts, bound)
            if entry.parts == 1:  # the C writes the caller's array: (n, ...) of its memory
                target = given.reshape(n, *state_shape)
        out = _run_batch(batch, arrays, entry.cholesky, target)
        if out is None:
            for a in args:
                check_states(a, bound[a], dof)
            raise DhdynError(f"the compiled {name} found NaN or inf that the checks did not")
        if entry.cholesky:  # (output, the first state whose B is not positive definite)
            out, bad = out
            if bad >= 0:
                where = f" (batch index {bad})" if batched else ""
                raise DhdynError(
                    f"{model}: the mass matrix is not positive definite at this state{where}"
                )
        if given is not None and entry.parts == 1:
            return given
        if entry.batch_rows and batched:  # (N, dof, p) -> (N * dof, p), state by state
            out = out.reshape(-1, out.shape[-1])
        if entry.parts > 1:  # (N, 3 dof, dof) -> its three (N, dof, dof)
            parts = out.reshape(len(out), entry.parts, dof, dof)
            parts = tuple(parts[:, k] if batched else parts[0, k] for k in range(entry.parts))
            if given is None:
                return parts
            for dest, part in zip(given, parts, strict=True):
                np.copyto(dest, part)
            return given  # the tuple given (tuple() of a tuple is itself), or one of a list
        return out if batched else out[0]

    method.__name__ = name
    return method


class CompiledRobot:
    """The numeric methods of a :class:`~dhdyn.Robot`, computed by generated, compiled C.

    Made by :func:`dhdyn.compile`. The constants and gravity are those of the robot when it was
    compiled. Each method takes one state (arrays of shape (dof,)) or a batch (N, dof), like the
    robot's own:

    - ``inverse_dynamics(q, qd, qdd)`` -> tau, (dof,) or (N, dof)
    - ``mass_matrix(q)`` -> B, (dof, dof) or (N, dof, dof)
    - ``coriolis_matrix(q, qd)`` -> C, (dof, dof) or (N, dof, dof)
    - ``velocity_torques(q, qd)`` -> phi = C qd, (dof,) or (N, dof)
    - ``gravity_torques(q)`` -> g, (dof,) or (N, dof)
    - ``forward_dynamics(q, qd, tau)`` -> qdd, (dof,) or (N, dof)
    - ``forward_kinematics(q)`` -> pose of the last frame, (4, 4) or (N, 4, 4)
    - ``jacobian(q)`` -> [v; w] of the last frame, (6, dof) or (N, 6, dof)
    - ``regressor(q, qd, qdd)`` -> Y, (dof, p) or (N * dof, p), when compiled with
      ``functions=("regressor",)``
    - ``dtau_dq(q, qd, qdd)``, ``dtau_dqd(q, qd, qdd)`` -> (dof, dof) or (N, dof, dof),
      ``rnea_derivatives(q, qd, qdd)`` -> (dtau_dq, dtau_dqd, B) from one pass, and
      ``inverse_dynamics_derivatives(q, qd, qdd)`` (the same), when compiled with
      ``functions=("dtau_dq", "dtau_dqd")`` (docs/derivatives.md)
    - ``forward_dynamics_derivatives(q, qd, tau)`` -> (dqdd_dq, dqdd_dqd, dqdd_dtau = B^-1),
      each (dof, dof) or (N, dof, dof), at qdd = forward_dynamics(q, qd, tau): one forward
      dynamics, one ``rnea_derivatives`` pass at its qdd and solves with the one Cholesky
      factor of B, in one C call; in every build with ``rnea_derivatives``

    Every method takes the keyword ``out=``, as NumPy's functions do: an ndarray of exactly the
    result's shape (one state's or the batch's, the regressor's (N * dof, p)), float64,
    C-contiguous, aligned and writeable, sharing no memory with an input; the method writes
    the result there and returns ``out`` itself. The three-output methods take a tuple (or
    list) of three such arrays and return them as a tuple (the one given, if a tuple). A
    single state then costs no allocation at all (puma560's ``rnea_derivatives`` per call:
    1.23 us against 1.49 us allocating). Any other ``out`` is a ValueError naming the method,
    the shape it writes and what ``out`` is. Where the mass matrix is not positive definite
    (forward dynamics and its derivatives) the error is raised as without ``out``, which may
    then have been partly written.

    Attributes
    ----------
    robot : Robot
    build : BuildInfo
        The cache entry and whether this call compiled it.
    """

    def __init__(self, robot, module, build: BuildInfo, functions=()):
        self.robot = robot
        self.build = build
        self._module = module
        methods = METHODS + tuple((f, OPTIONAL_METHODS[f]) for f in functions)
        p = len(robot.parameters) if "regressor" in functions else 0  # the regressor's columns
        module._set_fallbacks(
            tuple(_fallback(module, n, a, robot.dof, robot.name, p) for n, a in methods)
        )
        # the extension's functions themselves: one state costs a single C call
        for name, _ in methods:
            setattr(self, name, getattr(module, name))
        if "rnea_derivatives" in functions:
            # the same C function, not a method that calls it: 0.2 us of a 1.5 us call
            self.inverse_dynamics_derivatives = module.rnea_derivatives

    @property
    def name(self) -> str:
        return self.robot.name

    @property
    def dof(self) -> int:
        return self.robot.dof

    @property
    def coordinates(self) -> tuple[str, ...]:
        return self.robot.coordinates

    def params(self) -> dict:
        """The constants and gravity compiled in, as the C side sees them."""
        return self._module.params()

    def inverse_dynamics_derivatives(self, q, qd, qdd, *, out=None):
        """(d tau / dq, d tau / dqd, d tau / dqdd = B), as ``robot.inverse_dynamics_derivatives``
        (sign Coulomb friction), each (dof, dof) or (N, dof, dof); needs a build with
        ``functions=("dtau_dq", "dtau_dqd")`` (or ``("rnea_derivatives",)``): one C call of
        ``rnea_derivatives``, the three from one pass (views of one array), or written into
        ``out``, a tuple of three arrays."""
        stacked = getattr(self, "rnea_derivatives", None)
        if stacked is None:
            raise ValueError(
                f"{self.name}: compiled without derivatives; "
                'dhdyn.compile(robot, functions=("dtau_dq", "dtau_dqd"))'
            )
        return stacked(q, qd, qdd) if out is None else stacked(q, qd, qdd, out=out)

    def __repr__(self) -> str:
        return f"<CompiledRobot '{self.name}': {self.dof} coordinates, cache {self.build.path}>"
