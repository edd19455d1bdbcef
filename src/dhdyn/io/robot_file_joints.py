"""Reading a robot file's ``[[joints]]``: DH rows, the tree's order, bodies and their inertia.

:class:`JointsReader` holds the methods of the robot-file reader (``_Reader`` of
:mod:`dhdyn.io.robot_file_read`, which derives from it) that read and check the joint rows: their
keys, kinds and DH fields, the parent tree in topological order, and each body's mass, centre
of mass and inertia (positive semidefinite, the triangle inequality of its principal moments).
They use the reader's ``error``, ``expression`` and ``real``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping

import numpy as np
import sympy as sp

from dhdyn.errors import RobotFileWarning
from dhdyn.model.robot_model import Joint, JointType
from dhdyn.model.transforms import read_transform

_JOINT_KEYS = {
    "name",
    "type",
    "parent",
    "d",
    "theta",
    "a",
    "alpha",
    "origin",
    "mass",
    "com",
    "inertia",
    "body",
}
_INERTIAL_FIELDS = ("mass", "com", "inertia")
_DH_FIELDS = ("d", "theta", "a", "alpha")
# Inertia tolerance: eigenvalues down to -1e-12 kg m^2 count as zero (rounding in the file).
_INERTIA_TOL = 1e-12
# Triangle inequality of the principal moments, relative to their sum (rounding in the file).
_TRIANGLE_TOL = 1e-9


class JointsReader:
    """The joint rows' part of the robot-file reader (a base of ``robot_file_read._Reader``)."""

    def joints(self, raw_joints, names, qset, csyms, values) -> tuple[Joint, ...]:
        seen: dict[str, int] = {}
        parsed = []
        for index, row in enumerate(raw_joints):
            if not isinstance(row, Mapping):
                raise self.error(f"row {index + 1} of [[joints]] is not a table", field="joints")
            jname, jtype = self.row_kind(row, index, seen)
            dh, origin = self.row_geometry(row, jtype, jname, names, csyms, values)
            self.check_variable(jtype, dh, qset, jname)
            mass = self.expression(row.get("mass", 0), names, jname, "mass")
            com = self.vector(row.get("com", [0, 0, 0]), 3, names, jname, "com")
            inertia = self.inertia(row.get("inertia", [0] * 6), names, jname)
            for field, exprs in (("mass", [mass]), ("com", com), ("inertia", inertia)):
                for e in exprs:
                    if not e.free_symbols.isdisjoint(qset):
                        raise self.error("may use constants but not coordinates", jname, field)
            self.check_inertial(mass, inertia, csyms, values, jname)
            body = self.body(row, jtype, jname)
            parsed.append((jname, jtype, row.get("parent"), dh, mass, com, inertia, origin, body))

        parents = []
        for index, (jname, _, parent, *_rest) in enumerate(parsed):
            if parent is None:
                parents.append(index - 1)
            elif parent == "base":
                parents.append(-1)
            elif isinstance(parent, str) and parent in seen:
                if parent == jname:
                    raise self.error("a joint cannot be its own parent", jname, "parent")
                parents.append(seen[parent])
            else:
                raise self.error(
                    f"unknown parent {parent!r}; use 'base' or a joint's name", jname, "parent"
                )
        order = self.topological_order(parents, [p[0] for p in parsed])
        new_index = {old: new for new, old in enumerate(order)}
        joints = []
        for old in order:
            jname, jtype, _, dh, mass, com, inertia, origin, body = parsed[old]
            parent = parents[old]
            joints.append(
                Joint(
                    name=jname,
                    type=jtype,
                    parent=new_index[parent] if parent >= 0 else -1,
                    mass=mass,
                    com=tuple(com),
                    inertia=tuple(inertia),
                    origin=origin,
                    body=body,
                    **dh,
                )
            )
        return tuple(joints)

    def row_kind(self, row: Mapping, index: int, seen: dict[str, int]) -> tuple[str, JointType]:
        """The name (recorded in ``seen``) and kind of joint row ``index``, its keys checked."""
        jname = row.get("name", f"joint{index + 1}")
        if not isinstance(jname, str) or not jname:
            raise self.error("'name' must be a non-empty string", f"#{index + 1}", "name")
        if jname in seen or jname == "base":
            raise self.error(
                "duplicate joint name" if jname != "base" else "'base' is reserved",
                jname,
                "name",
            )
        seen[jname] = index
        unknown = set(row) - _JOINT_KEYS
        if unknown:
            raise self.error(f"unknown field(s) {sorted(unknown)}", jname, sorted(unknown)[0])
        type_text = row.get("type")
        if type_text is None:
            raise self.error("missing field 'type' (revolute, prismatic or fixed)", jname, "type")
        try:
            jtype = JointType(type_text)
        except ValueError:
            raise self.error(
                f"type must be revolute, prismatic or fixed, not {type_text!r}", jname, "type"
            ) from None
        return jname, jtype

    def row_geometry(self, row: Mapping, jtype: JointType, jname: str, names, csyms, values):
        """The row's DH entries and, for a fixed row that gives one, its ``origin`` (else None)."""
        dh = {}
        origin = None
        if "origin" in row:
            given = [f for f in _DH_FIELDS if f in row]
            if jtype.kind.moves:
                raise self.error(
                    "only a fixed row may give 'origin' instead of DH entries", jname, "origin"
                )
            if given:
                raise self.error(
                    f"give either 'origin' or the DH entries, not both ({given[0]})",
                    jname,
                    "origin",
                )
            subs = {csyms[k]: sp.Float(v) for k, v in values.items()}
            origin = read_transform(
                row["origin"],
                lambda v, field, jname=jname: self.expression(v, csyms, jname, field),
                lambda message, field, jname=jname: self.error(message, jname, field),
                "origin",
                subs,
            )
            dh = {f: sp.Integer(0) for f in _DH_FIELDS}
        for field in _DH_FIELDS if origin is None else ():
            if field not in row:
                raise self.error(f"missing field '{field}'", jname, field)
            dh[field] = self.expression(row[field], names, jname, field)
        return dh, origin

    def body(self, row: Mapping, jtype: JointType, jname: str) -> bool:
        """Whether the row carries a body (docs/robot-files.md, "Rows without a body").

        ``body = false`` states there is none (no inertial values allowed then); without the
        key, a row has a body unless it is a fixed row that gives no mass, com nor inertia (a
        helper frame: its body could only ever be identified merged into its parent's, and a
        fit would otherwise be free to put mass there).
        """
        given = [f for f in _INERTIAL_FIELDS if f in row]
        if "body" not in row:
            return bool(given) or jtype.kind.moves
        body = row["body"]
        if not isinstance(body, bool):
            raise self.error(f"must be true or false, not {body!r}", jname, "body")
        if not body and given:
            raise self.error(
                f"a row with body = false carries no inertial values; remove '{given[0]}' "
                "or the 'body' key",
                jname,
                given[0],
            )
        return body

    def topological_order(self, parents: list[int], names: list[str]) -> list[int]:
        order: list[int] = []
        state = [0] * len(parents)  # 0 new, 1 on the current path, 2 done

        def visit(i: int):
            if state[i] == 2:
                return
            if state[i] == 1:
                raise self.error("the parents form a cycle", names[i], "parent")
            state[i] = 1
            if parents[i] >= 0:
                visit(parents[i])
            state[i] = 2
            order.append(i)

        for i in range(len(parents)):
            visit(i)
        return order

    def check_variable(self, jtype: JointType, dh, qset, jname: str):
        allowed = jtype.kind.variable
        for field, expr in dh.items():
            if field != allowed and not expr.free_symbols.isdisjoint(qset):
                if allowed is None:
                    why = "a fixed row has no coordinate"
                else:
                    why = f"a {jtype.value} row's coordinates belong in '{allowed}' only"
                raise self.error(why, jname, field)
        if allowed and dh[allowed].free_symbols.isdisjoint(qset):
            raise self.error(
                f"a {jtype.value} row needs a coordinate in '{allowed}' "
                "(or make it type = 'fixed')",
                jname,
                allowed,
            )

    def vector(self, raw, n: int, names, jname: str, field: str) -> list[sp.Expr]:
        if not isinstance(raw, list) or len(raw) != n:
            raise self.error(f"must be a list of {n} values", jname, field)
        return [self.expression(v, names, jname, field) for v in raw]

    def inertia(self, raw, names, jname: str) -> list[sp.Expr]:
        if isinstance(raw, list) and len(raw) == 3 and all(isinstance(r, list) for r in raw):
            rows = [self.vector(r, 3, names, jname, "inertia") for r in raw]
            matrix = sp.Matrix(rows)
            if any(
                sp.simplify(matrix[i, j] - matrix[j, i]) != 0 for i in range(3) for j in range(i)
            ):
                raise self.error("the inertia matrix is not symmetric", jname, "inertia")
            return [
                matrix[0, 0],
                matrix[1, 1],
                matrix[2, 2],
                matrix[0, 1],
                matrix[0, 2],
                matrix[1, 2],
            ]
        if not isinstance(raw, list) or len(raw) != 6:
            raise self.error(
                "must be [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] or a 3x3 list of lists", jname, "inertia"
            )
        return [self.expression(v, names, jname, "inertia") for v in raw]

    def check_inertial(self, mass, inertia, csyms, values, jname: str):
        subs = {csyms[k]: self.value_names[k] for k in values}
        m = self.real(mass.xreplace(subs), jname, "mass")
        if m < 0:
            raise self.error(f"mass must be finite and non-negative, got {m}", jname, "mass")
        xx, yy, zz, xy, xz, yz = (self.real(e.xreplace(subs), jname, "inertia") for e in inertia)
        matrix = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        if not np.all(np.isfinite(matrix)):
            raise self.error("inertia entries must be finite", jname, "inertia")
        moments = np.linalg.eigvalsh(matrix)
        smallest = moments.min()
        if smallest < -_INERTIA_TOL:
            raise self.error(
                f"the inertia is not positive semi-definite (smallest eigenvalue {smallest:.3g})",
                jname,
                "inertia",
            )
        self.check_triangle(moments, jname)

    def check_triangle(self, moments: np.ndarray, jname: str) -> None:
        """Principal moments of a rigid body: each at most the sum of the other two.

        Only a warning: identified parameter sets (not physically consistent) break it and still
        give a positive definite mass matrix. An inertia given in part (a principal moment of
        zero, as in tables that give only the moment about the joint axis) is not checked.
        """
        if self.shipped or moments.min() <= _INERTIA_TOL:
            return
        total = float(moments.sum())
        worst = float(2 * moments.max() - total)  # largest moment minus the other two
        if worst > _TRIANGLE_TOL * total + _INERTIA_TOL:
            shown = ", ".join(f"{v:.4g}" for v in sorted(moments))
            warnings.warn(
                f"{self.source}: joint '{jname}', field 'inertia': principal moments {shown} "
                "break the triangle inequality (each at most the sum of the other two): "
                "no rigid body has this inertia",
                RobotFileWarning,
                stacklevel=2,
            )
