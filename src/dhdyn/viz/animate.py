"""Animation of a simulated run in 3-D: GIF (Pillow, shipped with matplotlib), MP4 with ffmpeg."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from dhdyn.viz.arm import (  # noqa: E402
    SHAFT_COLOR,
    _points,
    arm_geometry,
    draw_arm,
    format_q,
    set_equal_box,
    update_arm,
)


def animate_run(result, robot, path, *, frames: int = 40, fps: int = 15, dpi: int = 80) -> Path:
    """Write an animation of ``result`` (links, joint axes, RCM point, tool shaft, tip trace).

    Parameters
    ----------
    result : SimulationResult
    robot : Robot
        The robot that was simulated.
    path : str or path
        ``.gif`` (always available) or ``.mp4`` (needs ffmpeg on PATH).
    frames : int
        Number of frames, spread evenly over the samples.
    fps : int
    dpi : int

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        writer = PillowWriter(fps=fps)
    elif suffix == ".mp4":
        if shutil.which("ffmpeg") is None:
            raise ValueError(
                f"{path}: MP4 needs ffmpeg, which is not on PATH; write a .gif instead"
            )
        writer = FFMpegWriter(fps=fps)
    else:
        raise ValueError(f"{path}: animations are written as .gif or .mp4, not {path.suffix!r}")
    if len(result.t) == 0:
        raise ValueError("the run has no samples to animate")
    index = np.unique(np.linspace(0, len(result.t) - 1, max(int(frames), 1)).round().astype(int))
    geometries = [arm_geometry(robot, result.q[k]) for k in index]
    points = np.vstack([_points(g) for g in geometries])
    tip = result.tool[:, :3, 3]

    fig = plt.figure(figsize=(6, 5.6), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.03, top=0.9)
    lines = draw_arm(ax, geometries[0], frames=False)
    (trace,) = ax.plot(*tip[:1].T, color=SHAFT_COLOR, lw=1, alpha=0.5, label="tool tip path")
    set_equal_box(ax, points)
    ax.view_init(elev=22, azim=-60)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))  # tick labels are most of each frame's drawing
    fig.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize=6, framealpha=0.7)
    title = ax.set_title("", fontsize=9)

    def frame(n):
        k = index[n]
        update_arm(lines, geometries[n], frames=False)
        trace.set_data_3d(*tip[: k + 1].T)
        title.set_text(
            f"{result.model} ({result.controller})   t = {result.t[k]:.2f} s\n"
            f"{format_q(robot, result.q[k])}"
        )
        return [*lines, trace, title]

    anim = FuncAnimation(fig, frame, frames=len(index), blit=False)
    anim.save(str(path), writer=writer, dpi=dpi)
    plt.close(fig)
    return path
