"""The C that solves with the mass matrix: ``PREFIX_solve`` (the Cholesky solve of the forward
dynamics and its derivatives, :func:`solve_function`), ``PREFIX_forward_dynamics_batch``
and the block loop it shares with ``PREFIX_forward_dynamics_derivatives_batch``
(:mod:`dhdyn.codegen.c.composed`): B and the bias of a block from their block kernels
(:mod:`dhdyn.codegen.c.block`), then the solves.
"""

from __future__ import annotations

from dhdyn.codegen.c.block import has_block

SOLVE_STRAIGHT_DOF = 16
"""Up to this many coordinates ``PREFIX_solve`` is printed as straight-line code (one
statement per operation, the factor's entries in locals), above it as loops. The same
operations in the same order either way, so the results are the same to the last bit (and
``PREFIX_solve_block``'s, :func:`dhdyn.codegen.c.composed.solve_block`, still equal them):
what the loops cost is their branches, short inner loops of changing length whose exits a
processor mispredicts. gcc 12 -march=native, in a C loop (best of 31 runs of 10,000 calls,
interleaved with the loops' build): the solve alone of puma560 took 0.100 against 0.163 us,
of panda 0.143 against 0.213 us, of the 12-joint chain of benchmarks/chains.py 0.394 against
0.506 us; ``PREFIX_forward_dynamics`` of puma560 0.37 against 0.42 to 0.59 us, of panda 0.53
to 0.55 against 0.59 to 0.61 us, of the chain 1.9 to 2.1 us either way (its B and bias take
the rest). (Unrolling the loops of ``PREFIX_derivative_solves`` by ``#pragma
GCC unroll`` made it slower: 0.34 against 0.22 us for panda.)"""

_SOLVE_HEAD = (
    "/* qdd = B^-1 (tau - bias) from L = B (overwritten by its Cholesky factor); 0, or -1 if B"
    " is\n * not positive definite. */\n"
    "static int {prefix}_solve(double *L, const double *bias, const double *tau, double *qdd)\n"
    "{{\n"
)

_SOLVE_LOOPS = """    enum {{ n = {prefix}_DOF }};
    double y[n];
    int i, j, k;

    for (j = 0; j < n; ++j) {{
        const double bjj = L[j * n + j];
        double d = bjj;
        for (k = 0; k < j; ++k) {{
            d -= L[j * n + k] * L[j * n + k];
        }}
        if (!(d > 1e-13 * bjj)) {{
            return -1; /* B is not positive definite to working precision (or NaN) */
        }}
        d = sqrt(d);
        L[j * n + j] = d;
        for (i = j + 1; i < n; ++i) {{
            double s = L[i * n + j];
            for (k = 0; k < j; ++k) {{
                s -= L[i * n + k] * L[j * n + k];
            }}
            L[i * n + j] = s / d;
        }}
    }}
    for (i = 0; i < n; ++i) {{ /* L y = tau - bias */
        double s = tau[i] - bias[i];
        for (k = 0; k < i; ++k) {{
            s -= L[i * n + k] * y[k];
        }}
        y[i] = s / L[i * n + i];
    }}
    for (i = n - 1; i >= 0; --i) {{ /* L^T qdd = y */
        double s = y[i];
        for (k = i + 1; k < n; ++k) {{
            s -= L[k * n + i] * qdd[k];
        }}
        qdd[i] = s / L[i * n + i];
    }}
    return 0;
}}

"""


def solve_function(prefix: str, dof: int) -> str:
    """The C of ``PREFIX_solve(L, bias, tau, qdd)``, which the forward dynamics and its
    derivatives call: qdd = B^-1 (tau - bias) from L = B, by the Cholesky factor L L^T
    (column by column, left-looking: each entry one sum over k in increasing order; left in
    L's lower triangle, which ``PREFIX_derivative_solves`` reads) and two triangular solves;
    0, or -1 where B is not positive definite to working precision (a pivot at most 1e-13
    of B's diagonal entry, or NaN). Straight-line up to :data:`SOLVE_STRAIGHT_DOF`
    coordinates, loops above."""
    head = _SOLVE_HEAD.format(prefix=prefix)
    if dof > SOLVE_STRAIGHT_DOF:
        return head + _SOLVE_LOOPS.format(prefix=prefix)
    n = dof
    lines = []
    for j in range(n):
        lines += [f"    const double b{j} = L[{j * n + j}];", f"    double d{j} = b{j};"]
        lines += [f"    d{j} -= l{j}_{k} * l{j}_{k};" for k in range(j)]
        lines += [
            f"    if (!(d{j} > 1e-13 * b{j})) {{",
            "        return -1; /* B is not positive definite to working precision (or NaN) */",
            "    }",
            f"    d{j} = sqrt(d{j});",
            f"    L[{j * n + j}] = d{j};",
        ]
        for i in range(j + 1, n):
            lines.append(f"    double l{i}_{j} = L[{i * n + j}];")
            lines += [f"    l{i}_{j} -= l{i}_{k} * l{j}_{k};" for k in range(j)]
            lines += [f"    l{i}_{j} /= d{j};", f"    L[{i * n + j}] = l{i}_{j};"]
    lines.append("    /* L y = tau - bias */")
    for i in range(n):
        lines.append(f"    double y{i} = tau[{i}] - bias[{i}];")
        lines += [f"    y{i} -= l{i}_{k} * y{k};" for k in range(i)]
        lines.append(f"    y{i} /= d{i};")
    lines.append("    /* L^T qdd = y */")
    for i in reversed(range(n)):
        lines.append(f"    double x{i} = y{i};")
        lines += [f"    x{i} -= l{k}_{i} * x{k};" for k in range(i + 1, n)]
        lines += [f"    x{i} /= d{i};", f"    qdd[{i}] = x{i};"]
    return head + "\n".join([*lines, "    return 0;", "}"]) + "\n"


def forward_dynamics_batch(prefix: str, functions) -> str:
    """The C of ``PREFIX_forward_dynamics_batch`` (after ``PREFIX_forward_dynamics``)."""
    fd_args = "const double *q, const double *qd, const double *tau, double *qdd"
    return f"""
/* Returns 0, or the index + 1 of the first state whose mass matrix is not positive definite
 * (the states after it are not computed). */
int {prefix}_forward_dynamics_batch(const {prefix}_params *p, long n, {fd_args})
{{
    long k = 0;
{forward_dynamics_blocks(prefix, functions)}    for (; k < n; ++k) {{
        const long o = k * {prefix}_DOF;
        if ({prefix}_forward_dynamics(p, q + o, qd + o, tau + o, qdd + o) != 0) {{
            return (int)(k + 1);
        }}
    }}
    return 0;
}}
"""


def forward_dynamics_blocks(prefix: str, functions) -> str:
    """The block loop of ``PREFIX_forward_dynamics_batch`` (empty where neither B nor tau has
    a block kernel): :func:`solved_blocks`, qdd into the output."""
    if not any(has_block(functions[f]) for f in ("mass_matrix", "inverse_dynamics")):
        return ""
    return solved_blocks(prefix, functions)


def solved_blocks(
    prefix: str,
    functions,
    qdd: str = "qdd + s",
    declare: str = "",
    then: str = "",
    block_solve: str | None = None,
) -> str:
    """A block loop of a batch that solves with B (the forward dynamics and its derivatives):
    B and the bias of W states (:func:`mass_and_bias`, the scalar function's numbers), then
    one Cholesky solve per state into ``qdd`` (at ``s = o + i * DOF``, the state's offset in
    the batch), returning the index + 1 of a state whose B is not positive definite; the
    lines ``declare`` before and ``then`` after that, in the loop. With ``block_solve`` (the
    arguments after L, bias and tau) the W states are solved at once by ``PREFIX_solve_block``
    (which the caller defines: :func:`dhdyn.codegen.c.composed.solve_block`), and one by one
    only where it finds a B that is not positive definite."""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    pieces = mass_and_bias(prefix, functions)
    solve = f"""        for (i = 0; i < {w}; ++i) {{
            const long s = o + i * {dof};
            if ({prefix}_solve(L + i * {dof} * {dof}, bias + i * {dof}, tau + s, {qdd}) != 0) {{
                return (int)(k + i + 1);
            }}
        }}
"""
    if block_solve is not None:
        solve = (
            f"        if ({prefix}_solve_block(L, bias, tau + o, {block_solve}) != 0) {{\n"
            + "".join(f"    {line}\n" for line in solve.splitlines())
            + "        }\n"
        )
    return f"""    for (; k + {w} <= n; k += {w}) {{
        const double zero[{w} * {dof}] = {{0.0}};
        double L[{w} * {dof} * {dof}];
        double bias[{w} * {dof}];
{declare}        const long o = k * {dof};
        int i;
{pieces}{solve}{then}    }}
"""


def mass_and_bias(prefix: str, functions) -> str:
    """The lines of a block loop (at state ``k``, ``o = k * DOF``; ``zero``, ``L``, ``bias``
    and ``i`` declared) that write B of the W states into ``L`` and the bias phi + g (tau at
    qdd = 0) into ``bias``: each from its block kernel where it has one (:func:`has_block`),
    else state by state through the scalar function (a function above its
    :func:`block_limit`: B of a 48-joint chain)."""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    lines, scalar = [], []
    if has_block(functions["mass_matrix"]):
        lines.append(f"        {prefix}_mass_matrix_block(p, q + o, L);")
    else:
        scalar.append(f"{prefix}_mass_matrix(p, q + s, L + i * {dof} * {dof});")
    if has_block(functions["inverse_dynamics"]):
        lines.append(
            f"        {prefix}_inverse_dynamics_block(p, q + o, qd + o, zero, bias); /* phi + g */"
        )
    else:
        scalar.append(
            f"{prefix}_inverse_dynamics(p, q + s, qd + s, zero, bias + i * {dof}); /* phi + g */"
        )
    if scalar:
        lines.append(f"        for (i = 0; i < {w}; ++i) {{")
        lines.append(f"            const long s = o + i * {dof};")
        lines += [f"            {line}" for line in scalar]
        lines.append("        }")
    return "\n".join(lines) + "\n"
