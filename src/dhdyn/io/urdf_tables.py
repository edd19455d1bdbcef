"""URDF import, writing: the robot file (TOML text) of the rows the DH construction made.

Numbers are written as the shortest float text (``repr``), except that values within 1e-15 of
0 or of a multiple k pi / 12 are written exactly (``0``, ``"pi/2"``): the trigonometry of the
construction leaves rounding noise there. Every name reaches the file as a TOML string
(:func:`toml_string`), so any name reads back as itself. The construction is
:mod:`dhdyn.io.urdf_import`.
"""

from __future__ import annotations

import math

import numpy as np

from dhdyn.model.transforms import rpy_from_matrix

_EXACT = 1e-15
_PI_TOLERANCE = 1e-15
"""Relative distance within which a computed angle is written as a multiple of pi/12."""
_PI_MAX = 48
"""Multiples of pi/12 tried: angles up to 4 pi (the construction's lie within +-pi)."""


def _num(v: float, kind: str = "length"):
    """A TOML value of a number the construction computed.

    ``kind``: ``"angle"`` (rotation noise of +-1e-15 around 0 written as 0; within a relative
    :data:`_PI_TOLERANCE` of k pi / 12, ``|k| <=`` :data:`_PI_MAX`, written as the exact
    expression ``"pi/2"``); ``"length"`` (within 1e-15 of 0 written as 0); ``"exact"`` (a number
    read from the URDF, written as it is).
    """
    v = float(v)
    if kind == "exact":
        return v
    if abs(v) < _EXACT:
        return 0.0
    if kind == "angle":
        k = round(v / (math.pi / 12))
        if k and abs(k) <= _PI_MAX and abs(v - k * math.pi / 12) <= _PI_TOLERANCE * abs(v):
            from fractions import Fraction

            f = Fraction(k, 12)
            num = "" if abs(f.numerator) == 1 else f"{abs(f.numerator)}*"
            sign = "-" if f < 0 else ""
            den = "" if f.denominator == 1 else f"/{f.denominator}"
            return f"{sign}{num}pi{den}"
    return v


def _value(v, kind: str = "length") -> str:
    v = _num(v, kind)
    return f'"{v}"' if isinstance(v, str) else repr(v)


def _vec(values, kind: str = "length") -> str:
    return "[" + ", ".join(_value(v, kind) for v in values) + "]"


def _scaled(values) -> str:
    """A vector or tensor's entries, those below 1e-15 of its largest written as 0 (rotation
    noise, relative to the quantity's own size)."""
    values = [float(v) for v in values]
    scale = max((abs(v) for v in values), default=0.0)
    return "[" + ", ".join(repr(0.0 if abs(v) <= _EXACT * scale else v) for v in values) + "]"


def _rpy(R) -> tuple[float, float, float]:
    return rpy_from_matrix(R)


def _transform_text(T) -> str:
    return f"{{ xyz = {_vec(T[:3, 3])}, rpy = {_vec(_rpy(T[:3, :3]), 'angle')} }}"


def _plus(variable: str, value, kind: str) -> str:
    value = _num(value, kind)
    if not value:
        return variable
    if isinstance(value, str):
        return f"{variable} - {value[1:]}" if value.startswith("-") else f"{variable} + {value}"
    return f"{variable} - {-value!r}" if value < 0 else f"{variable} + {value!r}"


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
    """
    out = []
    for ch in str(text):
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def robot_file_toml(name, source, base, tool, rows, coordinates, limits) -> str:
    """The robot file as TOML text: ``rows`` are the construction's rows (name, type, parent,
    ``origin`` or ``dh`` and ``variable``, mass, com, inertia), ``base`` and ``tool`` 4x4 or
    None, ``limits`` by coordinate."""
    q = toml_string
    lines = [
        f"name = {q(name)}",
        f"description = {q('imported from the URDF ' + source)}",
        f"source = {q('URDF ' + source + ' (dhdyn import-urdf)')}",
        'convention = "modified"',
        f"coordinates = [{', '.join(q(c) for c in coordinates)}]",
        "gravity = [0.0, 0.0, -9.81]",
        "",
    ]
    for key, T in (("base", base), ("tool", tool)):
        if T is not None and not np.allclose(T, np.eye(4), rtol=0, atol=_EXACT):
            lines += [
                f"[{key}]",
                f"xyz = {_vec(T[:3, 3])}",
                f"rpy = {_vec(_rpy(T[:3, :3]), 'angle')}",
                "",
            ]
    for coord, lim in limits.items():
        lines.append(f"[limits.{coord}]")
        for k, v in lim.items():  # the URDF's own numbers, as they are
            lines.append(f"{k} = {_vec(v, 'exact') if isinstance(v, list) else repr(float(v))}")
        lines.append("")
    for row in rows:
        lines += [
            "[[joints]]",
            f"name = {q(row.name)}",
            f'type = "{row.type}"',
            f"parent = {q(row.parent)}",
        ]
        if row.origin is not None:
            lines.append(f"origin = {_transform_text(row.origin)}")
        else:
            dh = row.dh
            variable = f"({row.variable})" if "*" in row.variable else row.variable
            lines += [f"alpha = {_value(dh['alpha'], 'angle')}", f"a = {_value(dh['a'])}"]
            if row.type == "revolute":
                theta = _plus(variable, dh["theta"], "angle")
                lines += [f"theta = {q(theta)}", f"d = {_value(dh['d'])}"]
            else:
                d = _plus(variable, dh["d"], "length")
                lines += [f"theta = {_value(dh['theta'], 'angle')}", f"d = {q(d)}"]
        if row.mass or np.any(row.inertia):
            I = row.inertia
            lines += [
                f"mass = {float(row.mass)!r}",
                f"com = {_scaled(row.com)}",
                f"inertia = {_scaled([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}",
            ]
        lines.append("")
    return "\n".join(lines)
