"""The Python/NumPy backend: one module per robot, importable with only NumPy installed.

``PREFIX.py`` has ``DEFAULT_PARAMS`` (the constants and ``gravity``) and vectorised functions
``inverse_dynamics(q, qd, qdd, params=None)``, ``mass_matrix(q, params=None)``,
``coriolis_matrix``, ``velocity_torques``, ``gravity_torques``, ``forward_kinematics``,
``jacobian`` and ``forward_dynamics(q, qd, tau, params=None)``; states have shape (dof,) or
(N, dof). With ``rnea_derivatives`` also ``forward_dynamics_derivatives(q, qd, tau,
params=None)``, the three derivatives of qdd stacked (3 dof, dof).

The module keeps no state: with symbolic constants each function first computes the derived
constants it reads (:attr:`dhdyn.codegen.common.CodegenModel.derived`) from ``params``, once
per call, so a batch of N states pays for them once.
"""

from __future__ import annotations

import json

from dhdyn.codegen.backend import Backend
from dhdyn.codegen.common import (
    CodegenModel,
    composed_functions,
    count_table,
    fill,
    template_text,
)
from dhdyn.codegen.python.printer import PythonPrinter
from dhdyn.text import python_text


class PythonBackend(Backend):
    """Python/NumPy: ``PREFIX.py``; the inputs as locals of each function (``q_0``,
    ``c_m1``, ``gravity_2``) read from the state arrays and ``params``."""

    language, title, suffixes = "python", "Python", (".py",)
    argument_pattern = "{name}_{index}"
    constant_pattern = "c_{field}"
    gravity_pattern = "gravity_{index}"
    comment = staticmethod(python_text)

    def string(self, text: str) -> str:
        return json.dumps(text, ensure_ascii=False)

    def function_name(self, prefix: str, name: str) -> str:
        return name  # a module of its own per model: the module is the prefix

    def render(self, cmodel: CodegenModel) -> dict[str, str]:
        return render(cmodel)


BACKEND = PythonBackend()
LANGUAGE = BACKEND.language


def _body(cmodel: CodegenModel, function) -> list[str]:
    function = cmodel.with_derived_inlined(function)  # once per call, before the states
    names = BACKEND.names(cmodel, function)
    printer = PythonPrinter(names)
    used = function.free_symbols()
    lines = []
    for arg in function.arguments:
        for i, s in enumerate(arg.symbols):
            if s in used:
                lines.append(f"    {names[s]} = {arg.name}[..., {i}]")
    for const, sym in cmodel.constant_symbols.items():
        if sym in used:
            field = cmodel.field_names[const]
            key = BACKEND.string(field)
            lines.append(f"    {names[sym]} = numpy.asarray(p[{key}], dtype=float)")
    for k, sym in enumerate(cmodel.gravity_symbols):
        if sym in used:
            lines.append(f'    {names[sym]} = numpy.asarray(p["gravity"][{k}], dtype=float)')
    for sym, expr in function.temporaries:
        lines.append(f"    {sym.name} = {printer.doprint(expr)}")
    lines.append(f"    {function.output} = numpy.empty(batch + {_shape(function)})")
    cols = function.shape[1] if len(function.shape) == 2 else None
    for k, expr in enumerate(function.outputs):
        index = f"{k // cols}, {k % cols}" if cols else f"{k}"
        lines.append(f"    {function.output}[..., {index}] = {printer.doprint(expr)}")
    return lines


def _shape(function) -> str:
    return repr(tuple(function.shape))


def render(cmodel: CodegenModel) -> dict[str, str]:
    """``{"PREFIX.py": text}`` for a collected model."""
    module_tmpl, module_name = template_text(__file__, "module.py.tmpl")
    function_tmpl, function_name = template_text(__file__, "function.py.tmpl")
    functions = []
    for function in cmodel.functions.values():
        states = [a.name for a in function.arguments]
        functions.append(
            fill(
                function_tmpl,
                name=BACKEND.function_name(cmodel.prefix, function.name),
                signature=", ".join([*states, "params=None"]),
                summary=function.summary[0].upper() + function.summary[1:],
                shape=_shape(function),
                state_names=", ".join(states) + ("," if len(states) == 1 else ""),
                state_kwargs=", ".join(f"{s}={s}" for s in states),
                body="\n".join(_body(cmodel, function)),
                output=function.output,
            )
        )
    defaults = [
        f"    {BACKEND.string(cmodel.field_names[name])}: {BACKEND.literal(v)},"
        for name, v in cmodel.constants.items()
    ]
    defaults.append(f'    "gravity": ({", ".join(BACKEND.literal(v) for v in cmodel.gravity)}),')
    opcounts = [
        f'    "{name}": {{{", ".join(f"{k!r}: {v}" for k, v in f.count.as_dict().items())}}},'
        for name, f in cmodel.functions.items()
    ]
    mode = (
        "parameters (entries of DEFAULT_PARAMS), gravity too; each function computes\n"
        "the derived constants it reads (d0_, d1_, ...) from them, once per call"
        if cmodel.constants_mode == "symbolic"
        else "the file's values, substituted; only params['gravity'] is read"
    )
    text = fill(
        module_tmpl,
        name=BACKEND.comment(cmodel.name),
        source=BACKEND.comment(cmodel.source),
        template=f"{module_name} and\n{function_name}",
        constants_mode=mode,
        dof=str(cmodel.dof),
        coordinates=BACKEND.comment(", ".join(cmodel.coordinates)),
        coordinate_tuple=repr(tuple(cmodel.coordinates)),
        count_table=count_table(cmodel, comment="    "),
        defaults="\n".join(defaults),
        opcounts="\n".join(opcounts),
        functions="".join(functions),
        composed="".join(_composed(cmodel)),
    )
    return {f"{cmodel.prefix}.py": text}


def _composed(cmodel: CodegenModel) -> list[str]:
    """The functions written from the others (after ``forward_dynamics``)."""
    texts = []
    for name in composed_functions(cmodel):
        text, _ = template_text(__file__, f"{name}.py.tmpl")
        texts.append(fill(text, dof=str(cmodel.dof), rows=str(3 * cmodel.dof)))
    return texts


generate = BACKEND.generate
