"""model.md: sections, $$ math blocks, timings only when given."""

from __future__ import annotations

import re

from dhdyn.report import write_markdown
from dhdyn.report.markdown import markdown_text


def test_sections_and_math(polar_derivation, tmp_path):
    text = write_markdown(polar_derivation, tmp_path / "model.md").read_text()
    assert text.startswith("<!-- dhdyn derive: generated file, do not edit")
    for title in (
        "## Denavit-Hartenberg table",
        "## Coupling",
        "## Forward kinematics",
        "## Mass matrix",
        "## Coriolis matrix",
        "## Velocity torques",
        "## Gravity torques",
        "## Generalized forces",
        "## Worked solution",
        "### Link 2 (joint2, prismatic)",
        "## Constants",
    ):
        assert title in text, title
    assert text.count("$$") % 2 == 0
    assert re.search(r"\$\$\nB_\{22\} = m_\{2\}\n\$\$", text)
    assert r"\omega_{1}^{1}" in text and r"\ddot{p}_{C_{2}}^{2}" in text
    # gravity 9.81 is shown as a decimal, not as 981/100
    assert "9.81" in text.split("## Gravity torques")[1] and "981}{100}" not in text


def test_timings_only_when_given(polar_derivation):
    assert "Sizes and timings" not in markdown_text(polar_derivation)
    rows = [("B", "2x2", 12, "0.04")]
    assert "| B | 2x2 | 12 | 0.04 |" in markdown_text(polar_derivation, rows)
