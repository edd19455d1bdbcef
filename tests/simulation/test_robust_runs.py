"""Simulation as robust from the command line as from Python (issue 23, item 4): the start
inside the limits, the same limit-event default in both, stiff runs through ``auto``, a step
budget, messages in the CLI's terms with the partial run kept, the summary's dissipation."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import dhdyn
from dhdyn.cli.main import build_parser, main
from dhdyn.cli.simulate import METHODS as CLI_METHODS
from dhdyn.cli.simulate import summary_rows
from dhdyn.io.robot_file_read import shipped_models
from dhdyn.simulation import METHODS, SimulationResult, default_start, simulate


@pytest.mark.parametrize("name", shipped_models())
def test_the_default_start_lies_inside_the_limits_of_every_shipped_model(name):
    robot = dhdyn.load(name)
    q0, limits = default_start(robot), robot.limits
    assert q0.shape == (robot.dof,) and np.all(np.isfinite(q0))
    assert np.all(q0 >= limits.lower) and np.all(q0 <= limits.upper)
    # strictly inside where there is a range: a start on a limit (the dVRK's insertion at
    # 0) leaves it at once under gravity
    ranged = np.isfinite(limits.lower)
    assert np.all(q0[ranged] > limits.lower[ranged]) and np.all(q0[ranged] < limits.upper[ranged])
    assert np.all(q0[~ranged] == 0.0)  # no limits: zeros, as before


def test_the_default_start_is_the_home_pose_when_the_file_has_one(tmp_path):
    text = (
        'name = "arm"\ncoordinates = ["q1", "q2"]\n'
        '[[joints]]\nname = "j1"\ntype = "revolute"\nd = "0"\ntheta = "q1"\na = "0.5"\n'
        'alpha = "0"\nmass = "1"\ninertia = ["0.01", "0.01", "0.02", "0", "0", "0"]\n'
        '[[joints]]\nname = "j2"\ntype = "prismatic"\nd = "q2"\ntheta = "0"\na = "0"\n'
        'alpha = "0"\nmass = "1"\ninertia = ["0.01", "0.01", "0.02", "0", "0", "0"]\n'
        "[limits.q2]\nposition = [0.0, 0.3]\n"
    )
    path = tmp_path / "arm.toml"
    path.write_text(text + "[poses]\nhome = [0.4, 0.05]\n")
    np.testing.assert_array_equal(default_start(dhdyn.load(path)), [0.4, 0.05])
    path.write_text(text + "[poses]\nready = [0.4, 0.05]\n")  # no home: mid-range of q2
    np.testing.assert_array_equal(default_start(dhdyn.load(path)), [0.0, 0.15])


def test_python_and_the_cli_share_the_limit_event_default():
    python_default = inspect.signature(simulate).parameters["on_joint_limit"].default
    sub = build_parser().commands["simulate"]
    assert sub.get_default("on_joint_limit") == python_default
    assert CLI_METHODS == METHODS


def test_the_repr_shows_the_limits_a_run_went_past():
    robot = dhdyn.load("davinci-xi")
    res = simulate(robot, 0.3, q0=[0.0, 0.0, 0.0], dt=0.01)  # falls past theta2's upper limit
    assert res.status == "success" and res.limit_events
    t, c, side = res.limit_events[0]
    assert f"past the {side} limit of {c} from t = {t:.4g} s" in repr(res)


def test_max_steps_stops_in_cli_terms_and_keeps_the_partial_run(tmp_path, capsys):
    out = tmp_path / "sim"
    argv = ["simulate", "planar-2r", "--controller", "gravity", "--t-final", "1",
            "--method", "RK45", "--max-steps", "5", "--backend", "numpy", "--no-animation",
            "-o", str(out)]  # fmt: skip
    assert main(argv) == 1
    err = capsys.readouterr().err.splitlines()
    err = err[next(i for i, line in enumerate(err) if "error:" in line) :]
    assert err[0].startswith("dhdyn simulate: error: planar-2r: simulation stopped at t = ")
    assert "took 5 steps (--max-steps)" in err[0] and "--method Radau" in err[0]
    assert "method='" not in err[0] and "max_steps" not in err[0]
    assert err[1].startswith("  the partial run (") and "run.npz" in err[1]
    partial = SimulationResult.load(out / "run.npz")
    assert 1 <= len(partial.t) < 101 and partial.t[-1] < 1.0


def test_max_steps_is_range_checked(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "planar-2r", "--max-steps", "0"])
    assert "argument --max-steps: must be from 1 to" in capsys.readouterr().err


def _result(dissipated_end: float, drift: float) -> SimulationResult:
    t = np.linspace(0.0, 1.0, 3)
    z = np.zeros((3, 1))
    work = np.zeros(3)
    kinetic = np.array([0.0, 0.0, drift])  # energy balance error = drift at the end
    return SimulationResult(
        model="m", controller="free", coordinates=("q1",), t=t, q=z, qd=z, qdd=z, tau=z,
        tool=np.zeros((3, 4, 4)), kinetic=kinetic, potential=np.zeros(3), work=work,
        dissipated=np.array([0.0, 0.0, dissipated_end]),
    )  # fmt: skip


def test_no_negative_dissipation_is_printed_from_rounding():
    rows = dict(summary_rows(_result(-5.4e-8, 1e-6), 0.1, 0.2))
    assert rows["work dissipated by friction D (J)"] == "0"
    # a deficit larger than the integration's error is not rounding: shown as it is
    rows = dict(summary_rows(_result(-1e-3, 1e-6), 0.1, 0.2))
    assert rows["work dissipated by friction D (J)"] == "-0.001"


def test_simulate_help_keeps_its_line_breaks(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    out = capsys.readouterr().out
    assert "excitation.toml \\\n      --t-final 10 --torque-noise 0.05" in out
    assert "--max-steps N" in out
