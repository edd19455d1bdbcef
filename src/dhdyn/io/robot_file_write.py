"""Writing robot files: the one TOML writer of dhdyn.

Both robot files dhdyn writes go through it: the identified robot file
(:mod:`dhdyn.identification.robot_file` builds its tables) and the robot file of a URDF import
(:mod:`dhdyn.io.urdf_tables` builds its tables). It handles the TOML subset robot files use
(strings, numbers, booleans, arrays, tables, arrays of tables; a table inside a ``[[joints]]``
row, an ``origin``, is written inline). Every string and every key that is not a plain ASCII
word reaches the text through :func:`toml_string`, so no text of a source file or a URDF (a
name, a description) can change the structure of the written file; :func:`dumps` checks that
the text reads back to the very tables it was given.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from pathlib import Path

from dhdyn.io.robot_file_read import model_from_dict

COMMENT = "written by dhdyn"
"""The comment line :func:`write_toml` puts above the tables."""


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string: quotes, backslashes and every control character
    (line breaks included) escaped, so any name reads back as itself.

    Parameters
    ----------
    text : str

    Returns
    -------
    str
        The quoted TOML string.

    Raises
    ------
    ValueError
        For a lone surrogate (no Unicode character: no TOML string holds it).
    """
    out = []
    for ch in str(text):
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        elif 0xD800 <= ord(ch) <= 0xDFFF:
            raise ValueError(f"cannot write the lone surrogate U+{ord(ch):04X} into a robot file")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(key: str) -> str:
    """A bare key where TOML allows one (ASCII letters, digits, ``_``, ``-``), else quoted."""
    key = str(key)
    if key and key.isascii() and all(c.isalnum() or c in "_-" for c in key):
        return key
    return toml_string(key)


def _value(value) -> str:
    """One value on one line (tables inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value} into a robot file")
        return repr(float(value))
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }"
    raise ValueError(f"cannot write a {type(value).__name__} into a robot file")


def _is_table_array(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _emit(lines: list[str], table: dict, path: list[str], in_row: bool) -> None:
    """Plain keys first, then tables (``[a.b]``; inline inside a row of an array of tables),
    then arrays of tables (``[[a.b]]``). A table of tables alone gets no header of its own."""
    nested = [k for k, v in table.items() if isinstance(v, dict) and not in_row]
    arrays = [k for k, v in table.items() if _is_table_array(v)]
    for k, v in table.items():
        if k not in nested and k not in arrays:
            lines.append(f"{_key(k)} = {_value(v)}")
    for k in nested:
        sub, value = path + [_key(k)], table[k]
        if not value or any(not isinstance(v, dict) for v in value.values()):
            lines += ["", f"[{'.'.join(sub)}]"]
        _emit(lines, value, sub, False)
    for k in arrays:
        sub = path + [_key(k)]
        for item in table[k]:
            lines += ["", f"[[{'.'.join(sub)}]]"]
            _emit(lines, item, sub, True)


def dumps(data: dict) -> str:
    """The TOML text of a robot file's tables.

    Parameters
    ----------
    data : dict
        The tables, as :func:`tomllib.loads` gives them (str keys; str, int, float, bool,
        lists and dicts).

    Returns
    -------
    str

    Raises
    ------
    ValueError
        For a value TOML cannot hold (NaN, infinity, another type), or text that would not
        read back to ``data``.
    """
    lines: list[str] = []
    _emit(lines, data, [], False)
    text = "\n".join(lines).lstrip("\n") + "\n"
    if tomllib.loads(text) != data:
        raise ValueError("the robot file's text does not read back to the same tables")
    return text


def write_text(text: str, path) -> Path:
    """Write ``text`` to ``path`` through a temporary file beside it renamed over it: no
    partial file is ever left at ``path``.

    Returns
    -------
    Path
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path


def write_toml(data: dict, path, *, comment: str = COMMENT) -> Path:
    """Write a robot file's tables, only once the text reads back and loads as a robot.

    Parameters
    ----------
    data : dict
        The tables (see :func:`dumps`).
    path : str or Path
        The file to write.
    comment : str, optional
        One line put above the tables as a TOML comment.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        For a comment of more than one line, or tables :func:`dumps` cannot write.
    RobotFileError
        For tables that are no robot file (naming ``path``).
    """
    if any(ord(c) < 0x20 or ord(c) == 0x7F for c in comment):
        raise ValueError(f"the comment must be one line of text, not {comment!r}")
    text = (f"# {comment}\n" if comment else "") + dumps(data)
    model_from_dict(tomllib.loads(text), source=str(path))
    return write_text(text, path)
