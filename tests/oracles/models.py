"""Test robots built from the shipped ones: random parameters, uncoupled chains, Craig tables.

Everything here works on robot-file dictionaries (the TOML tables) and plain NumPy, never on
dhdyn's kinematics, so that the robots it builds are independent descriptions.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

import dhdyn
from dhdyn.io.robot_file_read import model_from_dict

DATA = Path(__file__).resolve().parent.parent / "data"
MODELS = Path(dhdyn.__file__).resolve().parent / "models"


def robot_file(name: str) -> dict:
    """The TOML tables of a shipped model (by name) or of a file in tests/data (by file name)."""
    path = DATA / name if name.endswith(".toml") else MODELS / f"{name}.toml"
    with path.open("rb") as fh:
        return tomllib.load(fh)


def robot_from_dict(data: dict, **kwargs) -> dhdyn.Robot:
    return dhdyn.Robot(model_from_dict(data, **kwargs))


def random_inertia(rng: np.random.Generator, scale: float) -> list[float]:
    """(Ixx, Iyy, Izz, Ixy, Ixz, Iyz) of a physically valid tensor about the centre of mass.

    Principal moments y+z, x+z, x+y from positive second moments x, y, z satisfy the triangle
    inequality; a random rotation makes the products of inertia non-zero.
    """
    x, y, z = rng.uniform(0.1, 1.0, size=3) * scale
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = Q @ np.diag([y + z, x + z, x + y]) @ Q.T
    return [
        inertia[0, 0],
        inertia[1, 1],
        inertia[2, 2],
        inertia[0, 1],
        inertia[0, 2],
        inertia[1, 2],
    ]


def with_random_inertials(data: dict, rng) -> dict:
    """The same table with every row's mass, centre of mass and inertia random numbers (rows
    that declare ``body = false`` keep none)."""
    out = dict(data)
    rows = []
    for row in data["joints"]:
        row = dict(row)
        if row.get("body") is False:
            rows.append(row)
            continue
        row["mass"] = repr(float(rng.uniform(0.2, 3.0)))
        row["com"] = [repr(float(c)) for c in rng.uniform(-0.2, 0.2, size=3)]
        row["inertia"] = [repr(float(v)) for v in random_inertia(rng, 0.05)]
        rows.append(row)
    out["joints"] = rows
    return out


def random_davinci_constants(rng: np.random.Generator) -> dict[str, float]:
    """Random geometry e, b, sigma, gamma and random link parameters for ``davinci-xi``."""
    values = {
        "e": rng.uniform(0.05, 0.2),
        "b": rng.uniform(0.2, 0.45),
        "sigma": rng.uniform(0.05, 0.5),
        "gamma": rng.uniform(0.2, 1.0),
    }
    for i in range(1, 6):
        values[f"m{i}"] = rng.uniform(0.3, 3.0)
        for axis, c in zip("xyz", rng.uniform(-0.2, 0.2, size=3), strict=True):
            values[f"c{i}{axis}"] = c
        names = ("xx", "yy", "zz", "xy", "xz", "yz")
        for name, v in zip(names, random_inertia(rng, 0.01), strict=True):
            values[f"I{i}{name}"] = v
    return {k: float(v) for k, v in values.items()}


def uncoupled(data: dict) -> dict:
    """The same rows with every joint variable an independent coordinate ``u<i>``.

    Rows of a coupled model hold expressions of the coordinates in their variable field; here
    that field is replaced by the bare coordinate, so u = q_joint(q) gives the same chain.
    """
    out = {k: v for k, v in data.items() if k not in ("limits", "rcm", "equivalent_to")}
    out["name"] = data["name"] + "-uncoupled"
    rows, coords = [], []
    for i, row in enumerate(data["joints"], start=1):
        row = dict(row)
        field = {"revolute": "theta", "prismatic": "d"}.get(row.get("type", "revolute"))
        if field is not None:
            row[field] = f"u{i}"
            coords.append(f"u{i}")
        rows.append(row)
    out["joints"], out["coordinates"] = rows, coords
    return out


def _rot_x(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def modified_from_standard(robot: dhdyn.Robot) -> dict:
    """Craig's (modified) table of the same physical arm as a standard-DH chain.

    Standard frames multiply Rz(theta_i) Tz(d_i) [Tx(a_i) Rx(alpha_i)]; regrouping the bracket
    with the next row gives modified row i+1 = Rx(alpha_i) Tx(a_i) Rz(theta_i+1) Tz(d_i+1), and
    modified frame i = standard frame i (Tx(a_i) Rx(alpha_i))^-1. A last fixed row
    Rx(alpha_n) Tx(a_n) restores the standard tool frame. Each link's centre of mass and inertia
    move to the modified frame: c' = Rx(alpha) c + a x, I' = Rx(alpha) I Rx(alpha)^T.
    """
    model = robot.model
    assert model.is_chain and str(model.convention) == "standard"
    subs = model.constant_values
    coords = list(model.coordinates)
    rows = []
    prev_a, prev_alpha = 0.0, 0.0
    for joint in model.joints:
        a = float(joint.a.subs(subs))
        alpha = float(joint.alpha.subs(subs))
        Rx = _rot_x(alpha)
        com = Rx @ np.array([float(c.subs(subs)) for c in joint.com]) + np.array([a, 0.0, 0.0])
        inertia = Rx @ np.array(joint.inertia_matrix.subs(subs), dtype=float) @ Rx.T
        rows.append(
            {
                "name": joint.name,
                "type": str(joint.type),
                "d": str(joint.d.subs(subs)),
                "theta": str(joint.theta.subs(subs)),
                "a": repr(prev_a),
                "alpha": repr(prev_alpha),
                "mass": repr(float(joint.mass.subs(subs))),
                "com": [repr(float(c)) for c in com],
                "inertia": [
                    repr(float(v))
                    for v in (
                        inertia[0, 0],
                        inertia[1, 1],
                        inertia[2, 2],
                        inertia[0, 1],
                        inertia[0, 2],
                        inertia[1, 2],
                    )
                ],
            }
        )
        prev_a, prev_alpha = a, alpha
    rows.append(
        {
            "name": "tool",
            "type": "fixed",
            "d": "0",
            "theta": "0",
            "a": repr(prev_a),
            "alpha": repr(prev_alpha),
        }
    )
    return {
        "name": model.name + "-modified",
        "convention": "modified",
        "coordinates": coords,
        "gravity": list(model.gravity),
        "joints": rows,
    }


def with_random_drives(data: dict, rng: np.random.Generator, transmission: bool = True) -> dict:
    """The robot file ``data`` plus random drives on every actuator, a spring on the first
    coordinate and (with ``transmission``) a random, well-conditioned transmission A
    (q = A m) whose entries are constants of the file."""
    out = {k: v for k, v in data.items()}
    coords = list(data["coordinates"])
    n = len(coords)
    constants = dict(data.get("constants", {}))
    if transmission:
        A = np.eye(n) + 0.4 * rng.uniform(-1.0, 1.0, size=(n, n))
        actuators = [f"motor{i + 1}" for i in range(n)]
        rows = []
        for i in range(n):
            row = []
            for j in range(n):
                constants[f"A{i + 1}{j + 1}"] = float(A[i, j])
                row.append(f"A{i + 1}{j + 1}")
            rows.append(row)
        out["transmission"] = {"actuators": actuators, "coordinates_from_actuators": rows}
    else:
        actuators = coords
    drives = {}
    for k, name in enumerate(actuators, start=1):
        constants[f"Jm{k}"] = float(rng.uniform(0.01, 0.2))
        drives[name] = {
            "rotor_inertia": f"Jm{k}",
            "viscous": float(rng.uniform(0.0, 0.5)),
            "coulomb": float(rng.uniform(0.0, 0.5)),
            "offset": float(rng.uniform(-0.2, 0.2)),
        }
    out["constants"] = constants
    out["drives"] = drives
    out["springs"] = {coords[0]: {"stiffness": float(rng.uniform(0.5, 3.0)), "rest": 0.2}}
    return out


def moves_mass(robot, seed: int = 5) -> bool:
    """Whether every coordinate moves inertia, so B(q) is positive definite (at a random
    state): not so for the kinematics-only arms (kuka-lwr4, kuka-kr5, massless), the IRB 140
    (no published wrist data) and the UR5 (point masses: its last joint turns none). Their
    forward dynamics is undefined, a DhdynError (or the generated code's error code)."""
    rng = np.random.default_rng(seed)
    B = robot.mass_matrix(rng.uniform(-1, 1, robot.dof))
    return bool(np.linalg.eigvalsh(B).min() > 1e-12 * max(1.0, np.abs(B).max()))
