"""benchmarks/derivatives.py runs, and it times the same numbers for dhdyn and Pinocchio."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

import dhdyn

pytest.importorskip("pinocchio")
pytest.importorskip("casadi")

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "derivatives.py"


def test_derivative_benchmark_row(tmp_path, monkeypatch):
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.syspath_prepend(str(SCRIPT.parent))
    spec = importlib.util.spec_from_file_location("dhdyn_benchmarks_derivatives", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    row = module.row(dhdyn.load("planar-2r"), tmp_path, batch=8, repeats=1)
    assert row["agree_pin"] < 1e-9  # compiled derivatives = computeRNEADerivatives
    assert row["agree_numpy"] < 1e-9  # compiled = the NumPy dual-number path
    assert row["agree_pin_fd"] < 1e-9  # compiled forward_dynamics_derivatives = ABA's
    assert row["compiled_fd_call"] > 0 and row["compiled_fd_state"] > 0
    text = module.report([row], 8, (1.3, 0.5))  # the load average at the start and the end
    assert text.count("| planar-2r | 2 |") == 2  # both derivative tables
    assert "Load average (1 minute) 1.3 at the start, 0.5 at the end." in text
    assert row["operations"] > 0 and f"| planar-2r | {row['operations']} | " in text
