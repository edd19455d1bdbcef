"""Code generation: the robot's kinematics and dynamics as C99, Python/NumPy or MATLAB/Octave.

Each language is a self-contained subpackage (``dhdyn.codegen.c``, ``.python``, ``.matlab``):
a printer for expressions, template files for the file structure and ``BACKEND``, an instance
of a :class:`~dhdyn.codegen.backend.Backend` (its name, file suffixes, naming, escaping and
``render(codegen_model) -> {file name: text}``); :func:`languages` finds them by name, so
adding a language means adding a folder. :mod:`dhdyn.codegen.common` derives and CSEs the
expressions all backends print; ``src/dhdyn/codegen/README.md`` describes the steps.

>>> import dhdyn
>>> from dhdyn.codegen import generate
>>> files = generate(dhdyn.load("polar"), "c")
>>> sorted(files)
['polar.c', 'polar.h']
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

from dhdyn.codegen.backend import Backend
from dhdyn.codegen.common import (
    EXPRESSION_FUNCTIONS,
    OPTIONAL_FUNCTIONS,
    CodegenModel,
    collect,
    operation_counts,
)
from dhdyn.codegen.expressions import OperationCount, count_operations
from dhdyn.codegen.sympy_path import sympy_path

_HERE = Path(__file__).resolve().parent


def languages() -> list[str]:
    """Names of the available backends (subpackages whose ``BACKEND`` is a
    :class:`~dhdyn.codegen.backend.Backend` of their name), sorted."""
    found = []
    for info in pkgutil.iter_modules([str(_HERE)]):
        if not info.ispkg or not (_HERE / info.name / "templates").is_dir():
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        language = getattr(module, "BACKEND", None)
        if isinstance(language, Backend) and language.language == info.name:
            found.append(info.name)
    return sorted(found)


def backend(language: str):
    """The backend module of ``language``; a clear error for an unknown one."""
    available = languages()
    if language not in available:
        raise ValueError(f"unknown code generation language {language!r}; choose from {available}")
    return importlib.import_module(f"{__name__}.{language}")


def generate(
    robot,
    language: str,
    constants: str = "symbolic",
    model: CodegenModel | None = None,
    functions=EXPRESSION_FUNCTIONS,
):
    """The generated files of ``robot`` in ``language``.

    Parameters
    ----------
    robot : dhdyn.Robot
    language : str
        One of :func:`languages` (``"c"``, ``"matlab"``, ``"python"``).
    constants : {"symbolic", "numeric"}
        Constants as parameters of the generated code, or their values baked in.
    model : CodegenModel, optional
        Expressions already collected by :func:`collect` (skips the derivation).
    functions : sequence of str, optional
        What to generate (default :data:`EXPRESSION_FUNCTIONS`); add ``"regressor"`` for the
        regressor Y(q, qd, qdd).

    Returns
    -------
    dict of str to str
        File name -> text, byte-identical for the same robot.
    """
    chosen = backend(language).BACKEND
    cmodel = model if model is not None else collect(robot, constants, functions=functions)
    files = chosen.render(cmodel)
    stray = [name for name in files if not name.endswith(chosen.suffixes)]
    if stray:
        raise ValueError(f"the {language} backend wrote {stray}, not ending in {chosen.suffixes}")
    return files


__all__ = [
    "EXPRESSION_FUNCTIONS",
    "Backend",
    "OPTIONAL_FUNCTIONS",
    "CodegenModel",
    "OperationCount",
    "backend",
    "collect",
    "count_operations",
    "generate",
    "languages",
    "operation_counts",
    "sympy_path",
]
