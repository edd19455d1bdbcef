"""Closed-form inverse kinematics of the RCM arms: every branch, from the arms' geometry.

- ``davinci-xi``: the notes' constrained chain is equivalent to the reduced table DH*
  (tip p = d (-cos t1 cos t2, -sin t1 cos t2, sin t2) about the RCM at the origin, with the
  insertion d = d5 of the offset coordinates, ERRATA point 1); a tip position gives four
  branches, d = +-|p| and t2 or pi - t2.
- ``dvrk-psm``: the published dVRK PSM modified DH (PSM.json and the Large Needle Driver tool:
  yaw, pitch, insertion, roll, wrist pitch, wrist yaw, tooltip offset); a tool pose gives up to
  eight branches (the wrist-pitch axis sign, the shaft sign, the pitch branch).

Written out here, independent of the robot-file machinery. :mod:`dhdyn.kinematics.ik` fits a
form to a robot (:func:`dhdyn.kinematics.ik.closed_form_for`) only where it reproduces the
robot's own forward kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dhdyn.errors import DhdynError

RCM_TOL = 1e-9
"""Targets closer than this (m) to the remote centre of motion are refused."""


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def davinci_xi_branches(p: np.ndarray) -> np.ndarray:
    """Every (theta1, theta2, d5) placing the Xi's tip at p (frame 0), shape (N, 4, 3).

    Raises
    ------
    DhdynError
        For a target at the remote centre of motion (the origin): every orientation of the
        shaft reaches it, so the joint angles are undefined.
    """
    r = np.linalg.norm(p, axis=1)
    refuse_rcm(r)
    out = np.empty((p.shape[0], 4, 3))
    k = 0
    for d_sign in (1.0, -1.0):
        d = d_sign * r
        s2 = np.clip(p[:, 2] / d, -1.0, 1.0)
        base = np.arcsin(s2)
        for t2 in (base, np.pi - base):
            c2 = np.cos(t2)
            scale = d * c2
            on_axis = np.abs(scale) < 1e-15
            safe = np.where(on_axis, 1.0, scale)
            t1 = np.where(on_axis, 0.0, np.arctan2(-p[:, 1] / safe, -p[:, 0] / safe))
            out[:, k] = np.stack([_wrap(t1), _wrap(t2), d], axis=1)
            k += 1
    return out


@dataclass(frozen=True)
class PsmGeometry:
    """The dVRK PSM's published lengths (m) and the Large Needle Driver's tooltip offset."""

    l_rcc: float = 0.4318
    l_tool: float = 0.4162
    l_p2y: float = 0.0091
    tooltip: tuple = ((0.0, -1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0102), (-1.0, 0.0, 0.0, 0.0))

    @property
    def tooltip_matrix(self) -> np.ndarray:
        return np.vstack([np.array(self.tooltip), [0.0, 0.0, 0.0, 1.0]])


def rot_x(a):
    """Rotations about x by the angles ``a``, shape ``a.shape + (3, 3)``."""
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack(
        [np.stack([one, zero, zero], -1), np.stack([zero, c, -s], -1), np.stack([zero, s, c], -1)],
        -2,
    )


def rot_z(a):
    """Rotations about z by the angles ``a``, shape ``a.shape + (3, 3)``."""
    c, s = np.cos(a), np.sin(a)
    one, zero = np.ones_like(c), np.zeros_like(c)
    return np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)],
        -2,
    )


def psm_forward(
    q: np.ndarray, geometry: PsmGeometry = PsmGeometry(), tooltip: bool = True
) -> np.ndarray:
    """Tool pose of the dVRK PSM modified DH (six joints), shape (N, 4, 4) for q (N, 6);
    without ``tooltip``, the pose of the last DH frame.

    Written out here, independent of the robot-file machinery: it is what the closed form is
    checked against (and what a robot must reproduce for the closed form to be used for it).
    """
    rows = [
        (np.pi / 2, 0.0, q[:, 0] + np.pi / 2, 0.0 * q[:, 0]),
        (-np.pi / 2, 0.0, q[:, 1] - np.pi / 2, 0.0 * q[:, 0]),
        (np.pi / 2, 0.0, 0.0 * q[:, 0], q[:, 2] - geometry.l_rcc),
        (0.0, 0.0, q[:, 3], 0.0 * q[:, 0] + geometry.l_tool),
        (-np.pi / 2, 0.0, q[:, 4] - np.pi / 2, 0.0 * q[:, 0]),
        (-np.pi / 2, geometry.l_p2y, q[:, 5] - np.pi / 2, 0.0 * q[:, 0]),
    ]
    n = q.shape[0]
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for alpha, a, theta, d in rows:
        step = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        Rx = rot_x(np.full(n, alpha))
        step[:, :3, :3] = Rx @ rot_z(theta)
        step[:, :3, 3] = np.stack([np.full(n, a), -np.sin(alpha) * d, np.cos(alpha) * d], -1)
        T = T @ step
    return T @ geometry.tooltip_matrix if tooltip else T


def psm_branches(
    T: np.ndarray, geometry: PsmGeometry = PsmGeometry(), tooltip: bool = True
) -> np.ndarray:
    """Every six-joint solution of the dVRK PSM for tool poses T (frame 0), shape (N, 8, 6);
    without ``tooltip``, T are poses of the last DH frame.

    Branches that do not exist (a degenerate wrist) are NaN.

    Raises
    ------
    DhdynError
        For a target at the remote centre of motion.
    """
    tip = T if tooltip else T @ geometry.tooltip_matrix
    refuse_rcm(np.linalg.norm(tip[:, :3, 3], axis=1))
    T6 = T @ np.linalg.inv(geometry.tooltip_matrix) if tooltip else T
    R6, p6 = T6[:, :3, :3], T6[:, :3, 3]
    z6 = R6[:, :, 2]
    normal = np.cross(z6, p6)
    size = np.linalg.norm(normal, axis=1, keepdims=True)
    n = T.shape[0]
    out = np.full((n, 8, 6), np.nan)
    k = 0
    for w_sign in (1.0, -1.0):
        z5 = w_sign * normal / np.where(size > 0, size, 1.0)
        x5 = np.cross(z6, z5)
        o5 = p6 - geometry.l_p2y * x5
        r5 = np.linalg.norm(o5, axis=1)
        for s_sign in (1.0, -1.0):
            u = s_sign * o5 / np.where(r5 > 0, r5, 1.0)[:, None]  # shaft direction z3
            q3 = s_sign * r5 + geometry.l_rcc - geometry.l_tool
            base = np.arcsin(np.clip(-u[:, 1], -1.0, 1.0))
            for q2 in (base, np.pi - base):
                c2 = np.cos(q2)
                safe = np.where(np.abs(c2) < 1e-15, 1.0, c2)
                q1 = np.arctan2(u[:, 0] / safe, -u[:, 2] / safe)
                R03 = rot_x(np.full(n, np.pi / 2)) @ rot_z(q1 + np.pi / 2)
                R03 = R03 @ rot_x(np.full(n, -np.pi / 2)) @ rot_z(q2 - np.pi / 2)
                R03 = R03 @ rot_x(np.full(n, np.pi / 2))
                z5_3 = np.einsum("nji,nj->ni", R03, z5)
                q4 = np.arctan2(-z5_3[:, 0], z5_3[:, 1])
                M = (R03 @ rot_z(q4) @ rot_x(np.full(n, -np.pi / 2))).transpose(0, 2, 1) @ R6
                a = np.arctan2(-M[:, 0, 2], M[:, 1, 2])
                b = np.arctan2(-M[:, 2, 0], -M[:, 2, 1])
                sol = np.stack(
                    [
                        _wrap(q1),
                        _wrap(q2),
                        q3,
                        _wrap(q4),
                        _wrap(a + np.pi / 2),
                        _wrap(b + np.pi / 2),
                    ],
                    axis=1,
                )
                sol[(size[:, 0] < 1e-12) | (np.abs(c2) < 1e-15)] = np.nan
                out[:, k] = sol
                k += 1
    return out


def refuse_rcm(r: np.ndarray):
    """DhdynError for the first target at distance ``r`` < :data:`RCM_TOL` from the RCM."""
    at = np.flatnonzero(r < RCM_TOL)
    if at.size:
        raise DhdynError(
            f"target {int(at[0])} is at the remote centre of motion (|p| = {r[at[0]]:.3g} m): "
            "every shaft direction reaches it, the joint angles are undefined"
        )


@dataclass(frozen=True)
class ClosedForm:
    """A closed-form solver: ``solve(T (N, 4, 4) in frame 0) -> (N, branches, core)``, for the
    first ``core`` coordinates of a robot; its name is the one robot files declare
    (``[ik] closed_form``, :data:`dhdyn.model.robot_model.IK_CLOSED_FORMS`)."""

    name: str
    core: int
    position_only: bool
    solve: object
    forward: object  # q (N, dof) -> (N, 4, 4) in frame 0 (tip position only if position_only)


CLOSED_FORMS = {
    "davinci-xi": ClosedForm(
        "davinci-xi", 3, True, lambda T: davinci_xi_branches(T[:, :3, 3]), None
    ),
    "dvrk-psm": ClosedForm(
        "dvrk-psm",
        6,
        False,
        lambda T: psm_branches(T, tooltip=False),
        lambda q: psm_forward(q, tooltip=False),
    ),
}


@dataclass(frozen=True, eq=False)
class BoundClosedForm:
    """A closed form fitted to one robot: its first ``core`` coordinates are the form's, the
    others do not move the tool (the PSM's jaw) and keep their start values; ``X`` is the
    constant transform from the form's last frame to the robot's (identity for positions)."""

    form: ClosedForm
    core: int
    X_inv: np.ndarray
    dof: int

    @property
    def position_only(self) -> bool:
        return self.form.position_only

    def solve(self, T0: np.ndarray, rest: np.ndarray) -> np.ndarray:
        """Branches (N, B, dof) for poses of the robot's last frame in frame 0; ``rest`` (N,
        dof) gives the coordinates the form does not solve."""
        branches = self.form.solve(T0 @ self.X_inv)
        if self.core == self.dof:
            return branches
        out = np.repeat(rest[:, None, :], branches.shape[1], axis=1)
        out[..., : self.core] = branches
        return out
