"""Derivation reports: Markdown, LaTeX and reloadable JSON of a robot's symbolic model.

>>> import dhdyn
>>> from dhdyn.report import derive
>>> d = derive(dhdyn.load("polar").model, constants="numeric")
>>> d.matrices["B"][1, 1]
1
"""

from dhdyn.report.derivation import Derivation, LinkStep, derive, worked_solution
from dhdyn.report.json_io import LoadedDerivation, load_json, write_json
from dhdyn.report.latex import write_latex
from dhdyn.report.markdown import write_markdown

__all__ = [
    "Derivation",
    "LinkStep",
    "LoadedDerivation",
    "derive",
    "load_json",
    "worked_solution",
    "write_json",
    "write_latex",
    "write_markdown",
]
