"""The C of ``PREFIX_rnea_derivatives`` for one state of a long chain, in loops.

:mod:`dhdyn.dynamics.rnea_derivatives_looped` records the recursion's steps once each, with
symbols for their inputs; this prints each as a static function (a row of the forward pass
per kind of row, a row's vectors, a column's vectors) and the function itself as calls of
them, one per row with the row's constants from a table, the subtree sums and the pairs of
joints as loops. The straight-line body of a 12-joint random chain is 126 kB of machine code
(16,000 instructions, more than the 32 kB instruction cache of the cores it was measured on);
this one is a few kB, and the call took 2.1 against 3.3 us (gcc 12, -march=native; both with
the same arithmetic to within the order of its sums).

It is used where the straight-line body has at least :data:`LOOPED_OPERATIONS` operations:
below that the numbers the straight line folds (zero offsets, twists of 90 degrees) make it
the shorter one. The batches keep the block kernels of the straight line, so a batch of a
looped model agrees with its single calls to rounding, not bit for bit.
"""

from __future__ import annotations

import sympy as sp

from dhdyn.codegen.c.printer import CPrinter, fma_macro
from dhdyn.codegen.common import CodegenModel
from dhdyn.dynamics.rnea_derivatives_looped import (
    STATE,
    STATE_SIZE,
    SUMMED,
    LoopedDerivatives,
    Step,
)

__all__ = ["LOOPED_OPERATIONS", "looped_body"]

LOOPED_OPERATIONS = 8000
"""Operations of the straight-line ``rnea_derivatives`` from which the single call is the
looped one (the 12-joint chain's has 12,774, panda's 5,382, puma560's 3,682)."""


def _c_double(value: float) -> str:
    text = repr(float(value))
    return text if any(ch in text for ch in ".en") else text + ".0"


def _renamed(program, outputs) -> tuple[list, list]:
    """``program``'s assignments and ``outputs`` with its temporaries named t0_, t1_, ... in
    order (a temporary prints as its name)."""
    rename = {sym: sp.Symbol(f"t{k}_") for k, sym in enumerate(program.assignments)}
    assignments = [(rename[s], e.xreplace(rename)) for s, e in program.assignments.items()]
    return assignments, [sp.sympify(e).xreplace(rename) for e in outputs]


def _step_function(prefix: str, name: str, step: Step, arrays: tuple[str, ...], stride=1) -> str:
    """``static void name(const double *a, ..., double *out)`` computing ``step``, its output
    k written to ``out[k * stride]``."""
    names = {s: f"{array}[{index}]" for s, (array, index) in step.inputs.items()}
    printer = CPrinter(names, fma=fma_macro(prefix))
    assignments, outputs = _renamed(step.program, step.outputs)
    lines = [f"    const double {sym} = {printer.doprint(expr)};" for sym, expr in assignments]
    lines += [f"    out[{k * stride}] = {printer.doprint(e)};" for k, e in enumerate(outputs)]
    args = ", ".join([*(f"const double *restrict {a}" for a in arrays), "double *restrict out"])
    return f"static void {name}({args})\n{{\n" + "\n".join(lines) + "\n}\n\n"


def looped_body(cmodel: CodegenModel, function, looped: LoopedDerivatives, names) -> tuple:
    """(parts, body) of ``PREFIX_rnea_derivatives`` (module text), as
    :func:`dhdyn.codegen.c._body` returns them; ``names`` prints the function's inputs."""
    prefix, D = cmodel.prefix, function.output
    base = f"{prefix}_rnea_derivatives"
    parts = [
        _step_function(prefix, f"{base}_row{k}", step, ("k", "parent", "x"))
        for k, step in enumerate(looped.row_steps)
    ]
    n = len(looped.rows)
    # the vectors of rows and columns across the chain (U[k][i], C[k][j]): the loops of
    # the pairs run along a row's entries, over contiguous columns
    parts.append(_step_function(prefix, f"{base}_joint", looped.joint, ("state",), n))
    parts.append(_step_function(prefix, f"{base}_column", looped.column, ("parent", "state"), n))
    printer = CPrinter(names, fma=fma_macro(prefix))
    setup, values = _renamed(looped.setup, [e for rates in looped.values for e in rates])
    table = ",\n".join(
        "        {" + ", ".join(_c_double(v) for v in numbers) + "}" for _, numbers in looped.rows
    )
    lines = [
        f"    enum {{ n = {n}, m = {n * n} }};",
        f"    static const double K[n][{len(looped.rows[0][1])}] = {{\n{table}\n    }};",
        f"    double base[{STATE_SIZE}] = {{0.0}}, st[n][{STATE_SIZE}], U[9][n], C[36][n];",
        "    int i, j, k;",
        "",
        "    base[0] = base[4] = base[8] = 1.0; /* the base: at rest, accelerating by -g */",
    ]
    lines += [
        f"    base[{STATE['a'] + 3 + k}] = {printer.doprint(-g)};"
        for k, g in enumerate(looped.gravity)
    ]
    lines += [f"    const double {sym} = {printer.doprint(expr)};" for sym, expr in setup]
    for i, (kind, _) in enumerate(looped.rows):
        x = ", ".join(printer.doprint(e) for e in values[3 * i : 3 * i + 3])
        parent = "base" if i == 0 else f"st[{i - 1}]"
        call = f"{base}_row{kind}(K[{i}], {parent}, x, st[{i}]);"
        lines.append(f"    {{ const double x[3] = {{{x}}}; {call} }}")
    pair = {s: f"{a}[{k}][{side}]" for s, (a, k, side) in looped.pair_inputs.items()}
    pairs = CPrinter(pair, fma=fma_macro(prefix))
    below = [pairs.doprint(e) for e in looped.below]
    above = [pairs.doprint(e) for e in looped.above]
    lines += [
        "    for (i = n - 1; i > 0; --i) { /* each subtree's sums, tip to base */",
        f"        for (k = {SUMMED}; k < {STATE_SIZE}; ++k) {{",
        "            st[i - 1][k] += st[i][k];",
        "        }",
        "    }",
        "    for (i = 0; i < n; ++i) {",
        f"        {base}_joint(st[i], &U[0][i]);",
        f"        {base}_column(i ? st[i - 1] : base, st[i], &C[0][i]);",
        "    }",
        "    for (i = 0; i < n; ++i) { /* row i: columns j <= i (i in their subtree), j > i */",
        "        for (j = 0; j <= i; ++j) {",
        f"            {D}[i * n + j] = {below[0]};",
        f"            {D}[m + i * n + j] = {below[1]};",
        f"            {D}[2 * m + i * n + j] = {below[2]};",
        "        }",
        "        for (j = i + 1; j < n; ++j) {",
        f"            {D}[i * n + j] = {above[0]};",
        f"            {D}[m + i * n + j] = {above[1]};",
        f"            {D}[2 * m + i * n + j] = {above[2]};",
        "        }",
        "    }",
    ]
    return "".join(parts), "\n".join(lines)
