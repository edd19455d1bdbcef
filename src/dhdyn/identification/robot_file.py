"""The identified robot file: the source file's tables with the identified numbers in place.

Every row's ``mass``, ``com`` and ``inertia`` become the numbers of the fit's standard
parameters (converted back to the centre of mass, :func:`dhdyn.model.inertial.
inertial_from_parameters`); constants and gravity are the values the robot was loaded with.
The tables are written by dhdyn's one robot-file writer, :func:`dhdyn.io.robot_file_write.
write_toml` (every string escaped, so no text of the source file can change the structure of
the written one).
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np

from dhdyn.identification.structure import parameter_structure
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
