"""Which path computes a robot's numbers: the one chooser of compiled or NumPy.

Every caller that can use generated code (a :class:`~dhdyn.Robot`'s dynamics methods,
:func:`dhdyn.simulate`, identification and excitation, the command line) asks :func:`choose`,
with one set of names and one default:

``"auto"`` (the default, or ``$DHDYN_BACKEND``)
    The compiled build of the robot when it can be had: the one in the cache, or a new one.
    A long computation (a simulation, an identification, a command) builds it at once; a
    robot's plain methods never wait for it: on first use they start a **background build**
    and answer on a fast path meanwhile (:mod:`dhdyn.codegen.scalar`, straight-line Python of
    the robot's own program, as soon as it is derived; NumPy before that). A build that fails,
    is refused (:mod:`dhdyn.codegen.cachefs`) or disagrees with NumPy is never used: the
    NumPy path answers and the reason is logged.
``"numpy"``
    The NumPy path, always.
``"compiled"``
    The compiled build, made now if needed; any failure raises :class:`~dhdyn.CompilerError`.

Before first use every build (compiled or straight-line Python) passes one spot check: its
results at seeded random states equal the NumPy path's within :data:`SPOT_CHECK_TOL`. What was
chosen, and why, is logged on the ``dhdyn`` logger (INFO for a build used, WARNING for a build
refused or failed) and kept in a :class:`Choice` (``robot.backend``).
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.dynamics import catalogue
from dhdyn.errors import CompilerError
from dhdyn.lazy import lazy_module
from dhdyn.text import escape_unicode

# start-up: the first dynamics call of every robot loads this module; these only where a
# compiled build (or the background build's straight-line Python) is looked for or used
compiled = lazy_module("dhdyn.codegen.compiled")  # start-up: the C build, its cache and loader
scalar = lazy_module("dhdyn.codegen.scalar")  # start-up: the straight-line Python's robot
# start-up: the NumPy derivatives, for the spot check of a build that has them
derivatives = lazy_module("dhdyn.dynamics.derivatives")

BACKENDS = ("auto", "numpy", "compiled")
"""The backend names, everywhere (``backend=`` arguments, ``--backend``, ``$DHDYN_BACKEND``)."""

DEFAULT = "auto"
"""The backend when none is given and ``$DHDYN_BACKEND`` is unset."""

SPOT_CHECK_TOL = 1e-8
"""Relative and absolute tolerance of the spot check of a build against the NumPy path."""

DYNAMICS = catalogue.names(single_state=True)
"""The methods a robot hands to a build (the rest stay on NumPy)."""

logger = logging.getLogger("dhdyn")


def backend_from(value: str | None = None) -> str:
    """``value``, else ``$DHDYN_BACKEND``, else :data:`DEFAULT`; checked against
    :data:`BACKENDS`.

    Raises
    ------
    ValueError
        For any other name (the message says where it came from).
    """
    where = "backend"
    if value is None:
        value, where = os.environ.get("DHDYN_BACKEND", ""), "DHDYN_BACKEND"
        value = value.strip().lower() or DEFAULT
    if value not in BACKENDS:
        raise ValueError(f"{where} must be one of {', '.join(BACKENDS)}, not {value!r}")
    return value


@dataclass
class Choice:
    """What computes a robot's dynamics and why.

    Attributes
    ----------
    name : {"compiled", "python", "numpy"}
        The path now in use: the compiled build, straight-line Python, or NumPy.
    reason : str
        Why (which build, where from; or why none).
    build : dhdyn.codegen.compiled.BuildInfo or None
        The cache entry of a compiled build.
    pending : bool
        Whether a background build is still running (``name`` may still change).
    """

    name: str
    reason: str
    build: object = None
    pending: bool = False
    _done: threading.Event | None = field(default=None, repr=False, compare=False)

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the background build (if any); True when none is running any more."""
        return True if self._done is None else self._done.wait(timeout)

    def __str__(self) -> str:
        return f"{self.name}: {self.reason}" + (" (a build is running)" if self.pending else "")


class InUse:
    """What one robot's plain methods compute with, as :func:`for_robot` chose it.

    The robot keeps it; a background build updates it in place when a build is ready.

    Attributes
    ----------
    fast : CompiledRobot, ScalarRobot or None
        The build its dynamics methods call (None: the NumPy path).
    choice : Choice
        What ``robot.backend`` answers.
    explicit : bool
        ``fast`` came from ``robot.compile``: a background build never replaces it (it may
        have more functions, the derivatives, than the background's default build).
    """

    __slots__ = ("choice", "explicit", "fast", "__weakref__")

    def __init__(self, fast=None, choice: Choice | None = None):
        self.choice = choice
        self.fast = fast
        self.explicit = False

    def use(self, fast, choice: Choice, explicit: bool = False) -> None:
        """Compute with ``fast`` from now on, for the reason ``choice`` gives (``explicit``:
        a build of ``robot.compile``)."""
        self.choice = choice  # the choice first: a reader of ``fast`` may look at it next
        self.fast = fast
        self.explicit = explicit


def spot_check(robot, fast, methods=DYNAMICS) -> str | None:
    """None when ``fast`` agrees with the NumPy path of ``robot`` at seeded random states (one
    state and a batch of two), else what differs. Methods ``fast`` lacks are skipped.

    ``methods`` are names of the catalogue (:mod:`dhdyn.dynamics.catalogue`) that compute
    what the robot's method of the same name does (not the derivatives, parts of
    ``inverse_dynamics_derivatives``: a ValueError)."""
    other = [m for m in methods if catalogue.ENTRIES[m].method != m]
    if other:
        raise ValueError(
            f"spot_check compares methods with the robot's of the same name, not {other}"
        )
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-1.0, 1.0, (2, robot.dof)) for _ in range(3))
    numpy_path = robot.numeric_dynamics
    try:
        tau = numpy_path.inverse_dynamics(q, qd, qdd)
        states = {"q": q, "qd": qd, "qdd": qdd, "tau": tau}
        for name in methods:
            method = getattr(fast, name, None)
            if method is None:
                continue
            entry = catalogue.ENTRIES[name]
            inputs = [states[a] for a in entry.inputs]
            if name == "forward_dynamics":  # the accelerations tau was made from
                want = qdd
            else:  # the NumPy path's own method (the regressor: the robot's)
                reference = getattr(numpy_path, entry.method, None) or getattr(robot, entry.method)
                want = reference(*inputs)
            got = np.asarray(method(*inputs))
            one = np.asarray(method(*(a[0] for a in inputs)))
            first = want[: robot.dof] if entry.batch_rows else want[0]
            if not (
                np.allclose(got, want, rtol=SPOT_CHECK_TOL, atol=SPOT_CHECK_TOL)
                and np.allclose(one, first, rtol=SPOT_CHECK_TOL, atol=SPOT_CHECK_TOL)
            ):
                return f"its {name} disagrees with the NumPy path"
    except (ValueError, ArithmeticError, TypeError) as exc:  # e.g. a singular mass matrix
        return f"its spot check failed ({type(exc).__name__}: {exc})"
    return None


DERIVATIVES = ("rnea_derivatives", "forward_dynamics_derivatives")
"""The derivatives a robot hands to a build that has them (``dhdyn.compile(robot,
functions=("rnea_derivatives",))``): its ``inverse_dynamics_derivatives``,
``forward_dynamics_derivatives`` and ``linearize`` without a base motion, with sign Coulomb
friction (or none in the model)."""


def spot_check_derivatives(robot, fast) -> str | None:
    """None when the derivatives ``fast`` has of :data:`DERIVATIVES` agree with the NumPy
    path's (:class:`dhdyn.dynamics.derivatives.DynamicsDerivatives`, sign Coulomb friction,
    coordinates) at seeded random states (one state and a batch of two), else what differs.
    A build without them passes."""
    present = [name for name in DERIVATIVES if getattr(fast, name, None) is not None]
    if not present:
        return None
    rng = np.random.default_rng(1)
    q, qd, qdd = (rng.uniform(-1.0, 1.0, (2, robot.dof)) for _ in range(3))
    reference = derivatives.DynamicsDerivatives(robot.numeric_dynamics)
    try:
        tau, *want = reference.inverse_dynamics(q, qd, qdd)
        for name in present:
            args = (q, qd, qdd)
            if name == "forward_dynamics_derivatives":
                args = (q, qd, tau)
                _, *want = reference.forward_dynamics(q, qd, tau)
            method = getattr(fast, name)
            got, one = method(*args), method(*(a[0] for a in args))
            for w, g, o in zip(want, got, one, strict=True):
                scale = max(1.0, float(np.abs(w).max()))
                if not (
                    np.allclose(g, w, rtol=SPOT_CHECK_TOL, atol=SPOT_CHECK_TOL * scale)
                    and np.allclose(o, w[0], rtol=SPOT_CHECK_TOL, atol=SPOT_CHECK_TOL * scale)
                ):
                    return f"its {name} disagrees with the NumPy path"
    except (ValueError, ArithmeticError, TypeError) as exc:  # e.g. a singular mass matrix
        return f"its spot check of the derivatives failed ({type(exc).__name__}: {exc})"
    return None


def _describe(fast) -> str:
    build = getattr(fast, "build", None)
    if build is None:
        return "the compiled build"
    how = f"built in {build.seconds:.1f} s" if build.built else "from the cache"
    return f"the compiled build {how} ({build.path})"


def _name(robot) -> str:
    return escape_unicode(robot.name, ascii_only=False)


def _note(robot, choice: Choice, level=logging.INFO) -> Choice:
    logger.log(level, "%s: %s", _name(robot), choice)
    return choice


def choose(robot, backend: str | None = None, *, functions=(), methods=DYNAMICS):
    """The build ``robot``'s long computation should use, made now if needed.

    Parameters
    ----------
    robot : Robot
    backend : {"auto", "numpy", "compiled"}, optional
        Default ``$DHDYN_BACKEND``, else ``"auto"``.
    functions : sequence of str
        Optional compiled functions needed (``("regressor",)``).
    methods : sequence of str
        The methods the caller will use: the spot check covers them.

    Returns
    -------
    (CompiledRobot or None, Choice)
        None means the NumPy path.

    Raises
    ------
    CompilerError
        For ``"compiled"`` when no build can be had or it disagrees with NumPy.
    """
    backend = backend_from(backend)
    if backend == "numpy":
        return None, Choice("numpy", "the NumPy path was asked for")
    try:
        fast = robot.compile(functions=tuple(functions)) if functions else robot.compile()
    except ImportError as exc:  # a broken install: the generator or the compiler module
        if backend == "compiled":
            raise CompilerError(f"the compiled backend is not available: {exc}") from exc
        return None, _note(robot, Choice("numpy", f"no compiled build ({exc})"), logging.WARNING)
    except CompilerError as exc:
        if backend == "compiled":
            raise
        reason = f"no compiled build ({str(exc).splitlines()[0]})"
        return None, _note(robot, Choice("numpy", reason), logging.WARNING)
    problem = spot_check(robot, fast, methods)
    if problem is not None:
        if backend == "compiled":
            raise CompilerError(f"{robot.name}: the compiled build is not used: {problem}")
        reason = f"the compiled build is not used: {problem}"
        return None, _note(robot, Choice("numpy", reason), logging.WARNING)
    return fast, _note(robot, Choice("compiled", _describe(fast), getattr(fast, "build", None)))


# --- a robot's plain methods: never wait ------------------------------------------------------
class _Background:
    """One background build of one model, shared by every robot of that model."""

    def __init__(self):
        self.done = threading.Event()
        self.lock = threading.Lock()
        self.robots: weakref.WeakSet = weakref.WeakSet()  # their InUse records
        self.best = None  # (fast, Choice) once a build passed its spot check
        self.final: Choice | None = None  # why none is used, once it is over without one

    def attach(self, in_use: InUse) -> None:
        with self.lock:  # not between a finish's installs and its end
            self.robots.add(in_use)
            if self.best is not None:
                _install(in_use, *self.best, pending=not self.done.is_set(), done=self.done)
            elif self.done.is_set() and self.final is not None:  # it ended meanwhile
                _install(in_use, None, self.final, pending=False, done=self.done)

    def offer(self, fast, choice: Choice) -> None:
        with self.lock:
            self.best = (fast, choice)
            for in_use in list(self.robots):
                _install(in_use, fast, choice, pending=not self.done.is_set(), done=self.done)

    def finish(self, final: Choice | None) -> None:
        # every robot gets its final choice before the build counts as done: a caller woken
        # by ``robot.backend.wait()`` reads the final choice, never the one before it
        with self.lock:
            self.final = final
            for in_use in list(self.robots):
                current = in_use.choice
                if self.best is not None:
                    _install(in_use, *self.best, pending=False, done=self.done)
                elif final is not None or current is not None:
                    _install(in_use, None, final or current, pending=False, done=self.done)
            self.done.set()


_BACKGROUND: dict[str, _Background] = {}
_BACKGROUND_LOCK = threading.Lock()

BUILDS_AT_ONCE = 1
"""How many build processes a process runs at once: the others queue (on the NumPy path
meanwhile), so a session that loads many models does not start a derivation and a compiler
per model side by side."""

_BUILD_SLOTS = threading.BoundedSemaphore(BUILDS_AT_ONCE)


EXPLICIT = "dhdyn.compile(robot) was called"
"""The reason of a build installed by ``robot.compile`` (``InUse.explicit``)."""


def _install(in_use: InUse, fast, choice: Choice, *, pending: bool, done) -> None:
    if in_use.explicit:  # robot.compile's build stays
        return
    in_use.use(fast, Choice(choice.name, choice.reason, choice.build, pending, done))


_ON_NUMPY: weakref.WeakSet = weakref.WeakSet()
"""The robots of :func:`numpy_robot`: :func:`for_robot` keeps them on the NumPy path."""


def numpy_robot(robot_class, model):
    """A robot of ``model`` kept on its NumPy path: what a build is checked against, and what
    checks the inputs a build hands on. ``robot_class`` is the facade's class, given by the
    caller (codegen does not import the facade)."""
    robot = robot_class(model)
    _ON_NUMPY.add(robot)
    return robot


def _model_key(robot) -> str:
    return compiled.model_key(robot)


def for_robot(robot) -> InUse:
    """What a robot's plain methods compute with from now on: the build (None: NumPy) and
    the :class:`Choice` that ``robot.backend`` answers. The robot keeps what this returns.

    ``"auto"``: a compiled build in the cache is used at once (after its spot check); without
    one, a background build starts (once per model and process), the NumPy path answers
    meanwhile and the build is put in the returned record when it is ready.
    ``"compiled"``: the build, made now.
    """
    if robot in _ON_NUMPY:
        return InUse(None, Choice("numpy", "the NumPy path of a build's checks"))
    backend = backend_from(None)
    if backend == "numpy":
        return InUse(None, Choice("numpy", "DHDYN_BACKEND=numpy"))
    if backend == "compiled":
        fast, choice = choose(robot, "compiled")
        return InUse(fast, choice)
    key = _model_key(robot)
    with _BACKGROUND_LOCK:
        job = _BACKGROUND.get(key)
        new = job is None
        if new:
            job = _BACKGROUND[key] = _Background()
    if not new:
        over = job.done.is_set()
        reason = job.final.reason if over and job.final else "a build of this model is running"
        in_use = InUse(None, Choice("numpy", reason, None, not over, job.done))
        job.attach(in_use)
        return in_use
    try:
        fast = compiled.compile_robot(robot, build=False)
    except CompilerError as exc:
        fast, error = None, exc
    else:
        error = None
    if fast is not None:
        problem = spot_check(robot, fast)
        if problem is None:
            choice = _note(robot, Choice("compiled", _describe(fast), fast.build))
            job.offer(fast, choice)
            job.finish(choice)
            return InUse(fast, choice)
        choice = Choice("numpy", f"the cached compiled build is not used: {problem}")
        _note(robot, choice, logging.WARNING)
        job.finish(choice)
        return InUse(None, choice)
    if error is not None and not isinstance(error, compiled.NoCompilerError):
        # a refused or unusable cache: never build into it, never load from it
        choice = _note(robot, Choice("numpy", str(error)), logging.WARNING)
        job.finish(choice)
        return InUse(None, choice)
    reason = "building the fast paths in the background"
    in_use = InUse(None, Choice("numpy", reason, None, True, job.done))
    job.attach(in_use)
    _note(robot, in_use.choice)
    thread = threading.Thread(
        target=_build_in_background, args=(type(robot), robot.model, job, compiled.cache_dir()),
        name=f"dhdyn-build-{key[:8]}", daemon=True,
    )  # fmt: skip
    thread.start()
    return in_use


def _worker_command(cache: Path) -> tuple[list[str], dict]:
    """The command and environment of the build process: this interpreter, this dhdyn."""
    import sys

    env = dict(os.environ)
    package_root = str(Path(__file__).resolve().parents[2])  # the folder that holds dhdyn/
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    env["DHDYN_BACKEND"] = "numpy"  # the worker's own robot never starts a build
    return [sys.executable, "-m", "dhdyn.cli.build_worker", str(cache)], env


def _take(message: dict, robot, job: _Background, cache: Path, seconds: float):
    """Act on one message of the build process; a Choice when it ends the background build."""
    if "python" in message:
        fast = scalar.ScalarRobot(numpy_robot(type(robot), robot.model), message["python"])
        problem = spot_check(robot, fast)
        if problem is None:
            choice = Choice("python", f"straight-line Python, derived in {seconds:.1f} s")
            job.offer(fast, _note(robot, choice))
        else:
            reason = f"the straight-line Python is not used: {problem}"
            _note(robot, Choice("numpy", reason), logging.WARNING)
        return None
    if "compiled" in message:
        built = compiled.compile_robot(robot, cache=cache, build=False)
        problem = "it is not in the cache" if built is None else spot_check(robot, built)
        if problem is None:
            reason = f"the compiled build made in {seconds:.1f} s ({built.build.path})"
            job.offer(built, _note(robot, Choice("compiled", reason, built.build)))
            return None
        return _note(robot, Choice("numpy", f"the compiled build is not used: {problem}"),
                     logging.WARNING)  # fmt: skip
    if "no_compiler" in message:
        logger.info("%s: no compiled build (%s)", _name(robot), message["no_compiler"])
        return None
    return _note(robot, Choice("numpy", f"no compiled build ({message.get('error')})"),
                 logging.WARNING)  # fmt: skip


def _build_in_background(robot_class, model, job: _Background, cache: Path) -> None:
    """Start the build process (:mod:`dhdyn.cli.build_worker`), offer its straight-line Python,
    then the compiled build it put in the cache, each after its spot check.

    Runs on a robot of its own of the same model (the callers' robots are only written to when
    a build is ready), so nothing a caller holds is used from two threads. Waits for a free
    slot first (:data:`BUILDS_AT_ONCE`); the seconds it reports count from its own start."""
    robot = numpy_robot(robot_class, model)
    final = None
    try:
        with _BUILD_SLOTS:
            final = _run_worker(robot, job, cache, time.perf_counter())
    finally:
        job.finish(final)


def _run_worker(robot, job: _Background, cache: Path, t0: float) -> Choice | None:
    """Run the build process of ``robot``'s model and act on its messages; the Choice that
    ends the build (None while one it offered stands)."""
    import pickle
    import subprocess

    final = None
    try:
        command, env = _worker_command(cache)
        with subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, env=env) as proc:  # fmt: skip
            proc.stdin.write(pickle.dumps(robot.model))
            proc.stdin.close()
            for line in proc.stdout:
                seconds = time.perf_counter() - t0
                final = _take(json.loads(line), robot, job, cache, seconds) or final
    except Exception as exc:  # a background build never raises into the caller: it says why
        final = Choice("numpy", f"the background build failed ({type(exc).__name__}: {exc})")
        _note(robot, final, logging.WARNING)
    return final


def forget_background_builds() -> None:
    """Forget the background builds of this process (for tests: a new cache, a new build)."""
    with _BACKGROUND_LOCK:
        for job in _BACKGROUND.values():
            job.done.wait(600)
        _BACKGROUND.clear()
