"""Benchmarks of dhdyn against Pinocchio and the Robotics Toolbox for Python, one process.

    python benchmarks/run.py [--quick] [--repeats N] [--out benchmarks/]

Every case (a robot, a quantity, one state or a batch) times all its peers in the same run and
in alternation: each repeat calls the peers round-robin, starting with a different one each
time, so machine noise hits all alike. A case reports the median over the repeats and the ratio
to Pinocchio measured in the same run. Before a peer is timed its numbers are checked against
dhdyn's NumPy path at three states (relative 1e-9); a peer that disagrees, or cannot be built,
is reported in the table and not timed.

All peers compute the SAME robot: Pinocchio loads dhdyn's URDF export; the Robotics Toolbox
uses its own ``models.DH.Puma560`` (friction removed, motor inertia Jm = 0, checked to agree)
and, for the da Vinci Xi, a ``DHRobot`` built from the same DH table and inertial parameters.
The coupled da Vinci Xi (5 DH rows, 3 coordinates) is given to Pinocchio as the 5-row chain of
the URDF with the mimic tags ignored, projected with the constant coupling Jacobian J
(tau-bar = J^T tau, B-bar = J^T B J, C-bar = J^T C J, g-bar = J^T g), and, where it agrees, as
Pinocchio's own mimic model; the toolbox has no coupled joints, so it gets the projection.

Writes ``RESULTS.md`` and ``results.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import os
import platform
import statistics
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# The "dhdyn NumPy" peer is the NumPy path: plain robots would otherwise take a cached compiled
# build by themselves (dhdyn.robot._cached_build); the compiled peer asks for it explicitly.
os.environ["DHDYN_BACKEND"] = "numpy"

import dhdyn  # noqa: E402
from dhdyn.io.urdf_write import urdf_from_robot

ROBOTS = ("puma560", "davinci-xi")
QUICK_ROBOTS = ("planar-2r",)
"""A smoke run: building the compiled path of the PUMA takes a minute, of the planar 2R seconds."""
QUANTITIES = ("inverse dynamics", "mass matrix", "gravity", "Coriolis matrix", "forward dynamics")
CHECK_RTOL = 1e-9
N_BATCH = 10_000
N_BATCH_QUICK = 50
BATCH_BUDGET_S = 1.0
"""A peer whose batch would take longer than this per measurement runs on a leading slice of
the batch (the per-state time is what is compared); the table says on how many states."""
HOLLERBACH_1980 = (852, 738)
"""Multiplications and additions of a general recursive Newton-Euler for a 6-joint arm
(J. M. Hollerbach, IEEE Trans. SMC 10(11), 1980)."""
SYMPYBOTICS_PUMA_OPS = 966
"""Operations of SymPyBotics' generated PUMA 560 inverse dynamics, symbolic inertial parameters
(C. D. Sousa, R. Cortesao, 'Physical feasibility of robot base inertial parameter
identification', IJRR 2014 / the SymPyBotics README)."""


# --- peers ------------------------------------------------------------------------------------
@dataclass
class Impl:
    """One peer's functions for one robot: quantity -> f(q, qd, x) for one state and a batch."""

    name: str
    single: dict[str, Callable] = field(default_factory=dict)
    batch: dict[str, Callable] = field(default_factory=dict)
    note: str = ""
    status: str = ""
    """Empty when usable, else why not (shown in the tables)."""


def _dhdyn_impl(name: str, obj) -> Impl:
    calls = {
        "inverse dynamics": lambda q, qd, x: obj.inverse_dynamics(q, qd, x),
        "mass matrix": lambda q, qd, x: obj.mass_matrix(q),
        "gravity": lambda q, qd, x: obj.gravity_torques(q),
        "Coriolis matrix": lambda q, qd, x: obj.coriolis_matrix(q, qd),
        "forward dynamics": lambda q, qd, x: obj.forward_dynamics(q, qd, x),
    }
    return Impl(name, single=calls, batch=calls)


def compiled_impl(robot) -> Impl:
    t0 = time.perf_counter()
    try:
        fast = dhdyn.compile(robot)
    except Exception as exc:  # any failure of the compiled path is reported, not fatal
        return Impl("dhdyn compiled", status=f"unavailable ({_short(exc)})")
    impl = _dhdyn_impl("dhdyn compiled", fast)
    impl.note = (
        f"dhdyn.compile(robot) took {time.perf_counter() - t0:.1f} s (generation and C build, "
        "or loading from its disk cache)"
    )
    return impl


@dataclass
class Projection:
    """The DH rows' URDF values u = U q + u0 of a robot and U (rows x dof)."""

    U: np.ndarray
    u0: np.ndarray
    identity: bool


def projection(robot, doc) -> Projection:
    """URDF joint values of every moving row: a driver's is its coordinate, a mimic's its
    DH variable (see :mod:`dhdyn.io.urdf_write`)."""
    J = robot.coupling_jacobian()
    drivers = dict(zip(doc.coordinate_joints, range(robot.dof), strict=True))
    rows, offsets = [], []
    for i, joint in enumerate(robot.joints):
        if joint.variable is None:
            continue
        if joint.name in drivers:
            row = np.zeros(robot.dof)
            row[drivers[joint.name]] = 1.0
            rows.append(row)
            offsets.append(0.0)
        else:
            rows.append(J[i])
            offsets.append(doc.mimics[joint.name].offset)
    U, u0 = np.array(rows), np.array(offsets)
    identity = U.shape[0] == U.shape[1] and np.array_equal(U, np.eye(robot.dof))
    return Projection(U, u0, bool(identity and not u0.any()))


def _loop(single: Callable) -> Callable:
    def run(Q, QD, X):
        return np.array([single(Q[k], QD[k], X[k]) for k in range(Q.shape[0])])

    return run


def pinocchio_impls(robot, urdf_path: str, doc) -> list[Impl]:
    try:
        import pinocchio as pin
    except ImportError as exc:
        return [Impl("Pinocchio", status=f"unavailable ({_short(exc)})")]
    P = projection(robot, doc)
    out = []
    model = pin.buildModelFromUrdf(urdf_path)
    model.gravity.linear = np.asarray(robot.gravity)
    if model.nq != model.nv:
        return [Impl("Pinocchio", status="unavailable (continuous joints in the URDF)")]
    data = model.createData()
    if P.identity:
        single = {
            "inverse dynamics": lambda q, qd, x: pin.rnea(model, data, q, qd, x),
            "mass matrix": lambda q, qd, x: pin.crba(model, data, q),
            "gravity": lambda q, qd, x: pin.computeGeneralizedGravity(model, data, q),
            "Coriolis matrix": lambda q, qd, x: pin.computeCoriolisMatrix(model, data, q, qd),
            "forward dynamics": lambda q, qd, x: pin.aba(model, data, q, qd, x),
        }
        note = "URDF export, Python loop for batches; pin.crba fills the upper triangle (timed so)"
    else:
        U, Ut, u0 = P.U, P.U.T, P.u0

        def mass(q):
            M = pin.crba(model, data, U @ q + u0)
            M = np.triu(M) + np.triu(M, 1).T
            return Ut @ M @ U

        def forward(q, qd, tau):
            u, ud = U @ q + u0, U @ qd
            nle = pin.nonLinearEffects(model, data, u, ud)
            return np.linalg.solve(mass(q), tau - Ut @ nle)

        single = {
            "inverse dynamics": lambda q, qd, x: (
                Ut @ pin.rnea(model, data, U @ q + u0, U @ qd, U @ x)
            ),
            "mass matrix": lambda q, qd, x: mass(q),
            "gravity": lambda q, qd, x: Ut @ pin.computeGeneralizedGravity(model, data, U @ q + u0),
            "Coriolis matrix": lambda q, qd, x: (
                Ut @ pin.computeCoriolisMatrix(model, data, U @ q + u0, U @ qd) @ U
            ),
            "forward dynamics": forward,
        }
        note = (
            f"URDF export as the {U.shape[0]}-row chain (mimics ignored), projected with J; "
            "forward dynamics = solve(J^T M J, tau - J^T nle)"
        )
    out.append(Impl("Pinocchio", single, {k: _loop(f) for k, f in single.items()}, note))
    if P.identity:
        for threads in sorted({1, os.cpu_count() or 1}):
            out.append(_parallel_impl(pin, model, threads))
    if doc.mimics:
        mm = pin.buildModelFromUrdf(urdf_path, mimic=True)
        mm.gravity.linear = np.asarray(robot.gravity)
        md = mm.createData()
        msingle = {
            "inverse dynamics": lambda q, qd, x: pin.rnea(mm, md, q, qd, x),
            "mass matrix": lambda q, qd, x: pin.crba(mm, md, q),
            "gravity": lambda q, qd, x: pin.computeGeneralizedGravity(mm, md, q),
            "Coriolis matrix": lambda q, qd, x: pin.computeCoriolisMatrix(mm, md, q, qd),
            "forward dynamics": lambda q, qd, x: pin.aba(mm, md, q, qd, x),
        }
        out.append(
            Impl(
                "Pinocchio (mimic)",
                msingle,
                {k: _loop(f) for k, f in msingle.items()},
                "URDF export with mimic=True (Pinocchio's own coupled joints); in pin 4.1 its crba "
                "is right on a fresh Data only (tests/test_urdf.py), computeCoriolisMatrix "
                "disagrees with its own nonLinearEffects - g (C qd != phi), and aba refuses "
                "mimic joints",
            )
        )
    return out


def _parallel_impl(pin, model, threads: int) -> Impl:
    """Pinocchio's batched calls (OpenMP over a pool of model/data pairs)."""
    pool = pin.ModelPool(model, threads)
    batch = {
        "inverse dynamics": lambda Q, QD, X: pin.rneaInParallel(threads, pool, Q.T, QD.T, X.T).T,
        "forward dynamics": lambda Q, QD, X: pin.abaInParallel(threads, pool, Q.T, QD.T, X.T).T,
    }
    return Impl(
        f"Pinocchio (parallel, {threads} thread{'s' if threads > 1 else ''})",
        batch=batch,
        note=f"batches through pin.rneaInParallel / pin.abaInParallel with {threads} thread(s)",
    )


def toolbox_impl(robot, doc) -> Impl:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import roboticstoolbox as rtb
    except ImportError as exc:
        return Impl("Robotics Toolbox", status=f"unavailable ({_short(exc)})")
    if robot.name == "puma560":
        arm = rtb.models.DH.Puma560().nofriction(coulomb=True, viscous=True)
        for link in arm.links:
            link.Jm = 0.0
        note = "rtb.models.DH.Puma560(), .nofriction(), Jm = 0"
    else:
        arm = _toolbox_arm(rtb, robot)
        note = "DHRobot from the same DH table"
    arm.gravity = np.asarray(robot.gravity)
    P = projection(robot, doc)
    if P.identity:
        single = {
            "inverse dynamics": lambda q, qd, x: arm.rne(q, qd, x),
            "mass matrix": lambda q, qd, x: arm.inertia(q),
            "gravity": lambda q, qd, x: arm.gravload(q),
            "Coriolis matrix": lambda q, qd, x: arm.coriolis(q, qd),
            "forward dynamics": lambda q, qd, x: arm.accel(q, qd, x),
        }
        batch = {
            "inverse dynamics": lambda Q, QD, X: arm.rne(Q, QD, X),
            "mass matrix": lambda Q, QD, X: arm.inertia(Q),
            "gravity": lambda Q, QD, X: arm.gravload(Q),
            "Coriolis matrix": lambda Q, QD, X: arm.coriolis(Q, QD),
            "forward dynamics": lambda Q, QD, X: arm.accel(Q, QD, X),
        }
        return Impl("Robotics Toolbox", single, batch, note + "; batches as a matrix of states")
    # The toolbox's joint values are the DH variables minus its offsets; see _toolbox_arm.
    U, Ut, u0 = P.U, P.U.T, P.u0

    def mass(q):
        return Ut @ arm.inertia(U @ q + u0) @ U

    def forward(q, qd, tau):
        u, ud = U @ q + u0, U @ qd
        return np.linalg.solve(mass(q), tau - Ut @ arm.rne(u, ud, np.zeros_like(ud)))

    single = {
        "inverse dynamics": lambda q, qd, x: Ut @ arm.rne(U @ q + u0, U @ qd, U @ x),
        "mass matrix": lambda q, qd, x: mass(q),
        "gravity": lambda q, qd, x: Ut @ arm.gravload(U @ q + u0),
        "Coriolis matrix": lambda q, qd, x: Ut @ arm.coriolis(U @ q + u0, U @ qd) @ U,
        "forward dynamics": forward,
    }
    batch = dict({k: _loop(f) for k, f in single.items()})
    batch["inverse dynamics"] = lambda Q, QD, X: arm.rne(Q @ Ut + u0, QD @ Ut, X @ Ut) @ U
    note += f" ({U.shape[0]} rows, projected with J); ID batch as a matrix of states"
    return Impl("Robotics Toolbox", single, batch, note)


def _toolbox_arm(rtb, robot):
    """A DHRobot of a standard-DH chain, with URDF values u as its joint values.

    A driver's toolbox offset is the constant of its DH variable (value = coordinate); a
    mimic's is zero (value = its DH variable), as in :func:`projection`.
    """
    from dhdyn.io.urdf_write import joint_motions
    from dhdyn.model.parameters import numeric_parameters

    model = robot.model
    if model.convention.value != "standard" or not model.is_chain:
        raise ValueError("the toolbox peer takes standard-DH chains only")
    doc = urdf_from_robot(robot)
    links = []
    for joint, row, motion in zip(
        model.joints, numeric_parameters(model), joint_motions(model), strict=True
    ):
        offset = motion.offset if joint.name in doc.coordinate_joints else 0.0
        inertial = {"m": row.mass, "r": row.com, "I": row.inertia, "Jm": 0.0, "G": 1.0}
        if joint.type.value == "revolute":
            links.append(
                rtb.RevoluteDH(d=row.d, a=row.a, alpha=row.alpha, offset=offset, **inertial)
            )
        elif joint.type.value == "prismatic":
            links.append(
                rtb.PrismaticDH(
                    theta=row.theta, a=row.a, alpha=row.alpha, offset=offset, **inertial
                )
            )
        else:
            raise ValueError("the toolbox peer takes no fixed rows")
    return rtb.DHRobot(links, name=robot.name)


# --- checks and timing --------------------------------------------------------------------------
def _states(robot, n: int, rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lower = np.array([_limit(robot, c, 0) for c in robot.coordinates])
    upper = np.array([_limit(robot, c, 1) for c in robot.coordinates])
    q = rng.uniform(lower, upper, size=(n, robot.dof))
    qd = rng.uniform(-1.0, 1.0, size=(n, robot.dof))
    x = rng.uniform(-1.0, 1.0, size=(n, robot.dof))
    return q, qd, x


def _limit(robot, coordinate: str, end: int) -> float:
    lim = robot.model.limits.get(coordinate)
    if lim is None or lim.lower is None:
        return (-1.0, 1.0)[end]
    return (lim.lower, lim.upper)[end]


def _full(value, quantity: str) -> np.ndarray:
    """Pinocchio's crba fills the upper triangle only: compare mass matrices made symmetric."""
    arr = np.asarray(value, dtype=float)
    if quantity != "mass matrix":
        return arr
    return np.triu(arr) + np.swapaxes(np.triu(arr, 1), -1, -2)


def check(impl: Impl, reference: Impl, quantity: str, states) -> str:
    """'' when ``impl`` agrees with ``reference`` at the states, else why not.

    The single-state function is called at each state in sequence (so a result that depends on
    a previous call shows), then the batch function on all of them.
    """
    q, qd, x = states
    want = np.array(
        [_full(reference.single[quantity](*s), quantity) for s in zip(q, qd, x, strict=True)]
    )
    scale = max(1.0, float(np.abs(want).max()))
    worst = 0.0
    if quantity in impl.single:
        for k in range(q.shape[0]):
            got = _full(impl.single[quantity](q[k], qd[k], x[k]), quantity)
            worst = max(worst, float(np.abs(got - want[k]).max()) / scale)
    if quantity in impl.batch:
        got = _full(impl.batch[quantity](q, qd, x), quantity)
        worst = max(worst, float(np.abs(got - want).max()) / scale)
    return "" if worst <= CHECK_RTOL else f"disagrees (relative error {worst:.1e})"


def _calibrate(fn: Callable, target_s: float) -> int:
    t0 = time.perf_counter()
    fn()
    once = time.perf_counter() - t0
    number = 1
    while once * number < target_s and number < 1_000_000:
        number *= 2
    return max(1, number // 2) if once * number > 2 * target_s else number


def interleaved(callables: dict[str, Callable], repeats: int, target_s: float) -> dict[str, float]:
    """Median seconds per call of each callable, timed round-robin (rotated each repeat)."""
    names = list(callables)
    if not names:
        return {}
    numbers = {n: _calibrate(callables[n], target_s) for n in names}
    samples: dict[str, list[float]] = {n: [] for n in names}
    for r in range(repeats):
        order = names[r % len(names) :] + names[: r % len(names)]
        for name in order:
            fn, number = callables[name], numbers[name]
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            samples[name].append((time.perf_counter() - t0) / number)
    return {n: statistics.median(s) for n, s in samples.items()}


@dataclass
class Row:
    robot: str
    mode: str  # "single" or "batch"
    quantity: str
    peer: str
    seconds_per_state: float | None
    states: int
    status: str
    note: str


def _status(impl: Impl, reference: Impl, quantity: str, states) -> str:
    if impl.status:
        return impl.status
    if quantity not in impl.single and quantity not in impl.batch:
        return "not offered"
    try:
        return check(impl, reference, quantity, states)
    except Exception as exc:  # a peer that crashes on a case is reported, not fatal
        return f"failed ({_short(exc)})"


def benchmark_robot(robot, impls: list[Impl], *, repeats: int, n_batch: int, target_s: float, rng):
    """Rows of the single-state and batch cases of every quantity for one robot."""
    reference = impls[0]
    check_states = _states(robot, 3, rng)
    one = [s[0] for s in _states(robot, 1, rng)]
    many = _states(robot, n_batch, rng)
    rows = []
    for quantity in QUANTITIES:
        print(f"  {robot.name}: {quantity}", file=sys.stderr, flush=True)
        status = {i.name: _status(i, reference, quantity, check_states) for i in impls}
        ok = [i for i in impls if not status[i.name]]
        single = interleaved(
            {i.name: _bind(i.single[quantity], *one) for i in ok if quantity in i.single},
            repeats,
            target_s,
        )
        sizes, calls = {}, {}
        for impl in (i for i in ok if quantity in i.batch):
            fn = impl.batch[quantity]
            n = _batch_size(fn, many, n_batch)
            sizes[impl.name] = n
            calls[impl.name] = _bind(fn, *(s[:n] for s in many))
        batch = interleaved(calls, repeats, target_s)
        for impl in impls:
            why = status[impl.name]
            for mode, times in (("single", single), ("batch", batch)):
                offered = quantity in (impl.single if mode == "single" else impl.batch)
                n = sizes.get(impl.name, n_batch) if mode == "batch" else 1
                t = times.get(impl.name)
                rows.append(
                    Row(
                        robot.name,
                        mode,
                        quantity,
                        impl.name,
                        None if t is None else t / n,
                        n,
                        why or ("" if offered else "not offered"),
                        impl.note,
                    )
                )
    return rows


def _batch_size(fn: Callable, states, n_batch: int) -> int:
    """The whole batch, or the leading slice that keeps one call under BATCH_BUDGET_S.

    The cost of a call is estimated as fixed + per-state from calls on 10 and 100 states, so a
    vectorized call's fixed overhead is not taken for a per-state cost.
    """
    times = []
    for n in (10, 100):
        t0 = time.perf_counter()
        fn(*(s[:n] for s in states))
        times.append(time.perf_counter() - t0)
        if times[-1] > BATCH_BUDGET_S:
            return n
    per_state = max((times[1] - times[0]) / 90, 1e-12)
    if times[0] + per_state * (n_batch - 10) <= BATCH_BUDGET_S:
        return n_batch
    return max(100, int((BATCH_BUDGET_S - times[0]) / per_state))


def _bind(fn, *args):
    return lambda: fn(*args)


# --- symbolic derivation and operation counts ---------------------------------------------------
def symbolic_timings(robot) -> dict[str, float]:
    t0 = time.perf_counter()
    sym = robot.symbolic()
    timings = dict(getattr(sym, "timings", {}) or {})
    timings["total"] = time.perf_counter() - t0
    return timings


def operation_counts(robot, constants: str) -> tuple[dict[str, int], str]:
    """Counts of the generated inverse dynamics and where they come from."""
    note = ""
    try:
        from dhdyn.codegen import operation_counts as counts  # the code generator's own
    except ImportError:
        counts = None
    if counts is not None:
        try:
            found = counts(robot, constants=constants)["inverse_dynamics"]
        except Exception as exc:  # reported next to the fallback count
            note = f" (dhdyn.codegen.operation_counts failed: {_short(exc)})"
        else:
            return _codegen_counts(found), "dhdyn.codegen.operation_counts"
    import sympy as sp

    sym = robot.symbolic(constants=constants)
    replacements, reduced = sp.cse(list(sym.tau))
    exprs = [e for _, e in replacements] + list(reduced)
    visual = sp.count_ops(exprs, visual=True)
    by_kind: dict[str, int] = {}
    for term in sp.Add.make_args(visual):
        coeff, kind = term.as_coeff_Mul()
        by_kind[str(kind)] = by_kind.get(str(kind), 0) + int(coeff)
    mul = sum(v for k, v in by_kind.items() if k in ("MUL", "DIV", "POW"))
    add = sum(v for k, v in by_kind.items() if k in ("ADD", "SUB", "NEG"))
    result = {"multiplications": mul, "additions": add, "total": sum(by_kind.values())}
    result.update({k.lower(): v for k, v in sorted(by_kind.items())})
    return result, "sympy.count_ops of sympy.cse(robot.symbolic(...).tau)" + note


def _codegen_counts(found) -> dict[str, int]:
    """The code generator's counts (adds, mults, divs, trig, ...) in this report's terms."""
    counts = {str(k): int(v) for k, v in dict(found).items()}
    mul = counts.get("mults", 0) + counts.get("divs", 0)
    add = counts.get("adds", 0)
    total = counts.get("total", sum(counts.values()))
    return {"multiplications": mul, "additions": add, "total": total, **counts}


# --- report --------------------------------------------------------------------------------------
def machine() -> dict[str, str]:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": platform.python_version()}
    for dist in ("dhdyn", "numpy", "sympy", "pin", "roboticstoolbox-python"):
        try:
            versions[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            versions[dist] = "not installed"
    blas = ", ".join(
        f"{k}={os.environ[k]}" for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE") if k in os.environ
    )
    return {
        "source": _source(),
        "cpu": cpu,
        "cores": str(os.cpu_count()),
        "os": f"{platform.system()} {platform.release()}",
        "versions": ", ".join(f"{k} {v}" for k, v in versions.items()),
        "openblas": blas or "OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE not set",
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def _source() -> str:
    """Which dhdyn was measured: its git commit, and whether the checkout had local changes."""
    import subprocess

    where = Path(dhdyn.__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--", "."],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "dhdyn from a folder that is not a git checkout"
    return f"dhdyn at commit {sha}" + (" with uncommitted changes" if dirty else "")


def _fmt_time(seconds: float | None) -> str:
    if seconds is None:
        return "-"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} us"
    return f"{seconds * 1e3:.2f} ms"


def _pin_best(rows: list[Row], robot: str, mode: str, quantity: str) -> float | None:
    times = [
        r.seconds_per_state
        for r in rows
        if r.robot == robot
        and r.mode == mode
        and r.quantity == quantity
        and r.peer.startswith("Pinocchio")
        and r.seconds_per_state is not None
    ]
    return min(times) if times else None


def results_table(rows: list[Row], robot: str, mode: str, peers: list[str], n_batch: int):
    """Markdown lines of one table (a row per peer, a column per quantity) and its footnotes."""
    lines = ["| peer | " + " | ".join(QUANTITIES) + " |", "|" + "---|" * (len(QUANTITIES) + 1)]
    footnotes: list[str] = []
    for peer in peers:
        cells = []
        for quantity in QUANTITIES:
            best = _pin_best(rows, robot, mode, quantity)
            row = _find(rows, robot, mode, quantity, peer)
            if row is None or row.status == "not offered":
                cells.append("-")
            elif row.status:
                if row.status not in footnotes:
                    footnotes.append(row.status)
                label = row.status.split(" ", 1)[0]
                cells.append(f"{label} [{footnotes.index(row.status) + 1}]")
            else:
                text = _fmt_time(row.seconds_per_state)
                if best:
                    text += f" ({_ratio(row.seconds_per_state / best)})"
                if mode == "batch" and row.states != n_batch:
                    text += f" on {row.states}"
                cells.append(text)
        if any(c != "-" for c in cells):
            lines.append(f"| {peer} | " + " | ".join(cells) + " |")
    if footnotes:
        lines.append("")
        lines += [f"[{k}] {text}" + "  " for k, text in enumerate(footnotes, start=1)]
    return lines


def _ratio(value: float) -> str:
    return f"{value:.2f}x" if value >= 0.1 else f"{value:.3f}x"


def _find(rows: list[Row], robot: str, mode: str, quantity: str, peer: str) -> Row | None:
    key = (robot, mode, quantity, peer)
    return next((r for r in rows if (r.robot, r.mode, r.quantity, r.peer) == key), None)


def target_lines(rows: list[Row], counts: dict) -> list[str]:
    out = []

    def get(robot, mode, quantity, peer):
        r = next(
            (
                r
                for r in rows
                if (r.robot, r.mode, r.quantity, r.peer) == (robot, mode, quantity, peer)
            ),
            None,
        )
        return None if r is None or r.status else r.seconds_per_state

    comp = get("puma560", "single", "inverse dynamics", "dhdyn compiled")
    pin_t = get("puma560", "single", "inverse dynamics", "Pinocchio")
    if comp is None or pin_t is None:
        out.append(
            "- compiled single-state ID faster than `pin.rnea` (puma560): not measured "
            "(a peer is unavailable or not in this run)."
        )
    else:
        verdict = "met" if comp < pin_t else f"MISSED: {comp / pin_t:.2f}x Pinocchio's time"
        out.append(
            f"- compiled single-state ID faster than `pin.rnea` (puma560): {_fmt_time(comp)} vs "
            f"{_fmt_time(pin_t)}: {verdict}."
        )
    for robot in ROBOTS:
        comp = get(robot, "batch", "inverse dynamics", "dhdyn compiled")
        best = _pin_best(rows, robot, "batch", "inverse dynamics")
        if comp is None or best is None:
            out.append(
                f"- batched compiled ID >= 5x faster per state than Pinocchio's fastest ({robot}): "
                "not measured (a peer is unavailable or not in this run)."
            )
        else:
            speedup = best / comp
            verdict = (
                "met" if speedup >= 5 else f"MISSED by {5 / speedup:.2f}x (speed-up {speedup:.2f}x)"
            )
            out.append(
                f"- batched compiled ID >= 5x faster per state than Pinocchio's fastest ({robot}): "
                f"{speedup:.2f}x: {verdict}."
            )
    for constants, limit in (("numeric", 450), ("symbolic", 700)):
        c = counts.get(("puma560", constants))
        if c is None:
            out.append(
                f"- puma560 generated ID, {constants} constants, < {limit} operations: not counted."
            )
            continue
        total = c[0]["total"]
        verdict = (
            "met"
            if total < limit
            else f"MISSED by {total - limit} operations ({total / limit:.2f}x)"
        )
        out.append(
            f"- puma560 generated ID, {constants} constants, < {limit} operations: {total}: "
            f"{verdict}."
        )
    return out


def write_report(out: Path, info, rows, symbolic, counts, quick: bool, repeats: int, n_batch: int):
    lines = [
        "# dhdyn benchmarks",
        "",
        "Generated by `python benchmarks/run.py"
        + (" --quick" if quick else "")
        + f" --repeats {repeats}`. Do not edit; rerun it.",
        "",
        f"- code: {info['source']}",
        f"- machine: {info['cpu']}, {info['cores']} cores, {info['os']}",
        f"- versions: {info['versions']}",
        f"- BLAS: {info['openblas']}",
        f"- date: {info['date']}",
        f"- method: each case timed in one process, peers round-robin per repeat (rotated), median "
        f"of {repeats} repeats; batches of {n_batch} seeded random states within the joint "
        "limits. In parentheses: time / Pinocchio's fastest time for the same case in the same run "
        "(below 1 is faster than Pinocchio). Every peer is first checked against dhdyn's NumPy "
        f"path at three states (relative {CHECK_RTOL:g}); a disagreeing peer is not timed. "
        "Times from Python include each library's call overhead. On a shared machine times "
        "move by tens of percent between runs; the ratios within one run move less.",
        "",
    ]
    notes = {}
    for r in rows:
        if r.note:
            notes.setdefault(r.robot, {})[r.peer] = r.note
    for robot in dict.fromkeys(r.robot for r in rows):
        lines += [f"## {robot}", ""]
        for peer, note in notes.get(robot, {}).items():
            lines.append(f"- {peer}: {note}")
        lines += ["", "### One state per call, from Python", ""]
        peers = list(dict.fromkeys(r.peer for r in rows if r.robot == robot))
        lines += results_table(rows, robot, "single", peers, n_batch)
        lines += ["", f"### Batch of {n_batch} states (time per state)", ""]
        lines += results_table(rows, robot, "batch", peers, n_batch)
        lines += [
            "",
            f"'on N': the peer was timed on the first N states of the batch (its whole batch "
            f"would take over {BATCH_BUDGET_S:g} s per measurement); the time is per state.",
        ]
        lines.append("")
    lines += ["## Symbolic derivation (`robot.symbolic()`, constants symbolic)", ""]
    lines += [
        "| robot | " + " | ".join(k for k in ("tau", "B", "C", "phi", "g", "total")) + " |",
        "|---" * 7 + "|",
    ]
    for robot, t in symbolic.items():
        lines.append(
            f"| {robot} | "
            + " | ".join(
                f"{t[k]:.2f} s" if k in t else "-" for k in ("tau", "B", "C", "phi", "g", "total")
            )
            + " |"
        )
    lines += ["", "## Operation counts of the generated inverse dynamics", ""]
    lines += [
        "| robot | constants | multiplications | additions | total | counted by |",
        "|---|---|---|---|---|---|",
    ]
    for (robot, constants), (c, how) in counts.items():
        lines.append(
            f"| {robot} | {constants} | {c.get('multiplications', '-')} | "
            f"{c.get('additions', '-')} | {c.get('total', '-')} | {how} |"
        )
    lines += [
        f"| general recursive Newton-Euler, 6 joints (Hollerbach 1980) | - | "
        f"{HOLLERBACH_1980[0]} | {HOLLERBACH_1980[1]} | {sum(HOLLERBACH_1980)} | "
        "published figure |",
        f"| PUMA 560, SymPyBotics | symbolic | - | - | {SYMPYBOTICS_PUMA_OPS} | "
        "published figure (sympybotics is not on the package index: not rerun) |",
        "",
        "dhdyn.codegen.operation_counts: multiplications = mults + divs, additions = adds, the "
        "total also counts trig and other calls. The sympy fallback (used where the code "
        "generator is missing or fails): multiplications = MUL + DIV + POW nodes, additions = "
        "ADD + SUB + NEG, the total also counts sin and cos.",
        "",
        "## Targets",
        "",
    ]
    lines += target_lines(rows, counts)
    lines.append("")
    lines += kept_sections(out / "RESULTS.md")
    (out / "RESULTS.md").write_text("\n".join(lines), encoding="utf-8")


def kept_sections(path: Path) -> list[str]:
    """Sections other benchmark scripts maintain in RESULTS.md, between
    ``<!-- section:NAME -->`` and ``<!-- /section:NAME -->`` (benchmarks/regressor.py): kept."""
    import re

    if not path.is_file():
        return []
    text = path.read_text(encoding="utf-8")
    found = re.findall(r"<!-- section:([\w-]+) -->.*?<!-- /section:\1 -->", text, flags=re.S)
    blocks = []
    for name in found:
        start = text.index(f"<!-- section:{name} -->")
        end = text.index(f"<!-- /section:{name} -->") + len(f"<!-- /section:{name} -->")
        blocks += [text[start:end], ""]
    return blocks


def write_section(out: Path, begin: str, end: str, text: str) -> None:
    """Replace the section between ``begin`` and ``end`` of ``out/RESULTS.md`` with ``text``
    (which carries both markers), or append it; the rest of the file stays."""
    path = out / "RESULTS.md"
    old = path.read_text(encoding="utf-8") if path.is_file() else ""
    if begin in old and end in old:
        head, rest = old.split(begin, 1)
        tail = rest.split(end, 1)[1].lstrip("\n")
        new = head + text + tail
    else:
        new = old.rstrip("\n") + ("\n\n" if old else "") + text
    path.write_text(new, encoding="utf-8")


def write_chart(out: Path, rows: list[Row]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    peers = [p for p in dict.fromkeys(r.peer for r in rows) if not p.startswith("Pinocchio")]
    robots = list(dict.fromkeys(r.robot for r in rows))
    fig, axes = plt.subplots(len(robots), 2, figsize=(12, 3.6 * len(robots)), squeeze=False)
    colors = {
        "dhdyn NumPy": "tab:blue",
        "dhdyn compiled": "tab:green",
        "Robotics Toolbox": "tab:orange",
    }
    for i, robot in enumerate(robots):
        for j, mode in enumerate(("single", "batch")):
            ax = axes[i][j]
            x = np.arange(len(QUANTITIES))
            width = 0.8 / max(1, len(peers))
            for k, peer in enumerate(peers):
                ratios = []
                for quantity in QUANTITIES:
                    best = _pin_best(rows, robot, mode, quantity)
                    r = next(
                        (
                            r
                            for r in rows
                            if (r.robot, r.mode, r.quantity, r.peer)
                            == (robot, mode, quantity, peer)
                        ),
                        None,
                    )
                    ok = r is not None and not r.status and best
                    ratios.append(r.seconds_per_state / best if ok else np.nan)
                label = peer if np.isfinite(ratios).any() else f"{peer} (not timed)"
                ax.bar(
                    x + (k - (len(peers) - 1) / 2) * width,
                    ratios,
                    width,
                    label=label,
                    color=colors.get(peer),
                )
            ax.axhline(1.0, color="black", linewidth=1)
            ax.set_yscale("log")
            ax.set_xticks(x, [q.replace(" ", "\n") for q in QUANTITIES], fontsize=8)
            ax.set_ylabel("time / Pinocchio's time")
            title = "one state per call" if mode == "single" else "per state, batched"
            ax.set_title(f"{robot}: {title} (below 1 = faster than Pinocchio)", fontsize=10)
            ax.grid(axis="y", which="both", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / (3.6 * len(robots))))
    fig.savefig(out / "results.png", dpi=110)
    plt.close(fig)


def _short(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return text[:120].replace("|", "/")


# --- main ----------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark dhdyn against Pinocchio and the Robotics Toolbox.",
        epilog="example: python benchmarks/run.py --quick --out /tmp/bench",
    )
    parser.add_argument("--quick", action="store_true", help="tiny sizes: a smoke run of seconds")
    parser.add_argument(
        "--repeats", type=int, default=None, help="repeats per case (default 7, quick 1)"
    )
    parser.add_argument(
        "--out", default=str(Path(__file__).parent), help="folder for RESULTS.md and results.png"
    )
    args = parser.parse_args(argv)
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 7)
    if repeats < 1:
        parser.error("--repeats must be at least 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    n_batch = N_BATCH_QUICK if args.quick else N_BATCH
    robots = QUICK_ROBOTS if args.quick else ROBOTS
    target_s = 0.002 if args.quick else 0.05
    rng = np.random.default_rng(20231506)
    rows: list[Row] = []
    counts: dict = {}
    symbolic: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in robots:
            robot = dhdyn.load(name)
            doc = urdf_from_robot(robot)
            path = os.path.join(tmp, f"{name}.urdf")
            doc.write(path)
            impls = [_dhdyn_impl("dhdyn NumPy", robot), compiled_impl(robot)]
            impls += pinocchio_impls(robot, path, doc)
            impls.append(toolbox_impl(robot, doc))
            rows += benchmark_robot(
                robot, impls, repeats=repeats, n_batch=n_batch, target_s=target_s, rng=rng
            )
    for name in robots:
        robot = dhdyn.load(name)
        print(f"  {name}: symbolic derivation and operation counts", file=sys.stderr, flush=True)
        symbolic[name] = symbolic_timings(robot)
        for constants in ("numeric", "symbolic"):
            counts[(name, constants)] = operation_counts(robot, constants)
    write_report(out, machine(), rows, symbolic, counts, args.quick, repeats, n_batch)
    write_chart(out, rows)
    print(f"wrote {out / 'RESULTS.md'} and {out / 'results.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
