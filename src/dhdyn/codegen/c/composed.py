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
(else state by state), the Cholesky solve across the block (:func:`solve_block`) and the
derivative solves too (:func:`derivative_solves`), the rest through the scalar function.
Each state of a block is computed by the same operations in the same order as the single
call, so that they agree bit for bit (with ``PREFIX_LIBM_TRIG``: the block kernels' sin and
cos are otherwise the only difference).
"""

from __future__ import annotations

from dhdyn.codegen.c.block import has_block
from dhdyn.codegen.c.solved import solved_blocks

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


def lane_kernels(names) -> set[str]:
    """The functions whose block kernels the composed functions ``names`` read lane by lane
    (``PREFIX_F_block_lanes``: :func:`dhdyn.codegen.c.block.batch_function` with ``lanes``)."""
    return {"rnea_derivatives"} if "forward_dynamics_derivatives" in names else set()


def functions(prefix: str, names, generated, batches: bool, scalar: str | None = None) -> str:
    """The C of the composed functions ``names`` (after ``PREFIX_forward_dynamics``);
    ``generated``: the model's functions (name -> GeneratedFunction), for the block kernels;
    ``scalar``, when given, the single call of ``forward_dynamics_derivatives`` in place of
    the one composed of the others (:func:`dhdyn.codegen.c.looped.
    looped_forward_dynamics_derivatives`)."""
    if "forward_dynamics_derivatives" not in names:
        return ""
    dof = generated["mass_matrix"].shape[0]
    text = _SCALAR if scalar is None else "${derivative_solves}\n" + scalar
    text = text.replace("${derivative_solves}", derivative_solves(dof, lanes=False))
    if batches:
        block = derivative_solves(dof, lanes=True)
        block += "\n" + solve_block(dof)
        text += _BATCH.replace("${derivative_solves_block}", block)
        text = text.replace("${blocks}", _blocks(prefix, generated))
    # each signature on one line: the build's split into units reads the file's functions
    # by their first lines (dhdyn.codegen.compiled_units; it compiles a file whole otherwise)
    return text.replace("${args}", FDD_ARGS).replace("${prefix}", prefix)


COLUMNS = 4
"""Columns of a row that ``PREFIX_derivative_solves`` sums at once (:func:`derivative_solves`):
one accumulator each, kept in a register across the sum (two each in the products, one for
dtau/dq and one for dtau/dqd: eight registers of W lanes, besides the row of B^-1 and the loads;
AVX2 has sixteen)."""


def _columns(dof: int) -> list[range]:
    """The columns 0 .. dof - 1 in runs of :data:`COLUMNS` (the last one shorter)."""
    return [range(j, min(j + COLUMNS, dof)) for j in range(0, dof, COLUMNS)]


def derivative_solves(dof: int, lanes: bool) -> str:
    """The C of ``PREFIX_derivative_solves(Lt, X, D)`` (``lanes`` False: one state) or of
    ``PREFIX_derivative_solves_block`` (``PREFIX_BLOCK`` states): the same text but for the
    number of lanes W (1 or PREFIX_BLOCK), so that a block computes each of its states by the
    same operations in the same order as the single call.

    From ``Lt``, the Cholesky factor of B (its lower triangle, as ``PREFIX_solve`` leaves it),
    and ``X`` = [dtau/dq; dtau/dqd; B] (3 dof x dof, row-major), both lane by lane
    (``X[i][l]``: entry i of state l; for one state the row-major matrix itself), it writes D
    = [-B^-1 dtau/dq; -B^-1 dtau/dqd; B^-1] (3 dof x dof, row-major, state after state): L^-1
    row by row, B^-1 = L^-T L^-1 (its upper triangle, mirrored: symmetric to the last bit),
    then the two products. Every entry is one sum, taken over k in increasing order by
    ``PREFIX_FMA`` (the macro of ``PREFIX.c``: a fused multiply-add, rounded once in scalar
    and vector code alike, where the target has one: ``FP_FAST_FMA``; else a * b + c), the
    :data:`COLUMNS` sums of a run of columns at once in registers, for each lane: the loop over
    the lanes has the sums inside it (gcc vectorises it as an outer loop, -O1
    -ftree-loop-vectorize) and writes what it computes to an array the sums do not read (which
    lets gcc tell the lanes apart). A sum may start above the triangle's edge: those terms are
    exact zeros (the zeroed upper triangle of L^-1) and leave it unchanged.

    For the 12-joint chain of ``benchmarks/chains.py`` (gcc 12, -march=native: AVX2 and FMA)
    the block took 0.6 against 1.1 us per state before, the single call 1.0 against 1.0; for 6
    and 7 joints the single call 0.16 against 0.24 and 0.24 against 0.35 us. Where the target
    has AVX and FMA (``PREFIX_AVX_FMA``, :func:`simd_macro`) the single call's products run
    four columns at a time in vector registers (:func:`_vector_products`: the same sums in the
    same order, so the bits are the same), 0.52 against 1.00 us for the chain's whole call.
    """
    w = "PREFIX_BLOCK" if lanes else "1"
    name = "PREFIX_derivative_solves_block" if lanes else "PREFIX_derivative_solves"
    runs = _columns(dof)
    lines = [
        f"static void {name}(const double (*restrict Lt)[{w}], "
        f"const double (*restrict X)[{w}], double *restrict D)",
        "{",
        f"    enum {{ n = PREFIX_DOF, m = PREFIX_DOF * PREFIX_DOF, w = {w} }};",
        "    double Li[m][w], Bi[m][w], r[n][w];",
        "    int i, k, l;",
        "",
        "    for (i = 0; i < m; ++i) {",
        "        for (l = 0; l < w; ++l) {",
        "            Li[i][l] = 0.0;",
        "        }",
        "    }",
        "    for (i = 0; i < n; ++i) {",
        "        for (l = 0; l < w; ++l) {",
        "            r[i][l] = 1.0 / Lt[i * n + i][l];",
        "        }",
        "    }",
        "    for (i = 0; i < n; ++i) { /* L^-1 row i: (e_i - sum of L_ik row k, k < i) / L_ii */",
    ]
    lines += _inverse_rows(runs)
    lines += ["    }", "    for (i = 0; i < n; ++i) { /* B^-1 = L^-T L^-1: row i, from column i */"]
    lines += _inverse_product(runs)
    lines += [
        "    }",
        "    for (i = 0; i < n; ++i) { /* row i of -B^-1 dtau/dq and of -B^-1 dtau/dqd */",
    ]
    if lanes:
        lines += _products(runs)
    else:  # four columns in an AVX register where there is one: the same sums
        full = [run for run in runs if len(run) == COLUMNS]
        rest = [run for run in runs if len(run) != COLUMNS]
        lines += ["#if defined(PREFIX_AVX_FMA)", *_vector_products(full), *_products(rest)]
        lines += ["#else", *_products(runs), "#endif"]
    lines += [
        "    }",
        "    for (l = 0; l < w; ++l) {",
        "        for (i = 0; i < m; ++i) {",
        "            D[l * 3 * m + 2 * m + i] = Bi[i][l];",
        "        }",
        "    }",
        "}",
    ]
    return "\n".join(lines).replace("PREFIX", "${prefix}") + "\n"


def _sums(
    pad: str, start: str, stop: str, factor: str, operands: dict[str, str], declared=None
) -> list[str]:
    """The loop of :func:`derivative_solves` over one lane's sums: each accumulator of
    ``operands`` (name -> the operand read at k, updated in that order) starts at 0 and takes
    ``factor`` * operand for k from ``start`` to ``stop`` - 1, in that order, by
    ``PREFIX_FMA``; declared in the order of ``declared`` (default: ``operands``')."""
    acc = ", ".join(f"{a} = 0.0" for a in declared or operands)
    lines = [
        f"{pad}double {acc};",
        f"{pad}for (k = {start}; k < {stop}; ++k) {{",
        f"{pad}    const double c = {factor};",
    ]
    lines += [f"{pad}    {a} = PREFIX_FMA(c, {x}, {a});" for a, x in operands.items()]
    return [*lines, f"{pad}}}"]


def _inverse_rows(runs) -> list[str]:
    """The lines of :func:`derivative_solves` that write row i of L^-1."""
    lines = []
    for run in runs:
        j0, count = run[0], len(run)
        ones = ", ".join(f"e{t} = i == {j} ? 1.0 : 0.0" for t, j in enumerate(run))
        operands = {f"a{t}": f"Li[k * n + {j}][l]" for t, j in enumerate(run)}
        lines += [
            f"        if (i > {j0}) {{",
            f"            const double {ones};",
            f"            double t[{count}][w];",
            "            for (l = 0; l < w; ++l) {",
            *_sums("                ", str(j0), "i", "-Lt[i * n + k][l]", operands),
        ]
        lines += [f"                t[{t}][l] = (a{t} + e{t}) * r[i][l];" for t in range(count)]
        lines += ["            }", "            for (l = 0; l < w; ++l) {"]
        lines += [f"                Li[i * n + {j}][l] = t[{t}][l];" for t, j in enumerate(run)]
        lines += [
            "            }",
            f"        }} else if (i == {j0}) {{",
            "            for (l = 0; l < w; ++l) {",
            "                Li[i * n + i][l] = r[i][l];",
            "            }",
            "        }",
        ]
    return lines


def _inverse_product(runs) -> list[str]:
    """The lines of :func:`derivative_solves` that write row i of B^-1 = L^-T L^-1."""
    lines = []
    for run in runs:
        j0, count = run[0], len(run)
        operands = {f"a{t}": f"Li[k * n + {j}][l]" for t, j in enumerate(run)}
        lines += [
            f"        if (i <= {run[-1]}) {{",
            f"            double t[{count}][w];",
            "            for (l = 0; l < w; ++l) {",
            *_sums("                ", str(j0), "n", "Li[k * n + i][l]", operands),
        ]
        lines += [f"                t[{t}][l] = a{t};" for t in range(count)]
        lines += ["            }", "            for (l = 0; l < w; ++l) {"]
        for t, j in enumerate(run):
            lines.append(f"                Bi[i * n + {j}][l] = t[{t}][l];")
            lines.append(f"                Bi[{j} * n + i][l] = t[{t}][l];")
        lines += ["            }", "        }"]
    return lines


def _products(runs) -> list[str]:
    """The lines of :func:`derivative_solves` that write row i of the two products."""
    lines = []
    for run in runs:
        # a_t and b_t, declared a's first, updated in pairs: the order of the text before
        operands = {}
        for t, j in enumerate(run):
            operands[f"a{t}"] = f"X[k * n + {j}][l]"
            operands[f"b{t}"] = f"X[m + k * n + {j}][l]"
        declared = [f"{x}{t}" for x in "ab" for t in range(len(run))]
        sums = _sums("            ", "0", "n", "-Bi[i * n + k][l]", operands, declared)
        lines += ["        for (l = 0; l < w; ++l) {", *sums]
        for t, j in enumerate(run):
            lines.append(f"            D[l * 3 * m + i * n + {j}] = a{t};")
            lines.append(f"            D[l * 3 * m + m + i * n + {j}] = b{t};")
        lines += ["        }"]
    return lines


VECTOR_RUNS = 3
"""Runs of four columns whose two products one pass over k of the vector code sums (six
accumulators of the sixteen AVX registers)."""


def _vector_products(runs) -> list[str]:
    """The lines of the single call's :func:`derivative_solves` (one state) that write row i
    of the two products for the runs of four columns ``runs`` with AVX and FMA intrinsics:
    each entry the same sum, in the same order, rounded the same way (``_mm256_fmadd_pd`` is
    ``fma()`` lane by lane), as the scalar code; ``VECTOR_RUNS`` runs per pass over k. For
    the 12-joint chain of benchmarks/chains.py the derivative solves took 0.52 against
    1.00 us."""
    lines = []
    for g in range(0, len(runs), VECTOR_RUNS):
        group = runs[g : g + VECTOR_RUNS]
        acc = [f"a{t}" for t in range(len(group))] + [f"b{t}" for t in range(len(group))]
        lines += [
            "        {",
            f"            __m256d {acc[0]} = _mm256_setzero_pd(), "
            + ", ".join(f"{a} = {acc[0]}" for a in acc[1:])
            + ";",
            "            for (k = 0; k < n; ++k) {",
            "                const __m256d c = _mm256_set1_pd(-Bi[i * n + k][0]);",
        ]
        for t, run in enumerate(group):
            for a, row in ((f"a{t}", "k * n"), (f"b{t}", "m + k * n")):
                x = f"_mm256_loadu_pd(&X[{row} + {run[0]}][0])"
                lines.append(f"                {a} = _mm256_fmadd_pd(c, {x}, {a});")
        lines.append("            }")
        for t, run in enumerate(group):
            j0 = run[0]
            lines.append(f"            _mm256_storeu_pd(&D[i * n + {j0}], a{t});")
            lines.append(f"            _mm256_storeu_pd(&D[m + i * n + {j0}], b{t});")
        lines.append("        }")
    return lines


def simd_macro(prefix: str) -> str:
    """The source's lines that define ``PREFIX_AVX_FMA`` (and include the intrinsics) where the
    target has AVX and fused multiply-adds: the single call's products of
    :func:`derivative_solves` then run four columns at a time."""
    return (
        "\n/* AVX and FMA: the single forward dynamics derivatives' products four columns at a\n"
        " * time, the same sums in the same order as the scalar code (fma() lane by lane) */\n"
        "#if defined(__AVX__) && defined(__FMA__) && \\\n"
        "    (defined(FP_FAST_FMA) || defined(__FP_FAST_FMA))\n"
        "#include <immintrin.h>\n"
        f"#define {prefix}_AVX_FMA 1\n"
        "#endif\n"
    )


def _factor_column(dof: int, first: bool) -> list[str]:
    """The lines of :func:`solve_block` that factor column j (``first``: j = 0, no sums)."""
    pad = "            "
    lines = [f"{pad}for (l = 0; l < w; ++l) {{", f"{pad}    double s = A[j * n + j][l];"]
    if not first:
        lines += [
            f"{pad}    k = 0;",
            f"{pad}    do {{",
            f"{pad}        s -= A[j * n + k][l] * A[j * n + k][l];",
            f"{pad}    }} while (++k < j);",
        ]
    lines += [
        f"{pad}    d[l] = s;",
        f"{pad}}}",
        f"{pad}for (l = 0; l < w; ++l) {{",
        f"{pad}    bad |= !(d[l] > 1e-13 * A[j * n + j][l]);",
        f"{pad}}}",
        f"{pad}if (bad) {{",
        f"{pad}    return -1;",
        f"{pad}}}",
        f"{pad}for (l = 0; l < w; ++l) {{",
        f"{pad}    d[l] = sqrt(d[l]);",
        f"{pad}    A[j * n + j][l] = d[l];",
        f"{pad}}}",
    ]
    for run in _columns(dof):
        if first and run[-1] == 0:
            continue
        count = len(run)
        sums = ", ".join(f"s{t} = A[{i} * n + j][l]" for t, i in enumerate(run))
        lines += [f"{pad}{{" if first else f"{pad}if (j < {run[-1]}) {{"]
        lines[-1] += f" /* rows {run[0]} .. {run[-1]} */"
        lines += [
            f"{pad}    double t[{count}][w];",
            f"{pad}    for (l = 0; l < w; ++l) {{",
            f"{pad}        double {sums};",
        ]
        if not first:
            lines += [f"{pad}        k = 0;", f"{pad}        do {{"]
            lines += [f"{pad}            const double c = A[j * n + k][l];"]
            lines += [f"{pad}            s{t} -= A[{i} * n + k][l] * c;" for t, i in enumerate(run)]
            lines += [f"{pad}        }} while (++k < j);"]
        lines += [f"{pad}        t[{t}][l] = s{t} / d[l];" for t in range(count)]
        lines += [f"{pad}    }}"]
        for t, i in enumerate(run):
            if first and i == 0:
                continue
            copy = [
                f"{pad}        for (l = 0; l < w; ++l) {{",
                f"{pad}            A[{i} * n + j][l] = t[{t}][l];",
                f"{pad}        }}",
            ]
            if first:
                lines += [line[4:] for line in copy]
            else:
                lines += [f"{pad}    if (j < {i}) {{", *copy, f"{pad}    }}"]
        lines += [f"{pad}}}"]
    return lines


def solve_block(dof: int) -> str:
    """The C of ``PREFIX_solve_block(L, bias, tau, qdd, F)``: ``PREFIX_solve`` of
    ``PREFIX_BLOCK`` states (L = B, bias, tau and qdd of each one after the other), each by the
    same operations in the same order as ``PREFIX_solve`` (no fused multiply-add: it is the
    forward dynamics' solve), the Cholesky factors into ``F`` lane by lane (``F[i][l]``: entry i
    of state l, as :func:`derivative_solves` reads them; L is not changed). It returns 0, or -1
    where B of any of the states is not positive definite, and then writes nothing (the caller
    solves the states one by one to find the first one).

    The Cholesky factor column by column (left-looking: each entry one sum over k in
    increasing order, as ``PREFIX_solve``), the sums of :data:`COLUMNS` rows of a column at
    once in registers, the loop over the lanes outside them (vectorised as an outer loop, as
    in :func:`derivative_solves`); a run of rows that reaches above the column computes those
    rows too and does not keep them.
    """
    head = [
        "static int PREFIX_solve_block(const double *restrict L, const double *restrict bias, "
        "const double *restrict tau, double *restrict qdd, double (*restrict F)[PREFIX_BLOCK])",
        "{",
        "    enum { n = PREFIX_DOF, m = PREFIX_DOF * PREFIX_DOF, w = PREFIX_BLOCK };",
        "    double A[m][w], y[n][w], d[w];",
        "    int i, j, k, l, bad = 0;",
        "",
        "    for (l = 0; l < w; ++l) {",
        "        for (i = 0; i < m; ++i) {",
        "            A[i][l] = L[l * m + i];",
        "        }",
        "        for (i = 0; i < n; ++i) {",
        "            y[i][l] = tau[l * n + i] - bias[l * n + i];",
        "        }",
        "    }",
        # the first column (and row, below) apart and the sums as do-while loops: gcc
        # vectorises no outer loop whose inner loop may run no times
        "    for (j = 0; j < n; ++j) { /* column j of L */",
        "        if (j == 0) {",
        *_factor_column(dof, first=True),
        "        } else {",
        *_factor_column(dof, first=False),
        "        }",
        "    }",
    ]
    solves = []
    for lower in (True, False):
        first, rest = ("0", "i = 1; i < n; ++i") if lower else ("n - 1", "i = n - 2; i >= 0; --i")
        what = "L y = tau - bias" if lower else "L^T qdd = y"
        solves += [
            f"    for (l = 0; l < w; ++l) {{ /* {what} */",
            f"        y[{first}][l] /= A[({first}) * n + {first}][l];",
            "    }",
            f"    for ({rest}) {{",
            "        for (l = 0; l < w; ++l) {",
            "            double s = y[i][l];",
            f"            k = {'0' if lower else 'i + 1'};",
            "            do {",
            f"                s -= A[{'i * n + k' if lower else 'k * n + i'}][l] * y[k][l];",
            f"            }} while (++k < {'i' if lower else 'n'});",
            "            d[l] = s / A[i * n + i][l];",
            "        }",
            "        for (l = 0; l < w; ++l) {",
            "            y[i][l] = d[l];",
            "        }",
            "    }",
        ]
    tail = [
        "    for (i = 0; i < m; ++i) {",
        "        for (l = 0; l < w; ++l) {",
        "            F[i][l] = A[i][l];",
        "        }",
        "    }",
        "    for (l = 0; l < w; ++l) {",
        "        for (i = 0; i < n; ++i) {",
        "            qdd[l * n + i] = y[i][l];",
        "        }",
        "    }",
        "    return 0;",
        "}",
    ]
    lines = head + solves + tail
    return "\n".join(lines).replace("PREFIX", "${prefix}") + "\n"


_SCALAR = """
${derivative_solves}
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
    double dtau[3 * n * n];
    int i;

    for (i = 0; i < n; ++i) {
        zero[i] = 0.0;
    }
    ${prefix}_mass_matrix(p, q, L);
    ${prefix}_inverse_dynamics(p, q, qd, zero, bias); /* phi + g */
    if (${prefix}_solve(L, bias, tau, qdd) != 0) {
        return -1;
    }
    ${prefix}_rnea_derivatives(p, q, qd, qdd, dtau);
    ${prefix}_derivative_solves((const double (*)[1])L, (const double (*)[1])dtau, D);
    return 0;
}
"""

_BATCH = """
${derivative_solves_block}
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
    B and the bias of W states (:func:`dhdyn.codegen.c.solved.solved_blocks`: B and the
    bias from their block kernels where they have them, else state by state), the Cholesky
    factors and qdd across the block (:func:`solve_block`; state by state where it finds a B
    that is not positive definite), the derivatives of tau from the block kernel lane by lane
    (``PREFIX_rnea_derivatives_block_lanes``, :func:`lane_kernels`), B^-1 and the products
    across the W states (``PREFIX_derivative_solves_block``) into D: the only writes to D.
    The lane-by-lane arrays between them spare the transposes to and from the states' own
    layout (the 12-joint chain: 2.49 to 2.55 against 2.70 to 3.02 us per state)."""
    if not has_block(generated["rnea_derivatives"]):
        return ""
    dof, w = f"{prefix}_DOF", f"{prefix}_BLOCK"
    then = (
        f"        {prefix}_rnea_derivatives_block_lanes(p, q + o, qd + o, qdd, dtau);\n"
        f"        {prefix}_derivative_solves_block(\n"
        f"            (const double (*)[{w}])F, (const double (*)[{w}])dtau, D + k * size);\n"
    )
    return solved_blocks(
        prefix,
        generated,
        qdd=f"qdd + i * {dof}",
        declare=(
            f"        double qdd[{w} * {dof}];\n"
            f"        double F[{dof} * {dof}][{w}]; /* the Cholesky factors, lane by lane */\n"
            f"        double dtau[size][{w}]; /* the derivatives of tau, lane by lane */\n"
        ),
        then=then,
        block_solve="qdd, F",
    )
