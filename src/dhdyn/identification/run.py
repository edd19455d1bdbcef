"""A measured run of a robot (:class:`Run`) and writing one to NPZ or CSV (:func:`save_run`).

Reading runs is :mod:`dhdyn.identification.loading`; filtering, differentiating and stacking
them for a fit is :mod:`dhdyn.identification.data`, which re-exports :class:`Run`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Run:
    """One run of a robot: samples of positions, rates, accelerations and torques.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Seconds, increasing.
    q, tau : ndarray, shape (T, dof)
    qd, qdd : ndarray, shape (T, dof), or None
        None where the run gives none (see :func:`dhdyn.identification.data.prepare`).
    name : str
        Where it came from (a file name).
    efforts : tuple of str, or None
        The names of the effort columns as logged (coordinates or actuators), in the order of
        ``effort_rows``; None: the coordinates themselves (an NPZ, a simulation).
    effort_rows : ndarray, shape (dof, dof), or None
        M with ``tau @ M.T`` the logged efforts (M tau = the effort columns; actuator efforts
        are A^T tau); None: the identity. A lag (:mod:`dhdyn.identification.lag`) shifts
        these columns.
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None
    name: str = "run"
    efforts: tuple | None = None
    effort_rows: np.ndarray | None = None

    def __post_init__(self):
        for key in ("t", "q", "tau", "qd", "qdd"):
            if np.iscomplexobj(getattr(self, key)):
                raise ValueError(f"{self.name}: {key} is complex; a run holds real numbers")
        t = np.asarray(self.t, dtype=float).reshape(-1)
        object.__setattr__(self, "t", t)
        for key in ("q", "tau", "qd", "qdd"):
            value = getattr(self, key)
            if value is None:
                continue
            arr = np.asarray(value, dtype=float)
            if arr.ndim == 1:
                arr = arr[:, None]
            if arr.ndim != 2 or arr.shape[0] != t.shape[0]:
                raise ValueError(
                    f"{self.name}: {key} must have shape ({t.shape[0]}, dof), got {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                bad = np.argwhere(~np.isfinite(arr))
                k, j = (int(v) for v in bad[0])
                raise ValueError(f"{self.name}: {key}[{k}, {j}] (sample {k}) is NaN or inf")
            object.__setattr__(self, key, arr)
        dofs = {
            getattr(self, k).shape[1]
            for k in ("q", "tau", "qd", "qdd")
            if getattr(self, k) is not None
        }
        if len(dofs) != 1:
            raise ValueError(f"{self.name}: q, tau, qd, qdd have different numbers of columns")
        dof = dofs.pop()
        if self.efforts is not None:
            object.__setattr__(self, "efforts", tuple(str(n) for n in self.efforts))
            if len(self.efforts) != dof or len(set(self.efforts)) != dof:
                raise ValueError(f"{self.name}: efforts must name {dof} distinct columns")
        if self.effort_rows is not None:
            rows = np.asarray(self.effort_rows, dtype=float)
            if rows.shape != (dof, dof) or not np.all(np.isfinite(rows)):
                raise ValueError(f"{self.name}: effort_rows must be a finite ({dof}, {dof}) array")
            object.__setattr__(self, "effort_rows", rows)
        if t.shape[0] < 2:
            raise ValueError(f"{self.name}: {t.shape[0]} sample(s); a run needs at least 2")
        if not np.all(np.isfinite(t)):
            k = int(np.flatnonzero(~np.isfinite(t))[0])
            raise ValueError(f"{self.name}: t[{k}] is NaN or inf")
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0]) + 1
            raise ValueError(
                f"{self.name}: t[{k}] ({t[k]:.9g}) "
                + ("repeats" if t[k] == t[k - 1] else "is before")
                + f" t[{k - 1}] ({t[k - 1]:.9g}); times must increase"
            )

    @property
    def dof(self) -> int:
        return self.q.shape[1]

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def rate(self) -> float:
        """Mean sample rate, Hz."""
        return (len(self.t) - 1) / (self.t[-1] - self.t[0])

    def save(self, path, coordinates) -> Path:
        """Write the run as NPZ or CSV (columns t, q_c, qd_c, qdd_c, tau_c per coordinate c)."""
        return save_run(path, self, coordinates)


def save_run(path, run: Run, coordinates, fields=("q", "qd", "qdd", "tau")) -> Path:
    """Write ``run`` as ``.npz`` or ``.csv``, naming the columns after ``coordinates``."""
    path = Path(path)
    fields = [(k, getattr(run, k)) for k in fields if getattr(run, k) is not None]
    if path.suffix.lower() == ".npz":
        np.savez(path, t=run.t, **dict(fields))
    elif path.suffix.lower() == ".csv":
        names = ["t"] + [f"{k}_{c}" for k, _ in fields for c in coordinates]
        data = np.column_stack([run.t] + [a for _, a in fields])
        np.savetxt(path, data, delimiter=",", header=",".join(names), fmt="%.17g", comments="")
    else:
        raise ValueError(f"{path}: a run is saved as .csv or .npz")
    return path
