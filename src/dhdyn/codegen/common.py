"""What every code generator shares: the expressions of each function, CSE'd, and their cost.

:func:`collect` derives the symbolic model once (constants and gravity as parameters, or the
constants substituted) and turns each generated function into a :class:`GeneratedFunction`:
its arguments, its temporaries and its outputs after one ``sympy.cse`` over *all* outputs of
the function together (so ``sin`` and ``cos`` of a joint angle, or a link's angular velocity,
are computed once), and the operation count of that code. A backend only prints.

Leaner code, beyond plain CSE: ``sin(x)**2 + cos(x)**2`` is merged inside every sum before
CSE (:func:`dhdyn.codegen.expressions.pythagoras`); with numeric constants the model is
derived with sympy's distribution of numbers over sums switched off (``2*(x + y)`` stays one
product) and the CSE'd code is folded and CSE'd again (``expressions._substitute``).

Parameters hoisted (symbolic constants): every temporary, output or part of a sum or product
that reads only the model's constants (the barycentric parameters m c and the inertia about
the frame origin, products of DH lengths, ...) becomes a *derived constant* of
:attr:`CodegenModel.derived`, shared by all functions of the model and computed once per
parameter set (C: ``PREFIX_update_params``), not per call. The functions' operation counts are
per state; :attr:`CodegenModel.derived_count` is the cost of one parameter set.

Every symbol a backend has to name is a :class:`Argument` entry (``q``, ``qd``, ``qdd``), a
constant, a gravity component or a derived constant; temporaries are ``t0_``, ``t1_``, ...
and derived constants ``d0_``, ``d1_``, ... (made by the generator, never from a file) so
that no constant name (``e``, ``b``) can collide with them, and backends reach constants
through a struct or a dictionary (``p->e``, ``p["e"]``), never as bare identifiers.

The expression passes themselves (CSE, folding, hoisting, counting) are
:mod:`dhdyn.codegen.expressions`; this module re-exports their names.
"""

from __future__ import annotations

import hashlib
import keyword
import re
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import sympy as sp
from sympy.core.parameters import distribute

from dhdyn.codegen.expressions import (  # noqa: F401 - re-exported
    TRIG_FUNCTIONS,
    OperationCount,
    _cse,
    _Hoist,
    _ordered,
    _substitute,
    count_operations,
    pythagoras,
    temporary_symbols,
)
from dhdyn.dynamics import catalogue
from dhdyn.dynamics.inputs import GRAVITY_SYMBOLS, rate_symbols
from dhdyn.dynamics.straightline import programs as straight_line_programs
from dhdyn.lazy import lazy_module
from dhdyn.model.drives import drives_key
from dhdyn.text import identifier

# start-up: a robot's first dynamics call loads this module; the derivative recursion is only
# for builds that generate the derivatives
rnea_derivatives = lazy_module("dhdyn.dynamics.rnea_derivatives_program")
rnea_derivatives_looped = lazy_module("dhdyn.dynamics.rnea_derivatives_looped")  # the same

CONSTANT_MODES = ("symbolic", "numeric")

# The names come from the catalogue of generated functions (dhdyn.dynamics.catalogue), the one
# place a generated function is declared.
EXPRESSION_FUNCTIONS = catalogue.EXPRESSIONS
"""The functions a backend generates from expressions, in the order files list them (the
straight-line programs derive them)."""

OPTIONAL_FUNCTIONS = catalogue.OPTIONAL
"""Generated on request only (``collect(..., functions=...)``, ``dhdyn codegen --extra``): the
regressor, and d tau / dq, d tau / dqd by the analytical recursion of Carpentier and Mansard
as a straight-line program (docs/derivatives.md), with ``rnea_derivatives`` the three of
Pinocchio's computeRNEADerivatives (dtau_dq, dtau_dqd, B) stacked, from one pass, and
``forward_dynamics_derivatives`` (d qdd / dq, d qdd / dqd, B^-1 stacked), which each backend
writes from the forward dynamics and ``rnea_derivatives`` (asking for it brings them)."""

DERIVATIVE_FUNCTIONS = catalogue.DERIVATIVES
"""The optional functions of the derivative recursion."""

# The reserved words of each language (RESERVED_WORDS[backend.language]: the backend's
# ``reserved``): C99 keywords (C99 6.4.1) and the C99 library macros a field could shadow,
# MATLAB keywords, Python keywords. A parameter has one name in every language's file, so no
# field may use any of them (field_names adds a ``_``), nor the gravity and derived-constants
# fields themselves.
RESERVED_WORDS = {
    "c": frozenset(
        """auto break case char const continue default do double else enum extern float for
        goto if inline int long register restrict return short signed sizeof static struct
        switch typedef union unsigned void volatile while _Bool _Complex _Imaginary
        NAN INFINITY HUGE_VAL errno assert""".split()
    ),
    "matlab": frozenset(
        """break case catch classdef continue else elseif end endfunction for function global
        if otherwise parfor persistent return spmd switch try while""".split()
    ),
    "python": frozenset(keyword.kwlist),
}
RESERVED_NAMES = frozenset({"gravity", "derived"}).union(*RESERVED_WORDS.values())
"""Names no constant's field may have, in any language."""


@dataclass(frozen=True)
class Argument:
    """An array argument of a generated function: its name and the symbol of each entry."""

    name: str
    symbols: tuple[sp.Symbol, ...]


@dataclass(frozen=True)
class GeneratedFunction:
    """One function, ready to print.

    Attributes
    ----------
    name : str
        ``inverse_dynamics``, ``mass_matrix``, ... (:data:`EXPRESSION_FUNCTIONS`).
    summary : str
        One line on what it computes, for the generated comments.
    arguments : tuple of Argument
        The input arrays, in order (``q``, then ``qd``, ``qdd`` where used).
    output : str
        Name of the output array (``tau``, ``B``, ``C``, ``phi``, ``g``, ``T``, ``J``).
    shape : tuple of int
        ``(rows,)`` or ``(rows, cols)``; outputs are flattened row-major.
    temporaries : tuple of (sympy.Symbol, sympy.Expr)
        Assignments, in order.
    outputs : tuple of sympy.Expr
        The output entries in the temporaries, row-major.
    count : OperationCount
    """

    name: str
    summary: str
    arguments: tuple[Argument, ...]
    output: str
    shape: tuple[int, ...]
    temporaries: tuple[tuple[sp.Symbol, sp.Expr], ...]
    outputs: tuple[sp.Expr, ...]
    count: OperationCount

    @property
    def size(self) -> int:
        n = 1
        for k in self.shape:
            n *= k
        return n

    def free_symbols(self) -> set[sp.Symbol]:
        """Input symbols the code reads (constants, gravity, coordinates)."""
        temps = {s for s, _ in self.temporaries}
        used: set[sp.Symbol] = set()
        for _, e in self.temporaries:
            used |= e.free_symbols
        for e in self.outputs:
            used |= e.free_symbols
        return used - temps


@dataclass(frozen=True)
class CodegenModel:
    """Everything a backend prints for one robot.

    Attributes
    ----------
    name : str
        The model's name (``davinci-xi``).
    prefix : str
        The model name as an identifier (``davinci_xi``): the prefix of every generated name.
    source : str
        File name of the robot file the code comes from (no directory: output is the same
        wherever the package lives).
    dof : int
    coordinates : tuple of str
    constants : mapping of str to float
        Every constant of the model and its value, in the file's order.
    field_names : mapping of str to str
        Constant name -> the name of its struct field / key in generated code (reserved
        words get a trailing ``_``).
    constant_symbols : mapping of str to sympy.Symbol
    gravity : tuple of 3 float
    gravity_symbols : tuple of 3 sympy.Symbol
    constants_mode : {"symbolic", "numeric"}
        ``numeric``: the constants' values are baked into the expressions (the parameters
        still carry gravity; the constants' fields are then unused).
    functions : mapping of str to GeneratedFunction
    derived : tuple of (sympy.Symbol, sympy.Expr)
        Derived constants ``d0_``, ``d1_``, ...: assignments, in order, that read only the
        constants and earlier derived constants; the functions' temporaries and outputs read
        them. Empty with numeric constants (the values are folded already).
    looped : mapping of str to LoopedDerivatives
        ``"rnea_derivatives"`` -> the recursion's steps recorded once each
        (:mod:`dhdyn.dynamics.rnea_derivatives_looped`), where the model is a chain they take
        and the constants are numeric: the C backend writes a long chain's single calls of
        the derivatives with them (:mod:`dhdyn.codegen.c.looped`). Empty otherwise.
    """

    name: str
    prefix: str
    source: str
    dof: int
    coordinates: tuple[str, ...]
    constants: Mapping[str, float]
    field_names: Mapping[str, str]
    constant_symbols: Mapping[str, sp.Symbol]
    gravity: tuple[float, float, float]
    gravity_symbols: tuple[sp.Symbol, sp.Symbol, sp.Symbol]
    constants_mode: str
    functions: Mapping[str, GeneratedFunction] = field(default_factory=dict)
    derived: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    looped: Mapping[str, Any] = field(default_factory=dict)

    def operation_counts(self) -> dict[str, dict[str, int]]:
        """Operations of each function per state (the derived constants not included)."""
        return {name: f.count.as_dict() for name, f in self.functions.items()}

    @property
    def derived_count(self) -> OperationCount:
        """Operations of the derived constants: paid once per parameter set."""
        return count_operations(self.derived, [])

    def derived_for(self, function: GeneratedFunction) -> tuple[tuple[sp.Symbol, sp.Expr], ...]:
        """The derived constants ``function`` reads, directly or through others, in order
        (for backends that compute them at the top of each function)."""
        definitions = dict(self.derived)
        needed: set[sp.Symbol] = set()
        stack = [s for s in function.free_symbols() if s in definitions]
        while stack:
            s = stack.pop()
            if s not in needed:
                needed.add(s)
                stack.extend(t for t in definitions[s].free_symbols if t in definitions)
        return tuple((s, e) for s, e in self.derived if s in needed)

    def with_derived_inlined(self, function: GeneratedFunction) -> GeneratedFunction:
        """``function`` with the derived constants it reads as its first temporaries (its
        count still per state, as the module header reports it)."""
        inlined = self.derived_for(function)
        if not inlined:
            return function
        return replace(function, temporaries=inlined + tuple(function.temporaries))


def prefix_from_name(name: str) -> str:
    """The model name as an identifier, the prefix of every generated name and file.

    ``davinci-xi`` gives ``davinci_xi``; a name with other characters, a leading digit or
    more than 40 characters is cleaned and gets a hash suffix (:func:`dhdyn.text.identifier`),
    so that a hostile name never reaches a C, Python or MATLAB identifier or a file name.
    """
    return identifier(name)


FIELD_MAX = 60
"""Longest field name (MATLAB keeps 63 characters of a struct field)."""


def field_names(constants) -> dict[str, str]:
    """Struct-field names of the constants: ASCII identifiers, reserved words get ``_``.

    A name with non-ASCII letters or more than :data:`FIELD_MAX` characters becomes an ASCII
    identifier with a hash suffix (:func:`dhdyn.text.identifier`).

    Raises
    ------
    ValueError
        When two constants would get the same field name.
    """
    out: dict[str, str] = {}
    taken: dict[str, str] = {}
    for name in constants:
        if re.fullmatch(r"\w+", name, flags=re.ASCII) and len(name) <= FIELD_MAX:
            safe = name
        else:  # non-ASCII letters (a robot file may say theta in Greek) or a very long name
            safe = identifier(name, max_length=FIELD_MAX, lead="k")
        if safe[:1].isdigit() or safe[:1] == "_":
            safe = "k" + safe
        if safe in RESERVED_NAMES:
            safe += "_"
        if safe in taken:
            raise ValueError(
                f"constants '{taken[safe]}' and '{name}' would both be called '{safe}' in "
                "generated code; rename one of them"
            )
        taken[safe] = name
        out[name] = safe
    return out


def derived_index(symbol: sp.Symbol) -> int:
    """k of the derived constant ``dk_`` (its entry in C's ``p->derived[k]``)."""
    return int(symbol.name[1:-1])


def _function(name, summary, arguments, output, matrix, cse_options, numeric, values):
    """CSE one function; ``values``: constants still to substitute (numeric mode only)."""
    shape = (matrix.rows,) if matrix.cols == 1 else (matrix.rows, matrix.cols)
    entries = [matrix[i, j] for i in range(matrix.rows) for j in range(matrix.cols)]
    if numeric and values is None:
        with distribute(False):
            temporaries, outputs = _cse(pythagoras(entries), cse_options)
    else:
        temporaries, outputs = _cse(pythagoras(entries), cse_options)
    if numeric:
        temporaries, outputs = _substitute(temporaries, outputs, values or {})
    return GeneratedFunction(
        name=name,
        summary=summary,
        arguments=tuple(arguments),
        output=output,
        shape=shape,
        temporaries=temporaries,
        outputs=outputs,
        count=count_operations(temporaries, outputs),
    )


def _distribution_safe(model) -> bool:
    """Whether sin/cos of every DH angle evaluate with products kept undistributed: sympy
    loops forever on the cosine of a negated sum then (a coupled row, -theta2 - gamma ...)."""
    subs = model.constant_values
    with distribute(False):
        for joint in model.joints:
            for entry in (joint.theta, joint.alpha):
                arg = entry.subs(subs)
                try:
                    sp.cos(arg), sp.sin(arg)
                except RecursionError:
                    return False
    return True


def collect(
    robot,
    constants: str = "symbolic",
    functions=EXPRESSION_FUNCTIONS,
    progress: Callable[[str], None] | None = None,
) -> CodegenModel:
    """Derive every generated function of ``robot`` as straight-line code.

    Parameters
    ----------
    robot : dhdyn.Robot
    constants : {"symbolic", "numeric"}
        ``symbolic``: the constants are parameters of the generated code. ``numeric``: their
        values are substituted (leaner code for one fixed robot; gravity stays a parameter).
    functions : sequence of str, optional
        A subset of :data:`EXPRESSION_FUNCTIONS` (default: all) and of
        :data:`OPTIONAL_FUNCTIONS` (the regressor Y, (dof, p), of
        :mod:`dhdyn.dynamics.regressor`, the derivatives). A composed one
        (``forward_dynamics_derivatives``) brings the functions it is written from
        (:func:`dhdyn.dynamics.catalogue.with_parts`) and has no function of its own in the
        result: the backends write it where those are (:func:`composed_functions`).
    progress : callable, optional
        Called with one line of text per derived function and per column of B and C.

    Returns
    -------
    CodegenModel

    Raises
    ------
    ValueError
        For an unknown ``constants`` mode or function name, or a derivation too large for
        memory.
    """
    if constants not in CONSTANT_MODES:
        raise ValueError(f"constants must be one of {CONSTANT_MODES}, not {constants!r}")
    known = EXPRESSION_FUNCTIONS + OPTIONAL_FUNCTIONS
    unknown = [f for f in functions if f not in known]
    if unknown:
        raise ValueError(f"unknown function(s) {unknown}; choose from {known}")
    functions = catalogue.with_parts(functions)
    key = _cache_key(robot.model, constants, functions)
    with _COLLECT_LOCK:
        if key is not None and key in _CACHE:
            return _CACHE[key]
        result = _collect(robot, constants, tuple(functions), progress)
        if key is not None:
            _CACHE[key] = result
            while len(_CACHE) > _CACHE_SIZE:
                _CACHE.pop(next(iter(_CACHE)))
    return result


def forget_derivations() -> None:
    """Drop the derivations :func:`collect` keeps for this process (the next call of each
    model records its programs again)."""
    with _COLLECT_LOCK:
        _CACHE.clear()


# Callers in one process (the CLI, dhdyn.compile, the FMU export, tests) often ask for the same
# model again. The key is everything the expressions depend on: the robot file's text, the
# constants, gravity and the functions (a model built without a file is not cached).
_CACHE: dict[tuple, CodegenModel] = {}
_CACHE_SIZE = 8

# One derivation at a time per process. sympy's expression cache is global while its
# ``distribute`` switch is per thread: a thread deriving with distribution off (numeric
# constants) would hand its undistributed products to a thread deriving with it on, and two
# threads compiling one model got two different sources. The derivation holds the GIL
# anyway, so serialising it costs no throughput; the cache check inside the lock also means
# that threads asking for one model derive it once.
_COLLECT_LOCK = threading.RLock()


def _cache_key(model, constants, functions):
    if not model.path or not Path(model.path).is_file():
        return None
    text = Path(model.path).read_bytes()
    return (
        str(Path(model.path).resolve()),
        hashlib.sha256(text).hexdigest(),
        drives_key(model),  # rigid_body() and with_payload() keep the file's path
        tuple(sorted(model.constants.items())),
        tuple(model.gravity),
        constants,
        tuple(functions),
    )


def _collect(robot, constants, functions, progress=None) -> CodegenModel:
    model = robot.model
    numeric = constants == "numeric"
    qd, qdd = rate_symbols(model)
    q = Argument("q", tuple(model.q))
    qd = Argument("qd", qd)
    qdd = Argument("qdd", qdd)
    arguments = {"q": q, "qd": qd, "qdd": qdd}
    dof = model.dof
    placed = model.base is not None or model.tool is not None
    wanted = [f for f in functions if f in catalogue.STRAIGHT_LINE]
    programs = straight_line_programs(model, constants, "symbolic", wanted, progress)
    generated = {}
    # symbolic constants: what reads only them is computed once per parameter set
    hoist = None if numeric else _Hoist(model.constant_symbols.values())
    wanted = [f for f in DERIVATIVE_FUNCTIONS if f in functions]
    derivatives = rnea_derivatives.derivative_programs(model, constants, progress) if wanted else {}
    looped = {}
    if "rnea_derivatives" in functions and numeric:  # the C's single call of a long chain
        steps = rnea_derivatives_looped.steps_for(model)
        if steps is not None:
            looped["rnea_derivatives"] = steps
    for entry in catalogue.CATALOGUE:
        name = entry.name
        if name not in functions or entry.program == "composed":
            continue  # a composed one: each backend writes it from the others
        args = tuple(arguments[a] for a in entry.inputs)
        if entry.program == "regressor":
            generated[name] = _regressor(model, numeric, args, entry)
            continue
        program, outputs = (derivatives if entry.derivative else programs)[name]
        with distribute(not numeric):
            temporaries, outs = _ordered(program.assignments, outputs)
            if hoist is not None:
                temporaries, outs = hoist.program(temporaries, outs)
        generated[name] = GeneratedFunction(
            name=name,
            summary=entry.summary_for(placed),
            arguments=args,
            output=entry.output,
            shape=entry.sizes(dof),
            temporaries=temporaries,
            outputs=outs,
            count=count_operations(temporaries, outs),
        )
    return CodegenModel(
        name=model.name,
        prefix=prefix_from_name(model.name),
        source=Path(model.path).name if model.path else "<no file>",
        dof=model.dof,
        coordinates=tuple(model.coordinates),
        constants=dict(model.constants),
        field_names=field_names(model.constants),
        constant_symbols=dict(model.constant_symbols),
        gravity=tuple(float(v) for v in model.gravity),
        gravity_symbols=GRAVITY_SYMBOLS,
        constants_mode=constants,
        functions=generated,
        derived=tuple(hoist.assignments) if hoist is not None else (),
        looped=looped,
    )


def composed_functions(cmodel: CodegenModel) -> tuple[str, ...]:
    """The optional composed functions a backend writes for ``cmodel`` besides its own
    (``forward_dynamics_derivatives`` where ``rnea_derivatives``, tau and B are), in
    catalogue order."""
    return catalogue.composed_in(cmodel.functions)


def _regressor(model, numeric: bool, arguments, entry) -> GeneratedFunction:
    """The regressor Y (dof x p) as one CSE'd function of expression trees."""
    # start-up: the regressor (about 10 ms), only when it is generated, not on a first call
    from dhdyn.dynamics.regressor import symbolic_regressor

    Y, values = None, None
    if numeric and _distribution_safe(model):
        try:
            with distribute(False):
                Y = symbolic_regressor(model, constants="numeric", gravity="symbolic")[0]
        except RecursionError:
            Y = None
    if Y is None:
        Y = symbolic_regressor(model, constants="symbolic", gravity="symbolic")[0]
        values = model.constant_values if numeric else None
    summary = entry.summary_for(False)
    return _function(entry.name, summary, arguments, entry.output, Y, None, numeric, values)


def operation_counts(
    robot, constants: str = "symbolic", functions=None
) -> dict[str, dict[str, int]]:
    """Operations of each generated function: adds, mults, divs, trig, other and total.

    Parameters
    ----------
    robot : dhdyn.Robot
    constants : {"symbolic", "numeric"}
        Constants as parameters, or their values substituted.
    functions : sequence of str, optional
        A subset of :data:`EXPRESSION_FUNCTIONS` (default: all).

    Returns
    -------
    dict of str to dict of str to int
        ``{"inverse_dynamics": {"adds": ..., "mults": ..., ...}, ...}``.
    """
    chosen = EXPRESSION_FUNCTIONS if functions is None else tuple(functions)
    cmodel = collect(robot, constants=constants, functions=chosen)
    return cmodel.operation_counts()


# --- templates -----------------------------------------------------------------------------
def template_text(package_file: str, name: str) -> tuple[str, str]:
    """The text of template ``name`` of a backend and the path generated files cite.

    Parameters
    ----------
    package_file : str
        The backend's ``__file__``.
    name : str
        File name under the backend's ``templates/`` folder.
    """
    folder = Path(package_file).resolve().parent
    path = folder / "templates" / name
    return path.read_text(encoding="utf-8"), f"dhdyn/codegen/{folder.name}/templates/{name}"


def fill(text: str, /, **values) -> str:
    """``string.Template`` substitution; a missing value is an error, not a silent blank."""
    import string

    return string.Template(text).substitute(values)


DERIVED_ROW = "per parameter set"
"""Label of the derived constants' line in the count tables (paid once per parameter set)."""


def count_table(cmodel: CodegenModel, comment: str = "") -> str:
    """The operation counts as a fixed-width table, each line starting with ``comment``: one
    line per function (per state), and with symbolic constants a last line, ``per parameter
    set``, for the derived constants."""
    headers = ("function", "adds", "mults", "divs", "trig", "other", "total")
    counts = {name: f.count for name, f in cmodel.functions.items()}
    if cmodel.derived:
        counts[DERIVED_ROW] = cmodel.derived_count
    rows = [(name, *(str(c.as_dict()[k]) for k in headers[1:])) for name, c in counts.items()]
    widths = [max(len(r[k]) for r in [headers, *rows]) for k in range(len(headers))]

    def line(row):
        cells = [row[0].ljust(widths[0])]
        cells += [c.rjust(w) for c, w in zip(row[1:], widths[1:], strict=True)]
        return (comment + "  ".join(cells)).rstrip()

    return "\n".join([line(headers)] + [line(r) for r in rows])
