"""The arm in 3-D: links between frame origins, joint axes, frames, the RCM and the tool shaft."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dhdyn.kinematics.forward import joint_axes_in_base
from dhdyn.ops import NUMPY
from dhdyn.states import check_states
from dhdyn.text import plot_text

LINK_COLOR = "#37474f"
REVOLUTE_COLOR = "#1e88e5"
PRISMATIC_COLOR = "#8e24aa"
RCM_COLOR = "#e53935"
SHAFT_COLOR = "#fb8c00"
FRAME_COLORS = ("#d62728", "#2ca02c", "#1f77b4")  # x, y, z


def new_figure(**kwargs):
    """A matplotlib ``Figure`` on its own Agg canvas (``kwargs`` go to ``Figure``).

    No pyplot: nothing global is registered (so nothing to close) and the user's backend is
    left alone; matplotlib is imported on the first picture, not with dhdyn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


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
    q, _ = check_states("q", q, robot.dof)
    frames = robot.frames(q[0])
    origins = frames[:, :3, 3]
    links = [(j.parent + 1, i + 1) for i, j in enumerate(robot.joints)]
    world = robot.numeric_kinematics.world(q)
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


def arm_pieces(geometry: ArmGeometry, *, frames: bool = True):
    """The drawing as a list of (points (M, 3), style) pieces, in a fixed order per robot.

    The order depends only on the robot, so an animation can update the lines of one
    configuration with the pieces of the next.
    """
    g = geometry
    s = g.scale
    pieces = []
    for k, (a, b) in enumerate(g.links):
        style = {"color": LINK_COLOR, "lw": 3, "solid_capstyle": "round"}
        if k == 0:
            style["label"] = "links"
        pieces.append((np.vstack([g.origins[a], g.origins[b]]), style))
    pieces.append((g.origins, {"color": LINK_COLOR, "ls": "none", "marker": "o", "ms": 4}))
    base = {"color": "black", "ls": "none", "marker": "s", "ms": 7, "label": "frame 0 (base)"}
    pieces.append((g.origins[:1], base))
    seen = set()
    half = 0.08 * s
    for p, z, kind in g.axes:
        color = REVOLUTE_COLOR if kind == "revolute" else PRISMATIC_COLOR
        style = {"color": color, "lw": 1.5, "ls": "--"}
        if kind not in seen:
            style["label"] = f"{kind} joint axis"
        seen.add(kind)
        pieces.append((np.vstack([p - half * z, p + half * z]), style))
    if frames:
        length = 0.06 * s
        for R, o in zip(g.rotations, g.origins, strict=True):
            for k in range(3):
                pieces.append(
                    (np.vstack([o, o + length * R[:, k]]), {"color": FRAME_COLORS[k], "lw": 1})
                )
    if g.shaft is not None:
        pieces.append((g.shaft, {"color": SHAFT_COLOR, "lw": 2.5, "label": "tool shaft"}))
    if g.rcm is not None:
        rcm = {"color": RCM_COLOR, "ls": "none", "marker": "X", "ms": 9, "label": "RCM point"}
        pieces.append((g.rcm[None, :], rcm))
    return pieces


def draw_arm(ax, geometry: ArmGeometry, *, frames: bool = True):
    """Draw ``geometry`` into 3-D axes; returns the lines, one per piece of :func:`arm_pieces`."""
    lines = []
    for points, style in arm_pieces(geometry, frames=frames):
        (line,) = ax.plot(*points.T, **style)
        lines.append(line)
    return lines


def update_arm(lines, geometry: ArmGeometry, *, frames: bool = True) -> None:
    """Move the lines of :func:`draw_arm` to another configuration of the same robot."""
    for line, (points, _) in zip(lines, arm_pieces(geometry, frames=frames), strict=True):
        line.set_data_3d(*points.T)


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
    fig = new_figure(figsize=(7, 6.5), dpi=110)
    ax = fig.add_subplot(projection="3d")
    draw_arm(ax, g)
    set_equal_box(ax, _points(g))
    ax.view_init(elev=22, azim=-60)
    ax.set_title(f"{plot_text(robot.name)}\n{format_q(robot, q)}", fontsize=11)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path)
