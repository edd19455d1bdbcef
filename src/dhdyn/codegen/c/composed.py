"""The C of the optional composed functions (:data:`dhdyn.dynamics.catalogue.COMPOSED`).

``PREFIX_forward_dynamics_derivatives(p, q, qd, tau, D)`` writes the three derivatives of the
forward dynamics stacked, as ``PREFIX_rnea_derivatives`` does those of tau (``D`` is
3 dof x dof, row-major)::

    D = [d qdd / dq; d qdd / dqd; d qdd / dtau] = [-B^-1 dtau/dq; -B^-1 dtau/dqd; B^-1]

at qdd = forward_dynamics(q, qd, tau): B and the bias phi + g, the Cholesky factor L of B and
qdd (``PREFIX_solve``, as ``PREFIX_forward_dynamics``), one ``PREFIX_rnea_derivatives`` pass
at (q, qd, qdd), whose third block B is replaced by the identity, then each block solved
with that one factor (``PREFIX_solve_blocks``: the minus sign is taken in the forward
substitution). It returns 0, or -1 where B is not positive definite (D is then not
written). Its batch runs blocks of ``PREFIX_BLOCK`` states through the block kernels of B,
tau and ``rnea_derivatives`` where all three have one (:func:`dhdyn.codegen.c.block.has_block`)
and the solves state by state, the rest through the scalar function.
"""

from __future__ import annotations

from dhdyn.codegen.c.block import has_block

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
    text = _SCALAR.replace("${prefix}", prefix)
    if batches:
        text += _BATCH.replace("${blocks}", _blocks(prefix, generated)).replace("${prefix}", prefix)
    return text


_SCALAR = """
/* Each of the three dof x dof blocks X of D (row-major, stacked) := B^-1 X, the first two
 * negated, L the Cholesky factor of B (its lower triangle, as PREFIX_solve leaves it). */
static void ${prefix}_solve_blocks(const double *L, double *D)
{
    enum { n = ${prefix}_DOF };
    double r[n];
    int b, i, j, k;

    for (i = 0; i < n; ++i) {
        r[i] = 1.0 / L[i * n + i];
    }
    for (b = 0; b < 3; ++b) {
        double *X = D + b * n * n;
        const double sign = b < 2 ? -1.0 : 1.0;
        for (i = 0; i < n; ++i) { /* L Y = -X (the first two), = X: Y_i = sign (X_i - ...) */
            double *x = X + i * n;
            const double s = sign * r[i];
            for (k = 0; k < i; ++k) {
                const double l = sign * L[i * n + k]; /* the rows above: sign Y_k */
                const double *y = X + k * n;
                for (j = 0; j < n; ++j) {
                    x[j] -= l * y[j];
                }
            }
            for (j = 0; j < n; ++j) {
                x[j] *= s;
            }
        }
        for (i = n - 1; i >= 0; --i) { /* L^T Z = Y */
            double *x = X + i * n;
            for (k = i + 1; k < n; ++k) {
                const double l = L[k * n + i];
                const double *z = X + k * n;
                for (j = 0; j < n; ++j) {
                    x[j] -= l * z[j];
                }
            }
            for (j = 0; j < n; ++j) {
                x[j] *= r[i];
            }
        }
    }
}

/* D = [d qdd / dq; d qdd / dqd; d qdd / dtau] at qdd = forward_dynamics(q, qd, tau): one
 * rnea_derivatives pass at qdd, then -B^-1, -B^-1 and B^-1 of its blocks (the identity
 * in place of B) with the Cholesky factor of the forward dynamics. */
static void ${prefix}_derivative_solves(const double *L, double *D)
{
    enum { n = ${prefix}_DOF };
    int i;
    double *I = D + 2 * n * n;

    for (i = 0; i < n * n; ++i) {
        I[i] = 0.0;
    }
    for (i = 0; i < n; ++i) {
        I[i * n + i] = 1.0;
    }
    ${prefix}_solve_blocks(L, D);
}

int ${prefix}_forward_dynamics_derivatives(const ${prefix}_params *p, const double *q,
    const double *qd, const double *tau, double *D)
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
/* Returns 0, or the index + 1 of the first state whose mass matrix is not positive definite
 * (the states after it are not computed). */
int ${prefix}_forward_dynamics_derivatives_batch(const ${prefix}_params *p, long n,
    const double *q, const double *qd, const double *tau, double *D)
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
    """The block loop of the batch: B, the bias and the derivatives of W states from the
    block kernels, the solves state by state (empty where one of the three has no kernel)."""
    if not all(has_block(generated[f]) for f in ("mass_matrix", "inverse_dynamics")):
        return ""
    if not has_block(generated["rnea_derivatives"]):
        return ""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    return f"""    for (; k + {w} <= n; k += {w}) {{
        const double zero[{w} * {dof}] = {{0.0}};
        double L[{w} * {dof} * {dof}];
        double bias[{w} * {dof}];
        double qdd[{w} * {dof}];
        const long o = k * {dof};
        int i;
        {prefix}_mass_matrix_block(p, q + o, L);
        {prefix}_inverse_dynamics_block(p, q + o, qd + o, zero, bias); /* phi + g */
        for (i = 0; i < {w}; ++i) {{
            const long s = i * {dof};
            if ({prefix}_solve(L + s * {dof}, bias + s, tau + o + s, qdd + s) != 0) {{
                return (int)(k + i + 1);
            }}
        }}
        {prefix}_rnea_derivatives_block(p, q + o, qd + o, qdd, D + k * size);
        for (i = 0; i < {w}; ++i) {{
            {prefix}_derivative_solves(L + i * {dof} * {dof}, D + (k + i) * size);
        }}
    }}
"""
