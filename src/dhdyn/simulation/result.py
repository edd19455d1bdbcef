"""The outcome of a simulation: sampled states, torques, poses, energies; saved as CSV or NPZ."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.text import terminal_text

# (field, per-coordinate?) in the order of the CSV columns
_SERIES = (
    ("q", True),
    ("qd", True),
    ("qdd", True),
    ("tau", True),
    ("q_ref", True),
    ("qd_ref", True),
    ("qdd_ref", True),
)
_SCALARS = ("kinetic", "potential", "work", "dissipated", "rcm_error")
_META = ("model", "controller", "status", "message", "method", "backend")


@dataclass
class SimulationResult:
    """Samples of a simulated run.

    Attributes
    ----------
    model, controller : str
        Names of the robot model and of the controller.
    coordinates : tuple of str
    t : ndarray, shape (T,)
        Seconds.
    q, qd, qdd, tau : ndarray, shape (T, dof)
        Coordinates, rates, accelerations and generalized forces (after saturation).
    tool : ndarray, shape (T, 4, 4)
        Pose of the last frame in frame 0.
    kinetic, potential : ndarray, shape (T,)
        Energies, J (potential zero at the base origin).
    work : ndarray, shape (T,)
        Work done by tau since t = 0, J (integrated with the state, not from the samples).
    dissipated : ndarray, shape (T,), or None
        Work done against friction since t = 0, J (robots with drives only; integrated with
        the state, with the simulation's smoothed Coulomb term).
    q_ref, qd_ref, qdd_ref : ndarray, shape (T, dof), or None
        The reference, where there is one.
    rcm_error : ndarray, shape (T,), or None
        Distance of the tool axis from the remote centre of motion, m (RCM robots only).
    status : str
        ``"success"``, ``"joint-limit"`` (stopped at a position limit) or ``"failed"``.
    message : str
    method, backend : str
    nfev : int
        Evaluations of the forward dynamics by the integrator.
    wall_time : float
        Seconds.
    limit_events : list of (float, str, str)
        ``(t, coordinate, "lower" | "upper")``: the first sample outside each position limit.
    """

    model: str
    controller: str
    coordinates: tuple
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    tool: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray
    dissipated: np.ndarray | None = None
    q_ref: np.ndarray | None = None
    qd_ref: np.ndarray | None = None
    qdd_ref: np.ndarray | None = None
    rcm_error: np.ndarray | None = None
    status: str = "success"
    message: str = ""
    method: str = ""
    backend: str = ""
    nfev: int = 0
    wall_time: float = 0.0
    limit_events: list = field(default_factory=list)

    def __repr__(self) -> str:
        span = f"t = {self.t[0]:g}..{self.t[-1]:g} s" if len(self.t) else "no samples"
        events = "".join(
            f", past the {side} limit of {c} from t = {t:.4g} s"
            for t, c, side in self.limit_events[:3]
        )
        if len(self.limit_events) > 3:
            events += f" (and {len(self.limit_events) - 3} more limits)"
        return terminal_text(
            f"<SimulationResult {self.model} / {self.controller}: {len(self.t)} samples, "
            f"{span}, {self.status}{events}>"
        )

    @property
    def dof(self) -> int:
        return len(self.coordinates)

    @property
    def energy(self) -> np.ndarray:
        """Total mechanical energy kinetic + potential, shape (T,), J."""
        return self.kinetic + self.potential

    @property
    def energy_balance_error(self) -> np.ndarray:
        """E(t) - E(0) - W(t) + D(t), shape (T,), J: zero for exact dynamics (D: friction)."""
        if not len(self.t):
            return np.zeros(0)
        lost = 0.0 if self.dissipated is None else self.dissipated
        return self.energy - self.energy[0] - self.work + lost

    @property
    def tracking_error(self) -> np.ndarray | None:
        """q_ref - q, shape (T, dof), or None without a reference."""
        return None if self.q_ref is None else self.q_ref - self.q

    # --- files ----------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the run to ``.npz`` (arrays) or ``.csv`` (one row per sample, named columns).

        Returns
        -------
        pathlib.Path
        """
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".npz":
            arrays = {
                name: getattr(self, name) for name, _ in _SERIES if getattr(self, name) is not None
            }
            arrays.update({n: getattr(self, n) for n in _SCALARS if getattr(self, n) is not None})
            np.savez(
                path, t=self.t, tool=self.tool, meta=np.array(json.dumps(self._meta())), **arrays
            )
        elif suffix == ".csv":
            names, columns = self._columns()
            header = "dhdyn simulation " + json.dumps(self._meta()) + "\n" + ",".join(names)
            data = np.column_stack(columns) if columns else np.zeros((0, 0))
            np.savetxt(path, data, delimiter=",", header=header, fmt="%.17g", comments="# ")
        else:
            raise ValueError(f"{path}: save as .csv or .npz, not {path.suffix or 'no suffix'!r}")
        return path

    def _meta(self) -> dict:
        meta = {name: getattr(self, name) for name in _META}
        meta.update(
            coordinates=list(self.coordinates),
            nfev=int(self.nfev),
            wall_time=float(self.wall_time),
            limit_events=[list(e) for e in self.limit_events],
        )
        return meta

    def _columns(self):
        names, columns = ["t"], [self.t]
        for name, _ in _SERIES:
            arr = getattr(self, name)
            if arr is None:
                continue
            for k, c in enumerate(self.coordinates):
                names.append(f"{name}_{c}")
                columns.append(arr[:, k])
        for name in _SCALARS:
            arr = getattr(self, name)
            if arr is not None:
                names.append(name)
                columns.append(arr)
        for i in range(3):
            for j in range(4):
                names.append(f"tool_{i}{j}")
                columns.append(self.tool[:, i, j])
        return names, columns

    @classmethod
    def load(cls, path) -> SimulationResult:
        """Read a run written by :meth:`save`."""
        path = Path(path)
        if path.suffix.lower() == ".npz":
            with np.load(path) as data:
                meta = json.loads(str(data["meta"]))
                arrays = {k: data[k] for k in data.files if k != "meta"}
        elif path.suffix.lower() == ".csv":
            meta, arrays = _read_csv(path)
        else:
            raise ValueError(f"{path}: expected a .csv or .npz written by SimulationResult.save")
        coordinates = tuple(meta.pop("coordinates"))
        meta["limit_events"] = [tuple(e) for e in meta["limit_events"]]
        return cls(coordinates=coordinates, **meta, **arrays)


def _read_csv(path: Path):
    with path.open() as fh:
        first = fh.readline()
        names = fh.readline()
    prefix = "# dhdyn simulation "
    if not first.startswith(prefix) or not names.startswith("# "):
        raise ValueError(f"{path}: not a CSV written by dhdyn (no '{prefix.strip()}' header)")
    meta = json.loads(first[len(prefix) :])
    names = names[2:].strip().split(",")
    data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2).reshape(-1, len(names))
    col = {n: data[:, i] for i, n in enumerate(names)}
    coords = meta["coordinates"]
    arrays = {"t": col["t"]}
    for name, _ in _SERIES:
        keys = [f"{name}_{c}" for c in coords]
        if all(k in col for k in keys):
            arrays[name] = np.column_stack([col[k] for k in keys]).reshape(-1, len(coords))
    for name in _SCALARS:
        if name in col:
            arrays[name] = col[name]
    tool = np.zeros((data.shape[0], 4, 4))
    tool[:, 3, 3] = 1.0
    for i in range(3):
        for j in range(4):
            tool[:, i, j] = col[f"tool_{i}{j}"]
    arrays["tool"] = tool
    return meta, arrays
