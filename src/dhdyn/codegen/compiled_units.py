"""A large generated C file as several translation units, for a build in parallel.

gcc compiles one translation unit on one core, and the C of a long chain is one file of
megabytes (3.1 MB for a random 24-joint chain, most of it the static parts of the Coriolis
matrix, :data:`dhdyn.codegen.c.PART_STATEMENTS`). :func:`split_source` cuts such a file at its
top-level functions into ``units`` files of about equal size, each with the file's preamble
(the includes and macros); the build (:func:`dhdyn.codegen.compiled.build_extension`) compiles
them at once and links the objects. The generated file itself is not changed: the split is
made from its text, and a text whose layout it does not recognise is compiled whole. Every
unit is compiled with the same flags (:func:`dhdyn.codegen.compiled.compile_flags`).

The big static functions (the parts, the block kernels) that another unit calls are given
external linkage and a prototype in every unit; those only their own unit calls stay static
(the compiler may specialise them for their callers there); the small static
helpers (``PREFIX_sincos``, ``PREFIX_solve``) are copied, still static, into every unit that
calls them, where the compiler can inline them as before.
"""

from __future__ import annotations

import os
import re
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from dhdyn.errors import CompilerError

SPLIT_BYTES = 400_000
"""Sources shorter than this are compiled whole: the build of every shipped arm stays one
command (it takes seconds), and splitting only pays where gcc runs for tens of seconds."""

HELPER_BYTES = 20_000
"""A static function shorter than this, not a part, is a helper copied where it is called."""

# a definition's line; a static one may be kept out of line (PREFIX_NOINLINE, codegen/c/looped.py)
_DEFINITION = re.compile(r"(static )?(?:\w+_NOINLINE )?(void|int) ([A-Za-z_]\w*)\((.*)\)")
_PART = re.compile(r"_part\d+")


def _chunks(lines: list[str]) -> tuple[list[str], list[tuple[bool, str, str, str]]] | None:
    """(preamble lines, [(static, name, definition line, text)]) of a generated C file, or
    None where its layout is not that of :mod:`dhdyn.codegen.c`'s files: every top-level
    definition a function whose signature is one line and whose body ends with ``}`` in the
    first column, with only comments and blank lines between them."""
    preamble: list[str] = []
    chunks = []
    pending: list[str] = []  # comments and blank lines before the next definition
    k = 0
    while k < len(lines):
        line = lines[k]
        match = _DEFINITION.fullmatch(line)
        if match is None:
            if not chunks:
                preamble.append(line)
            elif line.startswith(("/*", " *")) or not line.strip():
                pending.append(line)
            else:
                return None
            k += 1
            continue
        end = k + 1
        while end < len(lines) and lines[end] != "}":
            if _DEFINITION.fullmatch(lines[end]):
                return None
            end += 1
        if end == len(lines):
            return None
        text = "\n".join([*pending, *lines[k : end + 1]]) + "\n"
        chunks.append((match.group(1) is not None, match.group(3), line, text))
        pending = []
        k = end + 1
    if any(line.strip() for line in pending) or not chunks:
        return None
    return preamble, chunks


def split_source(text: str, units: int) -> list[str]:
    """The translation units of the generated C ``text``: ``[text]`` when it is short
    (:data:`SPLIT_BYTES`), ``units`` is 1 or its layout is not recognised; else up to
    ``units`` texts that together define each of its functions once.

    Parameters
    ----------
    text : str
        A C file of :func:`dhdyn.codegen.generate` (``PREFIX.c``).
    units : int
        How many units at most (the cores the build may use).

    Returns
    -------
    list of str
        The units' texts, in the order of the functions they define.
    """
    if units < 2 or len(text) < SPLIT_BYTES:
        return [text]
    parsed = _chunks(text.split("\n"))
    if parsed is None:
        return [text]
    preamble, chunks = parsed
    helpers = [
        (name, body)
        for static, name, _, body in chunks
        if static and len(body) < HELPER_BYTES and not _PART.search(name)
    ]
    helper_names = {name for name, _ in helpers}
    placed = [c for c in chunks if c[1] not in helper_names]
    target = sum(len(c[3]) for c in placed) / units
    groups: list[list[tuple[bool, str, str, str]]] = [[]]
    size = 0.0
    for chunk in placed:
        if size >= target and len(groups) < units:
            groups.append([])
            size = 0.0
        groups[-1].append(chunk)
        size += len(chunk[3])
    owns = ["".join(c[3] for c in group) for group in groups]
    copies = [  # the helpers each unit holds, copied in
        "".join(body for name, body in helpers if name in _helpers_needed(own, helpers))
        for own in owns
    ]
    texts = [own + copied for own, copied in zip(owns, copies, strict=True)]
    # a static function that only its own unit calls stays static there, with a static
    # prototype: the compiler may then specialise it for its callers (gcc's -fipa-cp: a fifth
    # of the 12-joint chain's rnea_derivatives); the others get external linkage and a
    # prototype in every unit
    shared = {
        name
        for g, group in enumerate(groups)
        for static, name, _, _ in group
        if static and any(re.search(rf"\b{name}\(", t) for k, t in enumerate(texts) if k != g)
    }
    prototypes = [line + ";" for static, name, line, _ in placed if static and name in shared]
    head = "\n".join(preamble) + "\n" + "\n".join(p.removeprefix("static ") for p in prototypes)
    out = []
    for group, copied in zip(groups, copies, strict=True):
        local = [line + ";" for static, name, line, _ in group if static and name not in shared]
        own = "".join(
            body.replace(line, line.removeprefix("static "), 1) if name in shared else body
            for _, name, line, body in group
        )
        out.append("\n".join([head, *local]) + "\n\n" + copied + own)
    return out


def _helpers_needed(text: str, helpers: list[tuple[str, str]]) -> set[str]:
    """The helpers ``text`` calls, directly or through other helpers."""
    needed: set[str] = set()
    frontier = [text]
    while frontier:
        body = frontier.pop()
        for name, helper in helpers:
            if name not in needed and re.search(rf"\b{name}\(", body):
                needed.add(name)
                frontier.append(helper)
    return needed


def available_cores() -> int:
    """The cores this process may use (its CPU affinity where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def build_jobs() -> int:
    """Compiler processes a build may run at once: :func:`available_cores`."""
    return available_cores()


def write_units(folder: Path, prefix: str, files: dict[str, str], jobs: int) -> list[str] | None:
    """The paths of the translation units ``PREFIX.c`` of ``files`` is compiled as, written
    into ``folder``; None where it is compiled whole (:func:`split_source`)."""
    name = prefix + ".c"
    if name not in files:
        return None
    texts = split_source(files[name], jobs)
    if len(texts) < 2:
        return None
    folder.mkdir(exist_ok=True)
    paths = []
    for k, text in enumerate(texts):
        path = folder / f"{prefix}_unit{k}.c"
        path.write_text(text)
        paths.append(str(path))
    return paths


def run_compiler(model: str, commands: list[list[str]], jobs: int) -> None:
    """Run the compiler ``commands``, ``jobs`` at a time; the first that failed is a
    :class:`~dhdyn.CompilerError` naming ``model`` (as shown) with the compiler's first lines."""

    def run(cmd):
        return subprocess.run(cmd, capture_output=True, text=True)

    if jobs > 1 and len(commands) > 1:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            runs = list(pool.map(run, commands))
    else:
        runs = [run(cmd) for cmd in commands]
    for done in runs:
        if done.returncode != 0:
            lines = (done.stderr or done.stdout).strip().splitlines()
            detail = "; ".join(lines[:3]) if lines else f"exit code {done.returncode}"
            raise CompilerError(f"building the compiled module of '{model}' failed: {detail}")


def build(
    model: str,
    compile_cmd: list[str],
    c_files: list[str],
    out: Path,
    *,
    includes: list[str],
    link: list[str],
    sources: tuple[str, dict[str, str]],
) -> None:
    """Build the shared library ``out`` from ``c_files``: with one compiler command (every
    small model), or, where ``PREFIX.c`` is long (:func:`split_source`), as its translation
    units and the other files compiled at once (:func:`build_jobs`) and linked.

    Parameters
    ----------
    model : str
        The model's name as error messages show it.
    compile_cmd : list of str
        The compiler and its flags.
    c_files : list of str
        The C files, ``PREFIX.c`` among them.
    out : Path
        The library to write.
    includes, link : list of str
        The ``-I`` flags; the link flags and libraries.
    sources : (str, dict of str to str)
        The prefix and the generated files (``PREFIX.c`` is read from them).
    """
    prefix, files = sources
    jobs = build_jobs()
    units = write_units(out.parent / "units", prefix, files, jobs)
    if units is None:
        cmd = [*compile_cmd, "-shared", "-fPIC", "-o", str(out), *c_files, *includes, *link]
        run_compiler(model, [cmd], 1)
        return
    objects = out.parent / "objects"
    objects.mkdir(exist_ok=True)
    # the long units first: module.c takes a second, on the core that is free first
    c_files = units + [f for f in c_files if Path(f).name != prefix + ".c"]
    objs = [str(objects / f"{Path(f).stem}.o") for f in c_files]
    commands = [
        [*compile_cmd, "-fPIC", "-c", f, "-o", o, *includes]
        for f, o in zip(c_files, objs, strict=True)
    ]
    run_compiler(model, commands, jobs)
    run_compiler(model, [[*compile_cmd, "-shared", "-fPIC", "-o", str(out), *objs, *link]], 1)
