"""A robot model's numbers, ready for an algorithm: numeric (floats) or symbolic (sympy).

The recursions take one :class:`RowParameters` per DH row: the row's fixed DH entries (the one
holding the joint variable is ``None`` and is filled from the joint values at call time), its
mass, centre of mass and inertia. :class:`NumericCoupling` evaluates the coupling q_joint(q),
J(q) and (dJ/dt) qd on batches of states.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from dhdyn.model.robot_model import JointType, RobotModel

_FIELDS = ("d", "theta", "a", "alpha")


@dataclass(frozen=True)
class RowParameters:
    """One row's numbers. ``variable`` names the DH field the joint value goes into."""

    d: Any
    theta: Any
    a: Any
    alpha: Any
    variable: str | None
    mass: Any
    com: Any
    inertia: Any
    type: JointType
    origin: Any = None
    """(R, p) of a fixed row given by a transform, in the backend's form; else ``None``."""

    def entries(self, joint_value):
        """(d, theta, a, alpha) with the joint value placed in the variable field."""
        values = {f: getattr(self, f) for f in _FIELDS}
        if self.variable is not None:
            values[self.variable] = joint_value
        return values["d"], values["theta"], values["a"], values["alpha"]


def _variable_field(joint) -> str | None:
    return joint.type.kind.variable


def numeric_parameters(model: RobotModel) -> tuple[RowParameters, ...]:
    """Float parameters of every row, with the model's constant values substituted."""
    subs = model.constant_values
    rows = []
    for joint in model.joints:
        var = _variable_field(joint)
        entries = {
            f: None if f == var else float(getattr(joint, f).xreplace(subs)) for f in _FIELDS
        }
        rows.append(
            RowParameters(
                **entries,
                variable=var,
                mass=float(joint.mass.xreplace(subs)),
                com=np.array([float(c.xreplace(subs)) for c in joint.com]),
                inertia=np.array(joint.inertia_matrix.xreplace(subs), dtype=float),
                type=joint.type,
                origin=None if joint.origin is None else joint.origin.numeric(subs),
            )
        )
    return tuple(rows)


def symbolic_parameters(model: RobotModel, substitute: bool = False) -> tuple[RowParameters, ...]:
    """sympy parameters of every row; ``substitute`` replaces the constants by their values."""
    subs = model.constant_values if substitute else {}

    def s(expr):
        return expr.xreplace(subs) if subs else expr

    rows = []
    for joint in model.joints:
        var = _variable_field(joint)
        entries = {f: None if f == var else s(getattr(joint, f)) for f in _FIELDS}
        rows.append(
            RowParameters(
                **entries,
                variable=var,
                mass=s(joint.mass),
                com=sp.Matrix([s(c) for c in joint.com]),
                inertia=s(joint.inertia_matrix),
                type=joint.type,
                origin=None if joint.origin is None else (s(joint.origin.R), s(joint.origin.p)),
            )
        )
    return tuple(rows)


def numeric_base_tool(model: RobotModel):
    """(base, tool) as float (R (3, 3), p (3,)) pairs, ``None`` where the model has none."""
    subs = model.constant_values
    return tuple(None if t is None else t.numeric(subs) for t in (model.base, model.tool))


def symbolic_base_tool(model: RobotModel, substitute: bool = False):
    """(base, tool) as sympy (R, p) pairs, ``None`` where the model has none."""
    subs = model.constant_values if substitute else {}
    return tuple(
        None if t is None else (t.R.xreplace(subs), t.p.xreplace(subs))
        for t in (model.base, model.tool)
    )


class NumericCoupling:
    """Batched evaluation of the coupling of a model with its constants substituted.

    Affine couplings (the usual case, the parallelogram among them) are a constant matrix
    product; others are evaluated through ``sympy.lambdify`` of the model's own expressions
    (built by the safe parser, so no file content is ever executed).
    """

    def __init__(self, model: RobotModel):
        coupling = model.coupling
        subs = model.constant_values
        self.dof = model.dof
        self.n_joints = model.n_joints
        self.is_affine = coupling.is_affine
        if self.is_affine:
            self.J = np.array(coupling.J.xreplace(subs), dtype=float).reshape(
                self.n_joints, self.dof
            )
            self.offset = np.array(coupling.offset.xreplace(subs), dtype=float).reshape(-1)
        else:
            args = list(model.q)
            self._values = _vectorized(coupling.values.xreplace(subs), args)
            self._J = _vectorized(coupling.J.xreplace(subs), args)
            self._Jdot_qd = _vectorized(coupling.Jdot_qd.xreplace(subs), args + list(coupling.qd))

    def values(self, q: np.ndarray) -> np.ndarray:
        """Joint values, shape (N, joints), for q of shape (N, dof)."""
        if self.is_affine:
            return q @ self.J.T + self.offset
        return self._values(q)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q), shape (joints, dof) when affine, else (N, joints, dof)."""
        if self.is_affine:
            return self.J
        return self._J(q)

    def rates(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Joint rates J qd, shape (N, joints)."""
        if self.is_affine:
            return qd @ self.J.T
        return np.einsum("nij,nj->ni", self._J(q), qd)

    def accelerations(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint accelerations J qdd + (dJ/dt) qd, shape (N, joints)."""
        if self.is_affine:
            return qdd @ self.J.T
        return np.einsum("nij,nj->ni", self._J(q), qdd) + self._Jdot_qd(np.hstack([q, qd]))


def _vectorized(matrix: sp.Matrix, args):
    """A function of a (N, len(args)) array returning (N, rows) or (N, rows, cols)."""
    shape = matrix.shape
    funcs = [sp.lambdify(args, entry, modules="numpy") for entry in matrix]

    def evaluate(x: np.ndarray) -> np.ndarray:
        cols = [x[:, k] for k in range(x.shape[1])]
        out = np.empty((x.shape[0], len(funcs)))
        for k, f in enumerate(funcs):
            out[:, k] = f(*cols)
        return out.reshape((x.shape[0],) + shape) if shape[1] > 1 else out

    return evaluate
