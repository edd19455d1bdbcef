"""benchmarks/compare_runs.py reads two run.py result files and compares dhdyn's times as
multiples of Pinocchio's in the same run."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "compare_runs.py"

RESULTS = """# dhdyn benchmarks

- code: dhdyn at commit {commit}

## puma560

### One state per call, from Python

| peer | inverse dynamics | mass matrix |
|---|---|---|
| dhdyn compiled | {id} ({id_ratio}x) | 0.50 us (0.50x) |
| Pinocchio | {pin} (1.00x) | 1.00 us (1.00x) |
"""


@pytest.fixture(scope="module")
def compare_runs():
    spec = importlib.util.spec_from_file_location("dhdyn_benchmarks_compare_runs", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_a_slower_case_shows_as_its_ratio_to_pinocchio(compare_runs, tmp_path, capsys):
    before, after = tmp_path / "before.md", tmp_path / "after.md"
    before.write_text(RESULTS.format(commit="aaa", id="1.00 us", id_ratio=0.25, pin="4.00 us"))
    # a loaded machine: Pinocchio twice as slow, dhdyn four times: dhdyn got 2x slower
    after.write_text(RESULTS.format(commit="bbb", id="4.00 us", id_ratio=0.5, pin="8.00 us"))
    assert compare_runs.main([str(before), str(after)]) == 0
    out = capsys.readouterr().out
    assert "before (aaa) and after (bbb)" in out
    assert (
        "| puma560 | One state per call, from Python | dhdyn compiled | inverse dynamics | " in out
    )
    assert "| 1.00 us | 4.00 us | 0.25x | 0.5x | 2.00 |" in out
    assert "| 0.50 us | 0.50 us | 0.5x | 0.5x | 1.00 |" in out
    assert "dhdyn compiled: median after / before 1.50 over 2 cases" in out


def test_files_with_nothing_in_common_are_one_message(compare_runs, tmp_path, capsys):
    empty = tmp_path / "empty.md"
    empty.write_text("# nothing\n")
    assert compare_runs.main([str(empty), str(empty)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "share no dhdyn case" in err
