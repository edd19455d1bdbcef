"""The compiled fast path: generated C for one robot, built into a CPython extension and cached.

``dhdyn.compile(robot)`` generates the C99 dynamics of the robot (:mod:`dhdyn.codegen.c`), adds a
small extension module around it (``compiled_templates/module.c.tmpl``) and builds both with the
system C compiler. A single state given as float64 arrays (or lists of floats) goes straight to C
with no Python in between; a batch (N, dof) is validated in Python and computed in one C call.

The build is cached on disk, in ``$DHDYN_CACHE_DIR`` or ``~/.cache/dhdyn/``:

- ``index/<fingerprint>`` names the entry of a model. The fingerprint hashes what the generated
  source depends on (the model's description, its constants and gravity, the source of dhdyn
  itself), the compiler and the Python and NumPy versions, so that a warm start skips the symbolic
  derivation.
- ``<key>/`` is the entry: the extension, ``manifest.json`` and the sources it was built from.
  ``key`` hashes the generated and wrapper sources, the constants, the compiler, its flags
  (:func:`compile_flags`: gcc's -O1 with the loop vectoriser, :data:`OPT_LEVEL`, or -O2) and
  the Python version; the fingerprint holds the flags too.
- The manifest (size and SHA-256 of the extension, written by dhdyn after the build, also kept
  in the index file) is checked before every load, and on ELF platforms the file's headers and
  segments must lie inside it: a truncated or swapped extension is rebuilt, never loaded (a
  truncated shared object kills the process with SIGBUS when loaded). A cache folder owned by
  another user or writable by everyone is refused; one that cannot be written is a
  :class:`~dhdyn.CompilerError` (``simulate(backend="auto")`` then uses NumPy and says so).
- Builds happen in a temporary folder under a lock file and are moved in with ``os.replace``, so
  processes compiling at once do not corrupt an entry.

The checks of the cache and the loading of a library are :mod:`dhdyn.codegen.compiled_cache`;
the Python side of a build (:class:`CompiledRobot`, the method tables, the threaded batches) is
:mod:`dhdyn.codegen.compiled_robot`; this module re-exports the names callers use.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import sysconfig
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dhdyn.codegen import EXPRESSION_FUNCTIONS, cachefs, compiled_units, generate
from dhdyn.codegen.common import field_names, prefix_from_name
from dhdyn.codegen.compiled_cache import (  # noqa: F401 - re-exported
    Manifest,
    _check_cache_folder,
    _close,
    _elf_problem,
    _load,
    _locked,
    _unwritable,
    _valid_entry,
    _write_atomic,
    library_problem,
)
from dhdyn.codegen.compiled_robot import (  # noqa: F401 - re-exported
    METHODS,
    OPTIONAL_METHODS,
    PARALLEL_MIN_STATES,
    BuildInfo,
    CompiledRobot,
    batch_threads,
)
from dhdyn.codegen.sourcekey import source_hash
from dhdyn.codegen.toolchain import (  # noqa: F401 - re-exported
    OPT_FLAGS,
    OPT_LEVEL,
    OPT_LEVEL_FALLBACK,
    NoCompilerError,
    _compiler_identity,
    find_compiler,
    optimisation_level,
    target_flags,
)
from dhdyn.dynamics.catalogue import ENTRIES, composed_in, with_parts
from dhdyn.errors import CompilerError
from dhdyn.lazy import lazy_module
from dhdyn.model.drives import drives_key
from dhdyn.text import c_comment, c_string, escape_unicode

# start-up: a robot's first dynamics call loads this module (to look for its build in the
# cache); the C generator (sympy's printers) only when a build is made
c_generator = lazy_module("dhdyn.codegen.c")

TEMPLATE = Path(__file__).with_name("compiled_templates") / "module.c.tmpl"

# Bumped when the layout of a cache entry or the build command changes.
CACHE_FORMAT = "2"  # 2: manifest.json in place of the sha256 and module files


@dataclass(frozen=True)
class Sources:
    """C sources of one model: the generator's files and their prefix.

    Attributes
    ----------
    prefix : str
        The C identifier prefix (``PREFIX_inverse_dynamics``, ...).
    header : str
        File name of the header (``PREFIX.h``).
    files : dict of str to str
        File name -> text: the header and the C files to compile.
    """

    prefix: str
    header: str
    files: dict[str, str]


def cache_dir() -> Path:
    """``$DHDYN_CACHE_DIR``, else ``~/.cache/dhdyn``.

    Raises
    ------
    CompilerError
        When the folder names a home folder that cannot be found (``~nouser/x``).
    """
    env = os.environ.get("DHDYN_CACHE_DIR")
    if env:
        return _expand(env, "DHDYN_CACHE_DIR")
    try:
        return Path.home() / ".cache" / "dhdyn"
    except RuntimeError as exc:  # no home folder (HOME unset and no passwd entry)
        raise CompilerError(
            f"no home folder for the compiled cache ({exc}): set DHDYN_CACHE_DIR"
        ) from None


def _expand(text: str | os.PathLike, what: str) -> Path:
    """``text`` as a path with ``~`` expanded; a clear error for an unknown user's home."""
    try:
        return Path(text).expanduser()
    except RuntimeError as exc:  # Path.expanduser: "Could not determine home directory."
        raise CompilerError(
            f"{what}={os.fspath(text)!r}: {exc} (no such user, or no home folder); "
            "give the compiled cache as a full path"
        ) from None


def compile_flags(path: str) -> tuple[str, ...]:
    """The flags of every compiler command of a build with the compiler at ``path``:
    :func:`optimisation_level`, :data:`OPT_FLAGS` and :func:`target_flags`. They are part of
    the cache's keys (the index's fingerprint and the entry's key)."""
    return (*optimisation_level(path), *OPT_FLAGS, *target_flags(path)[0])


def _dhdyn_source_hash() -> str:
    """Hash of the dhdyn source the build depends on (every module its code can import, found
    from the imports: :mod:`dhdyn.codegen.sourcekey`): a new generator never reuses a build."""
    return source_hash()


def _platform_identity() -> str:
    return "|".join(
        [sys.version, sysconfig.get_config_var("EXT_SUFFIX") or "", np.__version__, CACHE_FORMAT]
    )


def _model_parts(robot, constants: str, functions=()) -> list[str]:
    """What the generated source of ``robot`` depends on, from the model (not the toolchain)."""
    model = robot.model
    parts = [
        constants,
        repr(tuple(functions)),
        model.name,
        str(model.convention),
        repr(model.coordinates),
        repr(sorted(model.constants.items())),
        repr(model.gravity),
        *(t.key() if t is not None else "-" for t in (model.base, model.tool)),
        drives_key(model),
    ]
    for joint in model.joints:
        fields = (
            joint.d,
            joint.theta,
            joint.a,
            joint.alpha,
            joint.mass,
            *joint.com,
            *joint.inertia,
        )
        origin = joint.origin.key() if joint.origin is not None else "-"
        parts.append(
            f"{joint.name}|{joint.type}|{joint.parent}|{origin}|" + "|".join(map(str, fields))
        )
    return parts


def model_key(robot) -> str:
    """A hash of ``robot``'s model and of the cache it would use: robots with the same key
    share one background build (:mod:`dhdyn.codegen.choice`)."""
    try:
        where = str(cache_dir())
    except CompilerError as exc:
        where = str(exc)
    parts = [*_model_parts(robot, "numeric"), _dhdyn_source_hash(), where]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _model_fingerprint(robot, compiler: str, constants: str, functions=()) -> str:
    parts = _model_parts(robot, constants, functions)
    parts += [_dhdyn_source_hash(), _compiler_identity(compiler), _platform_identity(),
              target_flags(compiler)[1], repr(compile_flags(compiler))]  # fmt: skip
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def generate_sources(robot, constants: str = "numeric", functions=()) -> Sources:
    """The C99 sources of ``robot`` from the C generator (:mod:`dhdyn.codegen.c`).

    Parameters
    ----------
    robot : Robot
    constants : {"numeric", "symbolic"}
        Bake the constants' values into the expressions (leaner code for the compiled path) or
        keep them as fields of the parameter struct (an FMU's parameters).
    functions : sequence of str
        Optional functions (:data:`OPTIONAL_METHODS`) generated besides the standard ones.
    """
    prefix = prefix_from_name(robot.name)
    files = generate(robot, "c", constants, functions=EXPRESSION_FUNCTIONS + tuple(functions))
    return Sources(prefix=prefix, header=f"{prefix}.h", files=dict(files))


def struct_fields(robot) -> dict[str, str]:
    """Constant name -> its field in the generated parameter struct."""
    return c_generator.struct_fields(field_names(robot.constants))


# One state of a method whose output is (dof, dof) parts stacked (rnea_derivatives): a tuple
# of three views of the one array the C writes, made here (slicing in Python costs more than
# the C call). It used to compute on the stack and copy into three new arrays: the views are
# 0.01 to 0.03 us cheaper per call for puma560 (1.56 against 1.55 us, 2.38 against 2.36 us for
# forward_dynamics_derivatives, minima of 61 interleaved runs at load 2.6).
PARTS_TEMPLATE = TEMPLATE.with_name("parts.c.tmpl")


def _method(entry, k: int, prefix: str, p: int) -> tuple[str, str, str, str]:
    """C of one method of the catalogue, fallback ``k``: its single-state function, its batch
    entry point and their two method-table lines."""
    name, nin = entry.name, len(entry.inputs)
    dims = [str(d) if isinstance(d, int) else d for d in entry.shape]
    dims = [{"dof": "DOF", "3 dof": "3 * DOF", "p": str(p)}.get(d, d) for d in dims]
    dims += ["0"] * (2 - len(dims))
    x = ", ".join(f"x[{i}]" for i in range(nin))
    call = f"{prefix}_{name}(&P, {x}, y)"
    if entry.parts > 1:  # a tuple of (dof, dof) blocks, made here
        text = PARTS_TEMPLATE.read_text().rstrip("\n")
        # a function that solves with B's Cholesky factor says whether B was definite
        failed = f"{call} != 0" if entry.cholesky else f"({call}, 0)"
        single = fill_markers(text, {"K": str(k), "NAME": name, "FAILED": failed})
    else:
        single = f"SINGLE({k}, {name}, {nin}, {call}, {len(entry.shape)}, {', '.join(dims)})"
    if entry.cholesky:  # (output, first singular state)
        batch = f"BATCH_SOLVE({name}, {len(entry.shape) + 1}, {', '.join(dims)})"
    else:
        call = f"{prefix}_{name}_batch(&P, (long)n, {x}, y)"
        batch = f"BATCH({name}, {nin}, {call}, {len(entry.shape) + 1}, {', '.join(dims)})"
    doc = f"{name}({', '.join(entry.inputs)}, *, out=None) -> {entry.returns.format(p=p)}"
    return single, batch, f'    FAST({name}, "{doc}"),', f"    BATCHDEF({name}),"


def _methods(robot, prefix: str, functions) -> dict[str, str]:
    """The template's markers of the methods: the standard ones of the catalogue (forward
    dynamics, composed, is the template's own) and the optional ``functions`` after them."""
    unknown = [f for f in functions if f not in OPTIONAL_METHODS]
    if unknown:
        raise ValueError(
            f"no optional compiled method {unknown[0]!r}; choose from {OPTIONAL_METHODS}"
        )
    p = len(robot.parameters)
    names = [n for n, _ in METHODS] + list(functions)
    code = {n: _method(ENTRIES[n], k, prefix, p) for k, n in enumerate(names)}
    standard = [n for n, _ in METHODS if ENTRIES[n].program != "composed"]
    return {
        "SINGLE_FUNCTIONS": "\n".join(code[n][0] for n in standard),
        "BATCH_FUNCTIONS": "\n".join(code[n][1] for n in standard),
        "METHOD_DEFS": "\n".join(
            [code[n][2] for n, _ in METHODS] + [code[n][3] for n, _ in METHODS]
        ),
        "FORWARD_DYNAMICS": str(names.index("forward_dynamics")),
        "N_STANDARD": str(len(METHODS)),
        "EXTRA_FUNCTIONS": "\n".join(line for n in functions for line in code[n][:2]),
        "EXTRA_DEFS": "\n".join(line for n in functions for line in code[n][2:]),
    }


def fill_markers(text: str, values: dict[str, str]) -> str:
    """Replace every ``@NAME@`` of a C template in one pass: text from the model (which may
    itself contain ``@...@``) is never substituted again. An unknown marker is an error."""
    found = set(re.findall(r"@([A-Z_]+)@", text))
    if found - set(values):
        raise KeyError(f"template markers without a value: {sorted(found - set(values))}")
    return re.sub(r"@([A-Z_]+)@", lambda m: values[m.group(1)], text)


def wrapper_source(robot, sources: Sources, module: str, functions=()) -> str:
    """The extension module's C text: the template with the model's names and constants.

    The model name reaches the C only through :func:`dhdyn.text.c_comment` and
    :func:`dhdyn.text.c_string`; identifiers come from the sanitised prefix.
    """
    constants = robot.constants
    fields = struct_fields(robot)
    set_params = [f"    P.{fields[n]} = {c_generator.c_double(v)};" for n, v in constants.items()]
    set_params += [
        f"    P.gravity[{k}] = {c_generator.c_double(v)};" for k, v in enumerate(robot.gravity)
    ]
    values = "".join(f"{c_string(name)}, P.{fields[name]}, " for name in constants)
    return fill_markers(
        TEMPLATE.read_text(),
        {
            "N_METHODS": str(len(METHODS) + len(functions)),
            **_methods(robot, sources.prefix, functions),
            "SET_PARAMS": "\n".join(set_params),
            "PARAM_FORMAT": "sd" * len(constants),
            "PARAM_VALUES": values,
            "HEADER": sources.header,
            "PREFIX": sources.prefix,
            "MODULE": module,
            "MODEL_COMMENT": c_comment(robot.name),
            "MODULE_DOC": c_string(f"Compiled dynamics of model {robot.name} (dhdyn)."),
        },
    )


def _include_dirs() -> list[str]:
    paths = sysconfig.get_paths()
    return sorted({paths["include"], paths["platinclude"], np.get_include()})


def _shown(robot) -> str:
    return escape_unicode(robot.name, ascii_only=False)


def build_extension(
    robot,
    sources: Sources,
    compiler: str,
    root: Path,
    module: str,
    key: str,
    functions=(),
) -> Manifest:
    """Compile ``sources`` and the wrapper into ``root/key/``; returns what was built."""
    entry = root / key
    cachefs.private_folder(entry)
    _close(
        cachefs.open_trusted(root, key, folder=True)
    )  # checks the entry folder (owner, mode, link)
    library_name = module + (sysconfig.get_config_var("EXT_SUFFIX") or ".so")
    with tempfile.TemporaryDirectory(prefix=f".build-{key[:12]}-", dir=root) as tmp:
        tmp = Path(tmp)
        src = tmp / "sources"
        src.mkdir()
        for name, text in sources.files.items():
            (src / name).write_text(text)
        (src / "module.c").write_text(wrapper_source(robot, sources, module, functions))
        c_files = sorted(str(src / n) for n in [*sources.files, "module.c"] if n.endswith(".c"))
        out = tmp / library_name
        includes = [f"-I{src}", *(f"-I{d}" for d in _include_dirs())]
        link = ["-undefined", "dynamic_lookup"] if sys.platform == "darwin" else []
        compiled_units.build(
            _shown(robot),
            [compiler, *compile_flags(compiler)],
            c_files,
            out,
            includes=includes,
            link=[*link, "-lm"],
            sources=(sources.prefix, sources.files),
        )
        if not out.is_file():
            name = _shown(robot)
            raise CompilerError(f"building the compiled module of '{name}' failed: no library made")
        problem = _elf_problem(out.read_bytes()) if sys.platform.startswith("linux") else None
        if problem:
            raise CompilerError(f"the compiler's output for '{robot.name}' is {problem}")
        data = out.read_bytes()
        manifest = Manifest(key, library_name, len(data), hashlib.sha256(data).hexdigest())
        (tmp / "manifest.json").write_text(manifest.text())
        # whatever the umask: only the owner may write anything that is loaded or checked
        out.chmod(0o755)
        (tmp / "manifest.json").chmod(0o644)
        # sources first (for inspection), then the library, then the file that validates it
        dest_src = entry / "sources"
        cachefs.private_folder(dest_src)
        for path in src.iterdir():
            path.chmod(0o644)
            os.replace(path, dest_src / path.name)
        os.replace(out, entry / library_name)
        os.replace(tmp / "manifest.json", entry / "manifest.json")
    return manifest


def _checked_arguments(robot, constants: str, functions) -> tuple[str, ...]:
    """The optional functions of a build, each once, after checking ``compile_robot``'s input."""
    if not (hasattr(robot, "model") and hasattr(robot, "numeric_dynamics")):  # a dhdyn.Robot
        raise ValueError(f"dhdyn.compile takes a dhdyn.Robot, got {type(robot).__name__}")
    if constants not in ("numeric", "symbolic"):
        raise ValueError(f"constants must be 'numeric' or 'symbolic', not {constants!r}")
    functions = tuple(dict.fromkeys(functions))
    if {"dtau_dq", "dtau_dqd"} <= set(functions):
        # inverse_dynamics_derivatives in one C call: the three from one pass
        functions = tuple(dict.fromkeys((*functions, "rnea_derivatives")))
    unknown = [f for f in functions if f not in OPTIONAL_METHODS]
    if unknown:
        raise ValueError(
            f"unknown compiled function(s) {unknown}; "
            f"the optional ones are {tuple(OPTIONAL_METHODS)}"
        )
    # what a composed one is written from, and the composed ones written from what is there
    # (forward_dynamics_derivatives with rnea_derivatives): the C has them, so the module
    functions = tuple(f for f in with_parts(functions) if f in OPTIONAL_METHODS)
    everything = (*EXPRESSION_FUNCTIONS, *functions)
    return tuple(dict.fromkeys((*functions, *composed_in(everything))))


def _entry_key(robot, sources: Sources, wrapper: str, cc: str) -> str:
    """The cache entry's key: the generated and wrapper sources, the constants and gravity,
    the compiler, the platform, the target and the compiler's flags (a change of
    :data:`OPT_FLAGS` alone builds anew: the fingerprint of the index changes with dhdyn's
    source, but the entry it then finds is keyed by what the build reads)."""
    digest = hashlib.sha256()
    for part in (
        repr(sorted(sources.files.items())),
        wrapper,
        repr(sorted(robot.constants.items())),
        repr(robot.gravity),
        _compiler_identity(cc),
        _platform_identity(),
        target_flags(cc)[1],
        repr(compile_flags(cc)),
    ):
        digest.update(part.encode())
        digest.update(b"\0")
    return digest.hexdigest()


def compile_robot(
    robot,
    *,
    compiler: str | None = None,
    cache: str | os.PathLike | None = None,
    constants: str = "numeric",
    sources: Sources | Callable | None = None,
    functions=(),
    build: bool = True,
) -> CompiledRobot | None:
    """Generate, build (or find in the cache) and load the compiled dynamics of ``robot``.

    Parameters
    ----------
    robot : Robot
    compiler : str, optional
        The C compiler (default: ``$CC``, else ``cc`` or ``gcc``).
    cache : path, optional
        The cache folder (default: ``$DHDYN_CACHE_DIR`` or ``~/.cache/dhdyn``).
    constants : {"numeric", "symbolic"}
        Generate the C with the constants' values folded in (leaner, the default) or as fields
        of the parameter struct. Either way the build computes with ``robot``'s constants.
    sources : Sources or callable, optional
        The C sources (or a function of the robot giving them) instead of :mod:`dhdyn.codegen.c`.
    functions : sequence of str, optional
        Optional methods to build besides the standard ones: ``("regressor",)`` adds
        ``regressor(q, qd, qdd)`` (Y, as ``robot.regressor``; a longer derivation);
        ``("dtau_dq", "dtau_dqd")`` add the derivatives of tau and, with them,
        ``rnea_derivatives`` (the two and B stacked, from one pass: what
        ``inverse_dynamics_derivatives`` calls) and ``forward_dynamics_derivatives``
        (d qdd / dq, d qdd / dqd, B^-1 from it; docs/derivatives.md).
    build : bool
        Build when the cache has no entry (the default), or return None then: a look-up that
        never runs the generator or the compiler.

    Returns
    -------
    CompiledRobot, or None when ``build`` is False and nothing is cached

    Raises
    ------
    CompilerError
        No C compiler, or the build failed. The NumPy path of ``robot`` works regardless.
    """
    functions = _checked_arguments(robot, constants, functions)
    t0 = time.perf_counter()
    cc = find_compiler(compiler)
    root = _expand(cache, "cache") if cache is not None else cache_dir()
    if build:
        try:
            cachefs.private_folder(root)
        except OSError as exc:
            raise _unwritable(root, exc) from None
    _check_cache_folder(root)
    fingerprint = _model_fingerprint(robot, cc, constants, functions)
    if sources is not None:  # explicit sources: they are part of the fingerprint
        sources = sources(robot) if callable(sources) else sources
        fingerprint = hashlib.sha256(
            (fingerprint + repr(sorted(sources.files.items()))).encode()
        ).hexdigest()
    index = root / "index" / fingerprint
    recorded = manifest = Manifest.parse(cachefs.read_trusted(root, "index", fingerprint))
    library = _valid_entry(root / manifest.key, manifest) if manifest else None
    built = False
    if library is None and not build:
        return None
    if library is None:
        if sources is None:
            sources = generate_sources(robot, constants, functions)
        module = f"_dhdyn_{sources.prefix}"
        wrapper = wrapper_source(robot, sources, module, functions)
        key = _entry_key(robot, sources, wrapper, cc)
        # one module name per key: two entries never clash in one process (the prefix is
        # at most 40 characters, so the name and its file stay short)
        module = f"_dhdyn_{sources.prefix}_{key[:16]}"
        try:
            with _locked(root / f"{key}.lock"):
                # the index's record of this entry, when there is one, outranks the entry's own
                known = recorded if recorded is not None and recorded.key == key else None
                library = _valid_entry(root / key, known)
                manifest = (
                    (known or Manifest.read(root / key / "manifest.json")) if library else None
                )
                if library is None:
                    manifest = build_extension(robot, sources, cc, root, module, key, functions)
                    library = root / key / manifest.library
                    built = True
            _write_atomic(index, manifest.text())
        except OSError as exc:
            raise _unwritable(root, exc) from None
    module = _load(library, manifest)
    info = BuildInfo(
        path=library.parent, key=manifest.key, built=built, seconds=time.perf_counter() - t0
    )
    return CompiledRobot(robot, module, info, functions)
