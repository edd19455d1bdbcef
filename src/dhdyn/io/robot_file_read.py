"""Reading robot files (TOML, the format of DESIGN.md) into checked :class:`RobotModel` objects.

The joint rows are read by :mod:`dhdyn.io.robot_file_joints` (a base class of the reader here);
finding the files (shipped models, ``equivalent_to``) is :mod:`dhdyn.io.model_files`, whose
names this module re-exports.
"""

from __future__ import annotations

import math
import tomllib
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from dhdyn.errors import RobotFileError, RobotFileWarning
from dhdyn.io.model_files import (  # noqa: F401 - re-exported
    MODELS_DIR,
    did_you_mean,
    resolve_equivalent,
    resolve_model_path,
    shipped_models,
)
from dhdyn.io.robot_file_joints import JointsReader
from dhdyn.model.bounds import read_identification
from dhdyn.model.drives import EXTRA_TOP_KEYS
from dhdyn.model.edits import add_drives
from dhdyn.model.expressions import (
    BUILTIN_NAMES,
    FUNCTIONS,
    ExpressionError,
    number_from_value,
    parse_expression,
    real_value,
)
from dhdyn.model.robot_model import (
    IK_CLOSED_FORMS,
    Convention,
    Limits,
    RcmSpec,
    RobotModel,
)
from dhdyn.model.transforms import Transform, read_transform
from dhdyn.text import short_list

MAX_MAGNITUDE = 1e9
"""Largest value of a joint's field (DH entry, mass, centre of mass, inertia, origin) once
the constants are put in: past it the dynamics overflow floats, and no arm is that size
(the URDF import bounds what it reads the same way)."""

MAX_FILE_BYTES = 2_000_000
"""Largest robot file read (a 1000-row file is about 200 kB); checked before reading."""
MAX_JOINTS = 1000
"""Most DH rows (and coordinates) of a robot file, as for a URDF (``urdf_read.MAX_JOINTS``):
every step a row triggers is linear in the rows or more, so the cap bounds them all."""
_TOP_KEYS = {
    "name",
    "description",
    "convention",
    "coordinates",
    "gravity",
    "constants",
    "joints",
    "limits",
    "rcm",
    "ik",
    "equivalent_to",
    "source",
    "base",
    "tool",
    "poses",
    "identification",
    *EXTRA_TOP_KEYS,
}


def load_model(
    name_or_path: str | Path,
    constants: Mapping[str, float] | None = None,
    gravity: tuple[float, float, float] | None = None,
) -> RobotModel:
    """Read and check a robot file.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped model name (``"davinci-xi"``) or the path of a ``.toml`` file.
    constants : mapping of str to float, optional
        Values overriding the file's defaults; an unknown name is an error.
    gravity : sequence of 3 float, optional
        Gravity in the base frame (m/s^2), overriding the file's.

    Returns
    -------
    RobotModel

    Raises
    ------
    RobotFileError
        Naming the file, the joint and the field, for any problem.
    """
    path = resolve_model_path(name_or_path)
    source = path.name
    if path.suffix.lower() == ".urdf":
        raise RobotFileError(
            "a URDF is imported by dhdyn.load(path) (or dhdyn.io.urdf_import.load_urdf), "
            "not read as a robot file",
            source=source,
        )
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise RobotFileError(
                f"the file is {size} bytes; robot files of at most {MAX_FILE_BYTES} are read",
                source=source,
            )
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"not valid TOML: {exc}", source=source) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotFileError(f"cannot read the file: {exc}", source=source) from None
    reader = _Reader(data, source)
    # the shipped models keep their published parameters (PUMA 560 link 3 breaks the triangle
    # inequality, as published); the tests check them
    reader.shipped = path.resolve().parent == MODELS_DIR
    model = reader.read(constants or {}, gravity)
    return _replace(model, path=str(path))


def model_from_dict(
    data: Mapping[str, Any],
    *,
    source: str = "<robot>",
    constants: Mapping[str, float] | None = None,
    gravity: tuple[float, float, float] | None = None,
) -> RobotModel:
    """Build a checked :class:`RobotModel` from the parsed TOML tables of a robot file."""
    return _Reader(data, source).read(constants or {}, gravity)


class _Reader(JointsReader):
    def __init__(self, data: Mapping[str, Any], source: str):
        self.data = data
        self.source = source
        # constants -> exact values, coordinates -> 0: what value checks parse a field with
        self.value_names: dict[str, sp.Expr] = {}
        self.coordinate_names: set[str] = set()
        self.shipped = False

    def error(self, message: str, joint: str = "", field: str = "") -> RobotFileError:
        return RobotFileError(message, source=self.source, joint=joint, field=field)

    def read(self, overrides: Mapping[str, float], gravity_override) -> RobotModel:
        data = self.data
        if not isinstance(data, Mapping):
            raise self.error("the file must be a TOML table")
        unknown = set(data) - _TOP_KEYS
        if unknown:
            raise self.error(
                f"unknown top-level key(s) {sorted(unknown)}; known: {sorted(_TOP_KEYS)}"
            )
        name = self.string(data, "name")
        description = str(data.get("description", ""))
        convention_text = data.get("convention", "standard")
        try:
            convention = Convention(convention_text)
        except ValueError:
            raise self.error(
                f"convention must be 'standard' or 'modified', not {convention_text!r}",
                field="convention",
            ) from None

        coordinates = self.coordinates(data.get("coordinates"))
        q = tuple(sp.Symbol(c, real=True) for c in coordinates)
        exact, values, csyms = self.constants(data.get("constants", {}), overrides, coordinates)
        names = {**csyms, **dict(zip(coordinates, q, strict=True))}
        self.coordinate_names = set(coordinates)
        self.value_names = {**exact, **{c: sp.Integer(0) for c in coordinates}}

        raw_joints = data.get("joints")
        if not isinstance(raw_joints, list) or not raw_joints:
            raise self.error(
                "missing [[joints]]: a robot needs at least one DH row", field="joints"
            )
        if len(raw_joints) > MAX_JOINTS:
            raise self.error(
                f"{len(raw_joints)} DH rows; robot files of at most {MAX_JOINTS} are read",
                field="joints",
            )
        joints = self.joints(raw_joints, names, set(q), csyms, values)
        used = set().union(*(j.variable.free_symbols for j in joints if j.variable is not None))
        for coord, sym in zip(coordinates, q, strict=True):
            if sym not in used:
                raise self.error(f"coordinate '{coord}' is used by no joint", field="coordinates")

        base = self.transform(data, "base", csyms, values)
        tool = self.transform(data, "tool", csyms, values)
        world_gravity = self.gravity(
            data.get("gravity", [0.0, 0.0, -9.81]), gravity_override, csyms, values
        )
        gravity = world_gravity
        if base is not None:
            Rb, _ = base.numeric({csyms[k]: sp.Float(v) for k, v in values.items()})
            gravity = tuple(float(v) for v in Rb.T @ np.asarray(world_gravity))
        model = RobotModel(
            name=name,
            description=description,
            convention=convention,
            coordinates=coordinates,
            q=q,
            constants=values,
            constant_symbols=csyms,
            exact_constants=exact,
            gravity=gravity,
            world_gravity=world_gravity,
            base=base,
            tool=tool,
            joints=joints,
            limits=self.limits(data.get("limits", {}), coordinates, csyms, values),
            rcm=None,
            equivalent_to=data.get("equivalent_to"),
            source=self.source,
            reference=str(data.get("source", "")),
        )
        if "rcm" in data:
            model = _replace(model, rcm=self.rcm(data["rcm"], model))
        if "ik" in data:
            model = _replace(model, ik_closed_form=self.ik(data["ik"]))
        if "poses" in data:
            model = _replace(model, poses=self.poses(data["poses"], model, csyms, values))
        model = add_drives(model, data, csyms, values, self.source)
        if "identification" in data:
            bounds, lag = self.identification(data, model)
            model = _replace(model, identification_bounds=bounds, identification_effort_lag=lag)
        return model

    def transform(self, data, key: str, csyms, values) -> Transform | None:
        """``[base]`` or ``[tool]``: None when absent or the identity."""
        if key not in data:
            return None
        subs = {csyms[k]: sp.Float(v) for k, v in values.items()}
        out = read_transform(
            data[key],
            lambda v, field: self.expression(v, csyms, "", field),
            lambda message, field: self.error(message, field=field),
            key,
            subs,
        )
        return None if out.is_identity(subs) else out

    def poses(self, raw, model: RobotModel, csyms, values) -> dict[str, tuple[float, ...]]:
        if not isinstance(raw, Mapping):
            raise self.error("[poses] must be a table of name = [values]", field="poses")
        subs = {csyms[k]: sp.Float(v) for k, v in values.items()}
        out = {}
        for pose, entries in raw.items():
            where = f"poses.{pose}"
            if not isinstance(entries, list) or len(entries) != model.dof:
                raise self.error(
                    f"a pose is a list of {model.dof} values, one per coordinate "
                    f"({', '.join(model.coordinates)})",
                    field=where,
                )
            numbers = []
            for v in entries:
                expr = self.expression(v, csyms, "", where)
                try:
                    number = float(expr.xreplace(subs))
                except TypeError:
                    raise self.error(f"{expr} is not a number", field=where) from None
                if not math.isfinite(number):
                    raise self.error("values must be finite", field=where)
                numbers.append(number)
            for coord, number in zip(model.coordinates, numbers, strict=True):
                lim = model.limits.get(coord)
                if lim and lim.lower is not None and not lim.lower <= number <= lim.upper:
                    raise self.error(
                        f"{coord} = {number:g} is outside its limits [{lim.lower:g}, "
                        f"{lim.upper:g}]",
                        field=where,
                    )
            out[pose] = tuple(numbers)
        return out

    # --- pieces -----------------------------------------------------------------------------
    def string(self, table: Mapping[str, Any], key: str, joint: str = "") -> str:
        if key not in table:
            raise self.error(f"missing field '{key}'", joint=joint, field=key)
        value = table[key]
        if not isinstance(value, str) or not value:
            raise self.error(f"'{key}' must be a non-empty string", joint=joint, field=key)
        return value

    def coordinates(self, raw) -> tuple[str, ...]:
        if not isinstance(raw, list) or not all(isinstance(c, str) for c in raw):
            raise self.error("'coordinates' must be a list of names", field="coordinates")
        for c in raw:
            if not c.isidentifier() or c in FUNCTIONS or c in BUILTIN_NAMES:
                raise self.error(f"'{c}' cannot be a coordinate name", field="coordinates")
        if len(raw) > MAX_JOINTS:
            raise self.error(
                f"{len(raw)} coordinates; robot files of at most {MAX_JOINTS} are read",
                field="coordinates",
            )
        if len(set(raw)) != len(raw):
            raise self.error("duplicate coordinate name", field="coordinates")
        if not raw:
            raise self.error(
                "a robot needs at least one coordinate (a file of fixed rows only has no motion)",
                field="coordinates",
            )
        return tuple(raw)

    def constants(self, raw, overrides: Mapping[str, float], coordinates):
        if not isinstance(raw, Mapping):
            raise self.error("[constants] must be a table of name = value", field="constants")
        csyms: dict[str, sp.Symbol] = {}
        for key in raw:
            if not key.isidentifier() or key in FUNCTIONS or key in BUILTIN_NAMES:
                raise self.error(f"'{key}' cannot be a constant name", field=f"constants.{key}")
            if key in coordinates:
                raise self.error(
                    f"'{key}' is both a constant and a coordinate", field=f"constants.{key}"
                )
            csyms[key] = sp.Symbol(key, real=True)
        unknown = set(overrides) - set(raw)
        if unknown:
            hints = "".join(did_you_mean(k, raw) for k in sorted(unknown))
            raise RobotFileError(
                f"unknown constant(s) {sorted(unknown)} in the override{hints}; "
                f"the model has {len(raw)} constants: {short_list(sorted(raw))}",
                source=self.source,
            )
        exprs: dict[str, sp.Expr] = {}
        texts: dict[str, object] = {}
        for key, value in raw.items():
            if key in overrides:
                value = overrides[key]
                if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                    raise self.error(
                        f"override must be a number, not {value!r}", field=f"constants.{key}"
                    )
                value = float(value)
            if isinstance(value, bool) or not isinstance(value, int | float | str):
                raise self.error(
                    f"a constant must be a number or an expression string, not {value!r}",
                    field=f"constants.{key}",
                )
            try:
                exprs[key] = parse_expression(value, csyms)
            except ExpressionError as exc:
                raise self.error(str(exc), field=f"constants.{key}") from None
            texts[key] = value
        exact: dict[str, sp.Expr] = {}
        visiting: set[str] = set()

        def resolve(key: str) -> sp.Expr:
            if key in exact:
                return exact[key]
            if key in visiting:
                raise self.error(
                    "constants refer to each other in a cycle", field=f"constants.{key}"
                )
            visiting.add(key)
            deps = {str(s): resolve(str(s)) for s in exprs[key].free_symbols}
            # parsed again with the values in: the expression bounds hold for what is computed
            exact[key] = self.parsed_value(texts[key], deps, field=f"constants.{key}")
            visiting.discard(key)
            return exact[key]

        values: dict[str, float] = {}
        for key in exprs:
            values[key] = self.real(resolve(key), field=f"constants.{key}")
        return exact, values, csyms

    def parsed_value(self, raw, names, joint: str = "", field: str = "") -> sp.Expr:
        try:
            return parse_expression(raw, names)
        except ExpressionError as exc:
            raise self.error(f"with the constants' values: {exc}", joint, field) from None

    def real(self, expr: sp.Expr, joint: str = "", field: str = "") -> float:
        try:
            return real_value(expr, "the value")
        except ExpressionError as exc:
            raise self.error(str(exc), joint, field) from None

    def check_value(self, raw, expr: sp.Expr, joint: str, field: str) -> None:
        """A field must be a real, finite number once the constants' values are put in.

        A field that depends on coordinates is evaluated at q = 0, and a bad value there is only
        a warning (``theta = "1/q1"`` may be meant for q1 away from zero).
        """
        if not self.value_names:
            return
        moving = any(str(s) in self.coordinate_names for s in expr.free_symbols)
        try:
            value = real_value(parse_expression(raw, self.value_names), "the value")
            if joint and abs(value) > MAX_MAGNITUDE:
                raise ExpressionError(
                    f"{value:.6g} is larger than {MAX_MAGNITUDE:g} in magnitude: no arm has a "
                    "length (m), mass (kg) or inertia (kg m^2) that size, and the torques overflow"
                )
        except ExpressionError as exc:
            if not moving:
                raise self.error(f"with the constants' values: {exc}", joint, field) from None
            where = f"{self.source}: " + (f"joint '{joint}', " if joint else "")
            warnings.warn(
                f"{where}field '{field}': at q = 0, {exc}", RobotFileWarning, stacklevel=2
            )

    def expression(self, value, names, joint: str, field: str) -> sp.Expr:
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise self.error(
                f"expected a number or an expression string, got {value!r}", joint, field
            )
        try:
            expr = parse_expression(value, names)
        except ExpressionError as exc:
            raise self.error(str(exc), joint, field) from None
        self.check_value(value, expr, joint, field)
        return expr

    def gravity(self, raw, override, csyms, values) -> tuple[float, float, float]:
        if override is not None:
            raw = list(override)
        if not isinstance(raw, list | tuple) or len(raw) != 3:
            raise self.error("gravity must be a list of 3 numbers", field="gravity")
        subs = {csyms[k]: self.value_names[k] for k in values}
        out = []
        for v in raw:
            if isinstance(v, np.number):
                v = float(v)
            expr = self.expression(v, csyms, "", "gravity")
            out.append(self.real(expr.xreplace(subs), field="gravity"))
        return tuple(out)

    def limits(self, raw, coordinates, csyms=None, values=None) -> dict[str, Limits]:
        """``[limits]``: numbers or expressions in the constants (``"-170*pi/180"``), parsed
        and bounded as every other field, each a finite real once the constants are put in."""
        if not isinstance(raw, Mapping):
            raise self.error("[limits] must be a table per coordinate", field="limits")
        csyms = csyms or {}
        subs = {csyms[k]: sp.Float(v) for k, v in (values or {}).items()}
        out = {}
        for coord, table in raw.items():
            where = f"limits.{coord}"
            if coord not in coordinates:
                raise self.error(f"'{coord}' is not a coordinate", field=where)
            if not isinstance(table, Mapping) or set(table) - {"position", "velocity", "effort"}:
                keys = sorted(table) if isinstance(table, Mapping) else type(table).__name__
                raise self.error(
                    f"limits take position = [lower, upper], velocity = v, effort = e; read {keys}",
                    field=where,
                )
            lower = upper = None
            if "position" in table:
                pos = table["position"]
                if not isinstance(pos, list) or len(pos) != 2:
                    raise self.error(
                        f"position must be [lower, upper] (leave it out for no limit); read "
                        f"{_shown(pos)}",
                        field=where,
                    )
                lower, upper = (self.limit_value(p, csyms, subs, where, "position") for p in pos)
                if not lower < upper:
                    raise self.error(
                        f"position must be [lower, upper] with lower < upper; read "
                        f"[{_shown(pos[0])}, {_shown(pos[1])}] = [{lower:g}, {upper:g}]",
                        field=where,
                    )
            scalars = {}
            for key in ("velocity", "effort"):
                if key in table:
                    v = self.limit_value(table[key], csyms, subs, where, key)
                    if v <= 0:
                        raise self.error(
                            f"{key} must be a positive finite number (leave it out for no "
                            "limit); read "
                            f"{_shown(table[key])} = {v:g}",
                            field=where,
                        )
                    scalars[key] = v
            out[coord] = Limits(lower, upper, **scalars)
        return out

    def limit_value(self, raw, csyms, subs, where: str, key: str) -> float:
        """One limit: a number or an expression in the constants, finite and real."""
        if isinstance(raw, bool) or not isinstance(raw, int | float | str):
            raise self.error(
                f"{key} must be a number or an expression string; read {_shown(raw)}", field=where
            )
        if not isinstance(raw, str) and not _finite_number(raw):
            raise self.error(
                f"{key} must be a finite number{'' if key == 'position' else ' > 0'}; "
                f"read {_shown(raw)}",
                field=where,
            )
        try:
            expr = parse_expression(raw, csyms)
            number = real_value(expr.xreplace(subs), "the value")
        except ExpressionError as exc:
            raise self.error(
                f"{key}: {exc} (a limit is a number or an expression in the constants); "
                f"read {_shown(raw)}",
                field=where,
            ) from None
        if not math.isfinite(number):
            raise self.error(f"{key} must be finite; read {_shown(raw)}", field=where)
        return number

    def identification(self, data, model: RobotModel) -> tuple[dict | None, object]:
        """``[identification]``: its checked ``bounds`` and ``effort_lag``
        (:func:`dhdyn.model.bounds.read_identification`)."""

        def error(message: str, key: str) -> RobotFileError:
            return self.error(message, field=key)

        return read_identification(data["identification"], model, error)

    def ik(self, raw) -> str | None:
        """``[ik]``: ``closed_form`` names one of :data:`IK_CLOSED_FORMS` (or is absent)."""
        if not isinstance(raw, Mapping):
            raise self.error("[ik] must be a table: [ik] closed_form = '<name>'", field="ik")
        unknown = set(raw) - {"closed_form"}
        if unknown:
            raise self.error(
                f"unknown key(s) {sorted(unknown)} in [ik]; known: ['closed_form']", field="ik"
            )
        form = raw.get("closed_form")
        if form is None:
            return None
        if form not in IK_CLOSED_FORMS:
            raise self.error(
                f"closed_form must be one of {', '.join(IK_CLOSED_FORMS)}, not {_shown(form)}",
                field="ik.closed_form",
            )
        return form

    def rcm(self, raw, model: RobotModel) -> RcmSpec:
        if not isinstance(raw, Mapping) or "joint" not in raw:
            raise self.error(
                "[rcm] needs joint = '<name>' (and optionally point = [x, y, z])", field="rcm"
            )
        jname = raw["joint"]
        if jname not in model.joint_names:
            raise self.error(f"unknown joint {jname!r}", field="rcm.joint")
        point = raw.get("point", [0.0, 0.0, 0.0])
        if not isinstance(point, list) or len(point) != 3:
            raise self.error("point must be [x, y, z]", field="rcm.point")
        try:
            coords = tuple(real_value(number_from_value(p), "the point") for p in point)
        except ExpressionError as exc:
            raise self.error(str(exc), field="rcm.point") from None
        return RcmSpec(joint=model.joint_index(jname), point=coords)


def _shown(value, limit: int = 80) -> str:
    """A value as read, for a message: its repr, cut to ``limit`` characters."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _finite_number(value) -> bool:
    """A TOML number that a float holds (not a bool, NaN, inf or a 400-digit integer)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _replace(model: RobotModel, **changes) -> RobotModel:
    import dataclasses

    return dataclasses.replace(model, **changes)
