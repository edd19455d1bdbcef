"""A large generated C file as several translation units, for a build in parallel.

gcc compiles one translation unit on one core, and the C of a long chain is one file of
megabytes (3.1 MB for a random 24-joint chain, most of it the static parts of the Coriolis
matrix, :data:`dhdyn.codegen.c.PART_STATEMENTS`). :func:`split_source` cuts such a file at its
top-level functions into ``units`` files of about equal size, each with the file's preamble
(the includes and macros); the build (:func:`dhdyn.codegen.compiled.build_extension`) compiles
them at once and links the objects. The generated file itself is not changed: the split is
made from its text, and a text whose layout it does not recognise is compiled whole.

The big static functions (the parts, the block kernels) are given external linkage and a
prototype in every unit, so that a unit may call one defined in another; the small static
helpers (``PREFIX_sincos``, ``PREFIX_solve``) are copied, still static, into every unit that
calls them, where the compiler can inline them as before.
"""

from __future__ import annotations

import re

SPLIT_BYTES = 400_000
"""Sources shorter than this are compiled whole: the build of every shipped arm stays one
command (it takes seconds), and splitting only pays where gcc runs for tens of seconds."""

HELPER_BYTES = 20_000
"""A static function shorter than this, not a part, is a helper copied where it is called."""

_DEFINITION = re.compile(r"(static )?(void|int) ([A-Za-z_]\w*)\((.*)\)")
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
    prototypes = [line + ";" for static, _, line, _ in placed if static]
    bodies = [
        body.replace(line, line.removeprefix("static "), 1) if static else body
        for static, _, line, body in placed
    ]
    target = sum(len(b) for b in bodies) / units
    groups: list[list[str]] = [[]]
    size = 0.0
    for body in bodies:
        if size >= target and len(groups) < units:
            groups.append([])
            size = 0.0
        groups[-1].append(body)
        size += len(body)
    head = "\n".join(preamble) + "\n" + "\n".join(p.removeprefix("static ") for p in prototypes)
    out = []
    for group in groups:
        own = "".join(group)
        needed = _helpers_needed(own, helpers)
        out.append(head + "\n\n" + "".join(body for name, body in helpers if name in needed) + own)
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
