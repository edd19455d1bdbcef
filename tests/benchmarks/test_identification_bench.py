"""benchmarks/identification.py runs (a smoke run on a small arm), so it cannot rot."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

RUN = Path(__file__).resolve().parents[2] / "benchmarks" / "identification.py"


def test_smoke_run_writes_its_section(tmp_path, monkeypatch):
    monkeypatch.setenv("DHDYN_CACHE_DIR", str(tmp_path / "cache"))
    sys.path.insert(0, str(RUN.parent))
    spec = importlib.util.spec_from_file_location("dhdyn_benchmarks_identification", RUN)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    (tmp_path / "RESULTS.md").write_text("# results\n")
    args = ["--quick", "--model", "planar-2r", "--samples", "200", "--out", str(tmp_path)]
    assert module.main([*args, "--no-dask"]) == 0
    text = (tmp_path / "RESULTS.md").read_text()
    assert text.startswith("# results") and module.BEGIN in text and module.END in text
    assert "| consistent (compiled regressor) |" in text and "| pass |" in text
