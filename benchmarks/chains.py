"""Seeded random-geometry serial chains: the worst case of the code generator.

Shipped arms have kind geometry (alpha = +-pi/2, many zero offsets) that folds away; a chain
with every DH entry, centre of mass and inertia entry a general number has nothing to fold.
``random_chain_toml(n, seed)`` writes such a chain of ``n`` revolute joints (standard DH,
numeric values in the joint fields, no named constants) as robot-file text.
"""

from __future__ import annotations

import numpy as np


def random_chain_toml(n: int, seed: int = 0) -> str:
    """Robot-file text of an ``n``-joint revolute chain with random geometry and inertia.

    Each link: a, d in [0.05, 0.4] m, alpha in [-pi, pi], mass in [0.5, 5] kg, centre of mass
    within 0.1 m of the origin, inertia about it that of a physical body (principal moments
    in [0.01, 0.015] kg m^2, random axes).
    """
    rng = np.random.default_rng(seed)
    coords = [f"q{i + 1}" for i in range(n)]
    lines = [
        f'name = "random-chain-{n}"',
        f'description = "Random-geometry {n}-joint revolute chain (seed {seed}), for benchmarks"',
        'convention = "standard"',
        f"coordinates = [{', '.join(repr(c).replace(chr(39), chr(34)) for c in coords)}]",
        "gravity = [0.0, 0.0, -9.81]",
        "",
    ]
    for i, coord in enumerate(coords):
        a, d = rng.uniform(0.05, 0.4, 2)
        alpha = rng.uniform(-np.pi, np.pi)
        mass = rng.uniform(0.5, 5.0)
        com = rng.uniform(-0.1, 0.1, 3)
        # principal moments within a factor 1.5 satisfy the triangle inequality
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        inertia = 0.01 * Q @ np.diag(rng.uniform(1.0, 1.5, 3)) @ Q.T
        ixx, iyy, izz = inertia[0, 0], inertia[1, 1], inertia[2, 2]
        ixy, ixz, iyz = inertia[0, 1], inertia[0, 2], inertia[1, 2]
        values = ", ".join(f'"{float(v)!r}"' for v in (ixx, iyy, izz, ixy, ixz, iyz))
        lines += [
            "[[joints]]",
            f'name = "joint{i + 1}"',
            'type = "revolute"',
            f'd = "{float(d)!r}"',
            f'theta = "{coord}"',
            f'a = "{float(a)!r}"',
            f'alpha = "{float(alpha)!r}"',
            f'mass = "{float(mass)!r}"',
            f"com = [{', '.join(repr(str(float(c))).replace(chr(39), chr(34)) for c in com)}]",
            f"inertia = [{values}]",
            "",
        ]
    for coord in coords:  # limits make the URDF export revolute (not continuous) joints
        lines += [f"[limits.{coord}]", "position = [-3.1, 3.1]", ""]
    return "\n".join(lines)


def random_chain(n: int, seed: int = 0, folder=None):
    """The chain loaded as a :class:`dhdyn.Robot` (written to ``folder`` or a temporary one)."""
    import tempfile
    from pathlib import Path

    import dhdyn

    folder = Path(folder) if folder is not None else Path(tempfile.mkdtemp(prefix="dhdyn-chain-"))
    path = folder / f"random-chain-{n}-{seed}.toml"
    path.write_text(random_chain_toml(n, seed))
    return dhdyn.load(str(path))
