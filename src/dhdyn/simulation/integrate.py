"""Integration of the forward dynamics under a controller.

The state is x = (q, qd, W, D): the coordinates, their rates, the work W done by tau since
t = 0 (dW/dt = tau . qd) and the work D dissipated by friction (dD/dt = friction . qd),
integrated with the motion so that the energy balance E(t) - E(0) = W(t) - D(t) can be checked
to the integrator's accuracy. Coulomb friction is smoothed, sign(md) -> tanh(md / width) per
actuator (the drives' ``coulomb_width``), so that no integrator stalls at zero velocity.
The integrator is stepped by hand (scipy's ``OdeSolver`` classes, or a fixed-step RK4) so
that a failure at any step keeps every sample computed before it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dhdyn.codegen.choice import BACKENDS as CHOICES
from dhdyn.codegen.choice import choose
from dhdyn.errors import CompilerError, DhdynError, SimulationError
from dhdyn.kinematics.rcm import rcm_error
from dhdyn.simulation.control import FreeMotion, make_controller
from dhdyn.simulation.result import SimulationResult
from dhdyn.simulation.stepping import (  # noqa: F401  (STIFF_*: importable from here too)
    ADAPTIVE,
    MIN_STEPS,
    STIFF_METHOD,
    STIFF_STEPS_PER_SAMPLE,
    STIFF_WINDOW,
    Problem,
    Run,
    StepError,
    run_adaptive,
    run_rk4,
)

METHODS = ("auto", *ADAPTIVE, "rk4")
BACKENDS = CHOICES  # the one set of names (dhdyn.codegen.choice)
SATURATIONS = ("effort", "none")
JOINT_LIMIT_MODES = ("record", "stop")
MAX_SAMPLES = 10_000_000
"""Most samples of one run (t_final / dt + 1): 10^7 samples of a 6-dof state are about 2 GB."""


class NumpyForwardDynamics:
    """The NumPy path's forward dynamics for one state (one batched Newton-Euler pass of
    dof + 1 states and a Cholesky solve: :meth:`NumericDynamics.forward_dynamics`)."""

    name = "numpy"

    def __init__(self, robot):
        self.dynamics = robot.numeric_dynamics

    def __call__(self, q, qd, tau):
        return self.dynamics.forward_dynamics(q[None, :], qd[None, :], tau[None, :])[0]


class CompiledForwardDynamics:
    """The compiled fast path's ``forward_dynamics`` for one state."""

    name = "compiled"

    def __init__(self, fast):
        self.fast = fast

    def __call__(self, q, qd, tau):
        return np.asarray(self.fast.forward_dynamics(q, qd, tau), dtype=float).reshape(-1)


def forward_dynamics_backend(robot, backend: str | None = None):
    """The per-state forward dynamics ``f(q, qd, tau) -> qdd`` and a note on the choice.

    The choice is :func:`dhdyn.codegen.choice.choose` (``backend`` default
    ``$DHDYN_BACKEND``, else ``"auto"``): ``"compiled"`` raises :class:`dhdyn.CompilerError`
    when the compiled path cannot be had; ``"auto"`` falls back to NumPy then (and when the
    compiled result disagrees with NumPy), and the note says why.
    """
    fast, choice = choose(robot, backend, methods=("forward_dynamics",))
    if fast is None:
        if choice.reason == "the NumPy path was asked for":
            return NumpyForwardDynamics(robot), ""
        what = "disagrees with numpy" if "disagrees" in choice.reason else "unavailable"
        note = f"compiled backend {what} ({choice.reason}); using numpy"
        return NumpyForwardDynamics(robot), note
    return CompiledForwardDynamics(fast), ""


def _smooth_coulomb(drives, qd):
    """(correction, smoothed friction) for rates qd of shape (dof,) or (N, dof).

    The forward dynamics subtract the exact friction (sign Coulomb); adding ``correction``
    = friction_sign - friction_smooth to tau leaves the smoothed friction in its place.
    """
    if drives is None:
        zero = np.zeros_like(qd)
        return zero, zero
    rates = np.atleast_2d(qd)
    smooth = drives.friction(rates, "smooth")
    correction = drives.friction(rates, "sign") - smooth
    if qd.ndim == 1:
        return correction[0], smooth[0]
    return correction, smooth


def _check_initial(name: str, value, dof: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of {dof} numbers, got {value!r}") from None
    if arr.shape != (dof,):
        raise ValueError(f"{name} must have shape ({dof},); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise ValueError(f"{name} contains NaN or inf (at index {bad})")
    return arr


def default_start(robot) -> np.ndarray:
    """Where a run starts when no ``q0`` is given, shape (dof,): the file's ``home`` pose
    (``[poses]``) if it lies within the position limits, else zeros, with every coordinate
    whose zero is not strictly inside its position limits (the dVRK's insertion, whose lower
    limit is 0) moved to the middle of its range."""
    lower, upper = robot.limits.lower, robot.limits.upper
    poses = robot.model.poses
    if "home" in poses:
        home = np.asarray(poses["home"], dtype=float)
        if np.all((home >= lower) & (home <= upper)):
            return home
    inside = (lower < 0.0) & (upper > 0.0)  # no limits: -inf < 0 < inf, inside
    middle = 0.5 * (np.where(inside, 0.0, lower) + np.where(inside, 0.0, upper))
    return np.where(inside, 0.0, middle)


def _empty_result(robot, name, method, backend, message) -> SimulationResult:
    n = robot.dof
    z, z1 = np.zeros((0, n)), np.zeros(0)
    return SimulationResult(
        model=robot.name,
        controller=name,
        coordinates=robot.coordinates,
        t=z1,
        q=z,
        qd=z.copy(),
        qdd=z.copy(),
        tau=z.copy(),
        tool=np.zeros((0, 4, 4)),
        kinetic=z1.copy(),
        potential=z1.copy(),
        work=z1.copy(),
        status="failed",
        message=message,
        method=method,
        backend=backend,
    )


def simulate(
    robot,
    t_final: float,
    controller=None,
    *,
    q0=None,
    qd0=None,
    method: str = "RK45",
    dt: float = 0.01,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    reference=None,
    backend: str | None = None,
    saturation: str = "effort",
    on_joint_limit: str = "record",
    progress=None,
    max_steps: int | None = None,
) -> SimulationResult:
    """Integrate B(q) qdd + C(q, qd) qd + g(q) = tau with tau from a controller.

    Parameters
    ----------
    robot : Robot
    t_final : float
        End time, s (the run starts at t = 0).
    controller : callable ``(t, q, qd) -> tau``, or str, optional
        ``tau`` of shape (dof,). Default: zero torque (free motion). Built-in controllers are in
        :mod:`dhdyn.simulation.control`; their names (``"free"``, ``"gravity"``, ``"pd"``,
        ``"computed-torque"``) make one with its default gains, tracking ``reference``.
    q0, qd0 : array_like, shape (dof,), optional
        Initial state; default ``q0`` is the reference at t = 0 if there is one, else
        :func:`default_start` (the ``home`` pose, or zeros moved inside the position limits);
        default ``qd0`` the reference's rate, else zeros.
    method : {"RK45", "auto", "RK23", "DOP853", "Radau", "BDF", "LSODA", "rk4"}
        scipy's adaptive integrators, or the classical fixed-step Runge-Kutta of order 4 with
        step ``dt`` (as a real-time controller's loop would run). ``"auto"`` starts with RK45
        and hands over to the implicit Radau method when RK45's steps shrink far below the
        sampling interval (:data:`STIFF_STEPS_PER_SAMPLE`), with a step budget of its own;
        the result's ``method`` and ``message`` say which ran and why. High gains on light
        links make the equations stiff.
    dt : float
        Sampling interval of the result, s; for ``"rk4"`` also the integration step (the last
        step is shortened to end at ``t_final``).
    rtol, atol : float
        Tolerances of the adaptive integrators.
    reference : Reference, optional
        Recorded in the result (default: the controller's ``reference`` attribute, if any).
    backend : {"auto", "numpy", "compiled"}, optional
        Forward dynamics through the compiled C path when it can be built (``"auto"``, the
        default, or ``$DHDYN_BACKEND``), NumPy, or the compiled path only
        (:mod:`dhdyn.codegen.choice`).
    saturation : {"effort", "none"}
        Clip the controller's torques at the robot file's effort limits, or not.
    on_joint_limit : {"record", "stop"}
        Position limits of the file: record the first sample outside each (``limit_events``,
        also shown by the result's repr and the CLI's summary), or end the run there with
        status ``"joint-limit"``. ``dhdyn simulate --on-joint-limit`` has the same default.
    progress : callable ``(fraction, t)``, optional
        Called after each integrator step.
    max_steps : int, optional
        Most steps of an adaptive integrator (default: :data:`MIN_STEPS`, or 10 per sample if
        that is more; with ``"auto"`` the implicit method gets a budget afresh at the
        handover, scaled by how far RK45's steps had shrunk). A run that needs more (a motion
        that diverges, or a stiff one under an explicit method) stops with
        :class:`dhdyn.SimulationError` and the partial result.

    Returns
    -------
    SimulationResult

    Raises
    ------
    dhdyn.SimulationError
        For a bad initial state or option, or when the controller raises or returns a wrong
        shape or NaN, the dynamics fail, the state stops being finite or the integrator needs
        more than ``max_steps`` steps; the message names the time and integrator step, and
        ``error.result`` holds the samples computed up to then.
    dhdyn.CompilerError
        For ``backend="compiled"`` when the compiled path cannot be built.

    Examples
    --------
    >>> import dhdyn
    >>> from dhdyn.simulation import GravityCompensation
    >>> robot = dhdyn.load("planar-2r")
    >>> res = dhdyn.simulate(robot, 0.1, GravityCompensation(robot), q0=[0.3, -0.2])
    >>> res.q.shape, bool(abs(res.q - [0.3, -0.2]).max() < 1e-9)
    ((11, 2), True)
    """
    setup = _setup(robot, controller, reference)
    options, x0, fd, note = _checked(
        setup, t_final, dt, method, saturation, on_joint_limit, max_steps, q0, qd0, backend
    )
    torque = _torque_function(setup.controller, setup.name, robot.dof, options.effort)
    problem = _problem(setup, options, x0, torque, fd, rtol, atol, progress)
    run = _step(problem, method, options)
    return _result(setup, run, note, fd.name, problem, options.effort, torque)


# --- the options --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Setup:
    """What one run is of: the robot, its controller and their names, fixed before any check."""

    robot: object
    controller: object
    name: str
    reference: object
    started: float  # time.perf_counter() when simulate() was called


def _setup(robot, controller, reference) -> _Setup:
    """The controller (a built-in one by name, free motion for None), its name, and the
    reference (the controller's own when none is given); the clock starts here."""
    started = time.perf_counter()
    if isinstance(controller, str):  # a built-in controller by name, as on the command line
        controller = make_controller(controller, robot, reference=reference)
    name = getattr(controller, "name", None) or getattr(controller, "__name__", "custom")
    if controller is None:
        controller, name = FreeMotion(robot), "free"
    if reference is None:
        reference = getattr(controller, "reference", None)
    return _Setup(robot, controller, name, reference, started)


@dataclass(frozen=True)
class _Options:
    """The checked options of one run."""

    t_final: float
    dt: float
    samples: int
    max_steps: int
    budget_given: bool  # max_steps was given (no budget of its own at the stiff handover)
    effort: np.ndarray  # the torque limits, shape (dof,): the file's, or inf (no saturation)
    stop_at_limit: bool


def _checked(setup, t_final, dt, method, saturation, on_joint_limit, max_steps, q0, qd0, backend):
    """The options, the initial state x0 = (q0, qd0, 0, 0) and the forward dynamics with the
    note on their choice; a bad option or initial state is a SimulationError holding an
    empty result (a compiled backend that cannot be had is the CompilerError as it is)."""
    robot = setup.robot
    try:
        options = _check_options(
            robot, setup.controller, t_final, dt, method, saturation, on_joint_limit, max_steps
        )
        q0, qd0 = _initial_state(robot, setup.reference, q0, qd0)
        fd, note = forward_dynamics_backend(robot, backend)
    except CompilerError:
        raise  # backend="compiled" was asked for and cannot be had: say so as it is
    except ValueError as exc:
        result = _empty_result(robot, setup.name, method, backend or "auto", str(exc))
        raise SimulationError(f"{robot.name}: {exc}", result) from exc
    return options, np.concatenate([q0, qd0, [0.0, 0.0]]), fd, note


def _check_options(
    robot, controller, t_final, dt, method, saturation, on_joint_limit, max_steps
) -> _Options:
    """The options of :func:`simulate`, checked (ValueError naming the one that is wrong)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if saturation not in SATURATIONS:
        raise ValueError(f"saturation must be one of {', '.join(SATURATIONS)}; got {saturation!r}")
    if on_joint_limit not in JOINT_LIMIT_MODES:
        raise ValueError(
            f"on_joint_limit must be one of {', '.join(JOINT_LIMIT_MODES)}; got {on_joint_limit!r}"
        )
    if not callable(controller):
        raise ValueError(f"controller must be a callable (t, q, qd) -> tau, got {controller!r}")
    t_final = float(t_final)
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"t_final must be a positive number of seconds, got {t_final}")
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt}")
    samples = math.ceil(t_final / dt - 1e-9) + 1
    if samples > MAX_SAMPLES:
        raise ValueError(
            f"t_final / dt gives {samples:.3g} samples; the limit is {MAX_SAMPLES:.0e} "
            "(a larger dt, or a shorter run)"
        )
    budget_given = max_steps is not None
    if max_steps is None:
        max_steps = max(MIN_STEPS, 10 * samples)
    if isinstance(max_steps, bool) or not isinstance(max_steps, int | np.integer):
        raise ValueError(f"max_steps must be a whole number, got {max_steps!r}")
    if max_steps < 1:
        raise ValueError(f"max_steps must be at least 1, got {max_steps}")
    effort = robot.limits.effort if saturation == "effort" else np.full(robot.dof, np.inf)
    stop = on_joint_limit == "stop"
    return _Options(t_final, dt, samples, max_steps, budget_given, effort, stop)


def _initial_state(robot, reference, q0, qd0):
    """q0 and qd0, checked: by default the reference at t = 0, else :func:`default_start`
    at rest."""
    dof = robot.dof
    r_q, r_qd = default_start(robot), np.zeros(dof)
    if reference is not None:
        r_q, r_qd, _ = reference.evaluate(0.0)
    q0 = _check_initial("q0", r_q if q0 is None else q0, dof)
    qd0 = _check_initial("qd0", r_qd if qd0 is None else qd0, dof)
    return q0, qd0


# --- the problem and its stepper ----------------------------------------------------------
def _problem(setup, options, x0, torque, fd, rtol, atol, progress) -> Problem:
    """What the stepper integrates: the right-hand side from x0, sampled every ``dt``."""
    robot = setup.robot
    return Problem(
        rhs=_right_hand_side(torque, robot.numeric_dynamics.drives, fd, robot.dof),
        x0=x0,
        grid=np.linspace(0.0, options.t_final, options.samples),
        t_final=options.t_final,
        dt=options.dt,
        rtol=rtol,
        atol=atol,
        dof=robot.dof,
        lower=robot.limits.lower,
        upper=robot.limits.upper,
        stop_at_limit=options.stop_at_limit,
        progress=progress,
    )


def _step(problem, method, options) -> Run:
    """``problem`` run by the fixed-step RK4 loop, or by the adaptive solver ``method``."""
    if method == "rk4":
        return run_rk4(problem)
    return run_adaptive(problem, method, options.max_steps, options.budget_given)


def _torque_function(controller, name, dof, effort):
    """tau(t, q, qd) of the controller, checked and clipped at ``effort``; a failure is a
    :class:`~dhdyn.simulation.stepping.StepError` naming the controller."""

    def torque(t, q, qd):
        try:
            tau = controller(t, q.copy(), qd.copy())
        except Exception as exc:  # a user's controller: any failure ends the run, reported
            raise StepError(t, f"controller {name!r} raised {type(exc).__name__}: {exc}") from exc
        try:
            tau = np.asarray(tau, dtype=float)
        except (TypeError, ValueError):
            raise StepError(t, f"controller {name!r} returned {tau!r}, not numbers") from None
        if tau.shape != (dof,):
            raise StepError(t, f"controller {name!r} returned shape {tau.shape}, not ({dof},)")
        if not np.all(np.isfinite(tau)):
            raise StepError(t, f"controller {name!r} returned NaN or inf: tau = {tau}")
        return np.clip(tau, -effort, effort)

    return torque


def _right_hand_side(torque, drives, fd, dof):
    """x' = (qd, qdd, tau . qd, friction . qd) of the state x = (q, qd, W, D)."""

    def rhs(t, x):
        q, qd = x[:dof], x[dof : 2 * dof]
        if not np.all(np.isfinite(x[: 2 * dof])):
            raise StepError(t, "the state is no longer finite (the motion diverges)")
        tau = torque(t, q, qd)
        correction, friction = _smooth_coulomb(drives, qd)
        try:
            with np.errstate(over="ignore", invalid="ignore"):  # reported below, not warned
                qdd = fd(q, qd, tau + correction)
        except (DhdynError, np.linalg.LinAlgError) as exc:
            raise StepError(t, f"forward dynamics failed: {exc}") from None
        except (ValueError, FloatingPointError, OverflowError) as exc:  # scipy on inf input
            raise StepError(t, f"forward dynamics failed ({type(exc).__name__}: {exc})") from None
        if not np.all(np.isfinite(qdd)):
            raise StepError(t, f"forward dynamics gave NaN or inf at q = {q}, qd = {qd}")
        return np.concatenate([qd, qdd, [tau @ qd, friction @ qd]])

    return rhs


# --- the result ---------------------------------------------------------------------------
def _result(setup, run: Run, note, backend, problem, effort, torque) -> SimulationResult:
    """The result of ``run``, its status and message; SimulationError holding it for a run
    that failed."""
    robot = setup.robot
    status, message = "success", run.message
    if run.limit_hit is not None:
        status = "joint-limit"
        t_hit, which = run.limit_hit
        names = ", ".join(robot.coordinates[k] for k in which)
        message = f"stopped at t = {t_hit:.6g} s: {names} reached its position limit"
    elif run.failure is None:
        message = "; ".join(m for m in (note, run.note) if m) or message
        message = message or "integration finished"

    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's last samples
        result = _assemble(setup, run, backend, status, message, problem, effort, torque)
    if run.failure is not None:
        result.status = "failed"
        result.message = (
            f"{robot.name}: simulation stopped at t = {run.failure.t:.6g} s "
            f"(integrator step {run.steps}): {run.failure.what}"
        )
        raise SimulationError(result.message, result)
    return result


def _assemble(setup, run: Run, backend, status, message, problem, effort, torque):
    """The samples of ``run`` with the torques, accelerations, poses, energies, reference and
    limit events at each."""
    robot = setup.robot
    dof = robot.dof
    t, x = np.array(run.t), np.array(run.x).reshape(-1, 2 * dof + 2)
    q, qd, work, dissipated = x[:, :dof], x[:, dof : 2 * dof], x[:, -2], x[:, -1]
    drives = robot.numeric_dynamics.drives
    tau = _torques(setup.controller, torque, t, q, qd, effort)
    qdd = _accelerations(robot, q, qd, tau)
    refs = (None, None, None)
    if setup.reference is not None and t.shape[0]:
        refs = tuple(np.asarray(a, dtype=float) for a in setup.reference.evaluate(t))
    rcm = None
    if robot.model.rcm is not None and t.shape[0]:
        rcm = rcm_error(robot, q)
    empty = t.shape[0] == 0
    return SimulationResult(
        model=robot.name,
        controller=setup.name,
        coordinates=robot.coordinates,
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        tau=tau,
        tool=np.zeros((0, 4, 4)) if empty else robot.forward_kinematics(q),
        kinetic=np.zeros(0) if empty else robot.kinetic_energy(q, qd),
        potential=np.zeros(0) if empty else robot.potential_energy(q),
        work=work,
        dissipated=dissipated if drives is not None else None,
        q_ref=refs[0],
        qd_ref=refs[1],
        qdd_ref=refs[2],
        rcm_error=rcm,
        status=status,
        message=message,
        method=run.method,
        backend=backend,
        nfev=int(run.nfev),
        wall_time=time.perf_counter() - setup.started,
        limit_events=_limit_events(robot.coordinates, t, q, problem.lower, problem.upper),
    )


def _torques(controller, torque, t, q, qd, effort) -> np.ndarray:
    """The controller's torques at the samples, shape (N, dof): in one batch where the
    controller has one, else sample by sample, NaN from the first failing call on."""
    batch = getattr(controller, "batch", None)
    if batch is not None and t.shape[0]:
        try:
            return np.clip(
                np.asarray(batch(t, q, qd), dtype=float).reshape(q.shape), -effort, effort
            )
        except Exception:  # rebuilt sample by sample below, where failures are kept as NaN
            pass
    tau = np.full_like(q, np.nan)
    for k in range(t.shape[0]):
        try:
            tau[k] = torque(t[k], q[k], qd[k])
        except StepError:
            break  # samples after a failing controller call keep NaN torques
    return tau


def _accelerations(robot, q, qd, tau) -> np.ndarray:
    """qdd at the samples, shape (N, dof), with the smoothed friction of the integration;
    NaN where tau is not finite or the mass matrix is singular."""
    good = np.all(np.isfinite(tau), axis=1)
    qdd = np.full_like(q, np.nan)
    if good.any():
        try:
            correction = _smooth_coulomb(robot.numeric_dynamics.drives, qd[good])[0]
            qdd[good] = robot.forward_dynamics(q[good], qd[good], tau[good] + correction)
        except DhdynError:
            pass  # a singular mass matrix was reported by the integration; keep NaN here
    return qdd


def _limit_events(coordinates, t, q, lower, upper) -> list:
    """(t, coordinate, side) of the first sample outside each position limit, in time order."""
    events = []
    for k, c in enumerate(coordinates):
        for side, hit in (("lower", q[:, k] < lower[k]), ("upper", q[:, k] > upper[k])):
            if hit.any():
                events.append((float(t[np.argmax(hit)]), c, side))
    events.sort()
    return events
