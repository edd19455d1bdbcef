"""Block kernels of the C backend: one generated function over W states at once.

``PREFIX_F_batch`` runs its states in blocks of ``PREFIX_BLOCK`` (W) through a static
``PREFIX_F_block`` and the remainder (fewer than W states) through the scalar ``PREFIX_F``.
A block kernel holds the W states as structure of arrays (``q_T[i][l]``: coordinate i of
state l) and has three parts:

1. the library calls of all W states. Where every call is a sin or cos of arithmetic (DH
   angles: always, unless coordinates are coupled through asin and the like), their
   arguments are computed in a vectorisable loop and ``PREFIX_sincos`` gives sin and cos of
   W lanes at once (portable C, vectorised by the compiler; within 1.5 ulp of the exact
   values, at most 1 ulp from glibc's); otherwise a loop of scalar calls, each with the
   temporaries its argument needs;
2. one ``for (l = 0; l < W; ++l)`` loop over the straight-line arithmetic, the calls read
   from step 1: no call, branch or aliasing in it, so a compiler vectorises it across states
   (one SIMD lane per state; gcc does at -O2 from version 12, or -O3, or with
   -ftree-loop-vectorize: ``dhdyn.compile`` builds at -O1 with it,
   :data:`dhdyn.codegen.toolchain.OPT_LEVEL`);
3. the outputs copied back state by state (``PREFIX_F_block_lanes``, which a composed
   function reads, leaves them lane by lane: :func:`batch_function` with ``lanes``).

A long function of :data:`PARTED_BLOCKS` has step 2 in parts: static functions, each one
such loop, the values that later parts read kept in a scratch array (one row of W lanes each).

Each state is computed by the same expressions, printed the same way and in the same order
as in the scalar function, their fused multiply-adds included (``PREFIX_FMA``: ``fma()``
where the target has one, rounded once in a vector lane as in a scalar register). Without
floating-point contraction (``-ffp-contract=off``: gcc's
default in ISO C modes, ``-std=c99``) block and scalar results differ only through sin and
cos (1e-14 relative, tests/codegen/test_block.py); defining ``PREFIX_LIBM_TRIG`` when
compiling takes the C library's sin and cos in the blocks too, and then they agree bit for
bit.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from dhdyn.codegen.c.printer import CPrinter, fma_macro

BLOCK = 4
"""States per block (the default of ``PREFIX_BLOCK``): four AVX2 lanes of doubles. Eight were
no faster for puma560's batched ID with gcc 12 -march=native (0.067 against 0.063 us per
state at -O3, 0.068 against 0.067 at -O2, libm sin and cos)."""


BLOCK_MAX_STATEMENTS = 1000
"""Functions of more statements get no block kernel (their batch runs the scalar function),
unless :data:`PARTED_BLOCKS` gives them a higher bound: compilers spend several times longer
on a vectorised loop of straight-line code than on the same code once, and superlinearly in
its length (gcc 12 -O2, a random 12-joint chain: 6.7 s for its scalar functions, 22 s with
block kernels for all of them, most in register allocation). The same bound as where the
scalar function is printed in parts (``dhdyn.codegen.c.PART_STATEMENTS``, twice it)."""


PARTED_BLOCKS = {"rnea_derivatives": 4000, "inverse_dynamics": 8000, "mass_matrix": 5000}
"""Functions whose block kernel may have more statements than :data:`BLOCK_MAX_STATEMENTS`,
up to this many, printed as parts (:data:`BLOCK_PART_REFERENCES`): static functions, each
one vectorisable loop over the block, passing the values later parts read through a scratch
array of W lanes per value. Parts cost far less compiler time than one loop of the same
statements, but still some: the bounds are where that time was measured to stay small.

- ``rnea_derivatives``: a random 12-joint chain's have 1,800 statements: with the scalar
  batch they ran 2.0 to 2.3 x faster per state than Pinocchio's single call, with the block
  in 23 parts 5.6 to 7.5 x (three runs each, load 4 to 6; the scratch array is 1,410 x W
  doubles, 45 kB); the chain's whole build took 76 s instead of 66 s at that load. Only
  the function ``inverse_dynamics_derivatives`` calls: its single-output siblings
  ``dtau_dq`` and ``dtau_dqd`` share its program and keep the scalar batch (compile time).
- ``inverse_dynamics`` and ``mass_matrix``, the functions the forward dynamics and its
  derivatives are composed from (:func:`dhdyn.codegen.c.solved.mass_and_bias`): random
  chains of 12, 24 and 48 joints have 1,090, 2,240 and 4,550 statements in tau and 1,410,
  4,440 and 15,260 in B.
  With their kernels (``DHDYN_THREADS=1``, batches of 1000, gcc 12 at the build's flags,
  load 1.5 to 2.6 with another job on one of the two cores) tau ran 2.2 to 2.4 x and B
  2.4 to 2.7 x faster per state (24 joints: 1.45 against 0.60 us, 3.63 against 1.36 us),
  the forward dynamics 1.8 to 2.1 x and its derivatives 1.3 to 1.4 x (12 joints: 4.6
  against 3.2 to 3.5 us). The first build with the derivatives took 13.5 to 13.6 s instead
  of 12.0 s (12 joints) and 28.3 to 30.8 s instead of 29.1 to 31.1 s (24 joints: the
  build in units, now with the derivatives too, makes up for the kernels); the 48-joint
  chain's first compile (tau in 15 parts, B above its bound) 27.5 to 34.4 s instead of
  26.3 to 27.9 s, for tau 2.3 x faster per state (3.2 against 1.4 us); two runs each.
  B of 48 joints in 75 parts made it 43.0 s (13 s more compiler time) for 16.5 against
  6.2 us per state: B's bound keeps it out, tau's (8,000: some 80 joints) keeps tau of 48
  joints in."""

BLOCK_PART_REFERENCES = 600
"""Array references (reads of the inputs and of values computed in other parts, writes of
shared values and outputs) per part of a parted block kernel (:data:`PARTED_BLOCKS`): gcc 12
vectorises no loop of more than 1,000 (``--param loop-max-datarefs-for-datadeps``); parts
of 500 statements had up to 1,500 and half of them stayed scalar."""


def block_limit(function) -> int:
    """The most statements ``function`` may have and get a block kernel."""
    return max(BLOCK_MAX_STATEMENTS, PARTED_BLOCKS.get(function.name, 0))


def has_block(function) -> bool:
    """Whether ``function`` gets a block kernel (:data:`BLOCK_MAX_STATEMENTS`,
    :data:`PARTED_BLOCKS`)."""
    return len(function.temporaries) <= block_limit(function)


class _BlockPrinter(CPrinter):
    """A :class:`CPrinter` that prints the library calls already computed as array reads."""

    def __init__(self, names: Mapping[sp.Symbol, str], fma: str | None = None):
        super().__init__(names, fma)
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
    """Temporaries ``expr`` reads, the calls in ``calls`` taken as already computed: the
    symbols of its tree, not below a call of ``calls`` (what ``expr.xreplace`` of each call
    by a new symbol leaves, without building that expression: a search of every call in
    every expression was a tenth of the time of generating a long chain's code)."""
    if not calls:
        return expr.free_symbols & temps
    found: set[sp.Symbol] = set()
    seen: set = set()
    stack = [expr]
    while stack:
        node = stack.pop()
        if node in calls or node in seen:
            continue
        seen.add(node)
        if node.is_Symbol:
            if node in temps:
                found.add(node)
        else:
            stack.extend(node.args)
    return found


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


def _trig_arguments(calls, temporaries, temps) -> list[sp.Expr] | None:
    """The arguments of the calls, in order, when every call is a sin or cos of arithmetic
    (no call inside it, also through the temporaries it reads); else None."""
    if not calls or not all(isinstance(c, (sp.sin, sp.cos)) for c in calls):
        return None
    arguments = list(dict.fromkeys(c.args[0] for c in calls))
    if any(a.atoms(sp.Function) for a in arguments):
        return None
    for k in _needed(arguments, temporaries, {}, temps):
        if temporaries[k][1].atoms(sp.Function):
            return None
    return arguments


def _lane_row(argument, names) -> str | None:
    """``q_T[1]`` when a trig argument is an input entry itself, else None."""
    name = names.get(argument) if isinstance(argument, sp.Symbol) else None
    if name is not None and name.endswith("[l]") and "_T[" in name:
        return name[: -len("[l]")]
    return None


def _trig_declarations(prefix: str, arguments, names) -> list[str]:
    w, n = f"{prefix}_BLOCK", len(arguments)
    lines = []
    computed = sum(_lane_row(a, names) is None for a in arguments)
    if computed:
        lines.append(f"    double a_T[{computed}][{w}]; /* arguments of sin and cos */")
    lines.append(f"    double s_T[{n}][{w}];")
    lines.append(f"    double c_T[{n}][{w}];")
    return lines


def _trig_lines(prefix: str, arguments, temporaries, temps, printer, names) -> list[str]:
    """The arguments of sin and cos of the block (a vectorisable loop where they are not
    inputs themselves), then ``PREFIX_sincos`` of each; the calls then print as reads."""
    rows, computed = [], []
    for argument in arguments:
        row = _lane_row(argument, names)
        if row is None:
            row = f"a_T[{len(computed)}]"
            computed.append((row, argument))
        rows.append(row)
    lines = []
    if computed:
        lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
        for k in _needed([a for _, a in computed], temporaries, {}, temps):
            sym, expr = temporaries[k]
            lines.append(f"        const double {sym.name} = {printer.doprint(expr)};")
        for row, argument in computed:
            lines.append(f"        {row}[l] = {printer.doprint(argument)};")
        lines.append("    }")
    for j, (row, argument) in enumerate(zip(rows, arguments, strict=True)):
        lines.append(f"    {prefix}_sincos({row}, s_T[{j}], c_T[{j}]);")
        printer.calls[sp.sin(argument)] = f"s_T[{j}][l]"
        printer.calls[sp.cos(argument)] = f"c_T[{j}][l]"
    return lines


SINCOS = """
/* sin and cos of the ${prefix}_BLOCK lanes of x, in a loop a compiler vectorises: x is reduced
 * by pi/2 in three parts (Cody-Waite, as fdlibm's __ieee754_rem_pio2 for |x| < 2^19 pi/2) and
 * fdlibm's kernels run on [-pi/4, pi/4]; within 1.5 ulp of the exact values (1 of glibc's).
 * A block with a lane of magnitude 1e5 or more, or NaN, calls sin() and cos()
 * instead. Needs round-to-nearest and no value-changing optimisation (-ffast-math would
 * fold the rounding by adding and subtracting 1.5 * 2^52). */
static void ${prefix}_sincos(const double *restrict x, double *restrict s, double *restrict c)
{
    int i, big = 0;
#ifdef ${prefix}_LIBM_TRIG
    big = 1; /* the C library's sin and cos, as in the scalar functions: the same bits */
#endif
    for (i = 0; i < ${prefix}_BLOCK; ++i) {
        big |= !(fabs(x[i]) < 1e5);
    }
    if (big) {
        for (i = 0; i < ${prefix}_BLOCK; ++i) {
            s[i] = sin(x[i]);
            c[i] = cos(x[i]);
        }
        return;
    }
    for (i = 0; i < ${prefix}_BLOCK; ++i) {
        const double shift = 6755399441055744.0; /* 1.5 * 2^52: x + shift - shift rounds */
        const double fn = (x[i] * 6.36619772367581382433e-01 + shift) - shift;
        const double m = fn - 4.0 * ((fn * 0.25 + shift) - shift); /* quadrant, -2 .. 2 */
        double r = x[i] - fn * 1.57079632673412561417e+00; /* exact: 33 bits of pi/2 */
        double t = r, w = fn * 6.07710050630396597660e-11, y0, y1, z, v, ps, pc, hz, hw;
        r = t - w;
        w = fn * 2.02226624879595063154e-21 - ((t - r) - w);
        t = r;
        w = fn * 2.02226624871116645580e-21;
        r = t - w;
        w = fn * 8.47842766036889956997e-32 - ((t - r) - w);
        y0 = r - w; /* x - fn pi/2 = y0 + y1 */
        y1 = (r - y0) - w;
        z = y0 * y0;
        v = z * y0;
        ps = 8.33333333332248946124e-03 + z * (-1.98412698298579493134e-04
             + z * (2.75573137070700676789e-06 + z * (-2.50507602534068634195e-08
             + z * 1.58969099521155010221e-10)));
        pc = z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03
             + z * (2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07
             + z * (2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))));
        ps = y0 - ((z * (0.5 * y1 - v * ps) - y1) + v * 1.66666666666666324348e-01);
        hz = 0.5 * z;
        hw = 1.0 - hz;
        pc = hw + (((1.0 - hw) - hz) + (z * pc - y0 * y1));
        {
            const int odd = m == 1.0 || m == -1.0;
            const double a = odd ? pc : ps, b = odd ? ps : pc;
            s[i] = (m == 0.0 || m == 1.0) ? a : -a;
            c[i] = (m == 0.0 || m == -1.0) ? b : -b;
        }
    }
}
"""


def block_helpers(prefix: str, kernels: str) -> str:
    """The static helpers the block kernels ``kernels`` call (``PREFIX_sincos``), or ''."""
    if f"{prefix}_sincos(" not in kernels:
        return ""
    return SINCOS.replace("${prefix}", prefix)


def block_kernel(prefix: str, function, names: Mapping[sp.Symbol, str], lanes: bool = False) -> str:
    """The C of ``static void PREFIX_F_block(...)``: ``function`` over PREFIX_BLOCK states.

    Parameters
    ----------
    prefix : str
    function : dhdyn.codegen.common.GeneratedFunction
    names : mapping of sympy.Symbol to str
        How the scalar function prints its inputs (``q[0]``, ``p->m1``); the arguments'
        entries are renamed here to the block's arrays.
    lanes : bool
        Write ``PREFIX_F_block_lanes`` instead, whose output is lane by lane
        (``double (*D_T)[PREFIX_BLOCK]``, ``D_T[i][l]``: entry i of state l), not copied state
        by state (:func:`batch_function` with ``lanes``).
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
    printer = _BlockPrinter(names, fma_macro(prefix))
    calls = _calls_in_order(temporaries, outputs)

    ins = [f"const double *restrict {a.name}" for a in function.arguments]
    output = f"double (*restrict {out}_T)[{prefix}_BLOCK]" if lanes else f"double *restrict {out}"
    signature = ", ".join([f"const {prefix}_params *restrict p", *ins, output])
    name = f"{prefix}_{function.name}_block" + ("_lanes" if lanes else "")
    lines = [
        f"/* {prefix}_{function.name} of {prefix}_BLOCK states, as structure of arrays. */",
        f"static void {name}({signature})",
        "{",
    ]
    for arg in arguments:
        lines.append(f"    double {arg.name}_T[{dof}][{prefix}_BLOCK];")
    trig = _trig_arguments(calls, temporaries, temps)
    if trig is not None:
        lines += _trig_declarations(prefix, trig, names)
    elif calls:
        lines.append(f"    double f_T[{len(calls)}][{prefix}_BLOCK];")
    if not lanes:
        lines.append(f"    double {out}_T[{size}][{prefix}_BLOCK];")
    lines.append("    int i, l;" if arguments or not lanes else "    int l;")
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

    if trig is not None:
        lines += _trig_lines(prefix, trig, temporaries, temps, printer, names)
    elif calls:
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

    needed = _needed(outputs, temporaries, printer.calls, temps)
    parts = ""
    if len(needed) > BLOCK_MAX_STATEMENTS:
        arrays = [f"{a.name}_T" for a in arguments]
        if trig is not None:
            arrays += ["s_T", "c_T"]
        elif calls:
            arrays.append("f_T")
        parts, part_lines = _parted(prefix, function, needed, printer, arrays)
        lines += part_lines
    else:
        lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
        for k in needed:
            sym, expr = temporaries[k]
            lines.append(f"        const double {sym.name} = {printer.doprint(expr)};")
        for k, expr in enumerate(outputs):
            lines.append(f"        {out}_T[{k}][l] = {printer.doprint(expr)};")
        lines.append("    }")
    if not lanes:
        lines.append(f"    for (l = 0; l < {prefix}_BLOCK; ++l) {{")
        lines.append(f"        for (i = 0; i < {size}; ++i) {{")
        lines.append(f"            {out}[l * {size} + i] = {out}_T[i][l];")
        lines += ["        }", "    }"]
    lines.append("}")
    return parts + "\n".join(lines)


def _chunks(items, temps) -> list[list]:
    """``items`` (symbol or None, expression) cut into runs of at most
    :data:`BLOCK_PART_REFERENCES` array references each (a read of anything not computed in
    the run, a write per item)."""
    chunks, own, refs = [[]], set(), 0
    for item in items:
        sym, expr = item
        cost = 1 + len([s for s in expr.free_symbols if s not in own or s not in temps])
        if chunks[-1] and refs + cost > BLOCK_PART_REFERENCES:
            chunks.append([])
            own, refs = set(), 0
            cost = 1 + len(expr.free_symbols)
        chunks[-1].append(item)
        refs += cost
        if sym is not None:
            own.add(sym)
    return chunks


def _parted(prefix: str, function, needed, printer, arrays) -> tuple[str, list[str]]:
    """The part functions of a long block kernel (:data:`PARTED_BLOCKS`) and the kernel's
    lines that call them: each part one loop over the block's lanes (temporaries, then the
    outputs, in order), the values that later parts read kept in ``x_T`` (one row of W lanes
    per value)."""
    temporaries, out = function.temporaries, function.output
    w = f"{prefix}_BLOCK"
    temps = {s for s, _ in temporaries}
    items = [temporaries[k] for k in needed]
    items += [(None, expr) for expr in function.outputs]
    chunks = _chunks(items, temps)
    part_of = {sym: n for n, chunk in enumerate(chunks) for sym, _ in chunk if sym is not None}
    shared: set = set()
    for n, chunk in enumerate(chunks):
        for _, expr in chunk:
            shared.update(s for s in expr.free_symbols if part_of.get(s, n) != n)
    order = [temporaries[k][0] for k in needed]
    slots = {s: i for i, s in enumerate(s for s in order if s in shared)}
    params = [f"const {prefix}_params *restrict p"]
    params += [f"double (*restrict {a})[{w}]" for a in (*arrays, "x_T", f"{out}_T")]
    signature = ", ".join(params)
    call_args = ", ".join(["p", *arrays, "x_T", f"{out}_T"])
    texts = []
    lines = [f"    {{\n        double x_T[{max(1, len(slots))}][{w}]; /* values the parts share */"]
    k = 0  # the next output
    for n, chunk in enumerate(chunks):
        own = {sym for sym, _ in chunk if sym is not None}
        names = dict(printer._names)
        names.update((s, f"x_T[{i}][l]") for s, i in slots.items() if s not in own)
        part_printer = _BlockPrinter(names, fma_macro(prefix))
        part_printer.calls = printer.calls
        body = [f"    (void){name};" for name in ("p", *arrays, "x_T", f"{out}_T")]
        body += ["    int l;", f"    for (l = 0; l < {w}; ++l) {{"]
        for sym, expr in chunk:
            text = part_printer.doprint(expr)
            if sym is None:
                body.append(f"        {out}_T[{k}][l] = {text};")
                k += 1
                continue
            body.append(f"        const double {sym.name} = {text};")
            if sym in slots:
                body.append(f"        x_T[{slots[sym]}][l] = {sym.name};")
        body.append("    }")
        name = f"{prefix}_{function.name}_block_part{n}"
        texts.append(
            f"/* {prefix}_{function.name}_block, part {n} of {len(chunks)}. */\n"
            f"static void {name}({signature})\n{{\n" + "\n".join(body) + "\n}\n\n"
        )
        lines.append(f"        {name}({call_args});")
    lines.append("    }")
    return "".join(texts), lines


def block_loop(prefix: str, function, call: str) -> str:
    """The loop of a batch function over whole blocks (empty without a block kernel)."""
    if not has_block(function):
        return ""
    return (
        f"    for (; k + {prefix}_BLOCK <= n; k += {prefix}_BLOCK) {{\n"
        f"        {prefix}_{function.name}_block({call});\n"
        "    }\n"
    )


def block_macro(prefix: str) -> str:
    """The ``PREFIX_BLOCK`` macro of ``PREFIX.c`` (default :data:`BLOCK`), after its includes."""
    return f"""
/* States per block of the _batch functions: they run blocks of this many states through
 * loops a compiler vectorises across states (one SIMD lane each), the rest one by one. */
#ifndef {prefix}_BLOCK
#define {prefix}_BLOCK {BLOCK}
#endif
"""


def _lanes_copy(prefix: str, function) -> str:
    """``PREFIX_F_block``: ``PREFIX_F_block_lanes``, its output copied state by state."""
    out, size, w = function.output, function.size, f"{prefix}_BLOCK"
    ins = [f"const double *restrict {a.name}" for a in function.arguments]
    signature = ", ".join([f"const {prefix}_params *restrict p", *ins, f"double *restrict {out}"])
    call = ", ".join(["p", *(a.name for a in function.arguments), f"{out}_T"])
    return f"""/* {prefix}_{function.name} of {w} states, as structure of arrays. */
static void {prefix}_{function.name}_block({signature})
{{
    double {out}_T[{size}][{w}];
    int i, l;
    {prefix}_{function.name}_block_lanes({call});
    for (l = 0; l < {w}; ++l) {{
        for (i = 0; i < {size}; ++i) {{
            {out}[l * {size} + i] = {out}_T[i][l];
        }}
    }}
}}"""


def batch_function(
    prefix: str,
    function,
    names: Mapping[sp.Symbol, str],
    signature: str,
    call: str,
    lanes: bool = False,
) -> str:
    """The C of ``PREFIX_F_batch`` of ``function`` (after its scalar ``PREFIX_F``): the block
    kernel where it has one (:func:`has_block`), whole blocks through it and the rest through
    ``PREFIX_F``. ``signature``: its parameters; ``call``: PREFIX_F's arguments for state k.
    With ``lanes`` the kernel is ``PREFIX_F_block_lanes`` (:func:`block_kernel`), for a
    composed function that reads its output lane by lane, and ``PREFIX_F_block`` calls it and
    copies the output state by state."""
    kernel = ""
    if has_block(function) and lanes:
        kernel = "\n" + block_kernel(prefix, function, names, lanes=True) + "\n"
        kernel += "\n" + _lanes_copy(prefix, function) + "\n"
    elif has_block(function):
        kernel = "\n" + block_kernel(prefix, function, names) + "\n"
    return f"""{kernel}
void {prefix}_{function.name}_batch({signature})
{{
    long k = 0;
{block_loop(prefix, function, call)}    for (; k < n; ++k) {{
        {prefix}_{function.name}({call});
    }}
}}
"""
