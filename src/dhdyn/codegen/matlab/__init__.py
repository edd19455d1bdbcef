"""The MATLAB/Octave backend: one ``.m`` function per quantity, plus a Simulink block.

For a model with prefix PREFIX: ``PREFIX_default_params.m`` (a struct of the constants and
``gravity``), ``PREFIX_inverse_dynamics(q, qd, qdd, p)``, ``PREFIX_mass_matrix(q, p)``,
``PREFIX_coriolis_matrix(q, qd, p)``, ``PREFIX_velocity_torques(q, qd, p)``,
``PREFIX_gravity_torques(q, p)``, ``PREFIX_forward_kinematics(q, p)``,
``PREFIX_jacobian(q, p)``, ``PREFIX_forward_dynamics(q, qd, tau, p)`` (states are dof x 1 column
vectors, ``p`` optional) and ``PREFIX_block(q, qd, tau)``: fixed-size forward dynamics for a
MATLAB Function block. Everything carries ``%#codegen``.

The functions keep no state (no ``persistent``): with symbolic constants each one first computes
the derived constants it reads (:attr:`dhdyn.codegen.common.CodegenModel.derived`) from ``p``.
"""

from __future__ import annotations

from dhdyn.codegen.backend import Backend
from dhdyn.codegen.common import CodegenModel, composed_functions, fill, template_text
from dhdyn.codegen.expressions import count_operations
from dhdyn.codegen.matlab.printer import MatlabPrinter
from dhdyn.text import escape_unicode, matlab_comment


class MatlabBackend(Backend):
    """MATLAB/Octave: one ``PREFIX_F.m`` per function; the constants and gravity are fields of
    the struct ``p``, the states column vectors indexed from 1."""

    language, title, suffixes = "matlab", "MATLAB", (".m",)
    argument_pattern = "{name}({number})"
    constant_pattern = "p.{field}"
    gravity_pattern = "p.gravity({number})"
    comment = staticmethod(matlab_comment)

    def string(self, text: str) -> str:
        return "'" + escape_unicode(text).replace("'", "''") + "'"

    def render(self, cmodel: CodegenModel) -> dict[str, str]:
        return render(cmodel)


BACKEND = MatlabBackend()
LANGUAGE = BACKEND.language

_ARGUMENT_TEXT = {"q": "coordinates", "qd": "rates", "qdd": "accelerations"}


def _body(cmodel: CodegenModel, function) -> str:
    function = cmodel.with_derived_inlined(function)  # the derived constants, per call
    printer = MatlabPrinter(BACKEND.names(cmodel, function))
    lines = [f"{sym.name} = {printer.doprint(expr)};" for sym, expr in function.temporaries]
    shape = function.shape if len(function.shape) == 2 else (function.shape[0], 1)
    lines.append(f"{function.output} = zeros({shape[0]}, {shape[1]});")
    for k, expr in enumerate(function.outputs):
        i, j = divmod(k, shape[1])
        index = f"{i + 1}, {j + 1}" if len(function.shape) == 2 else f"{i + 1}"
        lines.append(f"{function.output}({index}) = {printer.doprint(expr)};")
    return "\n".join(lines)


def _mode_text(cmodel: CodegenModel) -> str:
    if cmodel.constants_mode == "symbolic":
        return "parameters (the fields of p), gravity too"
    return "the file's values, substituted; only p.gravity is read"


def _count_text(cmodel: CodegenModel, function) -> str:
    c = function.count
    text = f"{c.adds} adds, {c.mults} mults, {c.divs} divs, {c.trig} trig calls"
    derived = count_operations(cmodel.derived_for(function), [])
    if derived.total:
        text += f"\n%   (per state), plus {derived.total} for the derived constants of p (per call)"
    return text


def render(cmodel: CodegenModel) -> dict[str, str]:
    """``{"PREFIX_mass_matrix.m": text, ...}`` for a collected model."""
    prefix = cmodel.prefix
    files = {}
    function_tmpl, function_name = template_text(__file__, "function.m.tmpl")
    coordinates = BACKEND.comment(", ".join(cmodel.coordinates))
    common = {
        "prefix": prefix,
        "model": BACKEND.comment(cmodel.name),
        "source": BACKEND.comment(cmodel.source),
    }
    for function in cmodel.functions.values():
        args = [a.name for a in function.arguments]
        argument_text = (
            ", ".join(args)
            + f" {'is' if len(args) == 1 else 'are'} {cmodel.dof}x1 ("
            + ", ".join(_ARGUMENT_TEXT[a] for a in args)
            + f" of {coordinates});"
        )
        rows, cols = function.shape if len(function.shape) == 2 else (function.shape[0], 1)
        files[f"{BACKEND.function_name(prefix, function.name)}.m"] = fill(
            function_tmpl,
            **common,
            output=function.output,
            name=function.name,
            upper_name=f"{prefix}_{function.name}".upper(),
            arguments=", ".join(args),
            summary=function.summary,
            shape=f"{rows}x{cols}",
            argument_text=argument_text,
            template=function_name,
            constants_mode=_mode_text(cmodel),
            opcount=_count_text(cmodel, function),
            nargs=str(len(args) + 1),
            body=_body(cmodel, function),
        )
    fields = [
        f"    {BACKEND.string(cmodel.field_names[n])}, {BACKEND.literal(v)}"
        for n, v in cmodel.constants.items()
    ]
    fields.append(f"    'gravity', [{'; '.join(BACKEND.literal(v) for v in cmodel.gravity)}]")
    for stem, extra in (
        ("default_params", {"fields": ", ...\n".join(fields)}),
        ("forward_dynamics", {"dof": str(cmodel.dof), "coordinates": coordinates}),
        ("block", {"dof": str(cmodel.dof), "coordinates": coordinates}),
    ):
        text, name = template_text(__file__, f"{stem}.m.tmpl")
        files[f"{prefix}_{stem}.m"] = fill(
            text, **common, **extra, upper_name=f"{prefix}_{stem}".upper(), template=name
        )
    for stem in composed_functions(cmodel):  # written from the functions above
        text, name = template_text(__file__, f"{stem}.m.tmpl")
        files[f"{prefix}_{stem}.m"] = fill(
            text,
            **common,
            dof=str(cmodel.dof),
            rows=str(3 * cmodel.dof),
            coordinates=coordinates,
            upper_name=f"{prefix}_{stem}".upper(),
            template=name,
        )
    return dict(sorted(files.items()))


generate = BACKEND.generate
