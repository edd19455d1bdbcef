"""The benchmark suite runs (``--quick``), so it cannot rot; its peers compute the same robot."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.io.urdf_write import urdf_from_robot

# Pinocchio and the Robotics Toolbox are test dependencies: the peers are checked for real.

RUN = Path(__file__).resolve().parents[2] / "benchmarks" / "run.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("dhdyn_benchmarks_run", RUN)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", ["puma560", "davinci-xi"])
def test_peers_agree_with_dhdyn(bench, name, tmp_path, rng):
    """Pinocchio on the URDF export and the toolbox (its own Puma560 for the PUMA) give dhdyn's
    numbers for every quantity: the benchmark compares the same robot."""
    robot = dhdyn.load(name)
    doc = urdf_from_robot(robot)
    path = tmp_path / f"{name}.urdf"
    doc.write(path)
    reference = bench._dhdyn_impl("dhdyn NumPy", robot)
    peers = [p for p in bench.pinocchio_impls(robot, str(path), doc) if "mimic" not in p.name]
    peers.append(bench.toolbox_impl(robot, doc))
    states = bench._states(robot, 3, rng)
    for peer in peers:
        assert not peer.status, peer.status
        for quantity in bench.QUANTITIES:
            if quantity in peer.single or quantity in peer.batch:
                assert bench.check(peer, reference, quantity, states) == "", (peer.name, quantity)


def test_check_reports_a_peer_that_disagrees(bench, rng):
    robot = dhdyn.load("planar-2r")
    reference = bench._dhdyn_impl("dhdyn NumPy", robot)
    wrong = bench.Impl(
        "wrong", single={"gravity": lambda q, qd, x: robot.gravity_torques(q) * 1.01}
    )
    verdict = bench.check(wrong, reference, "gravity", bench._states(robot, 3, rng))
    assert verdict.startswith("disagrees (relative error")


def test_quick_run_writes_results_and_chart(bench, tmp_path):
    assert bench.main(["--quick", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text(encoding="utf-8")
    for heading in ("## planar-2r", "## Operation counts", "## Targets"):
        assert heading in text
    assert "| inverse dynamics |" in text
    assert "Hollerbach 1980" in text
    png = (tmp_path / "results.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


def test_missing_toolbox_is_reported_not_fatal(bench, monkeypatch):
    monkeypatch.setitem(sys.modules, "roboticstoolbox", None)  # import now raises ImportError
    robot = dhdyn.load("planar-2r")
    impl = bench.toolbox_impl(robot, urdf_from_robot(robot))
    assert impl.status.startswith("unavailable")


def test_repeats_must_be_positive(bench, tmp_path):
    with pytest.raises(SystemExit):
        bench.main(["--repeats", "0", "--out", str(tmp_path)])


def test_operation_counts_fall_back_to_sympy(bench):
    counts, how = bench.operation_counts(dhdyn.load("planar-2r"), "numeric")
    assert counts["total"] >= counts["multiplications"] + counts["additions"] > 0
    assert how


def test_interleaved_times_every_callable(bench):
    calls = {"a": lambda: np.zeros(3), "b": lambda: np.ones(3)}
    times = bench.interleaved(calls, repeats=3, target_s=1e-4)
    assert set(times) == {"a", "b"} and all(t > 0 for t in times.values())
