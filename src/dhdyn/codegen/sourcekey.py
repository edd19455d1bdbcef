"""Which dhdyn files a compiled build comes from: found from the imports, not listed by hand.

The cache key of a build (:mod:`dhdyn.codegen.compiled`) hashes the source of every dhdyn
module the build's code can import, so that changing or moving any of them never reuses a stale
build. The set is read from the code itself: starting at :data:`ROOTS`, every ``import`` and
``from ... import`` of a dhdyn module, at module level or inside a function, and every lazy
declaration (``lazy_module("dhdyn.x")``, :mod:`dhdyn.lazy`) is followed
(read from the text of the statements; ``tests/codegen/test_sourcekey.py`` checks that
every dhdyn module a build loads is in it).
Parent packages are included with their module-level imports (what importing a submodule runs,
which a lazy declaration does not import);
template folders beside an included module (``templates/``, ``compiled_templates/``) are
included whole.
"""

from __future__ import annotations

import hashlib
import os
import re
from functools import cache
from pathlib import Path

PACKAGE = "dhdyn"
PACKAGE_DIR = Path(__file__).resolve().parents[1]

ROOTS = ("dhdyn.codegen.compiled", "dhdyn.codegen.scalar")
"""Where a build starts: the compiled toolchain and the straight-line Python (which the
background build finds by name). The language backends, which :func:`dhdyn.codegen.languages`
discovers by importing every subpackage of ``codegen/``, are added by :func:`roots`."""


def roots() -> tuple[str, ...]:
    """:data:`ROOTS` and every subpackage of ``dhdyn/codegen`` (the languages, found by folder
    as :func:`dhdyn.codegen.languages` finds them)."""
    folder = PACKAGE_DIR / "codegen"
    found = sorted(p.name for p in folder.iterdir() if (p / "__init__.py").is_file())
    return ROOTS + tuple(f"dhdyn.codegen.{name}" for name in found)


@cache
def _python_files() -> frozenset[str]:
    """Every ``.py`` file of the package, as a path relative to it (one walk, not a stat per
    name: this runs on the first call of a process)."""
    found = set()
    for folder, dirs, files in os.walk(PACKAGE_DIR):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        rel = os.path.relpath(folder, PACKAGE_DIR)
        for name in files:
            if name.endswith(".py"):
                found.add(name if rel == "." else f"{rel}/{name}".replace(os.sep, "/"))
    return frozenset(found)


@cache
def module_file(name: str) -> Path | None:
    """The file of dhdyn module ``name`` (a package's ``__init__.py``), or None."""
    parts = name.split(".")[1:]
    files = _python_files()
    for rel in ("/".join(parts) + ".py", "/".join([*parts, "__init__.py"])):
        if rel in files:
            return PACKAGE_DIR / rel
    return None


_IMPORT = re.compile(r"^([ \t]*)import[ \t]+([\w., \t]+)", re.M)
_FROM = re.compile(r"^([ \t]*)from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]+)", re.M)
_LAZY = re.compile(r"lazy_module\([ \t]*[\"']([\w.]+)[\"']")


def _names(text: str) -> list[str]:
    text = re.sub(r"#[^\n]*", "", text).strip("()")
    return [part.split(" as ")[0].strip() for part in text.split(",") if part.strip()]


def _imports(name: str, path: Path, module_level_only: bool) -> set[str]:
    """The dhdyn modules ``path`` (module ``name``) imports: every ``import`` and ``from ...
    import`` statement, indented ones (inside functions) too unless ``module_level_only``, and
    unless ``module_level_only`` every lazy declaration (imported on use, not by importing it).

    Read with regular expressions rather than :mod:`ast` (a tenth of the time, and this runs on
    the first call of a process): a match inside a string only adds a module to the key."""
    text = path.read_text(encoding="utf-8")
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for indent, names in _IMPORT.findall(text):
        if not (module_level_only and indent):
            found.update(_names(names))
    for indent, module, names in _FROM.findall(text):
        if module_level_only and indent:
            continue
        level = len(module) - len(module.lstrip("."))
        if level:
            base = package.split(".")
            base = base[: len(base) - level + 1]
            target = ".".join(base + ([module[level:]] if module[level:] else []))
        else:
            target = module
        found.add(target)
        found.update(f"{target}.{n}" for n in _names(names))
    if not module_level_only:
        found.update(_LAZY.findall(text))
    return {m for m in found if (m == PACKAGE or m.startswith(PACKAGE + ".")) and module_file(m)}


@cache
def key_modules() -> tuple[str, ...]:
    """Every dhdyn module a build's code can import, sorted."""
    seen: set[str] = set()
    todo = [(name, False) for name in roots()]
    while todo:
        name, parent_only = todo.pop()
        if name in seen and not parent_only:
            continue
        path = module_file(name)
        if path is None:
            continue
        first = name not in seen
        seen.add(name)
        if first or not parent_only:
            todo.extend((m, False) for m in _imports(name, path, module_level_only=parent_only))
        parents = name.split(".")
        for k in range(1, len(parents)):
            parent = ".".join(parents[:k])
            if parent not in seen:
                todo.append((parent, True))
    return tuple(sorted(seen))


@cache
def key_files() -> tuple[Path, ...]:
    """The files hashed into the cache key: the modules and their template folders."""
    files = {module_file(name) for name in key_modules()}
    for path in list(files):
        for folder in path.parent.iterdir():
            if folder.is_dir() and folder.name.endswith("templates"):
                files.update(p for p in folder.rglob("*") if p.is_file() and
                             "__pycache__" not in p.parts)  # fmt: skip
    return tuple(sorted(files))


@cache
def source_hash() -> str:
    """SHA-256 of the path and bytes of every file of :func:`key_files`."""
    digest = hashlib.sha256()
    for path in key_files():
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()
