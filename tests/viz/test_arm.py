"""The arm drawing: its geometry and the PNG."""

from __future__ import annotations

import numpy as np
import pytest

import dhdyn
from dhdyn.viz.arm import arm_geometry, plot_arm

GEOM_TOL = 1e-12


def test_geometry_of_the_davinci_arm(rng):
    robot = dhdyn.load("davinci-xi")
    q = np.array([0.3, -0.2, 0.05])
    g = arm_geometry(robot, q)
    np.testing.assert_allclose(g.origins, robot.frames(q)[:, :3, 3], atol=GEOM_TOL)
    assert g.links == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
    assert [kind for _, _, kind in g.axes] == ["revolute"] * 4 + ["prismatic"]
    # the shaft starts at the tool tip, passes through the RCM point and lies on the tool axis
    np.testing.assert_allclose(g.shaft[0], robot.forward_kinematics(q)[:3, 3], atol=GEOM_TOL)
    d = g.shaft[1] - g.shaft[0]
    offset = g.rcm - g.shaft[0]
    assert np.linalg.norm(np.cross(offset, d)) / np.linalg.norm(d) < GEOM_TOL
    assert 0 < offset @ d / (d @ d) < 1
    assert arm_geometry(dhdyn.load("puma560"), rng.uniform(-1, 1, 6)).shaft is None


@pytest.mark.parametrize("name", ["davinci-xi", "puma560"])
def test_plot_arm_writes_a_png(name, tmp_path, picture):
    robot = dhdyn.load(name)
    path = tmp_path / "arm.png"
    plot_arm(robot, np.full(robot.dof, 0.1), path)
    picture(path)


def test_show_command_draws_the_arm(tmp_path, picture, capsys):
    from dhdyn.cli.main import main

    path = tmp_path / "arm.png"
    assert main(["show", "davinci-xi", "--plot", str(path), "--q", "0.3", "-0.2", "0.05"]) == 0
    assert f"drawing written to {path}" in capsys.readouterr().out
    picture(path)
    assert main(["show", "davinci-xi", "--plot", str(path), "--q", "0.3"]) == 1
    assert "q must have shape (3,)" in capsys.readouterr().err


def test_the_picture_check_rejects_a_blank_image(tmp_path, picture):
    from PIL import Image

    Image.new("RGB", (400, 300), "white").save(tmp_path / "blank.png")
    with pytest.raises(AssertionError):
        picture(tmp_path / "blank.png")
