"""Plots and animation of a simulated run are written and show something."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

import dhdyn
from dhdyn.simulation import ComputedTorque, Quintic
from dhdyn.viz.animate import animate_run
from dhdyn.viz.plots import plot_rcm_error, plot_run, plot_tracking_error


@pytest.fixture(scope="module")
def robot():
    return dhdyn.load("davinci-xi")


@pytest.fixture(scope="module")
def run(robot):
    ref = Quintic([0.0, 0.0, 0.0], [1.0, 0.8, 0.2], duration=0.5)
    return dhdyn.simulate(robot, 0.12, ComputedTorque(robot, ref), dt=0.01, rtol=1e-6, atol=1e-8)


def test_every_plot_is_written(run, robot, tmp_path, picture):
    paths = plot_run(run, robot, tmp_path / "plots")
    names = [p.name for p in paths]
    assert names == [
        "positions.png",
        "velocities.png",
        "torques.png",
        "tracking_error.png",
        "rcm_error.png",
        "energy.png",
    ]
    for p in paths:
        picture(p)


def test_plots_that_do_not_apply_are_refused(robot, tmp_path):
    res = dhdyn.simulate(robot, 0.02, dt=0.01)
    with pytest.raises(ValueError, match="no reference"):
        plot_tracking_error(res, robot, tmp_path / "e.png")
    puma = dhdyn.load("puma560")
    res = dhdyn.simulate(puma, 0.01, dt=0.01, rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match="puma560 has no remote centre of motion"):
        plot_rcm_error(res, puma, tmp_path / "r.png")
    assert [p.name for p in plot_run(res, puma, tmp_path)] == [
        "positions.png",
        "velocities.png",
        "torques.png",
        "energy.png",
    ]


def test_coordinate_kinds(robot):
    assert robot.model.coordinate_kinds == ("revolute", "revolute", "prismatic")


def test_gif_animation(run, robot, tmp_path, picture):
    path = animate_run(run, robot, tmp_path / "arm.gif", frames=3, dpi=60)
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 3
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
            im.convert("RGB").save(tmp_path / f"frame{k}.png")
            picture(tmp_path / f"frame{k}.png", min_size=(300, 300))
    assert np.abs(frames[0] - frames[-1]).max() > 0  # the arm moved


def test_animation_errors(run, robot, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="written as .gif or .mp4"):
        animate_run(run, robot, tmp_path / "arm.avi")
    monkeypatch.setattr("dhdyn.viz.animate.shutil.which", lambda name: None)
    with pytest.raises(ValueError, match="MP4 needs ffmpeg"):
        animate_run(run, robot, tmp_path / "arm.mp4")
    empty = dhdyn.simulate(robot, 0.01, dt=0.01)
    empty.t = empty.t[:0]
    with pytest.raises(ValueError, match="no samples"):
        animate_run(empty, robot, tmp_path / "arm.gif")
    assert np.isfinite(run.q).all()


def test_interactive_page(run, robot, tmp_path):
    import json

    from dhdyn.viz.html import write_html

    path = write_html(run, robot, tmp_path / "run.html", frames=5)
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>") and "do not edit" in text
    data = json.loads(text.split("const DATA = ", 1)[1].split(";\n", 1)[0])
    assert len(data["frames"]) == 5
    first = data["frames"][0]["pieces"][0][0]  # the first link: frame 0 to frame 1
    np.testing.assert_allclose(first, robot.frames(run.q[0])[:2, :3, 3], atol=1e-6)
    np.testing.assert_allclose(data["tip"], run.tool[:, :3, 3], atol=1e-6)


def test_gif_has_the_requested_frames_and_none_is_blank(run, robot, tmp_path):
    path = animate_run(run, robot, tmp_path / "arm.gif", frames=7, fps=10, dpi=50)
    with Image.open(path) as im:
        assert im.n_frames == 7 and im.info["loop"] == 0 and im.info["duration"] == 100
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("L"), dtype=float))
    for frame in frames:
        assert frame.var() > 100.0  # grey levels squared: axes, arm and text, not one colour
    # the background is drawn once and each frame redrawn over it: consecutive frames differ
    # only where the arm, the tip path and the title are, not everywhere
    changed = np.mean(np.abs(frames[0] - frames[-1]) > 0)
    assert 0 < changed < 0.2


def test_a_plot_whose_labels_do_not_fit_the_margins_is_laid_out_again(run, robot, tmp_path):
    from dhdyn.viz.plots import _finish, _stack

    fig, axes = _stack(run)
    for ax in axes:
        ax.plot([0.0, 1.0], [123456.125, 123456.5])  # long tick labels: 123456.125
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.set_ylabel("a long label of a quantity (unit)")
    _finish(fig, axes, tmp_path / "long.png")
    renderer = fig.canvas.get_renderer()
    for ax in axes:
        ext = ax.yaxis.label.get_window_extent(renderer)
        assert ext.x0 >= 0  # the layout was redone: the label is in the picture
    with Image.open(tmp_path / "long.png") as im:
        assert im.size == (800, round(100 * (1.2 + 1.9 * run.dof))) and im.mode == "RGB"


def test_plots_drawn_into_one_shared_figure_equal_plots_drawn_alone(run, robot, tmp_path):
    """plot_run reuses one figure for the stacked plots: nothing of one may leak into the next
    (lines, legends, limits, tick format, colours)."""
    from dhdyn.viz import plots

    together = plot_run(run, robot, tmp_path / "run")
    for path in together:
        alone = getattr(plots, f"plot_{path.stem}")(run, robot, tmp_path / path.name)
        with Image.open(path) as a, Image.open(alone) as b:
            assert a.size == b.size
            assert np.array_equal(np.asarray(a), np.asarray(b)), path.name
