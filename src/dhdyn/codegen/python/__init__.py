"""The Python/NumPy backend: one module per robot, importable with only NumPy installed.

``PREFIX.py`` has ``DEFAULT_PARAMS`` (the constants and ``gravity``) and vectorised functions
``inverse_dynamics(q, qd, qdd, params=None)``, ``mass_matrix(q, params=None)``,
``coriolis_matrix``, ``velocity_torques``, ``gravity_torques``, ``forward_kinematics``,
``jacobian`` and ``forward_dynamics(q, qd, tau, params=None)``; states have shape (dof,) or
(N, dof).

The module keeps no state: with symbolic constants each function first computes the derived
constants it reads (:attr:`dhdyn.codegen.common.CodegenModel.derived`) from ``params``, once
per call, so a batch of N states pays for them once.
"""

from __future__ import annotations

from dhdyn.codegen.common import CodegenModel, collect, count_table, fill, template_text
from dhdyn.codegen.python.printer import PythonPrinter
from dhdyn.text import python_text

LANGUAGE = "python"


def _names(cmodel: CodegenModel, function) -> dict:
    names = {}
    for arg in function.arguments:
        for i, s in enumerate(arg.symbols):
            names[s] = f"{arg.name}_{i}"
    for const, sym in cmodel.constant_symbols.items():
        names[sym] = f"c_{cmodel.field_names[const]}"
    for k, sym in enumerate(cmodel.gravity_symbols):
        names[sym] = f"gravity_{k}"
    return names


def _body(cmodel: CodegenModel, function) -> list[str]:
    function = cmodel.with_derived_inlined(function)  # once per call, before the states
    names = _names(cmodel, function)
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
            lines.append(f'    {names[sym]} = numpy.asarray(p["{field}"], dtype=float)')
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


def _literal(value: float) -> str:
    return repr(float(value))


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
                name=function.name,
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
        f'    "{cmodel.field_names[name]}": {_literal(v)},' for name, v in cmodel.constants.items()
    ]
    defaults.append(f'    "gravity": ({", ".join(_literal(v) for v in cmodel.gravity)}),')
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
        name=python_text(cmodel.name),
        source=python_text(cmodel.source),
        template=f"{module_name} and\n{function_name}",
        constants_mode=mode,
        dof=str(cmodel.dof),
        coordinates=python_text(", ".join(cmodel.coordinates)),
        coordinate_tuple=repr(tuple(cmodel.coordinates)),
        count_table=count_table(cmodel, comment="    "),
        defaults="\n".join(defaults),
        opcounts="\n".join(opcounts),
        functions="".join(functions),
    )
    return {f"{cmodel.prefix}.py": text}


def generate(robot, constants: str = "symbolic") -> dict[str, str]:
    """The module of ``robot``: ``{"PREFIX.py": text}``."""
    return render(collect(robot, constants=constants))
