"""Plausibility bounds of a consistent fit: :class:`Bounds` and the choice a fit makes of them.

Bounds come from the robot file's ``[identification.bounds]``, a ``--bounds`` TOML file, or a
mapping given to :func:`dhdyn.identify`; their keys are checked by
:func:`dhdyn.model.bounds.check_bounds`. :mod:`dhdyn.identification.fit` re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.identification.methods import method_named
from dhdyn.identification.structure import parameter_structure
from dhdyn.model.bounds import check_bounds
from dhdyn.text import terminal_text

# --- plausibility bounds ------------------------------------------------------------------
ROBOT_FILE_BOUNDS = "[identification.bounds]"


@dataclass(frozen=True)
class Bounds:
    """Plausibility bounds of a consistent fit (``bounds=`` of :func:`identify`, ``--bounds``,
    by default the robot file's ``[identification.bounds]``).

    Attributes
    ----------
    total_mass : float or None
        Upper bound on the sum of the bodies' masses (kg).
    bodies : dict of str to dict
        Per body (its row's name): ``mass`` = [lo, hi] (kg); ``com_min``, ``com_max`` (3 each,
        m, in the row's frame): a box for the centre of mass; ``ellipsoid_center``,
        ``ellipsoid_semi_axes`` (3 each, m, axis-aligned in the row's frame): an ellipsoid the
        body's mass lies in.
    source : str
        Where they were read: a bounds file, the robot file's table, or what was given.
    drives, friction : dict of str to dict
        Per actuator (``drives``) and per ``[friction.NAME]`` direction (``friction``):
        ``rotor_inertia``, ``viscous``, ``coulomb``, ``offset`` = [lo, hi], in the units of
        the robot file's ``[drives]``.
    """

    total_mass: float | None = None
    bodies: dict = field(default_factory=dict)
    source: str = "given to identify"
    drives: dict = field(default_factory=dict)
    friction: dict = field(default_factory=dict)

    @classmethod
    def from_data(cls, data, robot, source: str = "bounds") -> Bounds:
        """Checked bounds from a mapping (a ``--bounds`` TOML file's tables; the keys of
        :mod:`dhdyn.model.bounds`, checked as the robot file's table is)."""

        def error(message: str, key: str) -> ValueError:
            return ValueError(terminal_text(f"{source}: {key + ': ' if key else ''}{message}"))

        structure = parameter_structure(robot)
        names = [name for name, _ in structure.bodies]
        owners = [n.rsplit(".", 1)[0] for n in structure.names if n.endswith(".viscous")]
        frictions = [o.split(".", 1)[1] for o in owners if o.startswith("friction.")]
        actuators = [o for o in owners if not o.startswith("friction.")]
        checked = check_bounds(data, names, error, actuators, frictions)
        return cls.from_checked(checked, source)

    @classmethod
    def from_checked(cls, checked, source: str) -> Bounds:
        """From the result of :func:`dhdyn.model.bounds.check_bounds`."""
        return cls(
            checked["total_mass"],
            checked["bodies"],
            source,
            checked.get("drives", {}),
            checked.get("friction", {}),
        )

    @classmethod
    def of_robot(cls, robot) -> Bounds | None:
        """The robot file's ``[identification.bounds]``; None where it has none."""
        data = getattr(robot.model, "identification_bounds", None)
        if data is None:
            return None
        where = robot.model.path or robot.model.source or robot.name
        return cls.from_checked(data, f"{where} {ROBOT_FILE_BOUNDS}")

    @classmethod
    def load(cls, path, robot) -> Bounds:
        """Bounds from a TOML file (docs/identification.md, "Plausible fits: bounds")."""
        import tomllib

        shown = terminal_text(str(path))
        try:
            data = tomllib.loads(Path(path).read_text())
        except FileNotFoundError:
            raise ValueError(f"{shown}: no such bounds file") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{shown}: not valid TOML: {exc}") from None
        return cls.from_data(data, robot, shown)

    def as_dict(self) -> dict:
        """The bounds and their source, for the report (JSON-ready)."""
        return {
            "source": self.source,
            "total_mass": self.total_mass,
            "bodies": self.bodies,
            "drives": self.drives,
            "friction": self.friction,
        }

    def _drive_ranges(self, structure):
        """``(index in pi, name, lo, hi)`` for every drive range."""
        index = {n: k for k, n in enumerate(structure.names)}
        out = []
        for prefix, group in (("", self.drives), ("friction.", self.friction)):
            for owner, ranges in group.items():
                for key, (lo, hi) in ranges.items():
                    name = f"{prefix}{owner}.{key}"
                    out.append((index[name], name, lo, hi))
        return out

    def clip_drives(self, pi, structure) -> None:
        """Move the drive parameters of ``pi`` (in place) into their ranges: an interior-point
        solution meets them to the solver's tolerance only (1e-5 as 9.99999999e-06, say)."""
        for k, _, lo, hi in self._drive_ranges(structure):
            pi[k] = min(max(pi[k], lo), hi)

    def _ellipsoid_value(self, b, m, h, diag):
        """tr(J Q) for Q = [[-W, W c], [c^T W, 1 - c^T W c]], W = diag(1 / r^2) (Wensing, Kim
        and Slotine 2017): >= 0 iff the second moments fit inside the ellipsoid (c, r)."""
        c = np.array(b["ellipsoid_center"])
        w = 1.0 / np.array(b["ellipsoid_semi_axes"]) ** 2
        xx, yy, zz = diag
        half = (xx + yy + zz) / 2
        sigma = [half - xx, half - yy, half - zz]  # the diagonal of Sigma = tr(I)/2 E - I
        return (
            -sum(w[i] * sigma[i] for i in range(3))
            + 2 * sum(w[i] * c[i] * h[i] for i in range(3))
            + (1 - float(c @ (w * c))) * m
        )

    def constraints(self, x, structure) -> list:
        """The bounds as cvxpy constraints on the standard parameters ``x``."""
        import cvxpy as cp

        out, masses = [], []
        for name, k in structure.bodies:
            m, h = x[k], x[k + 1 : k + 4]
            masses.append(m)
            b = self.bodies.get(name, {})
            if "mass" in b:
                out += [m >= b["mass"][0], m <= b["mass"][1]]
            if "com_min" in b:
                out += [h >= m * np.array(b["com_min"]), h <= m * np.array(b["com_max"])]
            if "ellipsoid_center" in b:
                diag = (x[k + 4], x[k + 5], x[k + 6])
                out.append(self._ellipsoid_value(b, m, [h[i] for i in range(3)], diag) >= 0)
        if self.total_mass is not None and masses:
            out.append(cp.sum(cp.hstack(masses)) <= self.total_mass)
        for k, _, lo, hi in self._drive_ranges(structure):
            out += [x[k] >= lo, x[k] <= hi]
        return out

    def check(self, pi, structure, tol: float = 1e-6) -> list[str]:
        """The bounds ``pi`` breaks (beyond ``tol``), one line each."""
        bad, total = [], 0.0
        for name, k in structure.bodies:
            m, h = float(pi[k]), np.asarray(pi[k + 1 : k + 4], dtype=float)
            total += m
            b = self.bodies.get(name, {})
            if "mass" in b and not b["mass"][0] - tol <= m <= b["mass"][1] + tol:
                bad.append(f"{name}: mass {m:.4g} outside {b['mass']}")
            if "com_min" in b and m > tol:
                c = h / m
                lo, hi = np.array(b["com_min"]), np.array(b["com_max"])
                if np.any(c < lo - tol) or np.any(c > hi + tol):
                    bad.append(f"{name}: centre of mass {np.round(c, 4).tolist()} outside its box")
            if "ellipsoid_center" in b:
                value = self._ellipsoid_value(b, m, h, pi[k + 4 : k + 7])
                if value < -tol * max(1.0, m):
                    bad.append(f"{name}: mass outside its bounding ellipsoid ({value:.3g})")
        if self.total_mass is not None and total > self.total_mass + tol:
            bad.append(f"total mass {total:.4g} above {self.total_mass}")
        for k, name, lo, hi in self._drive_ranges(structure):
            v = float(pi[k])
            if not lo - tol * max(1.0, abs(lo)) <= v <= hi + tol * max(1.0, abs(hi)):
                bad.append(f"{name} {v:.4g} outside [{lo:g}, {hi:g}]")
        return bad


def resolve_bounds(robot, bounds, method: str) -> Bounds | None:
    """The bounds a fit uses: ``None`` -> the robot file's (for ``method="consistent"``; other
    methods take none); ``False`` -> none; a :class:`Bounds`, a mapping or a TOML file's path
    -> those, replacing the file's (only with ``method="consistent"``)."""
    if bounds is None:
        return Bounds.of_robot(robot) if method_named(method).consistent else None
    if bounds is False:
        return None
    if isinstance(bounds, bool):
        raise ValueError("bounds=True is not a choice: leave it out for the robot file's")
    if not isinstance(bounds, Bounds):
        if isinstance(bounds, (str, Path)):
            bounds = Bounds.load(bounds, robot)
        else:
            bounds = Bounds.from_data(dict(bounds), robot, "bounds given to identify")
    if not method_named(method).consistent:
        raise ValueError("bounds apply to method 'consistent' only")
    return bounds
