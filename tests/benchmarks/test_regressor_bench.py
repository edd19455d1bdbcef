"""benchmarks/regressor.py runs (``--quick``) and keeps its RESULTS.md section across reruns of
benchmarks/run.py, which rewrites the rest of the file."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

FOLDER = Path(__file__).resolve().parents[2] / "benchmarks"


def _module(name):
    spec = importlib.util.spec_from_file_location(f"dhdyn_benchmarks_{name}", FOLDER / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def regressor_bench():
    pytest.importorskip("pinocchio")
    return _module("regressor")


def test_quick_run_writes_its_section(regressor_bench, tmp_path):
    (tmp_path / "RESULTS.md").write_text("# dhdyn benchmarks\n\nother results\n")
    assert regressor_bench.main(["--quick", "--out", str(tmp_path)]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert text.startswith("# dhdyn benchmarks\n\nother results\n")
    assert text.count(regressor_bench.BEGIN) == 1 and regressor_bench.END in text
    assert "| planar-2r | 20 | 6 |" in text  # 20 standard, 6 base parameters
    assert "| dhdyn compiled |" in text and "| Pinocchio |" in text
    # run.py's rewrite keeps the section
    run = _module("run")
    kept = run.kept_sections(tmp_path / "RESULTS.md")
    assert kept and kept[0].startswith(regressor_bench.BEGIN)
    assert kept[0].endswith(regressor_bench.END)
