"""The identified robot file: the source file's tables with the identified numbers in place.

Every row's ``mass``, ``com`` and ``inertia`` become the numbers of the fit's standard
parameters (converted back to the centre of mass, :func:`dhdyn.model.inertial.
inertial_from_parameters`); constants and gravity are the values the robot was loaded with.
The writer handles the TOML subset robot files use (strings, numbers, booleans, arrays,
tables, arrays of tables); strings are written escaped, so no text of the source file can
change the structure of the written one.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from dhdyn.identification.structure import parameter_structure
from dhdyn.io.robot_file_read import model_from_dict
from dhdyn.model.inertial import inertial_from_parameters


def identified_robot_data(fit) -> dict:
    """The tables of the identified robot file.

    Raises
    ------
    ValueError
        For a robot not read from a file, or parameters that are no physical body.
    """
    robot = fit.source
    if not robot.model.path:
        raise ValueError(f"{robot.name} was not read from a file: no robot file to update")
    data = copy.deepcopy(tomllib.loads(Path(robot.model.path).read_text()))
    data["name"] = f"{robot.name}-identified"
    data["description"] = f"{data.get('description', robot.name)} (parameters identified by dhdyn)"
    runs = ", ".join(fit.runs) if fit.runs else "runs"
    data["source"] = (
        f"dhdyn identify, method {fit.method}, from {runs} ({fit.samples} samples); "
        f"kinematics and the rest from {robot.model.source}"
    )
    data["gravity"] = [float(g) for g in robot.gravity]
    if "constants" in data:
        data["constants"] = {k: float(v) for k, v in robot.constants.items()}
    structure = parameter_structure(robot)
    rows = {j.get("name"): j for j in data.get("joints", [])}
    for name, k in structure.bodies:
        pi = fit.parameters[k : k + 10]
        try:
            mass, com, inertia = inertial_from_parameters(pi)
        except ValueError as exc:
            raise ValueError(f"identified body {name}: {exc}") from None
        mass = float(mass)
        if mass < 0 or np.linalg.eigvalsh(_tensor(inertia)).min() < -1e-12 * max(1, mass):
            raise ValueError(
                f"identified body {name} is not physical (mass {mass:.4g} kg, inertia "
                f"{np.round(inertia, 6).tolist()}): use method 'consistent'"
            )
        row = rows.get(name)
        if row is None:
            raise ValueError(f"body {name} of the fit is no row of {robot.model.path}")
        row["mass"] = _clean(mass)
        row["com"] = [_clean(c) for c in com]
        row["inertia"] = [_clean(v) for v in inertia]
    in_bodies = {k + i for _, k in structure.bodies for i in range(10)}
    springs = {}
    for k, name in enumerate(structure.names):
        if k in in_bodies:
            continue
        owner, _, key = name.rpartition(".")
        value = _clean(fit.parameters[k])
        if key in DRIVE_KEYS and owner.startswith("friction."):
            data.setdefault("friction", {}).setdefault(owner.split(".", 1)[1], {})[key] = value
        elif key in DRIVE_KEYS:
            data.setdefault("drives", {}).setdefault(owner, {})[key] = value
        elif key in ("stiffness", "stiffness_rest"):
            springs.setdefault(owner, {})[key] = value
        else:
            raise ValueError(f"no robot-file key for the identified parameter {name}")
    for owner, values in springs.items():
        table = data.setdefault("springs", {}).setdefault(owner, {})
        stiffness = values.get("stiffness", 0.0)
        table["stiffness"] = stiffness
        moment = values.get("stiffness_rest", 0.0)
        if stiffness > 0:
            table["rest"] = _clean(moment / stiffness)
        elif moment != 0:
            raise ValueError(
                f"identified spring of {owner}: stiffness {stiffness:.4g} with a nonzero "
                f"stiffness * rest {moment:.4g} has no rest position"
            )
    return data


DRIVE_KEYS = ("rotor_inertia", "viscous", "coulomb", "offset")


def _tensor(i6):
    xx, yy, zz, xy, xz, yz = i6
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _clean(value: float) -> float:
    """A float rounded to 12 significant digits; -0.0 and tiny rounding become 0.0."""
    value = float(value)
    if value == 0 or abs(value) < 1e-15:
        return 0.0
    return float(f"{value:.12g}")


# --- a TOML writer for the subset robot files use -------------------------------------------
def _string(text: str) -> str:
    out = json.dumps(text, ensure_ascii=False)
    return out.replace("\x7f", "\\u007f")


def _key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key) and key.isascii():
        return key
    return _string(key)


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value} into a robot file")
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + "}"
    raise ValueError(f"cannot write a {type(value).__name__} into a robot file")


def _is_table_array(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dumps(data: dict) -> str:
    """TOML text of ``data``: plain keys first, then tables, then arrays of tables."""
    lines: list[str] = []

    def emit(table: dict, path: list[str]):
        plain = {
            k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)
        }
        for k, v in plain.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in table.items():
            if isinstance(v, dict):
                sub = path + [_key(k)]
                lines.append("")
                lines.append(f"[{'.'.join(sub)}]")
                emit(v, sub)
        for k, v in table.items():
            if _is_table_array(v):
                sub = path + [_key(k)]
                for item in v:
                    lines.append("")
                    lines.append(f"[[{'.'.join(sub)}]]")
                    emit(item, sub)

    emit(data, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def write_toml(data: dict, path) -> Path:
    """Write ``data`` as TOML, once it reads back to the same tables and loads as a robot."""
    path = Path(path)
    text = "# written by dhdyn identify\n" + dumps(data)
    if tomllib.loads(text) != data:
        raise RuntimeError("the identified robot file does not read back to the same tables")
    model_from_dict(tomllib.loads(text), source=str(path))
    path.write_text(text)
    return path
