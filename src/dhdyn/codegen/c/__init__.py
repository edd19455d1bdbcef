"""The C99 backend: ``PREFIX.h`` and ``PREFIX.c`` for one robot.

The C API (the contract the compiled path and the FMU build on), PREFIX being the model name
as an identifier (``davinci_xi``)::

    #define PREFIX_DOF 3
    #define PREFIX_N_CONSTANTS 54
    #define PREFIX_N_DERIVED 85
    typedef struct {
        double <each constant>; double gravity[3];
        double derived[PREFIX_N_DERIVED];   /* computed from the constants */
    } PREFIX_params;
    void PREFIX_default_params(PREFIX_params *p);   /* the file's values, then update_params */
    void PREFIX_update_params(PREFIX_params *p);    /* derived from the constants */
    void PREFIX_inverse_dynamics(const PREFIX_params *p, const double *q, const double *qd,
                                 const double *qdd, double *tau);
    void PREFIX_mass_matrix(const PREFIX_params *p, const double *q, double *B);
    void PREFIX_coriolis_matrix(const PREFIX_params *p, const double *q, const double *qd,
                                double *C);
    void PREFIX_velocity_torques(const PREFIX_params *p, const double *q, const double *qd,
                                 double *phi);
    void PREFIX_gravity_torques(const PREFIX_params *p, const double *q, double *g);
    void PREFIX_forward_kinematics(const PREFIX_params *p, const double *q, double *T);
    void PREFIX_jacobian(const PREFIX_params *p, const double *q, double *J);
    int  PREFIX_forward_dynamics(const PREFIX_params *p, const double *q, const double *qd,
                                 const double *tau, double *qdd);  /* 0, or -1: B not PD */
    /* with rnea_derivatives (optional): [dqdd/dq; dqdd/dqd; B^-1], 3 dof x dof (c/composed.py) */
    int  PREFIX_forward_dynamics_derivatives(const PREFIX_params *p, const double *q,
                                 const double *qd, const double *tau, double *D);
    /* and PREFIX_F_batch(p, long n, <the same arrays, n states each>) for each F */

Matrices are row-major (B, C: dof*dof; T: 4*4; J: 6*dof). Nothing allocates; there are no
globals. The functions take each product of a sum after its first term by ``PREFIX_FMA(a, b,
c)``, a macro of ``PREFIX.c``: ``fma()``, rounded once, where the target has a fused
multiply-add (``FP_FAST_FMA``: -mfma, or -march of a processor with one), else a * b + c.

Derived constants: with symbolic constants, whatever reads only the constants (the barycentric
parameters m c and the inertia about each frame's origin, products of DH lengths, ...) is
computed once per parameter set into ``p->derived`` by ``PREFIX_update_params``, and the
functions read it from there. **After changing any constant field of a PREFIX_params, call
PREFIX_update_params(p)** before the next computation (as RobCoGen's generated
``InertiaProperties::updateParameters``); ``PREFIX_default_params`` calls it. Gravity is read
directly and needs no update. With numeric constants there is nothing to derive (the array
has one unused entry, ``PREFIX_N_DERIVED`` is 0).

Batches: ``PREFIX_F_batch`` runs blocks of ``PREFIX_BLOCK`` states (a macro of ``PREFIX.c``, 4
unless defined when compiling) through a static kernel that a compiler vectorises across
states, with its own vectorisable sin and cos, and the rest through ``PREFIX_F``: the two agree
to 1e-14 relative without FMA contraction, bit for bit when ``PREFIX_LIBM_TRIG`` is defined
too (:mod:`dhdyn.codegen.c.block`). ``render(cmodel, variants="scalar")`` leaves every batch
version out (``PREFIX_forward_dynamics_batch`` too): the FMU's sources, which compute one state
at a time.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

from dhdyn.codegen.backend import Backend
from dhdyn.codegen.c import composed
from dhdyn.codegen.c.block import batch_function, block_helpers, block_macro
from dhdyn.codegen.c.looped import (
    LOOPED_FDD_OPERATIONS,
    LOOPED_OPERATIONS,
    looped_body,
    looped_forward_dynamics_derivatives,
    looped_macro,
)
from dhdyn.codegen.c.printer import CPrinter, c_double, fma_macro
from dhdyn.codegen.c.solved import forward_dynamics_batch, solve_function
from dhdyn.codegen.common import (
    CodegenModel,
    collect,
    composed_functions,
    count_table,
    derived_index,
    fill,
    template_text,
)
from dhdyn.text import c_comment, c_string

VARIANTS = ("all", "scalar")
"""What :func:`render` prints of each function: ``all``, the scalar ``PREFIX_F`` and its
``PREFIX_F_batch`` (with a block kernel); ``scalar``, only ``PREFIX_F`` (and no
``PREFIX_forward_dynamics_batch``): for a user of single states, the FMU, which compiles in a
fraction of the time."""
_BATCH_NOTE = (
    " Each F has F_batch, which runs n states\n"
    " * stored one after the other (q is n*dof, the output n*size)."
)
_SCALAR_NOTE = " Scalar functions only, no batch versions."

_SIZES = {"q": "dof", "qd": "dof", "qdd": "dof", "tau": "dof"}


# Lower-case object-like macros of compilers and C libraries (gcc -std=gnu99 predefines linux
# and unix; glibc's errno and stdin are macros; stdbool, complex.h, C11 keywords' headers).
C_LOWERCASE_MACROS = frozenset(
    """linux unix i386 i486 i586 i686 errno stdin stdout stderr math_errhandling bool true
    false complex imaginary static_assert alignas alignof noreturn thread_local environ""".split()
)
_MACRO_PREFIXES = ("Py", "_Py", "PY", "npy", "NPY", "fmi2")
_MACRO_SUFFIXES = ("_DOF", "_N_CONSTANTS")  # the generator's own PREFIX_DOF, ...


def macro_like(name: str) -> bool:
    """Whether a struct field called ``name`` could be an object-like C macro: no lower-case
    letter (``I``, ``NULL``, ``M_PI``, ``EOF``, ``DOF``), a known lower-case macro
    (``linux``, ``errno``), a Python/NumPy/FMI prefix, or a name the generator defines."""
    return (
        re.search("[a-z]", name) is None
        or name in C_LOWERCASE_MACROS
        or name.startswith(_MACRO_PREFIXES)
        or name.endswith(_MACRO_SUFFIXES)
    )


class CBackend(Backend):
    """C99: ``PREFIX.h`` and ``PREFIX.c``; inputs through the ``const PREFIX_params *p``
    struct, derived constants in ``p->derived``."""

    language, title, suffixes = "c", "C", (".h", ".c")
    argument_pattern = "{name}[{index}]"
    constant_pattern = "p->{field}"
    gravity_pattern = "p->gravity[{index}]"
    derived_pattern = "p->derived[{index}]"
    comment = staticmethod(c_comment)
    string = staticmethod(c_string)
    literal = staticmethod(c_double)

    def renames_field(self, field: str) -> bool:
        return super().renames_field(field) or macro_like(field)

    def render(self, cmodel: CodegenModel, *, variants: str = "all") -> dict[str, str]:
        return render(cmodel, variants=variants)


BACKEND = CBackend()
LANGUAGE = BACKEND.language


def struct_fields(field_names: Mapping[str, str]) -> dict[str, str]:
    """Constant name -> its field in the C parameter struct.

    The fields are the generator's field names (:func:`dhdyn.codegen.common.field_names`),
    with a trailing ``_`` where the name could be a macro of a header the generated code,
    the compiled module (``Python.h``) or an FMU (``stdio.h``) includes (:func:`macro_like`):
    ``p->NULL`` would not compile, ``p->I`` would not under ``complex.h``.

    Raises
    ------
    ValueError
        When two constants would get the same field.
    """
    return BACKEND.fields(field_names)


PART_STATEMENTS = 500
"""Statements of one part of a long function. gcc's time and memory on one straight-line
function grow faster than its length: the 40,000 statements of a random 24-joint chain's
Coriolis matrix took 59 s and 1.9 GB at -O2 as one function, 9.5 s and 340 MB as parts of 500
(and ran 10% faster). A body of more than twice this many statements is printed as static
parts that pass the values later parts read through a scratch array on the caller's stack;
where it has more than this many outputs, they are written by parts of this many too
(``PREFIX_F_outputs_partK``, reading the scratch array): the 2,304 outputs of a 48-joint
chain's C, one after the other in the function, took gcc 10 s at -O2 (1.8 s as parts)."""


def _void_lines(cmodel: CodegenModel, function, used) -> list[str]:
    """``(void)x;`` for each parameter a body does not read (-Wall -Wextra -Werror)."""
    lines = []
    params = (*cmodel.constant_symbols.values(), *cmodel.gravity_symbols)
    uses_params = any(s in used for s in params + tuple(s for s, _ in cmodel.derived))
    if not uses_params:
        lines.append("    (void)p;")
    for arg in function.arguments:
        if not used.intersection(arg.symbols):
            lines.append(f"    (void){arg.name};")
    return lines


def _body(cmodel: CodegenModel, function) -> tuple[str, str]:
    """(parts, body): the static part functions to print before the function (empty when the
    body is short enough, :data:`PART_STATEMENTS`) and the function's body."""
    temporaries = function.temporaries
    if len(temporaries) > 2 * PART_STATEMENTS:
        return _split_body(cmodel, function)
    printer = CPrinter(BACKEND.names(cmodel, function), fma=fma_macro(cmodel.prefix))
    lines = _void_lines(cmodel, function, function.free_symbols())
    for sym, expr in temporaries:
        lines.append(f"    const double {sym.name} = {printer.doprint(expr)};")
    for k, expr in enumerate(function.outputs):
        lines.append(f"    {function.output}[{k}] = {printer.doprint(expr)};")
    return "", "\n".join(lines)


def _split_body(cmodel: CodegenModel, function) -> tuple[str, str]:
    temporaries = function.temporaries
    parts = [
        temporaries[k : k + PART_STATEMENTS] for k in range(0, len(temporaries), PART_STATEMENTS)
    ]
    part_of = {sym: k for k, part in enumerate(parts) for sym, _ in part}
    shared: set = set()  # temporaries read outside their part (slots in definition order)
    for k, part in enumerate(parts):
        for _, expr in part:
            for sym in expr.free_symbols:
                if part_of.get(sym, k) != k:
                    shared.add(sym)
    for expr in function.outputs:
        shared.update(sym for sym in expr.free_symbols if sym in part_of)
    slots = {sym: k for k, sym in enumerate(s for s, _ in temporaries if s in shared)}
    names = BACKEND.names(cmodel, function)
    prefix, name = cmodel.prefix, function.name
    ins = [f"const double *{a.name}" for a in function.arguments]
    signature = ", ".join([f"const {prefix}_params *p", *ins, "double *s"])
    args = ", ".join(["p", *(a.name for a in function.arguments), "s"])
    texts, calls = [], []
    for k, part in enumerate(parts):
        own = {sym for sym, _ in part}
        part_names = dict(names)
        part_names.update((sym, f"s[{i}]") for sym, i in slots.items() if sym not in own)
        printer = CPrinter(part_names, fma=fma_macro(prefix))
        used = set()
        for _, expr in part:
            used |= expr.free_symbols
        lines = _void_lines(cmodel, function, used)
        for sym, expr in part:
            lines.append(f"    const double {sym.name} = {printer.doprint(expr)};")
            if sym in slots:
                lines.append(f"    s[{slots[sym]}] = {sym.name};")
        texts.append(
            f"/* {name}, statements {k * PART_STATEMENTS} to "
            f"{k * PART_STATEMENTS + len(part) - 1}. */\n"
            f"static void {prefix}_{name}_part{k}({signature})\n{{\n" + "\n".join(lines) + "\n}\n\n"
        )
        calls.append(f"    {prefix}_{name}_part{k}({args});")
    names.update((sym, f"s[{i}]") for sym, i in slots.items())
    printer = CPrinter(names, fma=fma_macro(prefix))
    lines = [f"    double s[{max(1, len(slots))}]; /* values the parts share */", *calls]
    outputs = [
        f"    {function.output}[{k}] = {printer.doprint(expr)};"
        for k, expr in enumerate(function.outputs)
    ]
    if len(outputs) <= PART_STATEMENTS:
        return "".join(texts), "\n".join(lines + outputs)
    # many outputs (B and C: dof^2) as parts too: gcc takes time quadratic in the stores of
    # one function that reads a scratch array its address escaped from (10 s at -O2 for the
    # 2304 outputs of a 48-joint chain's C, 1.8 s as parts of 500)
    out = function.output
    signature = ", ".join([f"const {prefix}_params *p", *ins, "const double *s", f"double *{out}"])
    args = ", ".join(["p", *(a.name for a in function.arguments), "s", out])
    for k in range(0, len(outputs), PART_STATEMENTS):
        chunk = function.outputs[k : k + PART_STATEMENTS]
        used = set().union(*(expr.free_symbols for expr in chunk))
        body = _void_lines(cmodel, function, used)
        if not used.intersection(slots):
            body.append("    (void)s;")
        body += outputs[k : k + PART_STATEMENTS]
        part = f"{prefix}_{name}_outputs_part{k // PART_STATEMENTS}"
        texts.append(
            f"/* {name}, outputs {k} to {k + len(chunk) - 1}. */\n"
            f"static void {part}({signature})\n{{\n" + "\n".join(body) + "\n}\n\n"
        )
        lines.append(f"    {part}({args});")
    return "".join(texts), "\n".join(lines)


def _looped(cmodel: CodegenModel, name: str, threshold: int | None = None):
    """The recorded steps of ``rnea_derivatives`` where the single call of function ``name``
    is written in loops (:mod:`dhdyn.codegen.c.looped`: the straight-line
    ``rnea_derivatives`` has at least ``threshold`` operations, default
    :data:`LOOPED_OPERATIONS`), else None."""
    looped = cmodel.looped.get("rnea_derivatives")
    if name not in cmodel.functions and name not in composed_functions(cmodel):
        return None
    limit = LOOPED_OPERATIONS if threshold is None else threshold
    if looped is None or cmodel.functions["rnea_derivatives"].count.total < limit:
        return None
    return looped


def _any_looped(cmodel: CodegenModel) -> bool:
    """Whether a single call of ``cmodel``'s C runs the recorded steps."""
    fdd = _looped(cmodel, "forward_dynamics_derivatives", LOOPED_FDD_OPERATIONS)
    return fdd is not None or _looped(cmodel, "rnea_derivatives") is not None


def _looped_fdd(cmodel: CodegenModel) -> str | None:
    """The looped single call of ``forward_dynamics_derivatives``, or None."""
    looped = _looped(cmodel, "forward_dynamics_derivatives", LOOPED_FDD_OPERATIONS)
    if looped is None:
        return None
    names = BACKEND.names(cmodel, cmodel.functions["rnea_derivatives"])
    printed = _looped(cmodel, "rnea_derivatives") is not None
    return looped_forward_dynamics_derivatives(cmodel, looped, names, printed)


def _shape_text(function) -> str:
    if len(function.shape) == 1:
        return f"{function.shape[0]} entries"
    rows, cols = function.shape
    return f"{rows}x{cols}, row-major"


def _signatures(prefix: str, function) -> tuple[str, str, str]:
    ins = [f"const double *{a.name}" for a in function.arguments]
    single = ", ".join([f"const {prefix}_params *p", *ins, f"double *{function.output}"])
    batch = ", ".join([f"const {prefix}_params *p", "long n", *ins, f"double *{function.output}"])
    dof = f"{prefix}_DOF"
    call = ["p"] + [f"{a.name} + k * {dof}" for a in function.arguments]
    call.append(f"{function.output} + k * {function.size}")
    return single, batch, ", ".join(call)


def _prototypes_and_functions(
    cmodel: CodegenModel, batches: bool, function_tmpl: str
) -> tuple[list[str], list[str]]:
    """The header's prototype lines and the source's function definitions."""
    prefix = cmodel.prefix
    prototypes, functions = [], []
    lanes = composed.lane_kernels(composed_functions(cmodel))
    for function in cmodel.functions.values():
        single, batch, call = _signatures(prefix, function)
        looped = _looped(cmodel, function.name) if function.name == "rnea_derivatives" else None
        if looped is not None:
            names = BACKEND.names(cmodel, function)
            parts, body = looped_body(cmodel, function, looped, names)
        else:
            parts, body = _body(cmodel, function)
        prototypes.append(f"/* {function.summary}; {function.output}: {_shape_text(function)}. */")
        identifier = BACKEND.function_name(prefix, function.name)
        prototypes.append(f"void {identifier}({single});")
        if batches:
            prototypes.append(f"void {identifier}_batch({batch});")
        functions.append(
            fill(
                function_tmpl,
                summary=function.summary,
                output=function.output,
                shape=_shape_text(function),
                prefix=prefix,
                name=function.name,
                signature=single,
                parts=parts,
                body=body,
                batch=(
                    batch_function(
                        prefix,
                        function,
                        BACKEND.names(cmodel, function),
                        batch,
                        call,
                        lanes=function.name in lanes,
                    )
                    if batches
                    else ""
                ),
            )
        )
    fd_args = "const double *q, const double *qd, const double *tau, double *qdd"
    prototypes.append(
        "/* qdd = B^-1 (tau - phi - g) by Cholesky; returns 0, or -1 if B is not positive"
        " definite. */"
    )
    prototypes.append(f"int {prefix}_forward_dynamics(const {prefix}_params *p, {fd_args});")
    if batches:
        prototypes.append(
            "/* Returns 0, or the index + 1 of the first state where B is not positive definite. */"
        )
        prototypes.append(
            f"int {prefix}_forward_dynamics_batch(const {prefix}_params *p, long n, {fd_args});"
        )
    prototypes += composed.prototypes(prefix, composed_functions(cmodel), batches)
    return prototypes, functions


def _params_parts(cmodel: CodegenModel) -> tuple[list[str], list[str], list[str]]:
    """The params struct's field lines, its default assignments and its derived updates."""
    prefix = cmodel.prefix
    names = struct_fields(cmodel.field_names)
    fields = [
        f"    double {names[name]}; /* {BACKEND.comment(name)}, default {BACKEND.literal(value)} */"
        if names[name] != name
        else f"    double {name}; /* default {BACKEND.literal(value)} */"
        for name, value in cmodel.constants.items()
    ]
    defaults = [
        f"    p->{names[name]} = {BACKEND.literal(value)};"
        for name, value in cmodel.constants.items()
    ]
    defaults += [
        f"    p->gravity[{k}] = {BACKEND.literal(v)};" for k, v in enumerate(cmodel.gravity)
    ]
    defaults.append(f"    {prefix}_update_params(p);")
    printer = CPrinter(BACKEND.names(cmodel, None))
    updates = [
        f"    p->derived[{derived_index(sym)}] = {printer.doprint(expr)};"
        for sym, expr in cmodel.derived
    ] or ["    (void)p;"]
    return fields, defaults, updates


def render(cmodel: CodegenModel, *, variants: str = "all") -> dict[str, str]:
    """``{"PREFIX.h": ..., "PREFIX.c": ...}`` for a collected model.

    Parameters
    ----------
    cmodel : CodegenModel
        With at least ``inverse_dynamics`` and ``mass_matrix`` (``PREFIX_forward_dynamics``
        calls them).
    variants : {"all", "scalar"}
        Each function with its batch version, or only the scalar one (:data:`VARIANTS`).
    """
    if variants not in VARIANTS:
        raise ValueError(f"variants must be one of {VARIANTS}, not {variants!r}")
    missing = [f for f in ("inverse_dynamics", "mass_matrix") if f not in cmodel.functions]
    if missing:
        raise ValueError(
            f"{cmodel.name}: the C backend needs {' and '.join(missing)} "
            f"({cmodel.prefix}_forward_dynamics calls them)"
        )
    batches = variants == "all"
    prefix = cmodel.prefix
    table = count_table(cmodel, comment=" *   ")
    header_tmpl, header_name = template_text(__file__, "header.h.tmpl")
    source_tmpl, source_name = template_text(__file__, "source.c.tmpl")
    function_tmpl, function_name = template_text(__file__, "function.c.tmpl")

    prototypes, functions = _prototypes_and_functions(cmodel, batches, function_tmpl)
    fields, defaults, updates = _params_parts(cmodel)
    common = {
        "prefix": prefix,
        "name": BACKEND.comment(cmodel.name),
        "source": BACKEND.comment(cmodel.source),
        "constants_mode": _mode_text(cmodel),
        "count_table": table,
    }
    header = fill(
        header_tmpl,
        **common,
        template=header_name,
        last=str(cmodel.dof - 1),
        coordinates=BACKEND.comment(", ".join(cmodel.coordinates)),
        guard=f"DHDYN_{prefix.upper()}_H",
        dof=str(cmodel.dof),
        n_constants=str(len(cmodel.constants)),
        n_derived=str(len(cmodel.derived)),
        batch_note=_BATCH_NOTE if batches else _SCALAR_NOTE,
        fields="\n".join(fields),
        prototypes="\n".join(prototypes),
    )
    source = fill(
        source_tmpl,
        **common,
        template=f"{source_name},\n * {function_name}",
        defaults="\n".join(defaults),
        updates="\n".join(updates),
        block_macro=block_macro(prefix) if batches else "",
        looped_macro=looped_macro(prefix) if _any_looped(cmodel) else "",
        simd_macro=(
            composed.simd_macro(prefix)
            if "forward_dynamics_derivatives" in composed_functions(cmodel)
            else ""
        ),
        block_helpers=block_helpers(prefix, "".join(functions)),
        functions="".join(functions),
        fma=fma_macro(prefix),
        solve=solve_function(prefix, cmodel.dof),
        batch_forward_dynamics=(
            forward_dynamics_batch(prefix, cmodel.functions) if batches else ""
        ),
        composed=composed.functions(
            prefix, composed_functions(cmodel), cmodel.functions, batches, _looped_fdd(cmodel)
        ),
    )
    return {f"{prefix}.h": header, f"{prefix}.c": source}


def _mode_text(cmodel: CodegenModel) -> str:
    if cmodel.constants_mode == "symbolic":
        return "parameters (the fields of PREFIX_params), gravity too".replace(
            "PREFIX", cmodel.prefix
        )
    return "the file's values, substituted; only gravity is read from the parameters"


def generate(robot, prefix: str | None = None, constants: str = "symbolic") -> dict[str, str]:
    """The C files of ``robot``: ``{"PREFIX.h": text, "PREFIX.c": text}``.

    Parameters
    ----------
    robot : dhdyn.Robot
    prefix : str, optional
        Must equal the model name as an identifier (the default); given by callers that
        computed it themselves.
    constants : {"symbolic", "numeric"}

    Raises
    ------
    ValueError
        When ``prefix`` differs from the model's.
    """
    cmodel = collect(robot, constants=constants)
    if prefix is not None and prefix != cmodel.prefix:
        raise ValueError(f"prefix {prefix!r} differs from the model's identifier {cmodel.prefix!r}")
    return render(cmodel)
