"""URDF import: the robot file's tables of the rows the DH construction made.

Numbers are kept as floats (the writer gives the shortest float text, ``repr``), except that
values within 1e-15 of 0 or of a multiple k pi / 12 become exact (``0``, ``"pi/2"``): the
trigonometry of the construction leaves rounding noise there. The text is written by dhdyn's
one robot-file writer (:func:`dhdyn.io.robot_file_write.dumps`), through which every name
reaches the file as an escaped TOML string, so any name reads back as itself. The
construction is :mod:`dhdyn.io.urdf_import`.
"""

from __future__ import annotations

import math

import numpy as np

from dhdyn.model.robot_model import JointType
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


def _vec(values, kind: str = "length") -> list:
    return [_num(v, kind) for v in values]


def _scaled(values) -> list[float]:
    """A vector or tensor's entries, those below 1e-15 of its largest written as 0 (rotation
    noise, relative to the quantity's own size)."""
    values = [float(v) for v in values]
    scale = max((abs(v) for v in values), default=0.0)
    return [0.0 if abs(v) <= _EXACT * scale else v for v in values]


def _rpy(R) -> tuple[float, float, float]:
    return rpy_from_matrix(R)


def _transform(T) -> dict:
    return {"xyz": _vec(T[:3, 3]), "rpy": _vec(_rpy(T[:3, :3]), "angle")}


def _plus(variable: str, value, kind: str) -> str:
    value = _num(value, kind)
    if not value:
        return variable
    if isinstance(value, str):
        return f"{variable} - {value[1:]}" if value.startswith("-") else f"{variable} + {value}"
    return f"{variable} - {-value!r}" if value < 0 else f"{variable} + {value!r}"


def robot_file_tables(name, source, base, tool, rows, coordinates, limits) -> dict:
    """The robot file's tables (for :func:`dhdyn.io.robot_file_write.dumps`): ``rows`` are the
    construction's rows (name, type, parent, ``origin`` or ``dh`` and ``variable``, mass, com,
    inertia), ``base`` and ``tool`` 4x4 or None, ``limits`` by coordinate."""
    data = {
        "name": str(name),
        "description": f"imported from the URDF {source}",
        "source": f"URDF {source} (dhdyn import-urdf)",
        "convention": "modified",
        "coordinates": [str(c) for c in coordinates],
        "gravity": [0.0, 0.0, -9.81],
    }
    for key, T in (("base", base), ("tool", tool)):
        if T is not None and not np.allclose(T, np.eye(4), rtol=0, atol=_EXACT):
            data[key] = _transform(T)
    if limits:
        data["limits"] = {  # the URDF's own numbers, as they are
            str(coord): {
                k: _vec(v, "exact") if isinstance(v, list) else float(v) for k, v in lim.items()
            }
            for coord, lim in limits.items()
        }
    data["joints"] = [_row(row) for row in rows]
    return data


def _row(row) -> dict:
    out = {"name": str(row.name), "type": str(row.type), "parent": str(row.parent)}
    if row.origin is not None:
        out["origin"] = _transform(row.origin)
    else:
        dh = row.dh
        variable = f"({row.variable})" if "*" in row.variable else row.variable
        out["alpha"] = _num(dh["alpha"], "angle")
        out["a"] = _num(dh["a"])
        if JointType(row.type).kind.variable == "theta":
            out["theta"] = _plus(variable, dh["theta"], "angle")
            out["d"] = _num(dh["d"])
        else:
            out["theta"] = _num(dh["theta"], "angle")
            out["d"] = _plus(variable, dh["d"], "length")
    if row.mass or np.any(row.inertia):
        I = row.inertia
        out["mass"] = float(row.mass)
        out["com"] = _scaled(row.com)
        out["inertia"] = _scaled([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])
    return out
