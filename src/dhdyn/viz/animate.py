"""Animation of a simulated run in 3-D: GIF (Pillow, shipped with matplotlib), MP4 with ffmpeg.

The axes, panes, ticks and legend do not change from frame to frame (the limits are fixed from
every frame's points), so they are drawn once; each frame restores that background and draws
only the moving lines and the title over it (blitting), then the GIF is written by Pillow in one
go with one palette for all frames.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from dhdyn.text import plot_text
from dhdyn.viz.arm import (
    SHAFT_COLOR,
    _points,
    arm_geometry,
    draw_arm,
    format_q,
    new_figure,
    set_equal_box,
    update_arm,
)

GIF_COLOURS = 255  # one palette for every frame: no flicker, and quantized once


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
        Number of frames, spread evenly over the samples (fewer when the run has fewer
        samples).
    fps : int
    dpi : int
        Pixels per inch of the 6 x 5.6 in figure (80: 480 x 448 pixels).

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"{path}: animations are written as .gif or .mp4, not {path.suffix!r}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError(f"{path}: MP4 needs ffmpeg, which is not on PATH; write a .gif instead")
    if len(result.t) == 0:
        raise ValueError("the run has no samples to animate")
    index = np.unique(np.linspace(0, len(result.t) - 1, max(int(frames), 1)).round().astype(int))
    geometries = [arm_geometry(robot, result.q[k]) for k in index]
    points = np.vstack([_points(g) for g in geometries])
    tip = result.tool[:, :3, 3]

    fig = new_figure(figsize=(6, 5.6), dpi=dpi)
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.0, right=0.95, bottom=0.03, top=0.9)
    lines = draw_arm(ax, geometries[0], frames=False)
    (trace,) = ax.plot(*tip[:1].T, color=SHAFT_COLOR, lw=1, alpha=0.5, label="tool tip path")
    set_equal_box(ax, points)
    ax.view_init(elev=22, azim=-60)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    fig.legend(*ax.get_legend_handles_labels(), loc="upper left", fontsize=6, framealpha=0.7)
    title = ax.set_title("", fontsize=9)
    moving = [*lines, trace, title]

    def show(n: int) -> None:
        k = index[n]
        update_arm(lines, geometries[n], frames=False)
        trace.set_data_3d(*tip[: k + 1].T)
        title.set_text(
            f"{plot_text(result.model)} ({result.controller})   t = {result.t[k]:.2f} s\n"
            f"{format_q(robot, result.q[k])}"
        )

    if suffix == ".mp4":
        from matplotlib.animation import FFMpegWriter

        writer = FFMpegWriter(fps=fps)
        with writer.saving(fig, str(path), dpi):
            for n in range(len(index)):
                show(n)
                writer.grab_frame()
        return path

    canvas = fig.canvas
    for artist in moving:
        artist.set_animated(True)  # left out of the full draw: the background
    show(0)
    canvas.draw()  # also fixes the projection (ax.M) that the lines use below
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for n in range(len(index)):
        show(n)
        canvas.restore_region(background)
        for artist in moving:
            ax.draw_artist(artist)
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    _write_gif(images, path, fps)
    return path


def _write_gif(images: list[np.ndarray], path: Path, fps: int) -> None:
    """RGB frames (each shape (H, W, 3), uint8) as a looping GIF with one shared palette."""
    from PIL import Image

    # the palette from the first and the last frame (the arm's two ends, the whole tip path)
    both = np.concatenate([images[0], images[-1]], axis=0)
    palette = Image.fromarray(both).quantize(GIF_COLOURS, method=Image.Quantize.MEDIANCUT)
    frames = [
        Image.fromarray(im).quantize(palette=palette, dither=Image.Dither.NONE) for im in images
    ]
    frames[0].save(
        path,
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
        optimize=False,
    )
