"""Block kernels of the C backend: one generated function over W states at once.

``PREFIX_F_batch`` runs its states in blocks of ``PREFIX_BLOCK`` (W) through a static
``PREFIX_F_block`` and the remainder (fewer than W states) through the scalar ``PREFIX_F``.
A block kernel holds the W states as structure of arrays (``q_T[i][l]``: coordinate i of
state l) and has three parts:

1. the library calls (``sin``, ``cos``, ``asin``, ...) of all W states, in a loop of scalar
   calls, each with the temporaries its argument needs;
2. one ``for (l = 0; l < W; ++l)`` loop over the straight-line arithmetic, the calls read
   from step 1: no call, branch or aliasing in it, so a compiler vectorises it across states
   (one SIMD lane per state; gcc does at -O2 from version 12, or -O3);
3. the outputs copied back state by state.

Each state is computed by the same expressions, printed the same way and in the same order
as in the scalar function, so without floating-point contraction (``-ffp-contract=off``:
gcc's default in ISO C modes, ``-std=c99``) the two agree bit for bit; with FMA contraction
allowed, a compiler may contract the two differently (a few ulp).
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from dhdyn.codegen.c.printer import CPrinter

BLOCK = 4
"""States per block (the default of ``PREFIX_BLOCK``): four AVX2 lanes of doubles; measured
on puma560 and panda with gcc 12 (benchmarks/SCALING.md)."""


BLOCK_MAX_STATEMENTS = 1000
"""Functions of more statements get no block kernel (their batch runs the scalar function):
compilers spend several times longer on a vectorised loop of straight-line code than on the
same code once, and superlinearly in its length (gcc 12 -O2, a random 12-joint chain: 6.7 s
for its scalar functions, 22 s with block kernels for all of them, most in register
allocation). The same bound as where the scalar function is printed in parts
(``dhdyn.codegen.c.PART_STATEMENTS``, twice it)."""


def has_block(function) -> bool:
    """Whether ``function`` gets a block kernel (:data:`BLOCK_MAX_STATEMENTS`)."""
    return len(function.temporaries) <= BLOCK_MAX_STATEMENTS


class _BlockPrinter(CPrinter):
    """A :class:`CPrinter` that prints the library calls already computed as array reads."""

    def __init__(self, names: Mapping[sp.Symbol, str]):
        super().__init__(names)
        self.calls: dict[sp.Expr, str] = {}

    def _print(self, expr, **settings):
        name = self.calls.get(expr)
        return name if name is not None else super()._print(expr, **settings)


def _calls_in_order(temporaries, outputs) -> list[sp.Expr]:
    """Every library call of the code, inner calls before the calls around them."""
    seen: dict[sp.Expr, None] = {}
    for expr in [e for _, e in temporaries] + list(outputs):
        for node in sp.postorder_traversal(expr):
            if isinstance(node, sp.Function) and node not in seen:
                seen[node] = None
    return list(seen)


def _reads(expr, calls, temps) -> set[sp.Symbol]:
    """Temporaries ``expr`` reads, the calls in ``calls`` taken as already computed."""
    if calls:
        expr = expr.xreplace({c: sp.Dummy() for c in calls if expr.has(c)})
    return expr.free_symbols & temps


def _needed(roots, temporaries, calls, temps) -> list[int]:
    """Indices of the temporaries that ``roots`` read, directly or through others."""
    index = {sym: k for k, (sym, _) in enumerate(temporaries)}
    want = set()
    stack = [s for r in roots for s in _reads(r, calls, temps)]
    while stack:
        sym = stack.pop()
        if sym in want:
            continue
        want.add(sym)
        stack += _reads(temporaries[index[sym]][1], calls, temps)
    return sorted(index[s] for s in want)


def block_kernel(prefix: str, function, names: Mapping[sp.Symbol, str]) -> str:
    """The C of ``static void PREFIX_F_block(...)``: ``function`` over PREFIX_BLOCK states.

    Parameters
    ----------
    prefix : str
    function : dhdyn.codegen.common.GeneratedFunction
    names : mapping of sympy.Symbol to str
        How the scalar function prints its inputs (``q[0]``, ``p->m1``); the arguments'
        entries are renamed here to the block's arrays.
    """
    dof, size, out = f"{prefix}_DOF", function.size, function.output
    used = function.free_symbols()
    arguments = [a for a in function.arguments if used.intersection(a.symbols)]
    names = dict(names)
    for arg in arguments:
        for i, s in enumerate(arg.symbols):
            names[s] = f"{arg.name}_T[{i}][l]"
    temporaries, outputs = function.temporaries, function.outputs
    temps = {s for s, _ in temporaries}
    printer = _BlockPrinter(names)
    calls = _calls_in_order(temporaries, outputs)

    ins = [f"const double *restrict {a.name}" for a in function.arguments]
    signature = ", ".join([f"const {prefix}_params *restrict p", *ins, f"double *restrict {out}"])
    lines = [
        f"/* {prefix}_{function.name} of {prefix}_BLOCK states, as structure of arrays. */",
        f"static void {prefix}_{function.name}_block({signature})",
        "{",
    ]
    for arg in arguments:
        lines.append(f"    double {arg.name}_T[{dof}][{prefix}_BLOCK];")
    if calls:
        lines.append(f"    double f_T[{len(calls)}][{prefix}_BLOCK];")
    lines.append(f"    double {out}_T[{size}][{prefix}_BLOCK];")
    lines.append("    int i, l;")
    if not used.difference(temps, *(a.symbols for a in function.arguments)):
        lines.append("    (void)p;")
    for arg in function.arguments:
        if arg not in arguments:
            lines.append(f"    (void){arg.name};")
    if arguments:
        lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
        lines.append(f"        for (i = 0; i < {dof}; ++i) {{")
        for arg in arguments:
            lines.append(f"            {arg.name}_T[i][l] = {arg.name}[l * {dof} + i];")
        lines += ["        }", "    }"]

    if calls:
        lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
        done: set[int] = set()
        for m, call in enumerate(calls):
            for k in _needed([call], temporaries, printer.calls, temps):
                if k not in done:
                    done.add(k)
                    sym, expr = temporaries[k]
                    lines.append(f"        const double {sym.name} = {printer.doprint(expr)};")
            lines.append(f"        f_T[{m}][l] = {printer.doprint(call)};")
            printer.calls[call] = f"f_T[{m}][l]"
        lines.append("    }")

    lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
    for k in _needed(outputs, temporaries, printer.calls, temps):
        sym, expr = temporaries[k]
        lines.append(f"        const double {sym.name} = {printer.doprint(expr)};")
    for k, expr in enumerate(outputs):
        lines.append(f"        {out}_T[{k}][l] = {printer.doprint(expr)};")
    lines.append("    }")
    lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
    lines.append(f"        for (i = 0; i < {size}; ++i) {{")
    lines.append(f"            {out}[l * {size} + i] = {out}_T[i][l];")
    lines += ["        }", "    }", "}"]
    return "\n".join(lines)


def block_loop(prefix: str, function, call: str) -> str:
    """The loop of a batch function over whole blocks (empty without a block kernel)."""
    if not has_block(function):
        return ""
    return (
        f"    for (; k + {prefix}_BLOCK <= n; k += {prefix}_BLOCK) {{\n"
        f"        {prefix}_{function.name}_block({call});\n"
        "    }\n"
    )


def forward_dynamics_blocks(prefix: str, functions) -> str:
    """The block loop of ``PREFIX_forward_dynamics_batch``: B and the bias of W states from
    the block kernels (the scalar function's numbers), then one Cholesky solve per state."""
    if not all(has_block(functions[f]) for f in ("mass_matrix", "inverse_dynamics")):
        return ""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    return f"""    for (; k + {w} <= n; k += {w}) {{
        const double zero[{w} * {dof}] = {{0.0}};
        double L[{w} * {dof} * {dof}];
        double bias[{w} * {dof}];
        const long o = k * {dof};
        int i;
        {prefix}_mass_matrix_block(p, q + o, L);
        {prefix}_inverse_dynamics_block(p, q + o, qd + o, zero, bias); /* phi + g */
        for (i = 0; i < {w}; ++i) {{
            const long s = o + i * {dof};
            if ({prefix}_solve(L + i * {dof} * {dof}, bias + i * {dof}, tau + s, qdd + s) != 0) {{
                return (int)(k + i + 1);
            }}
        }}
    }}
"""
