"""FMI 2.0 export: the robot's forward dynamics as a Functional Mock-up Unit.

The FMU offers model exchange and co-simulation. Its inputs are the generalized forces tau (one
per coordinate), its outputs and continuous states the coordinates q and rates qd; its parameters
are the model's constants, gravity and ``max_step``, the longest internal step of the
co-simulation's fourth-order Runge-Kutta integrator (inputs held over a communication step).
Both interfaces provide directional derivatives (``fmi2GetDirectionalDerivative``) of the
outputs and state derivatives with respect to the states and inputs, from the generated
d tau / dq and d tau / dqd (:data:`DERIVATIVE_FUNCTIONS`) and the FMU's own smoothed Coulomb
term (docs/fmu.md).

The archive holds ``modelDescription.xml``, ``sources/`` (the generated C of
:mod:`dhdyn.codegen.c`, only the scalar functions ``fmu.c`` calls (:func:`fmu_sources`), the
FMI wrapper ``templates/fmu.c`` and the FMI 2.0 headers, so that any importer can compile it)
and, where a C compiler is found, ``binaries/<platform>/`` built here. Everything but the
binary is deterministic: the same model gives the same bytes, in any process.

Value references: q ``0..dof-1``, qd ``dof..2dof-1``, der(q) and der(qd) next, then tau,
``max_step``, the constants in the model's order and ``gravity_x, gravity_y, gravity_z``.
"""

from __future__ import annotations

import hashlib
import os
import platform
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np
import sympy as sp

from dhdyn.codegen.c import c_double, render
from dhdyn.codegen.c.printer import CPrinter
from dhdyn.codegen.common import collect, prefix_from_name
from dhdyn.codegen.compiled import (
    Sources,
    fill_markers,
    find_compiler,
    struct_fields,
)
from dhdyn.dynamics import catalogue
from dhdyn.dynamics.drives import along_directions, inverse_transmission
from dhdyn.errors import CompilerError, DhdynError
from dhdyn.text import c_comment, c_string, xml_comment, xml_text
from dhdyn.version import __version__

if TYPE_CHECKING:  # annotations only: codegen sits below the facade
    from dhdyn.robot import Robot

TEMPLATE = Path(__file__).with_name("templates") / "fmu.c"
HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
FMU_FUNCTIONS = catalogue.names(fmu=True)
"""The generated functions ``fmu.c`` calls, directly or through ``PREFIX_forward_dynamics``
(B and the bias tau(q, qd, 0)); :func:`fmu_sources` generates only these."""
DERIVATIVE_FUNCTIONS = tuple(f for f in FMU_FUNCTIONS if catalogue.ENTRIES[f].optional)
"""The optional generated functions the FMU compiles in: fmi2GetDirectionalDerivative's."""
DEFAULT_MAX_STEP = 1e-3
"""The longest default internal step of co-simulation, s (models that are not stiff)."""
STIFF_FRACTION = 0.25
"""The default step is at most this over the fastest rate of the model, max |eig(A)| of its
linearisation x' = A x (:func:`default_max_step`): well inside the classical Runge-Kutta
method's stability interval (2.78 on the negative real axis) and accurate on that mode."""
UNITS = {  # FMI 2.0 unit name -> exponents of the SI base units (fmi2Unit's BaseUnit)
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "s": {"s": 1},
}
_COORDINATE_UNITS = {  # position, rate, acceleration, effort
    "revolute": ("rad", "rad/s", "rad/s2", "N.m"),
    "prismatic": ("m", "m/s", "m/s2", "N"),
}
ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # no timestamps in the archive


@dataclass(frozen=True)
class Variable:
    """One ScalarVariable of the model description."""

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    description: str
    derivative: int | None = None  # 1-based index of the state it is the derivative of
    unit: str | None = None  # a name of UNITS


@dataclass(frozen=True)
class ExportedFMU:
    """What :func:`export_fmu` wrote."""

    path: Path
    model_identifier: str
    guid: str
    variables: tuple[Variable, ...]
    platform: str | None  # the binaries/ folder built, None when only sources are inside


FMI2_DIR = Path(__file__).resolve().parent / "fmi2"
"""The FMI 2.0.1 standard headers, shipped with dhdyn (2-Clause BSD License, in each file)."""


def fmi2_headers() -> dict[str, str]:
    """The FMI 2.0 standard headers, from the copy shipped in :data:`FMI2_DIR`.

    Raises
    ------
    DhdynError
        When the installation lacks them.
    """
    missing = [h for h in HEADERS if not (FMI2_DIR / h).is_file()]
    if missing:
        raise DhdynError(
            f"the dhdyn installation lacks the FMI 2.0 headers {missing} in {FMI2_DIR}"
        )
    return {h: (FMI2_DIR / h).read_text() for h in HEADERS}


def model_variables(robot: Robot, max_step: float = DEFAULT_MAX_STEP) -> tuple[Variable, ...]:
    """The FMU's variables in value-reference order (see the module docstring)."""
    dof = robot.dof
    units = [_COORDINATE_UNITS[k] for k in robot.model.coordinate_kinds]
    out = []
    for i, c in enumerate(robot.coordinates):
        out.append(
            Variable(
                f"q_{c}", i, "output", "continuous", "exact", 0.0, f"coordinate {c}",
                unit=units[i][0],
            )
        )  # fmt: skip
    for i, c in enumerate(robot.coordinates):
        out.append(
            Variable(
                f"qd_{c}", dof + i, "output", "continuous", "exact", 0.0, f"rate of {c}",
                unit=units[i][1],
            )
        )  # fmt: skip
    for i, c in enumerate(robot.coordinates):
        out.append(
            Variable(
                f"der(q_{c})", 2 * dof + i, "local", "continuous", "calculated", None,
                f"d/dt q_{c}", derivative=i + 1, unit=units[i][1],
            )
        )  # fmt: skip
    for i, c in enumerate(robot.coordinates):
        out.append(
            Variable(
                f"der(qd_{c})", 3 * dof + i, "local", "continuous", "calculated", None,
                f"acceleration of {c}", derivative=dof + i + 1, unit=units[i][2],
            )
        )  # fmt: skip
    for i, c in enumerate(robot.coordinates):
        out.append(
            Variable(
                f"tau_{c}", 4 * dof + i, "input", "continuous", None, 0.0,
                f"generalized force on {c}", unit=units[i][3],
            )
        )  # fmt: skip
    vr = 5 * dof
    out.append(
        Variable(
            "max_step", vr, "parameter", "fixed", "exact", float(max_step),
            "longest internal Runge-Kutta step of co-simulation (s)", unit="s",
        )
    )  # fmt: skip
    for name, value in robot.constants.items():
        vr += 1
        out.append(Variable(name, vr, "parameter", "fixed", "exact", float(value), "constant"))
    for axis, value in zip("xyz", robot.gravity, strict=True):
        vr += 1
        out.append(
            Variable(
                f"gravity_{axis}", vr, "parameter", "fixed", "exact", float(value),
                f"gravity along {axis} of frame 0 (m/s^2)", unit="m/s2",
            )
        )  # fmt: skip
    names = [v.name for v in out]
    clashes = sorted({n for n in names if names.count(n) > 1})
    if clashes:
        raise DhdynError(f"{robot.name}: FMU variable names clash: {', '.join(clashes)}")
    return tuple(out)


def _attr(text: str) -> str:
    """An XML attribute value, quotes included: markup escaped, forbidden characters shown."""
    return quoteattr(xml_text(text))


def _xml_variable(v: Variable) -> str:
    attrs = f'name={_attr(v.name)} valueReference="{v.vr}" causality="{v.causality}"'
    attrs += f' variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    attrs += f" description={_attr(v.description)}"
    real = [f'unit="{v.unit}"'] if v.unit else []
    if v.start is not None:
        real.append(f'start="{v.start!r}"')
    if v.derivative is not None:
        real.append(f'derivative="{v.derivative}"')
    return f"    <ScalarVariable {attrs}>\n      <Real {' '.join(real)}/>\n    </ScalarVariable>"


def model_description(
    robot: Robot, identifier: str, variables: tuple[Variable, ...], c_files: list[str], guid: str
) -> str:
    """The text of ``modelDescription.xml``."""
    files = "".join(f'\n      <File name="{name}"/>' for name in c_files)
    source_files = f"\n    <SourceFiles>{files}\n    </SourceFiles>\n  "
    index = {v.name: k + 1 for k, v in enumerate(variables)}
    q = [index[f"q_{c}"] for c in robot.coordinates]
    qd = [index[f"qd_{c}"] for c in robot.coordinates]
    tau = [index[f"tau_{c}"] for c in robot.coordinates]

    def unknown(name, dependencies=None, kind=None):
        """One Unknown; ``dependencies`` (indices of knowns) None: it depends on all of them."""
        attrs = f'index="{index[name]}"'
        if dependencies is not None:
            attrs += f' dependencies="{" ".join(map(str, sorted(dependencies)))}"'
            attrs += f' dependenciesKind="{" ".join([kind] * len(dependencies))}"'
        return f"\n      <Unknown {attrs}/>"

    # the knowns are the states and inputs: q_ and qd_ are the states themselves, der(q_) = qd_,
    # and der(qd_) = qdd(q, qd, tau) depends on all of them
    states = [f"{s}_{c}" for s in ("q", "qd") for c in robot.coordinates]
    outputs = [unknown(name, [index[name]], "constant") for name in states]
    velocity = [unknown(f"der(q_{c})", [index[f"qd_{c}"]], "constant") for c in robot.coordinates]
    accelerations = [unknown(f"der(qd_{c})", q + qd + tau, "dependent") for c in robot.coordinates]
    # in initialization the knowns are the inputs and every variable with initial="exact", the
    # parameters too: der(qd_) depends on all of them
    initial = velocity + [unknown(f"der(qd_{c})") for c in robot.coordinates]
    body = "\n".join(_xml_variable(v) for v in variables)
    used = sorted({v.unit for v in variables if v.unit})
    unit_defs = "".join(
        f'\n    <Unit name="{u}"><BaseUnit '
        + " ".join(f'{b}="{e}"' for b, e in UNITS[u].items())
        + "/></Unit>"
        for u in used
    )
    comment_name = xml_comment(robot.name)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- Made by dhdyn {__version__} (dhdyn/codegen/fmu) from model "{comment_name}"; do not edit. -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName={_attr(robot.name)}
  guid="{guid}"
  description={_attr(robot.model.description or robot.name)}
  generationTool="dhdyn {__version__}"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <ModelExchange
    modelIdentifier="{identifier}"
    canNotUseMemoryManagementFunctions="true"
    providesDirectionalDerivative="true">{source_files}</ModelExchange>
  <CoSimulation
    modelIdentifier="{identifier}"
    canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="true"
    providesDirectionalDerivative="true">{source_files}</CoSimulation>
  <UnitDefinitions>{unit_defs}
  </UnitDefinitions>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="{DEFAULT_MAX_STEP!r}"/>
  <ModelVariables>
{body}
  </ModelVariables>
  <ModelStructure>
    <Outputs>{"".join(outputs)}
    </Outputs>
    <Derivatives>{"".join(velocity + accelerations)}
    </Derivatives>
    <InitialUnknowns>{"".join(initial)}
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def fmu_source(robot: Robot, sources: Sources, variables, guid: str, max_step: float) -> str:
    """The FMI wrapper ``fmu.c``: the template with the model's names and parameters."""
    params = [v for v in variables if v.causality == "parameter" and v.name != "max_step"]
    fields = struct_fields(robot) | {f"gravity_{a}": f"gravity[{k}]" for k, a in enumerate("xyz")}
    cases = [f"    case {k}: return &m->p.{fields[v.name]};" for k, v in enumerate(params)]
    set_params = [
        f"    m->p.{fields[name]} = {c_double(value)};" for name, value in robot.constants.items()
    ]
    set_params += [f"    m->p.gravity[{k}] = {c_double(g)};" for k, g in enumerate(robot.gravity)]
    names = ",\n    ".join(c_string(v.name) for v in variables)
    return fill_markers(
        TEMPLATE.read_text(),
        {
            "SMOOTHING": coulomb_smoothing_body(robot),
            "SMOOTHING_JACOBIAN": coulomb_smoothing_jacobian_body(robot),
            "PARAM_CASES": "\n".join(cases),
            "SET_PARAMS": "\n".join(set_params),
            "N_PARAMS": str(len(params)),
            "VARIABLE_NAMES": names,
            "MAX_STEP": c_double(max_step),
            "GUID": guid,
            "HEADER": sources.header,
            "PREFIX": sources.prefix,
            "MODEL_COMMENT": c_comment(robot.name),
        },
    )


def fmu_sources(robot: Robot) -> Sources:
    """The generated C the FMU compiles: :data:`FMU_FUNCTIONS` and
    ``PREFIX_forward_dynamics``, constants as fields of the parameter struct (the FMU's
    parameters), scalar functions only (``variants="scalar"`` of :func:`dhdyn.codegen.c.render`:
    the FMU computes one state at a time).

    The C API of :mod:`dhdyn.codegen.c` without what the FMU does not call (the Coriolis
    matrix, the kinematics, every ``_batch``), which took more than half of an export's time
    to derive and compile; ``dhdyn codegen MODEL --lang c`` writes it all.

    Parameters
    ----------
    robot : Robot

    Returns
    -------
    Sources
        ``PREFIX.c`` and ``PREFIX.h``, PREFIX the model name as an identifier.
    """
    prefix = prefix_from_name(robot.name)
    files = render(collect(robot, "symbolic", functions=FMU_FUNCTIONS), variants="scalar")
    return Sources(prefix=prefix, header=f"{prefix}.h", files=files)


def _coulomb_directions(robot: Robot):
    """The rate symbols qd and the Coulomb terms ``(s, Fc, width)`` of the model, or None
    without Coulomb friction: each term is the force s^T Fc sign(s qd) of the inverse dynamics
    (a drive: s the actuator's row of A^-1, so s qd = md; a ``[friction.NAME]``: its direction),
    which the FMU integrates as s^T Fc tanh(s qd / width). s is a sympy (1, dof) row."""
    spec = robot.model.drives
    if spec is None or all(d.coulomb == 0 for d in (*spec.drives, *spec.frictions)):
        return None
    qd = sp.symbols(f"qd0:{robot.dof}", real=True)
    A_inv = inverse_transmission(robot.model, substitute=False)
    terms = [(A_inv[a, :], d.coulomb, d.coulomb_width) for a, d in enumerate(spec.drives)]
    for row, f in zip(along_directions(robot.model, False), spec.frictions, strict=True):
        terms.append((row, f.coulomb, f.coulomb_width))
    return qd, terms


def _c_printer(robot: Robot, qd):
    names = {s: f"qd[{k}]" for k, s in enumerate(qd)}
    fields = struct_fields(robot)
    names.update({robot.model.constant_symbols[c]: f"p->{f}" for c, f in fields.items()})
    return CPrinter(names)


def coulomb_smoothing_body(robot: Robot) -> str:
    """C statements adding A^-T Fc (sign(md) - tanh(md / width)) (and s^T Fc (sign(v) -
    tanh(v / width)) of every ``[friction.NAME]``) to ``tau`` (constants as struct fields), or
    ``(void)`` casts for a robot without Coulomb friction."""
    import sympy as sp

    found = _coulomb_directions(robot)
    if found is None:
        return "    (void)p;\n    (void)qd;\n    (void)tau;"
    qd, terms = found
    correction = sp.zeros(robot.dof, 1)
    for row, fc, width in terms:
        v = (row * sp.Matrix(qd))[0]
        correction += row.T * (fc * (sp.sign(v) - sp.tanh(v / width)))
    printer = _c_printer(robot, qd)
    lines = [f"    tau[{k}] += {printer.doprint(e)};" for k, e in enumerate(correction) if e != 0]
    return "\n".join(["    (void)p;", *lines])


def coulomb_smoothing_jacobian_body(robot: Robot) -> str:
    """C statements adding d/dqd of the smoothed Coulomb force, s^T s Fc (1 - tanh^2(s qd /
    width)) / width for each term, to the row-major dof x dof ``D``: the generated d tau / dqd
    takes the sign of the inverse dynamics as flat, and with this ``D`` is d tau / dqd of the
    dynamics the FMU integrates. ``(void)`` casts for a robot without Coulomb friction."""
    import sympy as sp

    found = _coulomb_directions(robot)
    if found is None:
        return "    (void)p;\n    (void)qd;\n    (void)D;"
    qd, terms = found
    dof = robot.dof
    jacobian = sp.zeros(dof, dof)
    for row, fc, width in terms:  # the formula, not sympy's jacobian (ten times the time)
        v = (row * sp.Matrix(qd))[0]
        jacobian += (fc * (1 - sp.tanh(v / width) ** 2) / width) * (row.T * row)
    entries = [(k, e) for k, e in enumerate(jacobian) if e != 0]  # row-major, as D
    temporaries, reduced = sp.cse([e for _, e in entries], symbols=sp.numbered_symbols("w"))
    printer = _c_printer(robot, qd)
    lines = ["    (void)p;"]
    lines += [f"    const double {w} = {printer.doprint(e)};" for w, e in temporaries]
    lines += [
        f"    D[{k}] += {printer.doprint(e)};" for (k, _), e in zip(entries, reduced, strict=True)
    ]
    return "\n".join(lines)


def _platform() -> tuple[str, str] | None:
    """The FMI binaries folder and library suffix of this machine, None where unknown."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    machine = platform.machine().lower()
    if machine not in ("x86_64", "amd64", "i386", "i686"):
        return None  # FMI 2.0 names only x86 platforms
    if sys.platform.startswith("linux"):
        return f"linux{bits}", ".so"
    if sys.platform == "darwin":
        return f"darwin{bits}", ".dylib"
    if sys.platform == "win32":
        return f"win{bits}", ".dll"
    return None


def _build_binary(src: Path, c_files: list[str], compiler: str, out: Path) -> None:
    cmd = [compiler, "-O2", "-shared", "-fPIC", "-o", str(out), f"-I{src}"]
    cmd += [str(src / name) for name in c_files] + ["-lm"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        lines = (run.stderr or run.stdout).strip().splitlines()
        raise CompilerError(f"building the FMU binary failed: {'; '.join(lines[:3])}")


def default_max_step(robot: Robot, samples: int = 8) -> float:
    """The default internal step of co-simulation, s: :data:`DEFAULT_MAX_STEP`, or shorter for
    a stiff model, ``STIFF_FRACTION / max |eig(A)|`` where ``A`` is the linearisation of the
    dynamics (smoothed Coulomb friction, as the FMU integrates it) at rest under gravity
    compensation, over the FMU's start (zeros) and ``samples`` seeded configurations within
    the limits.

    The dVRK PSM's smoothed Coulomb friction (drives, blades and jaw) gives rates of about
    24,000 /s (a default of 10.5 us): at 1 ms the Runge-Kutta step is far past its stability
    limit and the run drifts.
    """
    states = np.vstack([np.zeros((1, robot.dof)), robot.random_configuration(samples, seed=0)])
    # NumPy's g(q), not robot.gravity_torques: a robot's first dynamics call chooses its
    # backend, and by default starts a compiled build of the whole robot in the background,
    # which the export never uses and which competed with it for the interpreter
    holding = robot.numeric_dynamics.gravity_torques(states)
    fastest = 0.0
    for q, tau in zip(states, holding, strict=True):
        try:
            A, _ = robot.linearize(q, np.zeros(robot.dof), tau)
        except (DhdynError, np.linalg.LinAlgError):  # a singular state: the others decide
            continue
        fastest = max(fastest, float(np.abs(np.linalg.eigvals(A)).max()))
    if not np.isfinite(fastest) or fastest <= 0.0:
        return DEFAULT_MAX_STEP
    return float(min(DEFAULT_MAX_STEP, STIFF_FRACTION / fastest))


def _add_binary(blobs, binary, compiler, identifier, c_files) -> str | None:
    """Build the binary into ``blobs`` as ``binary`` asks; the platform built for, if any."""
    built_for = None
    target = _platform()
    if binary != "none":
        try:
            cc = find_compiler(compiler)
        except CompilerError:
            if binary == "build":
                raise
            cc = None
        if binary == "build" and target is None:
            raise CompilerError(
                f"no FMI 2.0 binary platform for {sys.platform}/{platform.machine()}"
            )
        if cc and target:
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / "sources"
                src.mkdir()
                for name, blob in blobs.items():
                    if name.startswith("sources/"):
                        (src / name.removeprefix("sources/")).write_bytes(blob)
                lib = Path(tmp) / f"{identifier}{target[1]}"
                _build_binary(src, c_files, cc, lib)
                blobs[f"binaries/{target[0]}/{lib.name}"] = lib.read_bytes()
            built_for = target[0]
    return built_for


def _write_fmu(path: Path, blobs: dict[str, bytes]) -> None:
    """Write ``blobs`` as the zip archive ``path`` (atomically, with fixed dates)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_path = path.with_name(f".{path.name}.tmp")
    with zipfile.ZipFile(tmp_path, "w", zipfile.ZIP_DEFLATED) as archive:
        for name in sorted(blobs):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, blobs[name])
    os.replace(tmp_path, path)


def export_fmu(
    robot: Robot,
    path: str | os.PathLike,
    *,
    max_step: float | None = None,
    binary: str = "auto",
    compiler: str | None = None,
    sources: Sources | None = None,
) -> ExportedFMU:
    """Write the FMU of ``robot`` to ``path``.

    Parameters
    ----------
    robot : Robot
        Its constants and gravity become the parameters' start values.
    path : path
        The ``.fmu`` file to write.
    max_step : float, optional
        Default of the ``max_step`` parameter (s); by default :func:`default_max_step`, from
        the model's stiffness (1 ms where that is accurate).
    binary : {"auto", "build", "none"}
        Build the binary for this platform when a compiler is found ("auto"), always ("build":
        a missing compiler is an error) or never (sources only).
    compiler : str, optional
        The C compiler (default: ``$CC``, else ``cc`` or ``gcc``).
    sources : Sources, optional
        The C sources of the dynamics instead of :func:`fmu_sources`, with constants as
        struct fields and the optional functions :data:`DERIVATIVE_FUNCTIONS` (any superset
        of what ``fmu.c`` calls, e.g. ``generate_sources(robot, "symbolic",
        functions=DERIVATIVE_FUNCTIONS)`` with every function and its batch version).

    Returns
    -------
    ExportedFMU
    """
    if binary not in ("auto", "build", "none"):
        raise ValueError(f"binary must be 'auto', 'build' or 'none', not {binary!r}")
    if max_step is None:
        max_step = default_max_step(robot)
    if not max_step > 0:
        raise ValueError(f"max_step must be positive, got {max_step!r}")
    path = Path(path)
    if path.suffix != ".fmu":
        raise ValueError(f"the FMU file name must end in .fmu, got '{path}'")
    headers = fmi2_headers()
    # the constants stay fields of the struct: they are the FMU's parameters
    if sources is None:
        sources = fmu_sources(robot)
    missing = [
        f
        for f in DERIVATIVE_FUNCTIONS
        if f"{sources.prefix}_{f}(" not in sources.files.get(sources.header, "")
    ]
    if missing:
        raise ValueError(
            f"the FMU's sources lack {', '.join(missing)} (its directional derivatives): "
            "fmu_sources(robot) has them"
        )
    identifier = sources.prefix
    variables = model_variables(robot, max_step)
    c_files = sorted(n for n in sources.files if n.endswith(".c")) + ["fmu.c"]
    # GUID from everything the binary is built from: the same model gives the same GUID
    digest = hashlib.sha256(repr(sorted(sources.files.items())).encode())
    digest.update(repr(variables).encode() + TEMPLATE.read_bytes())
    guid = "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"
    files = {f"sources/{n}": t for n, t in sorted(sources.files.items())}
    files.update({f"sources/{h}": t for h, t in headers.items()})
    files["sources/fmu.c"] = fmu_source(robot, sources, variables, guid, max_step)
    files["modelDescription.xml"] = model_description(robot, identifier, variables, c_files, guid)
    blobs = {name: text.encode() for name, text in files.items()}
    built_for = _add_binary(blobs, binary, compiler, identifier, c_files)
    _write_fmu(path, blobs)
    return ExportedFMU(path, identifier, guid, variables, built_for)
