"""What a code-generation language implements: :class:`Backend`, its hooks and its naming.

A language is a subpackage of :mod:`dhdyn.codegen` (``c/``, ``python/``, ``matlab/``) whose
``BACKEND`` is an instance of a subclass of :class:`Backend`. The subclass says what the
language is called and which files it writes, how each input of a generated function is named
in it (an entry of a state array, a constant, a gravity component, a derived constant), which
constant fields it must rename, how free text from a robot file becomes a comment or a string
literal of the language, how a number prints, and it renders a collected model. Everything
else is shared here: the table of names a printer uses (:meth:`Backend.names`), the fields of
the parameters and their collisions (:meth:`Backend.fields`), :meth:`Backend.generate`.

Field names common to every language (the constants' names, reserved words of any language
renamed, :data:`~dhdyn.codegen.common.RESERVED_WORDS`) are
:func:`dhdyn.codegen.common.field_names`: a parameter is called the same in every file.
``src/dhdyn/codegen/README.md`` gives the steps of adding a language.
"""

from __future__ import annotations

from collections.abc import Mapping

import sympy as sp

from dhdyn.codegen.common import (
    RESERVED_WORDS,
    CodegenModel,
    GeneratedFunction,
    collect,
    derived_index,
)


class Backend:
    """A language of the generated code. Subclasses set the attributes (the patterns of
    names are ``str.format`` patterns) and the hooks they change; :meth:`render` is theirs
    alone.

    Attributes
    ----------
    language : str
        Its name, the name of its folder under ``dhdyn/codegen`` (``dhdyn codegen --lang``).
    suffixes : tuple of str
        The endings of the files it writes (``(".h", ".c")``); :func:`dhdyn.codegen.generate`
        refuses a file with any other.
    """

    language: str = ""
    suffixes: tuple[str, ...] = ()
    argument_pattern: str = ""
    """Entry ``index`` (from 0; ``number`` from 1) of the state array ``name``: ``{name}[{index}]``
    gives ``q[0]``."""
    constant_pattern: str = ""
    """The constant whose parameter field is ``field``: ``p->{field}``."""
    gravity_pattern: str = ""
    """Gravity component ``index`` (``number``) of the parameters: ``p->gravity[{index}]``."""
    derived_pattern: str | None = None
    """Where derived constant ``index`` is read (``p->derived[{index}]``), or None where each
    function computes those it reads as its first temporaries (under their own names)."""

    # --- hooks -------------------------------------------------------------------------------
    def argument(self, name: str, index: int) -> str:
        """Entry ``index`` (from 0) of the state array ``name`` (``q[0]``, ``q_0``, ``q(1)``)."""
        return self.argument_pattern.format(name=name, index=index, number=index + 1)

    def constant(self, field: str) -> str:
        """The constant whose parameter field is ``field`` (``p->m1``, ``p.m1``)."""
        return self.constant_pattern.format(field=field)

    def gravity(self, index: int) -> str:
        """Gravity component ``index`` (from 0) of the parameters."""
        return self.gravity_pattern.format(index=index, number=index + 1)

    def derived(self, symbol: sp.Symbol) -> str | None:
        """Where the derived constant ``symbol`` (``dk_``) is read, or None (see
        :attr:`derived_pattern`)."""
        if self.derived_pattern is None:
            return None
        return self.derived_pattern.format(index=derived_index(symbol))

    @property
    def reserved(self) -> frozenset[str]:
        """The language's reserved words: its entry of
        :data:`~dhdyn.codegen.common.RESERVED_WORDS`, which every language's field names avoid
        (a parameter is called the same in every file)."""
        return RESERVED_WORDS.get(self.language, frozenset())

    def renames_field(self, field: str) -> bool:
        """Whether a constant field called ``field`` gets a trailing ``_`` in this language:
        a reserved word (which :func:`~dhdyn.codegen.common.field_names` renamed already),
        and in C a name a header may define as a macro."""
        return field in self.reserved

    def function_name(self, prefix: str, name: str) -> str:
        """The identifier of generated function ``name`` of the model ``prefix``."""
        return f"{prefix}_{name}"

    def comment(self, text: str) -> str:
        """Free text (a model name, a file name) safe inside a comment of the language."""
        raise NotImplementedError

    def string(self, text: str) -> str:
        """Free text as a string literal of the language, quotes included."""
        raise NotImplementedError

    def literal(self, value: float) -> str:
        """A float that reads back to the same value (``repr``: 17 digits when needed)."""
        return repr(float(value))

    def render(self, cmodel: CodegenModel) -> dict[str, str]:
        """File name -> text for a collected model."""
        raise NotImplementedError

    # --- shared --------------------------------------------------------------------------------
    def fields(self, field_names: Mapping[str, str]) -> dict[str, str]:
        """Constant name -> its parameter field in this language: the common field name, with
        a trailing ``_`` where :meth:`renames_field` says so.

        Raises
        ------
        ValueError
            When two constants would get the same field.
        """
        out: dict[str, str] = {}
        taken: dict[str, str] = {}
        for const, name in field_names.items():
            field = name + "_" if self.renames_field(name) else name
            if field in taken:
                raise ValueError(
                    f"constants '{taken[field]}' and '{const}' would both be called '{field}' "
                    f"in generated {self.title}; rename one of them"
                )
            taken[field] = const
            out[const] = field
        return out

    @property
    def title(self) -> str:
        """The language's name in messages (``C``, ``Python``, ``MATLAB``)."""
        return self.language

    def names(self, cmodel: CodegenModel, function: GeneratedFunction | None) -> dict:
        """sympy symbol -> how the printer writes it in ``function`` (None: the parameters'
        derived constants alone): its arguments' entries, the constants, gravity and, where
        :meth:`derived` names them, the derived constants. Temporaries print as themselves."""
        names = {}
        for arg in function.arguments if function is not None else ():
            for i, s in enumerate(arg.symbols):
                names[s] = self.argument(arg.name, i)
        fields = self.fields(cmodel.field_names)
        for const, sym in cmodel.constant_symbols.items():
            names[sym] = self.constant(fields[const])
        for k, sym in enumerate(cmodel.gravity_symbols):
            names[sym] = self.gravity(k)
        for sym, _ in cmodel.derived:
            where = self.derived(sym)
            if where is not None:
                names[sym] = where
        return names

    def generate(self, robot, constants: str = "symbolic") -> dict[str, str]:
        """The files of ``robot`` with the standard functions: file name -> text."""
        return self.render(collect(robot, constants=constants))
