"""``model.json``: the derivation as plain expression strings, and its safe reader.

Layout (``"format": "dhdyn-derivation/1"``)::

    {
      "generated_by": "...do not edit...",
      "format": "dhdyn-derivation/1",
      "model": "polar", "convention": "standard", "constants_mode": "symbolic",
      "symbols": {"coordinates": [...], "rates": [...], "accelerations": [...],
                  "constants": [...]},              # the constants left symbolic
      "constant_values": {"l1": 0.2, ...},          # every constant's value (SI)
      "gravity": [0.0, -9.81, 0.0],
      "subexpressions": [["x0", "sin(theta1)"], ...],   # in evaluation order
      "matrices": {"B": {"shape": [2, 2], "entries": ["...", ...]}, ...}   # row-major
    }

Every expression is infix text in the robot-file language (numbers, the listed symbols, earlier
subexpressions, ``pi``, ``+ - * / **`` and ``sin cos tan asin acos atan atan2 sqrt exp``).
:func:`load_json` reads it with :func:`dhdyn.model.expressions.parse_expression`, which builds
sympy expressions from a whitelist of syntax nodes: a file from elsewhere can never run code.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import sympy as sp

from dhdyn.model.expressions import ExpressionError, parse_expression
from dhdyn.report.display import str_form

# Derived entries can be long; deep nesting is caught separately (RecursionError).
_MAX_EXPRESSION = 10_000_000

FORMAT = "dhdyn-derivation/1"
HEADER = "dhdyn derive: generated file, do not edit (rerun `dhdyn derive` instead)"


def json_document(derivation) -> dict:
    """The JSON document of a :class:`~dhdyn.report.derivation.Derivation` (a plain dict)."""
    model, dyn = derivation.model, derivation.dynamics
    matrices = {}
    for name, matrix in derivation.matrices.items():
        shared = derivation.shared_matrix(name)
        matrices[name] = {"shape": list(matrix.shape), "entries": [str_form(e) for e in shared]}
    return {
        "generated_by": HEADER,
        "format": FORMAT,
        "model": model.name,
        "convention": model.convention.value,
        "constants_mode": derivation.constants,
        "symbols": {
            "coordinates": list(model.coordinates),
            "rates": [str(s) for s in dyn.qd],
            "accelerations": [str(s) for s in dyn.qdd],
            "constants": list(derivation.constant_names),
        },
        "constant_values": {k: float(v) for k, v in model.constants.items()},
        "gravity": [float(v) for v in model.gravity],
        "subexpressions": [[str(s), str_form(e)] for s, e in derivation.shared.subexpressions],
        "matrices": matrices,
    }


def write_json(derivation, path: str | Path) -> Path:
    """Write ``model.json``; the same derivation always gives the same bytes."""
    path = Path(path)
    path.write_text(json.dumps(json_document(derivation), indent=1) + "\n", encoding="utf-8")
    return path


@dataclass
class LoadedDerivation:
    """A reloaded ``model.json``.

    Attributes
    ----------
    model : str
    constants_mode : {"symbolic", "numeric"}
    coordinates, rates, accelerations, constants : tuple of sympy.Symbol
        Real symbols with the file's names (``constants``: those left symbolic).
    constant_values : dict of str to float
    gravity : tuple of 3 float
    subexpressions : list of (sympy.Symbol, sympy.Expr)
        As written: each in the symbols and earlier subexpression symbols.
    reduced : dict of str to sympy.Matrix
        The matrices as written (large entries in the subexpression symbols).
    matrices : dict of str to sympy.Matrix
        The matrices in the model's symbols only (subexpressions put back).
    """

    model: str
    constants_mode: str
    coordinates: tuple
    rates: tuple
    accelerations: tuple
    constants: tuple
    constant_values: dict
    gravity: tuple
    subexpressions: list
    reduced: dict
    matrices: dict


def load_json(path: str | Path) -> LoadedDerivation:
    """Rebuild the sympy matrices of a ``model.json`` written by ``dhdyn derive``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    LoadedDerivation

    Raises
    ------
    ValueError
        When the file is not a dhdyn derivation, or an expression uses anything outside the
        robot-file language (the message names the file and the entry).
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f'{path}: not a dhdyn derivation (expected "format": "{FORMAT}")')
    try:
        symbols = doc["symbols"]
        groups = {
            k: tuple(_symbol(path, n) for n in symbols[k])
            for k in ("coordinates", "rates", "accelerations", "constants")
        }
        subexpr_items, matrix_items = doc["subexpressions"], doc["matrices"]
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: missing or malformed field {exc}") from None

    names = {str(s): s for group in groups.values() for s in group}
    expanded = dict(names)  # name -> expression in the model's symbols only
    subexpressions = []
    for k, item in enumerate(subexpr_items):
        if not (isinstance(item, list) and len(item) == 2):
            raise ValueError(f"{path}: subexpressions[{k}] must be [name, expression]")
        name, text = item
        symbol = _symbol(path, name)
        if name in names:
            raise ValueError(f"{path}: subexpression name '{name}' is already a symbol")
        where = f"subexpressions[{k}] ({name})"
        subexpressions.append((symbol, _parse(path, where, text, names)))
        expanded[name] = _parse(path, where, text, expanded)
        names[name] = symbol

    reduced, matrices = {}, {}
    for key, item in matrix_items.items():
        try:
            rows, cols = (int(n) for n in item["shape"])
            texts = list(item["entries"])
        except (KeyError, TypeError, ValueError):
            raise ValueError(
                f"{path}: matrices.{key} needs a shape [rows, cols] and entries"
            ) from None
        if len(texts) != rows * cols:
            raise ValueError(
                f"{path}: matrices.{key} has {len(texts)} entries for shape {rows}x{cols}"
            )
        where = [f"matrices.{key}[{k}]" for k in range(len(texts))]
        reduced[key] = sp.Matrix(
            rows, cols, [_parse(path, w, t, names) for w, t in zip(where, texts, strict=True)]
        )
        matrices[key] = sp.Matrix(
            rows, cols, [_parse(path, w, t, expanded) for w, t in zip(where, texts, strict=True)]
        )
    return LoadedDerivation(
        model=str(doc.get("model", "")),
        constants_mode=str(doc.get("constants_mode", "")),
        **groups,
        constant_values={str(k): float(v) for k, v in doc.get("constant_values", {}).items()},
        gravity=tuple(float(v) for v in doc.get("gravity", (0.0, 0.0, 0.0))),
        subexpressions=subexpressions,
        reduced=reduced,
        matrices=matrices,
    )


def _symbol(path: Path, name) -> sp.Symbol:
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"{path}: {name!r} is not a valid symbol name")
    return sp.Symbol(name, real=True)


def _parse(path: Path, where: str, text, names) -> sp.Expr:
    if not isinstance(text, str):
        raise ValueError(f"{path}: {where} must be an expression string, got {text!r}")
    try:
        return parse_expression(text, names, max_length=_MAX_EXPRESSION)
    except ExpressionError as exc:
        raise ValueError(f"{path}: {where}: {exc}") from None
    except (RecursionError, MemoryError):  # Python's parser on absurdly deep nesting
        raise ValueError(f"{path}: {where}: expression nested too deeply") from None
