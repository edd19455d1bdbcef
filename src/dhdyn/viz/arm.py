"""The arm in 3-D: links between frame origins, joint axes, frames, the RCM and the tool shaft."""

from __future__ import annotations

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dhdyn.kinematics.forward import joint_axes_in_base  # noqa: E402
from dhdyn.ops import NUMPY  # noqa: E402

LINK_COLOR = "#37474f"
REVOLUTE_COLOR = "#1e88e5"
PRISMATIC_COLOR = "#8e24aa"
RCM_COLOR = "#e53935"
SHAFT_COLOR = "#fb8c00"
FRAME_COLORS = ("#d62728", "#2ca02c", "#1f77b4")  # x, y, z


@dataclass
class ArmGeometry:
    """What a drawing of the arm shows, in the base frame (m).

    Attributes
    ----------
    origins : ndarray, shape (joints + 1, 3)
        Frame origins 0..n.
    links : list of (int, int)
        Pairs of frame indices joined by a link (a row's parent frame and its own).
    rotations : ndarray, shape (joints + 1, 3, 3)
    axes : list of (ndarray (3,), ndarray (3,), str)
        Per joint that moves: (point, unit direction, "revolute" | "prismatic").
    rcm : ndarray, shape (3,), or None
    shaft : ndarray, shape (2, 3), or None
        Ends of the tool shaft: the RCM joint's axis from the tool tip through the RCM point and
        a little beyond it.
    """

    origins: np.ndarray
    links: list
    rotations: np.ndarray
    axes: list
    rcm: np.ndarray | None
    shaft: np.ndarray | None

    @property
    def scale(self) -> float:
        """Size of the drawing, m: the spread of the origins (at least 0.1 m)."""
        pts = self.origins if self.shaft is None else np.vstack([self.origins, self.shaft])
        return max(float(np.ptp(pts, axis=0).max()), 0.1)


def arm_geometry(robot, q) -> ArmGeometry:
    """The geometry of :func:`plot_arm` at one configuration ``q`` (shape (dof,))."""
    from dhdyn.robot import check_states

    q, _ = check_states("q", q, robot.dof)
    frames = robot.frames(q[0])
    origins = frames[:, :3, 3]
    links = [(j.parent + 1, i + 1) for i, j in enumerate(robot.joints)]
    world = robot._world(q)
    axes = []
    for z, p in joint_axes_in_base(robot.model, world, NUMPY):
        z = np.broadcast_to(z, (1, 3))[0]
        p = np.broadcast_to(p, (1, 3))[0]
        axes.append((p.copy(), z / np.linalg.norm(z)))
    axes = [
        (p, z, j.type.value)
        for (p, z), j in zip(axes, robot.joints, strict=True)
        if j.type.value != "fixed"
    ]
    rcm = shaft = None
    spec = robot.model.rcm
    if spec is not None:
        rcm = np.asarray(spec.point, dtype=float)
        tip = origins[-1]
        z, p = joint_axes_in_base(robot.model, world, NUMPY)[spec.joint]
        z = np.broadcast_to(z, (1, 3))[0]
        z = z / np.linalg.norm(z)
        # the shaft runs from the tip back along the axis past the RCM point
        along = float((rcm - tip) @ z)
        beyond = along + np.sign(along or 1.0) * max(0.25 * abs(along), 0.05)
        shaft = np.vstack([tip, tip + beyond * z])
    return ArmGeometry(origins, links, frames[:, :3, :3], axes, rcm, shaft)


def draw_arm(ax, geometry: ArmGeometry, *, frames: bool = True, labels: bool = True):
    """Draw ``geometry`` into a 3-D axes; returns the list of artists."""
    g = geometry
    s = g.scale
    artists = []
    for k, (a, b) in enumerate(g.links):
        (line,) = ax.plot(
            *np.column_stack([g.origins[a], g.origins[b]]),
            color=LINK_COLOR,
            lw=3,
            solid_capstyle="round",
            label="links" if k == 0 and labels else None,
        )
        artists.append(line)
    artists.append(ax.scatter(*g.origins.T, color=LINK_COLOR, s=18, depthshade=False))
    artists.append(
        ax.scatter(
            *g.origins[0],
            color="black",
            s=50,
            marker="s",
            depthshade=False,
            label="frame 0 (base)" if labels else None,
        )
    )
    seen = set()
    for p, z, kind in g.axes:
        half = 0.08 * s
        color = REVOLUTE_COLOR if kind == "revolute" else PRISMATIC_COLOR
        label = f"{kind} joint axis" if labels and kind not in seen else None
        seen.add(kind)
        (line,) = ax.plot(
            *np.column_stack([p - half * z, p + half * z]),
            color=color,
            lw=1.5,
            ls="--",
            label=label,
        )
        artists.append(line)
    if frames:
        length = 0.06 * s
        for R, o in zip(g.rotations, g.origins, strict=True):
            for k in range(3):
                (line,) = ax.plot(
                    *np.column_stack([o, o + length * R[:, k]]), color=FRAME_COLORS[k], lw=1
                )
                artists.append(line)
    if g.shaft is not None:
        (line,) = ax.plot(
            *g.shaft.T, color=SHAFT_COLOR, lw=2.5, label="tool shaft" if labels else None
        )
        artists.append(line)
    if g.rcm is not None:
        artists.append(
            ax.scatter(
                *g.rcm,
                color=RCM_COLOR,
                s=60,
                marker="X",
                depthshade=False,
                label="RCM point" if labels else None,
                zorder=5,
            )
        )
    return artists


def set_equal_box(ax, points: np.ndarray, margin: float = 0.1) -> None:
    """Equal scales on x, y, z around ``points`` (shape (M, 3)), axes labelled in m."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center = 0.5 * (lo + hi)
    half = 0.5 * max(float((hi - lo).max()), 0.1) * (1 + margin)
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")


def _points(g: ArmGeometry) -> np.ndarray:
    extra = [p for p in (g.rcm,) if p is not None]
    if g.shaft is not None:
        extra += list(g.shaft)
    return np.vstack([g.origins, *extra]) if extra else g.origins


def format_q(robot, q) -> str:
    return ", ".join(
        f"{c} = {v:.3g}" for c, v in zip(robot.coordinates, np.asarray(q, float), strict=True)
    )


def plot_arm(robot, q, path) -> None:
    """Draw the arm at configuration ``q`` into a PNG file.

    Parameters
    ----------
    robot : Robot
    q : array_like, shape (dof,)
    path : str or path
    """
    g = arm_geometry(robot, q)
    fig = plt.figure(figsize=(7, 6.5), dpi=110)
    ax = fig.add_subplot(projection="3d")
    draw_arm(ax, g)
    set_equal_box(ax, _points(g))
    ax.view_init(elev=22, azim=-60)
    ax.set_title(f"{robot.name}\n{format_q(robot, q)}", fontsize=11)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
