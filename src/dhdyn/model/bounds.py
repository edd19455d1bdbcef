"""Plausibility bounds of an identification, checked: the ``[identification.bounds]`` table of
a robot file and the ``--bounds`` file of ``dhdyn identify`` share these keys and this check.

The table: ``total_mass`` (kg, an upper bound on the sum of the bodies' masses) and, per body
(a row that carries one), ``[bodies.NAME]`` with ``mass = [lo, hi]`` (kg), ``com_min`` and
``com_max`` (a box for the centre of mass, m, in the row's frame) and ``ellipsoid_center``
and ``ellipsoid_semi_axes`` (an axis-aligned ellipsoid, in the row's frame, the body's mass
lies in); per actuator ``[drives.NAME]`` and per friction direction ``[friction.NAME]`` a
range ``[lo, hi]`` of each drive parameter (``rotor_inertia``, ``viscous``, ``coulomb``,
``offset``, in the units of ``[drives]``). Every entry is a plain number (no expression: the
bounds are data), finite and within :data:`BOUND_MAGNITUDE`; the check returns plain floats,
so nothing read reaches the solver or a written file but numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from dhdyn.text import short_list

BODY_BOUND_KEYS = ("mass", "com_min", "com_max", "ellipsoid_center", "ellipsoid_semi_axes")
DRIVE_BOUND_KEYS = ("rotor_inertia", "viscous", "coulomb", "offset")
NONNEGATIVE_DRIVE_KEYS = ("rotor_inertia", "viscous", "coulomb")
BOUNDS_KEYS = ("total_mass", "bodies", "drives", "friction")
BOUND_MAGNITUDE = 1e9
"""Largest magnitude of a bound (kg or m), as the loader's for a joint's fields."""
MIN_SEMI_AXIS = 1e-6
"""Smallest semi-axis of a bounding ellipsoid (m): the condition weighs by 1 / r^2."""


def check_bounds(
    data,
    body_names,
    error: Callable[[str, str], Exception],
    actuators=(),
    frictions=(),
) -> dict[str, float | dict | None]:
    """Checked plausibility bounds: ``{"total_mass": float or None, "bodies": {name: {key:
    [floats]}}, "drives": {actuator: {key: [lo, hi]}}, "friction": {name: {key: [lo, hi]}}}``.

    Parameters
    ----------
    data : mapping
        The table as read (TOML).
    body_names : iterable of str
        The rows that carry a body; a ``[bodies.NAME]`` of any other name is an error.
    actuators, frictions : iterable of str
        The robot's actuators (its coordinates without a ``[transmission]``) and its
        ``[friction.NAME]`` directions: the names ``[drives.NAME]`` and ``[friction.NAME]``
        may take.
    error : callable (message, field) -> Exception
        Builds the error raised; ``field`` is the key within the table
        (``"bodies.yaw.mass"``), empty for the table itself.

    Raises
    ------
    Exception
        What ``error`` builds, for the first thing wrong.
    """
    if not isinstance(data, Mapping):
        raise error(f"must be a table of {', '.join(BOUNDS_KEYS)}; read {_kind(data)}", "")
    unknown = sorted(set(data) - set(BOUNDS_KEYS))
    if unknown:
        raise error(
            f"unknown key {unknown[0]!r}; use total_mass, [bodies.NAME], [drives.NAME] and "
            "[friction.NAME]",
            "",
        )
    total = data.get("total_mass")
    if total is not None and not (_number(total) and 0 < total <= BOUND_MAGNITUDE):
        raise error(
            f"total_mass must be a positive number up to {BOUND_MAGNITUDE:g} kg, got "
            f"{_shown(total)}",
            "total_mass",
        )
    names = set(body_names)
    raw_bodies = data.get("bodies", {})
    if not isinstance(raw_bodies, Mapping):
        raise error(f"must be a table of [bodies.NAME]; read {_kind(raw_bodies)}", "bodies")
    bodies = {}
    for name, table in raw_bodies.items():
        where = f"bodies.{name}"
        if name not in names:
            raise error(f"no body of that name; the bodies are {short_list(sorted(names))}", where)
        if not isinstance(table, Mapping):
            raise error(f"must be a table of {', '.join(BODY_BOUND_KEYS)}", where)
        bad = sorted(set(table) - set(BODY_BOUND_KEYS))
        if bad:
            raise error(f"unknown key; use {', '.join(BODY_BOUND_KEYS)}", f"{where}.{bad[0]}")
        out = {}
        for key, value in table.items():
            n = 2 if key == "mass" else 3
            if not (isinstance(value, list) and len(value) == n and all(map(_number, value))):
                raise error(f"must be a list of {n} numbers, got {_shown(value)}", f"{where}.{key}")
            if max(abs(v) for v in value) > BOUND_MAGNITUDE:
                raise error(f"entries past {BOUND_MAGNITUDE:g} in magnitude", f"{where}.{key}")
            out[key] = [float(v) for v in value]
        if "mass" in out and not 0 <= out["mass"][0] <= out["mass"][1]:
            raise error(f"need 0 <= lo <= hi, got {out['mass']}", f"{where}.mass")
        if ("com_min" in out) != ("com_max" in out):
            raise error("com_min and com_max go together", where)
        if "com_min" in out and any(
            lo > hi for lo, hi in zip(out["com_min"], out["com_max"], strict=True)
        ):
            raise error(f"com_min {out['com_min']} exceeds com_max {out['com_max']}", where)
        if ("ellipsoid_center" in out) != ("ellipsoid_semi_axes" in out):
            raise error("ellipsoid_center and ellipsoid_semi_axes go together", where)
        if "ellipsoid_semi_axes" in out and min(out["ellipsoid_semi_axes"]) < MIN_SEMI_AXIS:
            raise error(
                f"must be at least {MIN_SEMI_AXIS:g} m, got {out['ellipsoid_semi_axes']}",
                f"{where}.ellipsoid_semi_axes",
            )
        bodies[name] = out
    drives = {
        group: _drive_ranges(data.get(group, {}), group, names_, error)
        for group, names_ in (("drives", actuators), ("friction", frictions))
    }
    total = None if total is None else float(total)
    lowest = sum(b["mass"][0] for b in bodies.values() if "mass" in b)
    if total is not None and lowest > total:
        raise error(
            f"the bodies' lower mass bounds add up to {lowest:g} kg, above total_mass {total:g}",
            "total_mass",
        )
    return {"total_mass": total, "bodies": bodies, **drives}


def _drive_ranges(raw, group: str, names, error) -> dict:
    """``[drives.NAME]`` or ``[friction.NAME]``: ``key = [lo, hi]`` per drive parameter."""
    if not isinstance(raw, Mapping):
        raise error(f"must be a table of [{group}.NAME]; read {_kind(raw)}", group)
    names = set(names)
    out = {}
    for name, table in raw.items():
        where = f"{group}.{name}"
        if name not in names:
            known = short_list(sorted(names)) if names else "none"
            raise error(
                f"no {'actuator' if group == 'drives' else 'friction'} of that name; "
                f"the robot's are {known}",
                where,
            )
        if not isinstance(table, Mapping):
            raise error(f"must be a table of {', '.join(DRIVE_BOUND_KEYS)}", where)
        bad = sorted(set(table) - set(DRIVE_BOUND_KEYS))
        if bad:
            raise error(f"unknown key; use {', '.join(DRIVE_BOUND_KEYS)}", f"{where}.{bad[0]}")
        ranges = {}
        for key, value in table.items():
            field = f"{where}.{key}"
            if not (isinstance(value, list) and len(value) == 2 and all(map(_number, value))):
                raise error(f"must be [lo, hi], two numbers, got {_shown(value)}", field)
            lo, hi = (float(v) for v in value)
            if max(abs(lo), abs(hi)) > BOUND_MAGNITUDE:
                raise error(f"entries past {BOUND_MAGNITUDE:g} in magnitude", field)
            if lo > hi:
                raise error(f"need lo <= hi, got {[lo, hi]}", field)
            if key in NONNEGATIVE_DRIVE_KEYS and hi < 0:
                raise error(f"hi must be >= 0 (a {key} is never negative), got {hi:g}", field)
            ranges[key] = [lo, hi]
        out[name] = ranges
    return out


def _number(v) -> bool:
    """A TOML number a float holds, finite (not a bool, NaN, inf or a 400-digit integer)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:
        return False


def _kind(value) -> str:
    return "a table" if isinstance(value, Mapping) else f"a {type(value).__name__}"


def _shown(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


EFFORT_LAG_AUTO = "auto"
"""The ``effort_lag`` that chooses each effort's lag on the fit's own runs."""
MAX_EFFORT_LAG = 10.0
"""Largest lag (s) a robot file or a call may give: beyond it a number is a mistake."""


def check_effort_lag(value, names, error: Callable[[str, str], Exception]):
    """A checked effort lag: None (no lag), ``"auto"``, a float (s, every effort) or a dict
    {effort name: float (s)}.

    Parameters
    ----------
    value : None, str, number or mapping
        As given (``[identification] effort_lag`` of a robot file, or ``effort_lag=``).
    names : iterable of str
        The names an effort may have: the robot's coordinates and actuators.
    error : callable (message, field) -> Exception
        Builds the error raised; ``field`` is ``""`` for the value itself, the effort's name
        for an entry of a table.

    Raises
    ------
    Exception
        What ``error`` builds: a string other than ``"auto"``, a lag that is not a finite
        number in [0, :data:`MAX_EFFORT_LAG`] s, an unknown effort name.
    """
    if value is None:
        return None
    if isinstance(value, str):
        if value != EFFORT_LAG_AUTO:
            raise error(
                f"an effort lag is 'auto', a number of seconds or a table of them, not "
                f"{_shown(value)}",
                "",
            )
        return EFFORT_LAG_AUTO
    if isinstance(value, Mapping):
        known = tuple(names)
        out = {}
        for name, seconds in value.items():
            if name not in known:
                raise error(
                    f"{_shown(name)} is no coordinate or actuator (known: {short_list(known)})",
                    str(name),
                )
            out[str(name)] = _lag_seconds(seconds, error, str(name))
        return out or None
    seconds = _lag_seconds(value, error, "")
    return seconds or None


def _lag_seconds(value, error, field: str) -> float:
    what = f"the lag of {field}" if field else "an effort lag"
    if hasattr(value, "item") and getattr(value, "shape", None) == ():
        value = value.item()  # a NumPy scalar
    if not _number(value):
        raise error(
            f"{what} must be a finite number of seconds, not {_kind_of(value)} {_shown(value)}",
            field,
        )
    seconds = float(value)
    if not 0.0 <= seconds <= MAX_EFFORT_LAG:
        raise error(
            f"{what} must lie in [0, {MAX_EFFORT_LAG:g}] s (an effort lags the state, it does "
            f"not lead it), got {seconds:g}",
            field,
        )
    return seconds


def _kind_of(value) -> str:
    return "a table" if isinstance(value, Mapping) else type(value).__name__


def read_identification(raw, model, error: Callable[[str, str], Exception]):
    """A robot file's ``[identification]``: its ``bounds`` table, checked against the rows that
    carry a body (the payload row included), the actuators and the friction directions
    (:func:`check_bounds`), and its ``effort_lag`` (:func:`check_effort_lag`).

    Parameters
    ----------
    raw : object
        The table as read.
    model : RobotModel
    error : callable (message, field) -> Exception
        ``field`` is the full key (``"identification.bounds.bodies.yaw.mass"``).

    Returns
    -------
    (bounds or None, effort lag or None)
    """
    if not isinstance(raw, Mapping) or set(raw) - {"bounds", "effort_lag"}:
        keys = sorted(raw) if isinstance(raw, Mapping) else type(raw).__name__
        raise error(
            f"[identification] takes [identification.bounds] and effort_lag; read {keys}",
            "identification",
        )
    drives = model.drives
    actuators = tuple(drives.actuators) if drives is not None else ()
    names = tuple(model.coordinates) + tuple(a for a in actuators if a not in model.coordinates)

    def under(prefix: str):
        return lambda message, key: error(message, prefix + (f".{key}" if key else ""))

    lag = check_effort_lag(raw.get("effort_lag"), names, under("identification.effort_lag"))
    if "bounds" not in raw:
        return None, lag
    bodies = [j.name for j in model.joints if j.body]
    frictions = [f.name for f in drives.frictions] if drives is not None else ()
    bounds = check_bounds(
        raw["bounds"], bodies, under("identification.bounds"), actuators, frictions
    )
    return bounds, lag
