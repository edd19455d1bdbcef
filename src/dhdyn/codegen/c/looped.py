"""The C of the single calls of ``PREFIX_rnea_derivatives`` and
``PREFIX_forward_dynamics_derivatives`` of a long chain, in loops.

:mod:`dhdyn.dynamics.rnea_derivatives_looped` records the recursion's steps once each, with
symbols for their inputs; this prints each as a static function (a row of the forward pass
per kind of row, a row's vectors, a column's vectors, a row's share of the accelerations)
and the functions as calls of them, one per row with the row's constants from a table, the
subtree sums and the pairs of joints as loops. The straight-line body of a 12-joint random
chain is 126 kB of machine code (16,000 instructions, more than the 32 kB instruction cache
of the cores it was measured on); this one is a few kB.

The forward dynamics' derivatives run the recursion once at qdd = 0, which gives B, the bias
(tau there) and d tau / dqd (qdd does not enter it), solve for qdd with ``PREFIX_solve``,
add qdd's share to the rows' accelerations and the subtrees' wrenches
(:func:`dhdyn.dynamics.rnea_derivatives_steps.accelerated`) and take d tau / dq there,
where the composed function (:mod:`dhdyn.codegen.c.composed`) calls B, tau and the whole
recursion after the solve. For the 12-joint chain (gcc 12, -march=native, one C loop with
both builds linked, the best of 400 runs) ``rnea_derivatives`` took 1.80 against 3.24 us and
``forward_dynamics_derivatives`` 3.36 against 5.92 us.

They are used where the straight-line ``rnea_derivatives`` has at least
:data:`LOOPED_OPERATIONS` operations: below that the numbers the straight line folds (zero
offsets, twists of 90 degrees) make it the shorter and it was as fast or faster (7 joints,
the panda, puma560). The batches keep the block kernels of the straight line, so a batch of a
looped model agrees with its single calls to rounding, not bit for bit.
"""

from __future__ import annotations

import sympy as sp

from dhdyn.codegen.c.composed import FDD_ARGS
from dhdyn.codegen.c.printer import CPrinter, c_double, fma_macro
from dhdyn.codegen.common import CodegenModel
from dhdyn.dynamics.rnea_derivatives_looped import (
    STATE,
    STATE_SIZE,
    SUMMED,
    LoopedDerivatives,
    Step,
)

__all__ = [
    "LOOPED_FDD_OPERATIONS",
    "LOOPED_OPERATIONS",
    "looped_body",
    "looped_forward_dynamics_derivatives",
    "looped_macro",
    "noinline_macro",
]

LOOPED_OPERATIONS = 8000
"""Operations of the straight-line ``rnea_derivatives`` from which its single call is the
looped one (the 12-joint chain's has 12,774, panda's 5,382, puma560's 3,682)."""

LOOPED_FDD_OPERATIONS = 5000
"""The same for the single call of ``forward_dynamics_derivatives``, which the loops spare a
mass matrix and a bias besides: the panda's took 1.69 against 1.92 us in a C loop (1.96 against
2.13 from Python), a 7-joint random chain's 1.49 against 2.05, puma560's 1.53 against 1.43
from Python (so it keeps the straight line)."""


def noinline_macro(prefix: str) -> str:
    """The name of the macro that keeps a step's function out of line (``PREFIX_NOINLINE``):
    inlined into the one function that calls them, the steps made the panda's forward
    dynamics' derivatives slower than the straight line (1.99 against 1.78 us), out of line
    faster (1.69 against 1.92 us)."""
    return f"{prefix}_NOINLINE"


def looped_macro(prefix: str) -> str:
    """The source's definition of :func:`noinline_macro` (gcc and clang's attribute, else
    nothing)."""
    name = noinline_macro(prefix)
    return (
        "\n/* the recorded steps of the derivatives stay functions of their own: a few kB that\n"
        " * each row calls again */\n"
        "#if defined(__GNUC__)\n"
        f"#define {name} __attribute__((noinline))\n"
        "#else\n"
        f"#define {name}\n"
        "#endif\n"
    )


def _renamed(program, outputs) -> tuple[list, list]:
    """``program``'s assignments that ``outputs`` read, and ``outputs``, with its temporaries
    named t0_, t1_, ... in the program's order (a temporary prints as its name). Not
    :func:`dhdyn.codegen.expressions._ordered`, which names them in first-use order: the
    printer takes a sum's terms in the order of their names, so that would change the order
    of the fused multiply-adds, and the last bits of the results."""
    live = set().union(*(sp.sympify(e).free_symbols for e in outputs))
    kept = []
    for sym, expr in reversed(program.assignments.items()):  # what the outputs read
        if sym in live:
            kept.append((sym, expr))
            live |= expr.free_symbols
    kept.reverse()
    rename = {sym: sp.Symbol(f"t{k}_") for k, (sym, _) in enumerate(kept)}
    assignments = [(rename[s], e.xreplace(rename)) for s, e in kept]
    return assignments, [sp.sympify(e).xreplace(rename) for e in outputs]


def _step_function(prefix: str, name: str, step: Step, arrays: tuple[str, ...], stride=1) -> str:
    """``static void name(const double *a, ..., double *out)`` computing ``step``, its output
    k written to ``out[k * stride]``."""
    names = {s: f"{array}[{index}]" for s, (array, index) in step.inputs.items()}
    printer = CPrinter(names, fma=fma_macro(prefix))
    assignments, outputs = _renamed(step.program, step.outputs)
    slots = step.slots or range(len(outputs))
    read = set().union(
        *(e.free_symbols for e in outputs), *(e.free_symbols for _, e in assignments)
    )
    lines = [
        f"    (void){a};"
        for a in arrays
        if not any(step.inputs[s][0] == a for s in read if s in step.inputs)
    ]
    lines += [f"    const double {sym} = {printer.doprint(expr)};" for sym, expr in assignments]
    lines += [
        f"    out[{k * stride}] = {printer.doprint(e)};"
        for k, e in zip(slots, outputs, strict=True)
    ]
    args = ", ".join([*(f"const double *restrict {a}" for a in arrays), "double *restrict out"])
    head = f"static {noinline_macro(prefix)} void {name}({args})"
    return head + "\n{\n" + "\n".join(lines) + "\n}\n\n"


def _pairs(D: str, entries: tuple, parts: tuple[int, ...], copy: str | None = None) -> list[str]:
    """The loops over the pairs of joints that write the blocks ``parts`` (0: d tau / dq, 1:
    d tau / dqd, 2: B) of ``D``; ``entries`` is (below, above), their expressions printed;
    ``copy``, when given, is an array that gets B too."""
    below, above = entries

    def writes(side):
        lines = []
        for part in parts:
            target = f"{D}[{part} * m + i * n + j]" if part else f"{D}[i * n + j]"
            if part == 2 and copy is not None:
                target = f"{copy}[i * n + j] = {target}"
            lines.append(f"            {target} = {side[part]};")
        return lines

    return [
        "    for (i = 0; i < n; ++i) { /* row i: columns j <= i (i in their subtree), j > i */",
        "        for (j = 0; j <= i; ++j) {",
        *writes(below),
        "        }",
        "        for (j = i + 1; j < n; ++j) {",
        *writes(above),
        "        }",
        "    }",
    ]


def _vectors(base: str, accelerations: bool = True) -> list[str]:
    """The calls of the row's and column's steps (U[k][i], C[k][j]: the loops of the pairs run
    along a row's entries, over contiguous columns); without ``accelerations`` the column's
    vectors that qdd does not enter alone."""
    calls = [
        f"{base}_joint(st[i], &U[0][i]);",
        f"{base}_column0(i ? st[i - 1] : base, st[i], &C[0][i]);",
    ]
    if accelerations:
        calls.append(f"{base}_column1(i ? st[i - 1] : base, st[i], &C[0][i]);")
    return ["    for (i = 0; i < n; ++i) {", *(f"        {c}" for c in calls), "    }"]


class _Looped:
    """What the two looped functions of one model share: the steps' static functions, the
    table, the forward pass and the subtree sums, the pairs' expressions."""

    def __init__(self, cmodel: CodegenModel, looped: LoopedDerivatives, names):
        self.looped = looped
        self.prefix = prefix = cmodel.prefix
        self.base = f"{prefix}_rnea_derivatives"
        self.n = len(looped.rows)
        self.printer = CPrinter(names, fma=fma_macro(prefix))
        pair = {s: f"{a}[{k}][{side}]" for s, (a, k, side) in looped.pair_inputs.items()}
        pairs = CPrinter(pair, fma=fma_macro(prefix))
        self.entries = tuple(
            [pairs.doprint(e) for e in side] for side in (looped.below, looped.above)
        )

    def parts(self) -> str:
        """The steps' static functions (printed once per file: by the first of the two that
        runs in loops)."""
        looped, prefix, base, n = self.looped, self.prefix, self.base, self.n
        parts = [
            _step_function(prefix, f"{base}_row{k}", step, ("k", "parent", "x"))
            for k, step in enumerate(looped.row_steps)
        ]
        parts.append(_step_function(prefix, f"{base}_joint", looped.joint, ("state",), n))
        for k, step in enumerate(looped.columns):
            arrays = ("parent", "state")
            parts.append(_step_function(prefix, f"{base}_column{k}", step, arrays, n))
        return "".join(parts)

    def forward(self, accelerations: bool, arrays: str = "") -> list[str]:
        """The table, the arrays, the base, the rows (at the inputs' qdd, or at 0) and the
        subtree sums."""
        looped, printer, base = self.looped, self.printer, self.base
        setup, values = _renamed(looped.setup, [e for rates in looped.values for e in rates])
        table = ",\n".join(
            "        {" + ", ".join(c_double(v) for v in numbers) + "}"
            for _, numbers in looped.rows
        )
        state = f"base[{STATE_SIZE}] = {{0.0}}, st[n][{STATE_SIZE}], U[10][n], C[36][n]"
        lines = [
            f"    enum {{ n = {self.n}, m = {self.n * self.n} }};",
            f"    static const double K[n][{len(looped.rows[0][1])}] = {{\n{table}\n    }};",
            f"    double {state}{arrays};",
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
            rates = [printer.doprint(e) for e in values[3 * i : 3 * i + 3]]
            if not accelerations:
                rates[2] = "0.0"
            parent = "base" if i == 0 else f"st[{i - 1}]"
            call = f"{base}_row{kind}(K[{i}], {parent}, x, st[{i}]);"
            lines.append(f"    {{ const double x[3] = {{{', '.join(rates)}}}; {call} }}")
        return [
            *lines,
            "    for (i = n - 1; i > 0; --i) { /* each subtree's sums, tip to base */",
            f"        for (k = {SUMMED}; k < {STATE_SIZE}; ++k) {{",
            "            st[i - 1][k] += st[i][k];",
            "        }",
            "    }",
        ]


def looped_body(cmodel: CodegenModel, function, looped: LoopedDerivatives, names) -> tuple:
    """(parts, body) of ``PREFIX_rnea_derivatives`` (module text), as
    :func:`dhdyn.codegen.c._body` returns them; ``names`` prints the function's inputs."""
    steps = _Looped(cmodel, looped, names)
    lines = steps.forward(accelerations=True) + _vectors(steps.base)
    lines += _pairs(function.output, steps.entries, (0, 1, 2))
    return steps.parts(), "\n".join(lines)


def looped_forward_dynamics_derivatives(
    cmodel: CodegenModel, looped: LoopedDerivatives, names, steps_printed: bool = True
) -> str:
    """The C of ``PREFIX_forward_dynamics_derivatives(p, q, qd, tau, D)`` of a long chain (as
    :mod:`dhdyn.codegen.c.composed` writes it for the others, after its static helper
    ``PREFIX_derivative_solves``): the recursion at qdd = 0 gives B, the bias (tau there)
    and d tau / dqd (which qdd does not enter), ``PREFIX_solve`` qdd; the rows' accelerations
    and the subtrees' wrenches then take qdd's part (``accelerated``), and d tau / dq follows
    at that qdd. ``names`` prints the inputs (``tau`` for qdd); without ``steps_printed``
    (``rnea_derivatives`` is the straight line) the steps' static functions come first."""
    steps = _Looped(cmodel, looped, names)
    base, prefix = steps.base, steps.prefix
    accelerate = _step_function(
        prefix, f"{base}_accelerate", looped.accelerate, ("state", "abar", "x")
    )
    arrays = ", L[m], bias[n], qdd[n], dtau[3 * m], abar[6] = {0.0}, sums[6] = {0.0}, out[18]"
    a, F = STATE["a"], STATE["F"]
    lines = steps.forward(accelerations=False, arrays=arrays) + _vectors(base, False)
    lines += _pairs("dtau", steps.entries, (1, 2), copy="L")
    lines += [
        "    for (i = 0; i < n; ++i) {",
        "        bias[i] = U[9][i]; /* tau at qdd = 0: phi + g */",
        "    }",
        f"    if ({prefix}_solve(L, bias, tau, qdd) != 0) {{",
        "        return -1;",
        "    }",
        "    for (i = 0; i < n; ++i) { /* the part of each acceleration that qdd makes */",
        "        const double x[3] = {0.0, 0.0, qdd[i]};",
        f"        {base}_accelerate(st[i], abar, x, out);",
        "        for (k = 0; k < 6; ++k) {",
        "            abar[k] = out[k];",
        f"            st[i][{a} + k] = out[6 + k];",
        f"            st[i][{F} + k] = out[12 + k];",
        "        }",
        "    }",
        "    for (i = n - 1; i >= 0; --i) { /* the subtree's wrench: + sum of qdd_l u_l, l >= i */",
        "        for (k = 0; k < 6; ++k) {",
        f"            sums[k] = {fma_macro(prefix)}(qdd[i], U[k][i], sums[k]);",
        f"            st[i][{F} + k] += sums[k];",
        "        }",
        "    }",
        "    for (i = 0; i < n; ++i) {",
        f"        {base}_column1(i ? st[i - 1] : base, st[i], &C[0][i]);",
        "    }",
        *_pairs("dtau", steps.entries, (0,)),
        f"    {prefix}_derivative_solves((const double (*)[1])L, (const double (*)[1])dtau, D);",
        "    return 0;",
    ]
    signature = f"int {prefix}_forward_dynamics_derivatives(const {prefix}_params *p, {FDD_ARGS})"
    parts = "" if steps_printed else steps.parts()
    return parts + accelerate + signature + "\n{\n" + "\n".join(lines) + "\n}\n"
