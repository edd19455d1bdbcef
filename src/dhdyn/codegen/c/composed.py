"""The C of the optional composed functions (:data:`dhdyn.dynamics.catalogue.COMPOSED`).

``PREFIX_forward_dynamics_derivatives(p, q, qd, tau, D)`` writes the three derivatives of the
forward dynamics stacked, as ``PREFIX_rnea_derivatives`` does those of tau (``D`` is
3 dof x dof, row-major)::

    D = [d qdd / dq; d qdd / dqd; d qdd / dtau] = [-B^-1 dtau/dq; -B^-1 dtau/dqd; B^-1]

at qdd = forward_dynamics(q, qd, tau): B and the bias phi + g, the Cholesky factor L of B and
qdd (``PREFIX_solve``, as ``PREFIX_forward_dynamics``), one ``PREFIX_rnea_derivatives`` pass
at (q, qd, qdd) (its third block, B, is replaced), then B^-1 from that one factor and the
two products (``PREFIX_derivative_solves``). It returns 0, or -1 where B is not positive
definite (D is then not written). Its batch runs blocks of ``PREFIX_BLOCK`` states through
the block kernel of ``rnea_derivatives`` where it has one
(:func:`dhdyn.codegen.c.block.has_block`), with B and tau from theirs where they have them
(else state by state) and the solves state by state, the rest through the scalar function.
"""

from __future__ import annotations

from dhdyn.codegen.c.block import has_block, solved_blocks

FDD_ARGS = "const double *q, const double *qd, const double *tau, double *D"


def prototypes(prefix: str, names, batches: bool) -> list[str]:
    """The header's lines of the composed functions ``names``."""
    lines = []
    if "forward_dynamics_derivatives" in names:
        lines.append(
            "/* [d qdd / dq; d qdd / dqd; B^-1] at qdd = forward_dynamics(q, qd, tau); D: 3 dof"
            " x dof, row-major; returns 0, or -1 if B is not positive definite. */"
        )
        lines.append(
            f"int {prefix}_forward_dynamics_derivatives(const {prefix}_params *p, {FDD_ARGS});"
        )
        if batches:
            lines.append(
                "/* Returns 0, or the index + 1 of the first state where B is not positive"
                " definite. */"
            )
            lines.append(
                f"int {prefix}_forward_dynamics_derivatives_batch(const {prefix}_params *p, "
                f"long n, {FDD_ARGS});"
            )
    return lines


def functions(prefix: str, names, generated, batches: bool) -> str:
    """The C of the composed functions ``names`` (after ``PREFIX_forward_dynamics``);
    ``generated``: the model's functions (name -> GeneratedFunction), for the block kernels."""
    if "forward_dynamics_derivatives" not in names:
        return ""
    text = _SCALAR
    if batches:
        text += _BATCH.replace("${blocks}", _blocks(prefix, generated))
    # each signature on one line: the build's split into units reads the file's functions
    # by their first lines (dhdyn.codegen.compiled_units; it compiles a file whole otherwise)
    return text.replace("${args}", FDD_ARGS).replace("${prefix}", prefix)


_SCALAR = """
/* D = [dtau/dq; dtau/dqd; B] (3 dof x dof, row-major) := [-B^-1 dtau/dq; -B^-1 dtau/dqd; B^-1],
 * L the Cholesky factor of B (its lower triangle, as PREFIX_solve leaves it): L^-1 row by
 * row, B^-1 = L^-T L^-1 (symmetric to the last bit), then the two products. Five times
 * faster than solving the blocks in place (puma560: 0.37 against 1.8 us), whose rows the
 * compiler could not tell apart. */
static void ${prefix}_derivative_solves(const double *restrict L, double *restrict D)
{
    enum { n = ${prefix}_DOF };
    double Li[n * n], X[2 * n * n], r[n];
    double *restrict Bi = D + 2 * n * n;
    int i, j, k;

    for (i = 0; i < n; ++i) {
        r[i] = 1.0 / L[i * n + i];
    }
    for (i = 0; i < n; ++i) { /* row i of L^-1: (e_i - sum over k < i of L_ik row k) / L_ii */
        double row[n];
        for (j = 0; j < n; ++j) {
            row[j] = 0.0;
        }
        for (k = 0; k < i; ++k) {
            const double l = L[i * n + k];
            for (j = 0; j < n; ++j) {
                row[j] -= l * Li[k * n + j];
            }
        }
        row[i] += 1.0;
        for (j = 0; j < n; ++j) {
            Li[i * n + j] = row[j] * r[i];
        }
    }
    for (i = 0; i < n * n; ++i) {
        Bi[i] = 0.0;
    }
    for (k = 0; k < n; ++k) { /* B^-1 = L^-T L^-1 */
        for (i = 0; i <= k; ++i) {
            const double a = Li[k * n + i];
            for (j = 0; j < n; ++j) {
                Bi[i * n + j] += a * Li[k * n + j];
            }
        }
    }
    for (i = 0; i < 2 * n * n; ++i) {
        X[i] = D[i];
    }
    for (i = 0; i < n; ++i) { /* row i of -B^-1 dtau/dq and of -B^-1 dtau/dqd */
        double row[2][n];
        for (j = 0; j < n; ++j) {
            row[0][j] = 0.0;
            row[1][j] = 0.0;
        }
        for (k = 0; k < n; ++k) {
            const double a = Bi[i * n + k];
            for (j = 0; j < n; ++j) {
                row[0][j] -= a * X[k * n + j];
                row[1][j] -= a * X[n * n + k * n + j];
            }
        }
        for (j = 0; j < n; ++j) {
            D[i * n + j] = row[0][j];
            D[n * n + i * n + j] = row[1][j];
        }
    }
}

/* D = [d qdd / dq; d qdd / dqd; d qdd / dtau] at qdd = forward_dynamics(q, qd, tau): one
 * rnea_derivatives pass at qdd, then -B^-1, -B^-1 and B^-1 from the Cholesky factor of the
 * forward dynamics. */
int ${prefix}_forward_dynamics_derivatives(const ${prefix}_params *p, ${args})
{
    enum { n = ${prefix}_DOF };
    double L[n * n];
    double bias[n];
    double zero[n];
    double qdd[n];
    int i;

    for (i = 0; i < n; ++i) {
        zero[i] = 0.0;
    }
    ${prefix}_mass_matrix(p, q, L);
    ${prefix}_inverse_dynamics(p, q, qd, zero, bias); /* phi + g */
    if (${prefix}_solve(L, bias, tau, qdd) != 0) {
        return -1;
    }
    ${prefix}_rnea_derivatives(p, q, qd, qdd, D);
    ${prefix}_derivative_solves(L, D);
    return 0;
}
"""

_BATCH = """
/* ${prefix}_derivative_solves of ${prefix}_BLOCK states (L and D of each one after the other)
 * as structure of arrays, in a loop over the states a compiler vectorises: each state
 * computed by the same operations in the same order as the scalar function. */
static void ${prefix}_derivative_solves_block(const double *restrict L, double *restrict D)
{
    enum { n = ${prefix}_DOF, m = ${prefix}_DOF * ${prefix}_DOF, w = ${prefix}_BLOCK };
    double Lt[m][w], Li[m][w], Bi[m][w], X[2 * m][w], r[n][w], row[2][n][w];
    int i, j, k, l;

    for (l = 0; l < w; ++l) {
        for (i = 0; i < m; ++i) {
            Lt[i][l] = L[l * m + i];
        }
        for (i = 0; i < 2 * m; ++i) {
            X[i][l] = D[l * 3 * m + i];
        }
    }
    for (i = 0; i < n; ++i) {
        for (l = 0; l < w; ++l) {
            r[i][l] = 1.0 / Lt[i * n + i][l];
        }
    }
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            for (l = 0; l < w; ++l) {
                row[0][j][l] = 0.0;
            }
        }
        for (k = 0; k < i; ++k) {
            for (j = 0; j < n; ++j) {
                for (l = 0; l < w; ++l) {
                    row[0][j][l] -= Lt[i * n + k][l] * Li[k * n + j][l];
                }
            }
        }
        for (l = 0; l < w; ++l) {
            row[0][i][l] += 1.0;
        }
        for (j = 0; j < n; ++j) {
            for (l = 0; l < w; ++l) {
                Li[i * n + j][l] = row[0][j][l] * r[i][l];
            }
        }
    }
    for (i = 0; i < m; ++i) {
        for (l = 0; l < w; ++l) {
            Bi[i][l] = 0.0;
        }
    }
    for (k = 0; k < n; ++k) {
        for (i = 0; i <= k; ++i) {
            for (j = 0; j < n; ++j) {
                for (l = 0; l < w; ++l) {
                    Bi[i * n + j][l] += Li[k * n + i][l] * Li[k * n + j][l];
                }
            }
        }
    }
    for (i = 0; i < n; ++i) {
        for (j = 0; j < n; ++j) {
            for (l = 0; l < w; ++l) {
                row[0][j][l] = 0.0;
                row[1][j][l] = 0.0;
            }
        }
        for (k = 0; k < n; ++k) {
            for (j = 0; j < n; ++j) {
                for (l = 0; l < w; ++l) {
                    row[0][j][l] -= Bi[i * n + k][l] * X[k * n + j][l];
                    row[1][j][l] -= Bi[i * n + k][l] * X[m + k * n + j][l];
                }
            }
        }
        for (j = 0; j < n; ++j) {
            for (l = 0; l < w; ++l) {
                D[l * 3 * m + i * n + j] = row[0][j][l];
                D[l * 3 * m + m + i * n + j] = row[1][j][l];
            }
        }
    }
    for (l = 0; l < w; ++l) {
        for (i = 0; i < m; ++i) {
            D[l * 3 * m + 2 * m + i] = Bi[i][l];
        }
    }
}

/* Returns 0, or the index + 1 of the first state whose mass matrix is not positive definite
 * (the states after it are not computed). */
int ${prefix}_forward_dynamics_derivatives_batch(const ${prefix}_params *p, long n, ${args})
{
    enum { size = 3 * ${prefix}_DOF * ${prefix}_DOF };
    long k = 0;
${blocks}    for (; k < n; ++k) {
        const long o = k * ${prefix}_DOF;
        if (${prefix}_forward_dynamics_derivatives(p, q + o, qd + o, tau + o, D + k * size) != 0) {
            return (int)(k + 1);
        }
    }
    return 0;
}
"""


def _blocks(prefix: str, generated) -> str:
    """The block loop of the batch (empty where ``rnea_derivatives`` has no block kernel):
    B, the bias and qdd of W states (:func:`dhdyn.codegen.c.block.solved_blocks`: B and the
    bias from their block kernels where they have them, else state by state; qdd state by
    state), the derivatives from the block kernel, B^-1 and the products across the W states
    (``PREFIX_derivative_solves_block``)."""
    if not has_block(generated["rnea_derivatives"]):
        return ""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    then = (
        f"        {prefix}_rnea_derivatives_block(p, q + o, qd + o, qdd, D + k * size);\n"
        f"        {prefix}_derivative_solves_block(L, D + k * size);\n"
    )
    return solved_blocks(
        prefix,
        generated,
        qdd=f"qdd + i * {dof}",
        declare=f"        double qdd[{w} * {dof}];\n",
        then=then,
    )
