"""Declared lazy imports: a module named at the top of the module that needs it, imported on
first use.

A dhdyn module imports what it uses at its top. Where that would slow ``import dhdyn`` (or the
first call of a robot method) for every user, because the module used is large or pulls in
SciPy, the C build or an optional dependency that only some functions need, it declares the
import at its top instead, with the reason::

    from dhdyn.lazy import lazy_module

    compiled = lazy_module("dhdyn.codegen.compiled")  # start-up: the C build and its cache

``compiled`` is then a stand-in (:class:`LazyModule`) that imports ``dhdyn.codegen.compiled``
on its first attribute access (``compiled.compile_robot(...)``) and from then on is the module
itself: the declaring module's global of that name is rebound to the imported module, so
later uses cost nothing. Declaring imports nothing (not even the parent packages), so a lazy
declaration leaves ``sys.modules`` as it was.

``tools/layers.py`` reads each ``lazy_module("...")`` call as an import of the module named
(flagged lazy), under the same rules as any import: the layers, the import cycles
(``tests/test_architecture.py``). The name must therefore be a literal, absolute dotted name of
a module (not a package attribute). See ARCHITECTURE.md, "Imports".

Thread safety: the first uses from several threads may each import the module, and the
import system's per-module locks make them all wait for the one import and get the same
module; storing it is a single assignment.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from types import ModuleType

__all__ = ["LazyModule", "lazy_module"]


class LazyModule:
    """Stands in for the module ``name`` until its first attribute access imports it.

    Made by :func:`lazy_module`; ``declarer`` is the name of the module that declared it and
    ``namespace`` that module's globals, in which every name bound to this stand-in is rebound
    to the module once imported. Its own attributes are named ``_lazy_*``, so that it hides
    none of the module's. Names of the form ``__x__`` (introspection: ``inspect``,
    ``doctest``, ``copy``) do not import it; once it is imported those it does not define
    itself (``__repr__``, ``__doc__``, ...) are the module's.
    """

    __slots__ = ("_lazy_name", "_lazy_declarer", "_lazy_namespace", "_lazy_module")

    def __init__(self, name: str, declarer: str, namespace: dict | None):
        self._lazy_name = name
        self._lazy_declarer = declarer
        self._lazy_namespace = namespace
        self._lazy_module: ModuleType | None = None

    def _lazy_load(self) -> ModuleType:
        module = self._lazy_module
        if module is not None:
            return module
        try:
            __import__(self._lazy_name)  # not importlib: `import dhdyn` does not load it
        except ImportError as exc:
            message = (
                f"{self._lazy_name} (imported lazily by {self._lazy_declarer}) could not be "
                f"imported: {exc}"
            )
            raise type(exc)(message, name=exc.name, path=exc.path) from exc
        module = self._lazy_module = sys.modules[self._lazy_name]
        namespace = self._lazy_namespace
        if namespace is not None:
            for key in [k for k, v in namespace.items() if v is self]:
                namespace[key] = module
        return module

    def __getattr__(self, attr: str):
        # only called for what the stand-in itself lacks: everything but its own slots
        if attr.startswith("__") and attr.endswith("__") and self._lazy_module is None:
            raise AttributeError(
                f"{attr} of the lazy module {self._lazy_name}: not imported yet (dunder names "
                f"do not import it)"
            )
        return getattr(self._lazy_load(), attr)

    def __setattr__(self, attr: str, value) -> None:
        if attr in LazyModule.__slots__:
            object.__setattr__(self, attr, value)
        else:
            setattr(self._lazy_load(), attr, value)

    def __dir__(self) -> list[str]:
        return dir(self._lazy_load())

    def __repr__(self) -> str:
        state = "imported" if self._lazy_module is not None else "not imported yet"
        return f"<lazy module {self._lazy_name!r} of {self._lazy_declarer}, {state}>"


def lazy_module(name: str) -> LazyModule:
    """Declare an import of the module ``name``, made on its first attribute access.

    Call it at the top of a module, bound to a global, with the reason in a comment
    (``# start-up: ...`` or ``# optional: ...``); see the module docstring.

    Parameters
    ----------
    name : str
        The module's absolute dotted name, as a literal string (``"dhdyn.codegen.compiled"``):
        ``tools/layers.py`` reads it to check the import against the layers.

    Returns
    -------
    LazyModule
        The stand-in; an :class:`ImportError` of the first use names ``name`` and the module
        that declared it.

    Examples
    --------
    >>> from dhdyn.lazy import lazy_module
    >>> textwrap = lazy_module("textwrap")  # an example: not a slow import
    >>> textwrap
    <lazy module 'textwrap' of ..., not imported yet>
    >>> textwrap.dedent("  x")
    'x'
    >>> textwrap  # the global is now the module itself
    <module 'textwrap' from '...'>
    """
    if not isinstance(name, str) or not name or name.startswith("."):
        raise ValueError(f"lazy_module takes an absolute dotted module name, got {name!r}")
    caller = sys._getframe(1).f_globals
    return LazyModule(name, caller.get("__name__", "?"), caller)
