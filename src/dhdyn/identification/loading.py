"""Reading runs: NPZ, CSV and ROS-bag columns mapped to a robot's coordinates.

A run file's columns are named after coordinates or actuators (:class:`Spaces`); columns in
actuator space are mapped to coordinates through the robot's ``[transmission]`` (q = A m,
tau_m = A^T tau) exactly. :func:`load_run` is the entry point; the bounded file readers are
:mod:`dhdyn.identification.readers`, the layouts of arbitrary logs
:mod:`dhdyn.identification.layouts`. :mod:`dhdyn.identification.data` re-exports
:func:`load_run`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dhdyn.identification.checks import check_run as _check_run
from dhdyn.identification.layouts import layout_from
from dhdyn.identification.readers import is_bag, read_bag, read_csv, read_npz, shown_path
from dhdyn.identification.run import Run


@dataclass(frozen=True)
class Spaces:
    """A robot's coordinates and actuators and the transmission q = A m between them.

    Built from a :class:`dhdyn.Robot` (or from a plain sequence of coordinate names: then
    there are no actuators but the coordinates themselves, no limits and no kinds).
    """

    name: str
    coordinates: tuple
    actuators: tuple
    A: np.ndarray
    kinds: tuple | None = None
    limits: dict = field(default_factory=dict)

    @classmethod
    def of(cls, robot) -> Spaces:
        if hasattr(robot, "coordinates") and hasattr(robot, "model"):
            model = robot.model
            return cls(
                robot.name,
                tuple(robot.coordinates),
                tuple(robot.actuators),
                _transmission_matrix(model),
                tuple(model.coordinate_kinds),
                dict(model.limits),
            )
        if isinstance(robot, str) or not all(isinstance(c, str) for c in robot):
            raise ValueError(
                f"load_run takes a dhdyn.Robot (or its coordinate names), not {robot!r}"
            )
        coords = tuple(robot)
        return cls("robot", coords, coords, np.eye(len(coords)))

    @property
    def dof(self) -> int:
        return len(self.coordinates)

    @property
    def names(self) -> tuple:
        return self.coordinates + tuple(a for a in self.actuators if a not in self.coordinates)

    def row(self, name: str, quantity: str) -> np.ndarray:
        """The row r with r @ q = the column ``name`` of ``quantity``, shape (dof,).

        A coordinate's own column is e_i; an actuator k's position (velocity, acceleration)
        is m_k = (A^-1 q)_k and its effort tau_m,k = (A^T tau)_k.
        """
        in_c, in_a = name in self.coordinates, name in self.actuators
        rows = []
        if in_c:
            rows.append(np.eye(self.dof)[self.coordinates.index(name)])
        if in_a:
            k = self.actuators.index(name)
            rows.append(self.A[:, k] if quantity == "effort" else np.linalg.inv(self.A)[k])
        if not rows:
            raise KeyError(name)
        if len(rows) == 2 and not np.allclose(rows[0], rows[1], rtol=0, atol=1e-12):
            raise ValueError(
                f"{name!r} is both a coordinate and an actuator of {self.name}, through a "
                "transmission: the log cannot say which; rename the actuator in the robot file"
            )
        return rows[0]

    def one_to_one(self, j: int) -> int | None:
        """The actuator that alone drives coordinate j and nothing else (q_j = A_jk m_k)."""
        row = np.flatnonzero(np.abs(self.A[j]) > 1e-12)
        if len(row) != 1:
            return None
        k = int(row[0])
        if len(np.flatnonzero(np.abs(self.A[:, k]) > 1e-12)) != 1:
            return None
        return k


def _transmission_matrix(model) -> np.ndarray:
    """A of q = A m with the constants substituted (without building the numeric dynamics)."""
    import sympy as sp

    spec = model.drives
    if spec is None or not spec.has_transmission:
        return np.eye(model.dof)
    A = spec.coordinates_from_actuators
    subs = model.constant_values
    return np.array(
        [
            [float(sp.sympify(A[i, j]).xreplace(subs)) for j in range(A.shape[1])]
            for i in range(A.shape[0])
        ]
    )


@dataclass
class Columns:
    """What a reader found, before the mapping to coordinates.

    ``values[quantity][name]`` is one column (T,), already scaled; ``labels`` names it in
    messages ("column q_q3", "column 5", "topic /a joint yaw"); ``where(k)`` names sample k
    ("row 502", "message 12 of /a").
    """

    shown: str
    t: np.ndarray
    time_label: str
    values: dict
    labels: dict
    where: object
    style: str = "layout"  # "dhdyn": dhdyn's named columns (a missing one is named so)


def load_run(path, robot, layout=None) -> Run:
    """Read a measured or simulated run, in the robot's coordinates.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.csv`` (dhdyn's own columns, or any layout), a ``.npz`` (``t``, ``q``, ``tau`` and
        optionally ``qd``, ``qdd``, in coordinates), or a ROS bag of ``sensor_msgs/JointState``
        messages (``.bag``, ``.mcap``, ``.db3`` or a ROS 2 bag folder; needs ``dhdyn[ros]``).
    robot : dhdyn.Robot or sequence of str
        The robot whose coordinates and actuators the columns name; its ``[transmission]``
        maps actuator columns to coordinates, its ``[limits]`` and kinds are used to check
        the units. A sequence of coordinate names reads dhdyn's own files without checks.
    layout : str, os.PathLike, Mapping or Layout, optional
        For header-less or mixed logs: a built-in name (``"wpi-psm"``), a layout file, TOML
        text, or the table itself (``docs/identification.md``, "Log files"). None: dhdyn's
        columns ``t``, ``q_<name>``, ``qd_<name>``, ``qdd_<name>``, ``tau_<name>`` (a name is a
        coordinate or an actuator), or a bag's joint names as they are.

    Returns
    -------
    Run
        ``t`` (T,), ``q``, ``tau`` and, where the log has them, ``qd``, ``qdd`` (T, dof), in
        coordinates; named by the path as given.

    Raises
    ------
    ValueError
        One message naming the file (as given) and, where there is one, the row and the
        column: a missing or repeated column, a value that is not a number, NaN or inf, a
        time that does not increase, a file too large to read, an unknown suffix.

    Warns
    -----
    RunFileWarning
        Where the log reads but looks wrong for the robot (see :func:`check_run`).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"a run file is a path, not {type(path).__name__}")
    shown = shown_path(path)
    spaces = Spaces.of(robot)
    spec = layout_from(layout) if layout is not None else None
    p = Path(path)
    if not p.exists():
        raise ValueError(f"{shown}: no such run file")
    try:
        return _load_run(p, shown, spaces, spec)
    except MemoryError:
        raise ValueError(
            f"{shown}: too large to read into memory; read it in parts (the Dask path, "
            "docs/identification.md)"
        ) from None


def _load_run(p: Path, shown: str, spaces: Spaces, spec) -> Run:
    suffix = p.suffix.lower()
    if is_bag(p) or (spec is not None and spec.format == "ros"):
        columns = _columns_from_bag(p, shown, spaces, spec)
    elif p.is_dir():
        raise ValueError(f"{shown}: a folder, and not a ROS 2 bag (no metadata.yaml)")
    elif suffix == ".npz":
        # an NPZ names its arrays (t, q, tau, qd, qdd in coordinates): no layout applies, so a
        # validation NPZ beside CSV logs read with one is read as it is
        return _run_from_npz(p, shown, spaces)
    elif suffix == ".csv" or (spec is not None and spec.format == "csv"):
        columns = _columns_from_csv(p, shown, spaces, spec)
    else:
        raise ValueError(
            f"{shown}: a run is a .csv, .npz or ROS bag (.bag, .mcap, .db3), "
            f"not {p.suffix or 'no suffix'!r}"
        )
    return run_from_columns(columns, spaces, check=True)


PREFIXES = {"position": "q", "velocity": "qd", "acceleration": "qdd", "effort": "tau"}


def _columns_from_csv(path: Path, shown: str, spaces: Spaces, spec) -> Columns:
    wanted: list = []  # (quantity or "time", name, scale)

    chosen: list = []  # (index, label) as select returned them

    def select(names, width):
        wanted.clear()
        chosen[:] = _select(names, width)
        return chosen

    def _select(names, width):
        if spec is None or not spec.columns:
            # dhdyn's own columns: t and <prefix>_<name>, any order, other columns ignored
            index = {n: i for i, n in enumerate(names)}
            out = [(index["t"], "column t")]
            wanted.append(("time", "t", 1.0))
            for quantity, prefix in PREFIXES.items():
                for name in spaces.names:
                    key = f"{prefix}_{name}"
                    if key in index:
                        out.append((index[key], f"column {key}"))
                        wanted.append((quantity, name, 1.0))
            return out
        out = []
        entries = [("time", "t", spec.time)] if spec.time is not None else []
        entries += [(q, n, c) for q, table in spec.columns.items() for n, c in table.items()]
        for quantity, name, col in entries:
            if quantity != "time" and name not in spaces.names:
                raise ValueError(
                    f"{spec.name}: {quantity}.{name}: {spaces.name} has no coordinate or "
                    f"actuator {name!r} (coordinates: {', '.join(spaces.coordinates)}; "
                    f"actuators: {', '.join(spaces.actuators)})"
                )
            if isinstance(col.column, str):
                if col.column not in names:
                    raise ValueError(
                        f"{shown}: no column {col.column!r} ({quantity} of {name}, layout "
                        f"{spec.name}); the header names {', '.join(names[:12])}"
                    )
                i, label = names.index(col.column), f"column {col.column}"
            else:
                i = col.column - 1
                if i >= width:
                    raise ValueError(
                        f"{shown}: has {width} columns, but layout {spec.name} puts the "
                        f"{quantity} of {name} in column {col.column}"
                    )
                label = f"column {col.column}" + (f" ({names[i]})" if names else "")
            out.append((i, label))
            wanted.append((quantity, name, col.scale))
        used: dict = {}
        for (i, label), (quantity, name, _) in zip(out, wanted, strict=True):
            if i in used:
                raise ValueError(
                    f"{spec.name}: {label} is given twice ({used[i]} and {quantity} of {name})"
                )
            used[i] = f"{quantity} of {name}"
        return out

    if spec is None or not spec.columns:
        options = {"header": None}
    else:
        options = {
            "header": spec.header,
            "delimiter": spec.delimiter,
            "comments": spec.comments,
            "skip_rows": spec.skip_rows,
        }
    table = read_csv(path, shown, select, **options)
    rows = table.rows
    labels: dict = {}
    values: dict = {}
    t = None
    time_label = "time"
    for j, (quantity, name, scale) in enumerate(wanted):
        column = table.values[:, j] * scale if scale != 1.0 else table.values[:, j]
        if quantity == "time":
            t = column
            time_label = "time"
            continue
        values.setdefault(quantity, {})[name] = column
        labels[(quantity, name)] = chosen[j][1]
    if t is None:
        t = np.arange(len(rows)) / spec.rate
    style = "dhdyn" if spec is None or not spec.columns else "layout"
    return Columns(shown, t, time_label, values, labels, lambda k: f"row {rows[k]}", style)


def _columns_from_bag(path: Path, shown: str, spaces: Spaces, spec) -> Columns:
    topics = spec.topics if spec is not None else ()
    rename = spec.names if spec is not None else {}
    stamp = spec.stamp if spec is not None else "header"
    series = read_bag(path, shown, topics, stamp)
    quantities = {"position": "position", "velocity": "velocity", "effort": "effort"}
    used = []  # (series, index in its names, robot name)
    owner: dict = {}
    for s in series:
        for i, joint in enumerate(s.names):
            name = rename.get(joint, joint)
            if name not in spaces.names:
                continue
            if name in owner:
                raise ValueError(
                    f"{shown}: {name} is on two topics ({owner[name]} and {s.topic}); "
                    "choose one with the layout's topics"
                )
            owner[name] = s.topic
            used.append((s, i, name))
    if not used:
        joints = sorted({n for s in series for n in s.names})
        raise ValueError(
            f"{shown}: no joint of the JointState topics is a coordinate or actuator of "
            f"{spaces.name} (joints: {', '.join(joints[:12])}); map them with a layout's [names]"
        )
    # the time base: the topic that gives the most of the robot's names; others interpolated
    counts = {s.topic: sum(1 for u in used if u[0] is s) for s in series}
    ref = max((s for s in series if counts[s.topic]), key=lambda s: counts[s.topic])
    involved = [s for s in series if counts[s.topic]]
    for s in involved:
        bad = np.flatnonzero(np.diff(s.t) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise ValueError(
                f"{shown}: topic {s.topic}: time at message {k + 1} ({s.t[k]:.9g} s) "
                f"{'repeats' if s.t[k] == s.t[k - 1] else 'goes back from'} message {k}"
            )
    lo = max(s.t[0] for s in involved)
    hi = min(s.t[-1] for s in involved)
    keep = (ref.t >= lo) & (ref.t <= hi)
    idx = np.flatnonzero(keep)
    t = ref.t[keep]
    values: dict = {}
    labels: dict = {}
    for s, i, name in used:
        for quantity, key in quantities.items():
            if key not in s.values:
                continue
            col = s.values[key][:, i]
            bad = np.flatnonzero(~np.isfinite(col))
            if bad.size:
                k = int(bad[0])
                raise ValueError(
                    f"{shown}: topic {s.topic}, message {k + 1}, joint {s.names[i]}: "
                    f"{key} is {_nonfinite(col[k])}"
                )
            col = col[keep] if s is ref else np.interp(t, s.t, col)
            values.setdefault(quantity, {})[name] = col
            labels[(quantity, name)] = f"topic {s.topic} joint {s.names[i]}"
    # a quantity some joints give and others not is incomplete: leave it out if optional
    for quantity in ("velocity",):
        if quantity in values and len(values[quantity]) < len(values.get("position", {})):
            del values[quantity]
    return Columns(
        shown, t, "time", values, labels, lambda k: f"message {idx[k] + 1} of {ref.topic}", "bag"
    )


def _nonfinite(x: float) -> str:
    return "NaN" if np.isnan(x) else ("inf" if x > 0 else "-inf")


def _run_from_npz(path: Path, shown: str, spaces: Spaces) -> Run:
    arrays, headers = read_npz(path, shown, ("t", "q", "tau"), ("qd", "qdd"))
    dof = spaces.dof
    t = arrays["t"]
    if t.ndim == 2 and t.shape[1] == 1:
        t = t[:, 0]
    if t.ndim != 1:
        raise ValueError(f"{shown}: t must have shape (T,), got {t.shape}")
    out = {"t": t}
    for key in ("q", "tau", "qd", "qdd"):
        if key not in arrays:
            continue
        arr = arrays[key]
        if arr.ndim == 1 and dof == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape != (t.shape[0], dof):
            raise ValueError(
                f"{shown}: {key} must have shape ({t.shape[0]}, {dof}) (t's samples, "
                f"{', '.join(spaces.coordinates)}), got {arr.shape}"
            )
        out[key] = arr
    _check_time(shown, t, lambda k: f"t[{k}]", "time")
    for key in ("q", "qd", "qdd", "tau"):
        if key in out:
            bad = np.argwhere(~np.isfinite(out[key]))
            if bad.size:
                k, j = (int(v) for v in bad[0])
                raise ValueError(
                    f"{shown}: {key}[{k}, {j}] (sample {k}, {spaces.coordinates[j]}): "
                    f"{_nonfinite(out[key][k, j])}"
                )
    run = Run(name=shown, **out)
    check_run(run, spaces)
    return run


def _check_time(shown: str, t: np.ndarray, where, label: str = "time") -> None:
    if t.shape[0] < 2:
        raise ValueError(f"{shown}: {t.shape[0]} sample(s); a run needs at least 2")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        k = int(bad[0])
        raise ValueError(f"{shown}: {where(k)}, {label}: {_nonfinite(t[k])}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        if t[k] == t[k - 1]:
            raise ValueError(f"{shown}: {label} at {where(k)} ({t[k]:.9g}) repeats {where(k - 1)}")
        raise ValueError(
            f"{shown}: {label} at {where(k)} ({t[k]:.9g}) goes back from {where(k - 1)} "
            f"({t[k - 1]:.9g})"
        )


def run_from_columns(columns: Columns, spaces: Spaces, *, check: bool = True) -> Run:
    """The run in coordinates from columns in any mix of coordinate and actuator space.

    Per quantity the columns given (coordinates and actuators, in any mix) must determine
    every coordinate: the rows r_i with r_i @ q = column i (:meth:`Spaces.row`) are stacked
    into a square matrix M and q = M^-1 (columns), exactly (a solve, no fit).
    """
    shown, t = columns.shown, columns.t
    systems = {}
    for quantity in PREFIXES:
        named = columns.values.get(quantity)
        if not named:
            if quantity in ("position", "effort"):
                raise ValueError(_missing_message(columns, spaces, quantity, spaces.coordinates))
            continue
        systems[quantity] = transmission_system(quantity, list(named), spaces, columns)
    _check_time(shown, t, columns.where, columns.time_label)
    first = None
    for (quantity, name), label in columns.labels.items():
        col = columns.values[quantity][name]
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size and (first is None or bad[0] < first[0]):
            first = (int(bad[0]), label, _nonfinite(col[bad[0]]))
    if first is not None:
        k, label, what = first
        raise ValueError(f"{shown}: {columns.where(k)}, {label}: {what}")
    out = {}
    for quantity, M in systems.items():
        named = columns.values[quantity]
        Y = np.column_stack([named[n] for n in named])
        out[PREFIXES[quantity]] = Y.copy() if M is None else np.linalg.solve(M, Y.T).T
    # the effort columns as logged, for a lag (dhdyn.identification.lag) to shift
    out["efforts"] = tuple(columns.values["effort"])
    out["effort_rows"] = systems["effort"]
    run = Run(name=shown, t=t, **out)
    if check:
        check_run(run, spaces, columns)
    return run


def transmission_system(quantity: str, names: list, spaces: Spaces, columns) -> np.ndarray | None:
    """M with M q = the columns ``names`` of ``quantity``, shape (dof, dof); None for M = I.

    Raises one clear error where the columns do not determine every coordinate (naming the
    missing ones) or give one twice.
    """
    shown = columns.shown
    try:
        M = np.array([spaces.row(n, quantity) for n in names]).reshape(len(names), spaces.dof)
    except ValueError as exc:
        raise ValueError(f"{shown}: {exc}") from None
    rank = np.linalg.matrix_rank(M, tol=1e-9) if names else 0
    if len(names) == spaces.dof and rank == spaces.dof:
        return None if np.array_equal(M, np.eye(spaces.dof)) else M
    if rank < len(names):
        involved = [
            n
            for i, n in enumerate(names)
            if np.linalg.matrix_rank(np.delete(M, i, axis=0), tol=1e-9) == rank
        ]
        raise ValueError(
            f"{shown}: the {quantity} columns of {', '.join(involved)} are not independent "
            "(one coordinate given twice, as itself and through its actuators?): keep one "
            "column per coordinate"
        )
    raise ValueError(_missing_message(columns, spaces, quantity, _undetermined(spaces, M)))


def _undetermined(spaces: Spaces, M) -> list:
    if M is None or len(M) == 0:
        return list(spaces.coordinates)
    _, s, vt = np.linalg.svd(M)
    rank = int(np.sum(s > 1e-9))
    null = vt[rank:]
    return [c for j, c in enumerate(spaces.coordinates) if np.any(np.abs(null[:, j]) > 1e-9)]


def _missing_message(columns, spaces, quantity, coords) -> str:
    prefix = PREFIXES[quantity]
    if columns.style == "dhdyn":
        return f"{columns.shown}: no column {', '.join(f'{prefix}_{c}' for c in coords)}"
    return (
        f"{columns.shown}: no {quantity} of {', '.join(coords)}: give a column for each "
        "(or for the actuators that drive them)"
    )


def check_run(run: Run, spaces: Spaces, columns: Columns | None = None) -> list[str]:
    """Warn (:class:`dhdyn.RunFileWarning`) where a run looks wrong for its robot.

    See :mod:`dhdyn.identification.checks`; returns the messages warned.
    """
    return _check_run(run, spaces, columns)
