"""dhdyn excite / simulate --reference / identify, end to end on a small arm."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

import dhdyn
from dhdyn.cli.main import main
from dhdyn.identification import FourierTrajectory, Run, load_run

MODEL = "planar-2r"
NOISE = 0.01


@pytest.fixture(scope="module")
def workflow(tmp_path_factory):
    out = tmp_path_factory.mktemp("identify")
    for name, seed in (("exc1", 0), ("exc2", 1)):
        args = ["excite", MODEL, "--period", "4", "--harmonics", "3", "--samples", "30"]
        args += ["--iterations", "2", "--starts", "2", "--seed", str(seed), "--rate", "50"]
        assert main([*args, "-o", str(out / name)]) == 0
    for name, seed in (("run1", 0), ("run2", 1)):
        args = ["simulate", MODEL, "--reference", str(out / f"exc{seed + 1}" / "excitation.toml")]
        args += [
            "--t-final",
            "4",
            "--dt",
            "0.01",
            "--torque-noise",
            str(NOISE),
            "--seed",
            str(seed),
        ]
        assert main([*args, "--no-animation", "-o", str(out / name)]) == 0
    return out


def test_excite_writes_a_trajectory_a_controller_can_play(workflow):
    robot = dhdyn.load(MODEL)
    exc = workflow / "exc1"
    assert {p.name for p in exc.iterdir()} >= {
        "excitation.csv",
        "excitation.toml",
        "excitation.png",
    }
    traj = FourierTrajectory.load(exc / "excitation.toml")
    csv = np.genfromtxt(exc / "excitation.csv", delimiter=",", names=True)
    assert len(csv) == 200
    q, qd, qdd = traj.evaluate(csv["t"])
    for k, c in enumerate(robot.coordinates):
        np.testing.assert_allclose(csv[f"q_{c}"], q[:, k], atol=1e-12)
        np.testing.assert_allclose(csv[f"qd_{c}"], qd[:, k], atol=1e-12)
        np.testing.assert_allclose(csv[f"qdd_{c}"], qdd[:, k], atol=1e-12)


def test_simulated_run_follows_the_excitation_with_noisy_torques(workflow):
    robot = dhdyn.load(MODEL)
    run = load_run(workflow / "run1" / "run.npz", robot.coordinates)
    traj = FourierTrajectory.load(workflow / "exc1" / "excitation.toml")
    np.testing.assert_allclose(run.q, traj.evaluate(run.t)[0], atol=1e-6)
    clean = robot.inverse_dynamics(run.q, run.qd, run.qdd)
    # the noise the CLI added has the std asked for: s^2 (n - 1) / NOISE^2 is chi2(n - 1),
    # two-sided at a 1e-3 false-alarm rate
    noise = (run.tau - clean).ravel()
    n = noise.size
    lo, hi = (np.sqrt(chi2.ppf(p, n - 1) / (n - 1)) for p in (0.0005, 0.9995))
    assert lo * NOISE < np.std(noise, ddof=1) < hi * NOISE


@pytest.mark.parametrize("method", ["wls", "consistent"])
def test_identify_writes_the_report(workflow, method, capsys):
    out = workflow / f"ident-{method}"
    args = ["identify", MODEL, str(workflow / "run1" / "run.npz"), "--validate"]
    args += [str(workflow / "run2" / "run.csv"), "--method", method, "-o", str(out)]
    assert main(args) == 0
    text = (out / "identification.md").read_text()
    for what in ("condition number", "Base parameters", "Validation on", "Physical checks"):
        assert what in text
    assert (out / "validation.png").stat().st_size > 10_000
    assert (out / "parameters.png").is_file()
    printed = capsys.readouterr().out
    assert "RMS / noise" in printed and printed.strip().splitlines()[-3].startswith("next:")
    # the machine-readable report: the same validation numbers as the Markdown's source
    import json

    data = json.loads((out / "identification.json").read_text())
    robot = dhdyn.load(MODEL)
    assert set(data["validation"]["relative_error"]) == set(robot.coordinates)
    assert len(data["parameters"]) == len(data["parameters"]) and all(
        {"name", "value", "std", "poorly_determined"} <= set(p) for p in data["parameters"]
    )
    assert data["processing"]["filter_order"] == 4 and data["next_step"].startswith("next:")
    assert "relative_error" in data["validation"] and "Next step" in text
    if method == "consistent":
        assert "all pass" in printed
        robot = dhdyn.load(out / "identified.toml")
        assert robot.name == f"{MODEL}-identified"


def test_identify_errors_are_one_line(workflow, capsys, tmp_path):
    assert main(["identify", MODEL, str(tmp_path / "missing.npz")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"dhdyn identify: error: {tmp_path / 'missing.npz'}: no such run file"]
    assert main(["simulate", MODEL, "--reference", "spline"]) == 1
    assert "neither quintic, sine nor a trajectory file" in capsys.readouterr().err
    assert main(["excite", MODEL, "--limit", "q1:speed=2"]) == 1
    assert "KEY is velocity" in capsys.readouterr().err


def test_help_has_examples(capsys):
    for command in ("excite", "identify"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert f"dhdyn {command} " in capsys.readouterr().out


def test_hostile_robot_name_stays_inert(tmp_path, capsys):
    """A robot name with Markdown, HTML and matplotlib math reaches the report escaped."""
    source = dhdyn.load(MODEL).model.path
    text = open(source).read().replace(f'name = "{MODEL}"', 'name = "ev$\\\\frac{il$ <b>|x"', 1)
    path = tmp_path / "evil.toml"
    path.write_text(text)
    robot = dhdyn.load(path)
    traj = FourierTrajectory(
        4.0, [0.0, 0.0], [[0.5, -0.5], [0.3, -0.3]], [[0.2, -0.1], [0.4, -0.2]]
    )
    t = np.arange(100) * 0.04
    q, qd, qdd = traj.evaluate(t)
    tau = robot.inverse_dynamics(q, qd, qdd) + np.random.default_rng(0).normal(0, NOISE, q.shape)
    Run(t=t, q=q, tau=tau, qd=qd, qdd=qdd).save(tmp_path / "run.npz", robot.coordinates)
    args = ["excite", str(path), "--iterations", "1", "--starts", "1", "--samples", "20"]
    assert main([*args, "--harmonics", "2", "-o", str(tmp_path / "exc")]) == 0
    out = tmp_path / "ident"
    args = ["identify", str(path), str(tmp_path / "run.npz"), "--validate"]
    assert main([*args, str(tmp_path / "run.npz"), "-o", str(out)]) == 0
    report = (out / "identification.md").read_text()
    assert "<b>" not in report and "&lt;b" in report
    assert "\\$" in report and (out / "validation.png").is_file()


def test_identify_on_a_local_dask_cluster(workflow, capsys):
    out = workflow / "ident-dask"
    args = ["identify", MODEL, str(workflow / "run1" / "run.npz"), "--dask", "-o", str(out)]
    assert main(args) == 0
    assert "tall-skinny QR on a local Dask cluster" in capsys.readouterr().err
    assert (out / "identification.md").is_file()


def test_identify_on_dask_with_an_effort_lag_reads_the_rate_from_the_run(workflow, capsys):
    """--dask --effort-lag: the lag in samples comes from the run's own t (100 Hz here), the
    fit equal to identify_dask given that rate by hand."""
    import json

    from dhdyn.identification.distributed import identify_dask, runs_as_dask

    out = workflow / "ident-dask-lag"
    run = workflow / "run1" / "run.npz"
    args = ["identify", MODEL, str(run), "--dask", "--effort-lag", "0.02", "--method", "ols"]
    assert main([*args, "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "effort lag (ms)" in printed and "20" in printed
    robot = dhdyn.load(MODEL)
    fit = identify_dask(robot, *runs_as_dask([run], robot.coordinates), "ols", effort_lag=0.02,
                        rate=100.0)  # fmt: skip
    data = json.loads((out / "identification.json").read_text())
    n = len(load_run(run, robot).t)
    assert data["samples"] == fit.samples == n - 2  # 0.02 s at 100 Hz: 2 samples dropped
    values = [p["value"] for p in data["parameters"]]
    np.testing.assert_allclose(values, fit.values, rtol=1e-9, atol=1e-12)


def test_identify_processes_the_validation_run_like_the_fit(workflow, capsys):
    """--cutoff, --filter-order and --trim reach the validation run: the JSON's errors are
    those of the run filtered, differentiated and trimmed by hand (scipy's filter, the fit)."""
    import json

    from dhdyn.identification.data import prepare

    out = workflow / "ident-filtered"
    args = ["identify", MODEL, str(workflow / "run1" / "run.npz"), "--validate"]
    args += [str(workflow / "run2" / "run.csv"), "--method", "ols", "--cutoff", "10"]
    args += ["--filter-order", "6", "--trim", "20", "--prior-weight", "0.5", "-o", str(out)]
    assert main(args) == 0
    capsys.readouterr()
    data = json.loads((out / "identification.json").read_text())
    assert data["processing"] == {
        "cutoff": 10.0,
        "filter_order": 6,
        "trim": 20,
        "min_velocity": 1e-3,
    }
    robot = dhdyn.load(MODEL)
    fit = dhdyn.identify(
        robot,
        [workflow / "run1" / "run.npz"],
        method="ols",
        cutoff=10.0,
        filter_order=6,
        trim=20,
    )
    val = prepare(load_run(workflow / "run2" / "run.csv", robot), 10.0, order=6)
    sl = slice(20, len(val) - 20)
    predicted = fit.predict((val.q[sl], val.qd[sl], val.qdd[sl]))
    expected = np.linalg.norm(predicted - val.tau[sl], axis=0) / np.linalg.norm(val.tau[sl], axis=0)
    got = [data["validation"]["relative_error"][c] for c in robot.coordinates]
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    # and it is not the unprocessed run's
    raw = load_run(workflow / "run2" / "run.csv", robot)
    raw_error = np.linalg.norm(fit.predict((raw.q, raw.qd, raw.qdd)) - raw.tau, axis=0)
    assert not np.allclose(got, raw_error / np.linalg.norm(raw.tau, axis=0), rtol=1e-3)
