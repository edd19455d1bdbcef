"""Inverse kinematics: a batched numeric solver for any arm, closed forms for the RCM arms.

Numeric solver (:func:`solve_numeric`). Levenberg-Marquardt on the pose error of the tool in the
world, vectorised over targets: every iteration is one batched forward-kinematics-and-Jacobian
call for all targets still running. The error is ``e = [p_t - p; log(R_t R^T)]`` (metres and
radians, world frame), which the world-frame geometric Jacobian ``[v; w]`` maps exactly to
first order. A step ``dq = (J^T J + lambda I)^-1 J^T e`` is clipped to the joint limits and
accepted when it lowers ``|e|`` (lambda / 10), else rejected (lambda * 10). Targets still
running after ``max_iter`` restart from random configurations inside the limits, up to
``restarts`` times. A target none of whose tries converges is ``not_converged`` (a statement
about the solver: the restarts found no solution, the target may still be reachable); if a
solve without the joint limits reaches it, ``limits`` (reachable, but not inside the limits).
Only a closed form, which gives every branch, says ``unreachable``.

Closed forms (:data:`CLOSED_FORMS`) return every branch:

- ``davinci-xi``: the notes' constrained chain is equivalent to the reduced table DH*
  (tip p = d (-cos t1 cos t2, -sin t1 cos t2, sin t2) about the RCM at the origin, with the
  insertion d = d5 of the offset coordinates, ERRATA point 1); a tip position gives four
  branches, d = +-|p| and t2 or pi - t2.
- ``dvrk-psm``: the published dVRK PSM modified DH (PSM.json and the Large Needle Driver tool:
  yaw, pitch, insertion, roll, wrist pitch, wrist yaw, tooltip offset); a tool pose gives up to
  eight branches (the wrist-pitch axis sign, the shaft sign, the pitch branch).

A robot file declares its closed form (``[ik] closed_form = "dvrk-psm"``); a declared form is
used only when it reproduces the robot's own forward kinematics (checked at random
configurations the first time); otherwise the numeric solver runs. The forms themselves
are in :mod:`dhdyn.kinematics.ik_closed_form` (their names are importable from here too).
"""

from __future__ import annotations

import enum
import weakref
from dataclasses import dataclass

import numpy as np

from dhdyn.errors import DhdynError
from dhdyn.kinematics.ik_closed_form import (
    CLOSED_FORMS,
    RCM_TOL,
    BoundClosedForm,
    ClosedForm,
    PsmGeometry,
    davinci_xi_branches,
    psm_branches,
    psm_forward,
    refuse_rcm,
    rot_x,
)
from dhdyn.model.robot_model import Convention, JointType
from dhdyn.states import check_states

__all__ = [
    "CLOSED_FORMS",
    "RCM_TOL",
    "BoundClosedForm",
    "Bounds",
    "ChainKinematics",
    "ClosedForm",
    "IKStatus",
    "PsmGeometry",
    "closed_form_for",
    "davinci_xi_branches",
    "inverse_kinematics",
    "manipulability",
    "pose_error",
    "psm_branches",
    "psm_forward",
    "rotation_log",
    "solve_numeric",
]


class IKStatus(enum.StrEnum):
    """Outcome of one inverse-kinematics target."""

    CONVERGED = "converged"
    """A solution inside the joint limits, to the tolerance."""
    LIMITS = "limits"
    """The target is reached only outside the joint limits (the solution returned)."""
    NOT_CONVERGED = "not_converged"
    """The numeric solver's tries (``restarts`` random starts) did not reach the target, with
    or without the limits; the best try is returned. The target may still be reachable (more
    restarts, another ``q0``)."""
    UNREACHABLE = "unreachable"
    """A closed form's every branch misses the target: no configuration reaches it."""


# --- orientation error ---------------------------------------------------------------------------
def rotation_log(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle) of rotations R, shape (N, 3, 3) -> (N, 3)."""
    v = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    s = 0.5 * np.linalg.norm(v, axis=1)
    c = 0.5 * (np.trace(R, axis1=1, axis2=2) - 1.0)
    angle = np.arctan2(s, c)
    out = np.empty_like(v)
    small = s < 1e-9
    big = ~small
    out[big] = v[big] * (angle[big] / (2 * s[big]))[:, None]
    near_zero = small & (c > 0)
    out[near_zero] = 0.5 * v[near_zero]  # angle ~ s: first order is exact enough
    flip = small & (c <= 0)  # angle ~ pi: the axis from R + I
    for k in np.flatnonzero(flip):
        B = R[k] + np.eye(3)
        col = B[:, np.argmax(np.linalg.norm(B, axis=0))]
        axis = col / np.linalg.norm(col)
        out[k] = axis * angle[k]
    return out


def pose_error(R, p, R_t, p_t, position_only: bool) -> np.ndarray:
    """[p_t - p; log(R_t R^T)], shape (N, 6) (or (N, 3) for position only)."""
    ep = p_t - p
    if position_only:
        return ep
    return np.concatenate([ep, rotation_log(R_t @ R.transpose(0, 2, 1))], axis=1)


# --- the numeric solver -------------------------------------------------------------------------
@dataclass(frozen=True)
class Bounds:
    """Joint limits per coordinate (inf where none) and the range random restarts draw from."""

    lower: np.ndarray
    upper: np.ndarray
    sample_lower: np.ndarray
    sample_upper: np.ndarray

    @classmethod
    def of(cls, robot) -> Bounds:
        limits = robot.model.limit_arrays
        return cls(limits.lower, limits.upper, *robot.model.sampling_range)


def solve_numeric(
    pose_jacobian,
    dof: int,
    R_t: np.ndarray | None,
    p_t: np.ndarray,
    q0: np.ndarray,
    bounds: Bounds,
    *,
    position_only: bool = False,
    tol: float = 1e-10,
    max_iter: int = 100,
    restarts: int = 20,
    seed: int = 0,
    use_limits: bool = True,
    step_limit: float = 1.0,
):
    """Batched damped least squares (Levenberg-Marquardt) from ``q0``, with restarts.

    One loop runs every target: a target whose start has used ``max_iter`` iterations, or whose
    damping has grown to its cap (no step lowers the error: a local minimum, or stuck on a
    limit), restarts from a random configuration inside the limits, at most ``restarts`` times.
    A restarted target's new start is evaluated with the next iteration's batch.

    Parameters
    ----------
    pose_jacobian : callable
        ``q (M, dof) -> (R (M, 3, 3), p (M, 3), J (M, 6, dof))``: the tool pose and its
        world-frame geometric Jacobian.
    R_t : ndarray, shape (N, 3, 3), or None for position only
    p_t : ndarray, shape (N, 3)
    q0 : ndarray, shape (N, dof)
    bounds : Bounds
    tol : float
        Converged when the error norm (m and rad) is below it.
    step_limit : float
        Largest joint step per iteration (rad or m): keeps the first steps from far starts sane.

    Returns
    -------
    q : ndarray, shape (N, dof)
        Each target's best configuration.
    error : ndarray, shape (N,)
        Its error norm.
    """
    rng = np.random.default_rng(seed)
    n = p_t.shape[0]
    lower = bounds.lower if use_limits else np.full(dof, -np.inf)
    upper = bounds.upper if use_limits else np.full(dof, np.inf)
    rows = slice(0, 3) if position_only else slice(0, 6)
    q = np.clip(np.array(q0, dtype=float), lower, upper)
    R, p, J = pose_jacobian(q)
    J = np.array(J)
    e = pose_error(R, p, R_t, p_t, position_only)
    err = np.linalg.norm(e, axis=1)
    q_best, err_best = q.copy(), err.copy()
    lam = np.full(n, 1e-2)
    age = np.zeros(n, dtype=int)
    tries = np.zeros(n, dtype=int)
    fresh = np.zeros(n, dtype=bool)
    active = np.flatnonzero(err >= tol)
    for _ in range((max_iter + 1) * (restarts + 1)):
        if active.size == 0:
            break
        stepping = active[~fresh[active]]
        q_try = q[active].copy()
        if stepping.size:
            dq = _damped_step(J[stepping][:, rows, :], e[stepping], lam[stepping], step_limit)
            q_try[~fresh[active]] = np.clip(q[stepping] + dq, lower, upper)
        R2, p2, J2 = pose_jacobian(q_try)
        e2 = pose_error(R2, p2, None if R_t is None else R_t[active], p_t[active], position_only)
        err2 = np.linalg.norm(e2, axis=1)
        ok = (err2 < err[active]) | fresh[active]
        good, bad = active[ok], active[~ok]
        q[good], e[good], err[good], J[good] = q_try[ok], e2[ok], err2[ok], J2[ok]
        lam[good] = np.maximum(lam[good] * 0.1, 1e-12)
        lam[bad] = np.minimum(lam[bad] * 10.0, 1e8)
        fresh[active] = False
        age[active] += 1
        improved = active[err[active] < err_best[active]]
        q_best[improved], err_best[improved] = q[improved], err[improved]
        active = active[err[active] >= tol]
        stalled = active[(age[active] >= max_iter) | (lam[active] >= 1e8)]
        out = stalled[tries[stalled] >= restarts]
        active = np.setdiff1d(active, out, assume_unique=True)
        again = stalled[tries[stalled] < restarts]
        if again.size:
            q[again] = rng.uniform(bounds.sample_lower, bounds.sample_upper, (again.size, dof))
            q[again] = np.clip(q[again], lower, upper)
            err[again], fresh[again], lam[again], age[again] = np.inf, True, 1e-2, 0
            tries[again] += 1
    return q_best, err_best


def _damped_step(J: np.ndarray, e: np.ndarray, lam: np.ndarray, step_limit: float) -> np.ndarray:
    """Levenberg-Marquardt steps dq = (J^T J + lambda I)^-1 J^T e, shape (M, dof), for J (M,
    rows, dof), e (M, rows) and lambda (M,), each scaled so that no joint moves more than
    ``step_limit``."""
    JT = J.transpose(0, 2, 1)
    A = JT @ J + lam[:, None, None] * np.eye(J.shape[2])
    g = np.einsum("nij,nj->ni", JT, e)
    dq = np.linalg.solve(A, g[..., None])[..., 0]
    size = np.abs(dq).max(axis=1)
    dq *= np.minimum(1.0, step_limit / np.maximum(size, 1e-300))[:, None]
    return dq


class ChainKinematics:
    """Tool pose and world Jacobian for the solver, written for speed on small batches.

    The same kinematics as :meth:`dhdyn.Robot.forward_kinematics` and ``jacobian`` (checked
    against them in the tests), with each row split into a constant 4x4 factor and its motion
    about z, so an iteration costs a few stacked matrix products instead of the general
    recursion's many small operations. Only for affine couplings (every shipped model).

    Parameters
    ----------
    kinematics : dhdyn.kinematics.forward.NumericKinematics
        The model's numeric kinematics (``robot.numeric_kinematics``), whose coupling,
        row numbers, base and tool it uses.
    """

    def __init__(self, kinematics):
        model = kinematics.model
        self.modified = model.convention is Convention.MODIFIED
        self.coupling = kinematics.coupling
        self.Jc = np.asarray(self.coupling.J, dtype=float)
        self.params = kinematics.params
        self.parents = [j.parent for j in model.joints]
        self.kinds = [j.type for j in model.joints]
        self.path = model.ancestors(model.n_joints - 1)
        self.REVOLUTE, self.PRISMATIC = JointType.REVOLUTE, JointType.PRISMATIC
        base, tool = kinematics.base_tool
        self.base = np.eye(4) if base is None else _hom(*base)
        self.tool = np.eye(4) if tool is None else _hom(*tool)
        self.pre, self.post = [], []
        for row in self.params:
            if row.origin is not None:
                self.pre.append(_hom(*row.origin))
                self.post.append(None)
                continue
            d, theta, a, alpha = (0.0 if v is None else float(v) for v in row.entries(0.0))
            # modified: Rx(alpha) Tx(a) [Rz Tz]; standard: [Rz Tz] Tx(a) Rx(alpha)
            self.pre.append(_hom(rot_x(np.array(alpha)), np.array([a, 0.0, 0.0])))
            self.post.append((row.variable, theta, d))

    def __call__(self, q: np.ndarray):
        n = q.shape[0]
        qj = self.coupling.values(q)
        frames = []
        for i, (pre, post) in enumerate(zip(self.pre, self.post, strict=True)):
            if post is None:
                local = np.broadcast_to(pre, (n, 4, 4))
            else:
                var, theta, d = post
                th = qj[:, i] + theta if var == "theta" else np.full(n, theta)
                dd = qj[:, i] + d if var == "d" else np.full(n, d)
                M = np.zeros((n, 4, 4))
                c, s_ = np.cos(th), np.sin(th)
                M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1] = c, -s_, s_, c
                M[:, 2, 2] = M[:, 3, 3] = 1.0
                M[:, 2, 3] = dd
                local = pre @ M if self.modified else M @ pre
            parent = self.parents[i]
            frames.append(self.base @ local if parent < 0 else frames[parent] @ local)
        T = frames[-1] @ self.tool
        p_tool = T[:, :3, 3]
        Jg = np.zeros((n, 6, len(frames)))
        for i in self.path:
            kind = self.kinds[i]
            if kind is not self.REVOLUTE and kind is not self.PRISMATIC:
                continue
            if self.modified:
                F = frames[i]
            elif self.parents[i] >= 0:
                F = frames[self.parents[i]]
            else:
                F = np.broadcast_to(self.base, (n, 4, 4))
            z, o = F[:, :3, 2], F[:, :3, 3]
            if kind is self.REVOLUTE:
                Jg[:, :3, i] = np.cross(z, p_tool - o)
                Jg[:, 3:, i] = z
            else:
                Jg[:, :3, i] = z
        return T[:, :3, :3], p_tool, Jg @ self.Jc


def _hom(R, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


_CLOSED_FORM_OF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Robot -> its fitted closed form (or None), found once per robot object."""
_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""NumericKinematics -> the solver's ChainKinematics of it, made once."""


def closed_form_for(robot) -> BoundClosedForm | None:
    """The closed form of ``robot`` if it has one and it reproduces the robot's kinematics
    (checked at random configurations; the PSM's tool tail is fitted as a constant
    transform, coordinates after the form's must not move the tool)."""
    try:
        return _CLOSED_FORM_OF[robot]
    except KeyError:
        found = _CLOSED_FORM_OF[robot] = _fit_closed_form(robot)
        return found


def _fit_closed_form(robot) -> BoundClosedForm | None:
    declared = robot.model.ik_closed_form  # the robot file's [ik] closed_form
    if declared is None or robot.dof < CLOSED_FORMS[declared].core:
        return None
    form = CLOSED_FORMS[declared]
    core = form.core
    if form.position_only and robot.model.tool is not None:
        _, pt = robot.numeric_kinematics.base_tool[1]
        if np.any(pt):
            return None  # a tool offset moves the tip off the shaft's end
    rng = np.random.default_rng(7)
    bounds = Bounds.of(robot)
    q = rng.uniform(bounds.sample_lower, bounds.sample_upper, (4, robot.dof))
    T = _frame0_poses(robot, robot.forward_kinematics(q))
    if core < robot.dof and np.abs(robot.jacobian(q)[:, :, core:]).max() > 1e-12:
        return None
    X_inv = np.eye(4)
    if not form.position_only:
        X = np.linalg.inv(form.forward(q[:1, :core])[0]) @ T[0]
        X_inv = np.linalg.inv(X)
    bound = BoundClosedForm(form, core, X_inv, robot.dof)
    try:
        branches = bound.solve(T, q)
    except DhdynError:
        return None
    for k in range(q.shape[0]):
        ok = np.isfinite(branches[k]).all(axis=1)
        if not ok.any():
            return None
        reached = robot.forward_kinematics(branches[k][ok])[:, :3]
        world = robot.forward_kinematics(q[k])[:3]
        if form.position_only:
            reached, world = reached[:, :, 3], world[:, 3]
        if np.abs(reached - world).max() > 1e-9:
            return None
    return bound


def _frame0_poses(robot, T_world: np.ndarray, tool: bool = True) -> np.ndarray:
    """World targets as poses of the last frame in frame 0 (base and tool removed; with
    ``tool=False`` the tool point's pose in frame 0)."""
    base, tool_pair = robot.numeric_kinematics.base_tool
    if not tool:
        tool_pair = None
    T = np.array(T_world, dtype=float)
    if base is not None:
        Rb, pb = base
        T[:, :3, 3] = (T[:, :3, 3] - pb) @ Rb
        T[:, :3, :3] = Rb.T @ T[:, :3, :3]
    if tool_pair is not None:
        Rt, pt = tool_pair
        inv = np.eye(4)
        inv[:3, :3] = Rt.T
        inv[:3, 3] = -Rt.T @ pt
        T = T @ inv
    return T


# --- the public entry -----------------------------------------------------------------------------
def inverse_kinematics(
    robot,
    T,
    q0=None,
    *,
    position_only: bool | None = None,
    method: str = "auto",
    all_solutions: bool = False,
    tol: float = 1e-10,
    max_iter: int = 30,
    restarts: int = 50,
    seed: int = 0,
    kinematics=None,
):
    """Joint coordinates placing the tool at ``T``; see :meth:`dhdyn.Robot.inverse_kinematics`."""
    if method not in ("auto", "numeric", "closed-form"):
        raise ValueError(f"method must be 'auto', 'numeric' or 'closed-form', not {method!r}")
    targets, batched, positions = _targets(T)
    form = closed_form_for(robot) if method != "numeric" else None
    if method == "closed-form" and form is None:
        declared = robot.model.ik_closed_form
        if declared is None:
            why = (
                "its file declares none ([ik] closed_form = one of "
                f"{', '.join(sorted(CLOSED_FORMS))})"
            )
        else:
            why = f"its file declares {declared!r}, which does not reproduce its kinematics"
        raise ValueError(f"{robot.name} has no closed-form inverse kinematics: {why}")
    if position_only is None:
        position_only = positions or (form is not None and form.position_only)
    if positions and not position_only:
        raise ValueError("T of shape (3,) or (N, 3) is a position: use position_only=True")
    if all_solutions and form is None:
        raise ValueError(f"all_solutions needs a closed form; {robot.name} has none")
    n = targets.shape[0]
    bounds = Bounds.of(robot)
    if form is not None and (all_solutions or not positions or form.position_only):
        if not form.position_only and position_only:
            form = None  # a position alone does not fix the PSM's six joints
    if form is not None:
        T0 = _frame0_poses(robot, targets)
        rcm = np.asarray(robot.model.rcm.point) if robot.model.rcm else np.zeros(3)
        refuse_rcm(
            np.linalg.norm(_frame0_poses(robot, targets, tool=False)[:, :3, 3] - rcm, axis=1)
        )
        branches = form.solve(T0, _starts(robot, q0, n))
        status = _branch_status(robot, branches, targets, bounds, position_only, tol)
        if all_solutions:
            return (branches, status) if batched else (branches[0], status[0])
        q, st = _pick(branches, status, q0, robot.dof, n)
        return (q, st) if batched else (q[0], st[0])
    start = _starts(robot, q0, n)
    pose_jacobian = _pose_jacobian_of(robot, kinematics)
    R_t = None if position_only else targets[:, :3, :3]
    p_t = targets[:, :3, 3]
    options = dict(
        position_only=position_only, tol=tol, max_iter=max_iter, restarts=restarts, seed=seed
    )
    q, err = solve_numeric(pose_jacobian, robot.dof, R_t, p_t, start, bounds, **options)
    status = np.where(err < tol, IKStatus.CONVERGED.value, IKStatus.NOT_CONVERGED.value)
    failed = np.flatnonzero(err >= tol)
    if failed.size and np.isfinite(bounds.lower).any():
        q_free, err_free = solve_numeric(
            pose_jacobian,
            robot.dof,
            None if R_t is None else R_t[failed],
            p_t[failed],
            start[failed],
            bounds,
            use_limits=False,
            **{**options, "restarts": min(restarts, 5)},
        )
        reached = err_free < tol
        status[failed[reached]] = IKStatus.LIMITS.value
        q[failed[reached]] = q_free[reached]
    status = np.array([IKStatus(s) for s in status], dtype=object)
    return (q, status) if batched else (q[0], status[0])


def _targets(T):
    arr = np.asarray(T, dtype=float)
    if arr.shape == (4, 4) or (arr.ndim == 3 and arr.shape[1:] == (4, 4)):
        batched = arr.ndim == 3
        poses = arr.reshape(-1, 4, 4)
        positions = False
    elif arr.shape == (3,) or (arr.ndim == 2 and arr.shape[1] == 3):
        batched = arr.ndim == 2
        p = arr.reshape(-1, 3)
        poses = np.broadcast_to(np.eye(4), (p.shape[0], 4, 4)).copy()
        poses[:, :3, 3] = p
        positions = True
    else:
        raise ValueError(
            f"T must be a pose (4, 4), poses (N, 4, 4), a position (3,) or positions (N, 3); "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(poses)):
        raise ValueError("T contains NaN or inf")
    if not positions:
        R = poses[:, :3, :3]
        bad = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2)) > 1e-6
        if bad.any():
            raise ValueError(f"T[{int(np.flatnonzero(bad)[0])}] has no rotation in its 3x3 block")
    return poses, batched, positions


def _starts(robot, q0, n):
    if q0 is None:
        bounds = Bounds.of(robot)
        mid = 0.5 * (bounds.sample_lower + bounds.sample_upper)
        return np.broadcast_to(mid, (n, robot.dof)).copy()
    q, batched = check_states("q0", q0, robot.dof)
    if batched and q.shape[0] != n:
        raise ValueError(f"q0 has {q.shape[0]} states for {n} targets")
    return np.broadcast_to(q, (n, robot.dof)).copy()


def _pose_jacobian_of(robot, kinematics):
    if kinematics is None:
        numeric = robot.numeric_kinematics
        if not numeric.coupling.is_affine:
            return numeric.pose_jacobian
        cached = _CHAINS.get(numeric)
        if cached is None:
            cached = _CHAINS[numeric] = ChainKinematics(numeric)
        return cached

    def evaluate(q):
        T = np.asarray(kinematics.forward_kinematics(q)).reshape(-1, 4, 4)
        J = np.asarray(kinematics.jacobian(q)).reshape(q.shape[0], 6, robot.dof)
        return T[:, :3, :3], T[:, :3, 3], J

    return evaluate


def _branch_status(robot, branches, targets, bounds, position_only, tol):
    n, b, dof = branches.shape
    status = np.full((n, b), IKStatus.UNREACHABLE, dtype=object)
    finite = np.isfinite(branches).all(axis=2)
    flat = np.where(finite[..., None], branches, 0.0).reshape(-1, dof)
    R, p, _ = robot.numeric_kinematics.pose_jacobian(flat)
    rep = np.repeat(targets, b, axis=0)
    err = np.linalg.norm(
        pose_error(R, p, rep[:, :3, :3], rep[:, :3, 3], position_only), axis=1
    ).reshape(n, b)
    inside = np.all((branches >= bounds.lower - 1e-12) & (branches <= bounds.upper + 1e-12), axis=2)
    reached = finite & (err < max(tol, 1e-9))
    status[reached & inside] = IKStatus.CONVERGED
    status[reached & ~inside] = IKStatus.LIMITS
    return status


def _pick(branches, status, q0, dof, n):
    """Per target, the converged branch nearest q0 (else a limits one, else the first)."""
    q_ref = np.zeros((n, dof)) if q0 is None else np.broadcast_to(np.asarray(q0, float), (n, dof))
    rank = np.where(status == IKStatus.CONVERGED, 0, np.where(status == IKStatus.LIMITS, 1, 2))
    dist = np.nan_to_num(np.linalg.norm(branches - q_ref[:, None, :], axis=2), nan=np.inf)
    key = rank * 1e6 + np.minimum(dist, 1e5)
    best = np.argmin(key, axis=1)
    idx = np.arange(n)
    return branches[idx, best], status[idx, best]


def manipulability(J: np.ndarray, axes: str = "all") -> np.ndarray:
    """Yoshikawa's measure sqrt(det(J J^T)) of Jacobians (N, 6, dof) -> (N,)."""
    rows = {"all": slice(0, 6), "trans": slice(0, 3), "rot": slice(3, 6)}
    if axes not in rows:
        raise ValueError(f"axes must be 'all', 'trans' or 'rot', not {axes!r}")
    Js = J[:, rows[axes], :]
    return np.sqrt(np.maximum(np.linalg.det(Js @ Js.transpose(0, 2, 1)), 0.0))
