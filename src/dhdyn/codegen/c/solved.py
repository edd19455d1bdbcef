"""The C of the batches that solve with the mass matrix: ``PREFIX_forward_dynamics_batch``
and the block loop it shares with ``PREFIX_forward_dynamics_derivatives_batch``
(:mod:`dhdyn.codegen.c.composed`): B and the bias of a block from their block kernels
(:mod:`dhdyn.codegen.c.block`), then the solves.
"""

from __future__ import annotations

from dhdyn.codegen.c.block import has_block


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
