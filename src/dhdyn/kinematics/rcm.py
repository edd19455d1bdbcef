"""Remote centre of motion (RCM) and kinematic equivalence checks.

A robot file's ``[rcm]`` table says that the axis of one joint (the tool shaft of the da Vinci
arm: the insertion axis z_4) passes through a fixed point of the base frame. These functions
measure how far it misses, numerically over many configurations and symbolically.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from dhdyn.kinematics.forward import joint_axes_in_base
from dhdyn.kinematics.symbolic import symbolic_frames
from dhdyn.ops import NUMPY
from dhdyn.states import check_states


def rcm_error(robot, q) -> np.ndarray:
    """Distance of the RCM joint's axis from the RCM point.

    Parameters
    ----------
    robot : Robot
        A robot whose file has an ``[rcm]`` table.
    q : array_like, shape (dof,) or (N, dof)

    Returns
    -------
    ndarray, shape () or (N,)
        Metres.
    """
    spec = robot.model.rcm
    if spec is None:
        raise ValueError(f"{robot.name} declares no remote centre of motion ([rcm] table)")
    q, batched = check_states("q", q, robot.dof)
    world = robot.numeric_kinematics.world(q)
    z, point = joint_axes_in_base(robot.model, world, NUMPY)[spec.joint]
    offset = np.asarray(spec.point) - point
    dist = np.linalg.norm(np.cross(offset, z), axis=-1) / np.linalg.norm(z, axis=-1)
    return dist if batched else dist[0]


@dataclass
class Equivalence:
    """Largest tool-pose difference of two robots over random configurations."""

    max_position_error: float
    max_rotation_error: float
    samples: int


def pose_difference(robot, other, q: np.ndarray) -> Equivalence:
    """Compare the last-frame poses of two robots with the same coordinates, at q (N, dof)."""
    if robot.dof != other.dof:
        raise ValueError(f"{robot.name} has {robot.dof} coordinates, {other.name} {other.dof}")
    T1 = robot.forward_kinematics(q)
    T2 = other.forward_kinematics(q)
    pos = np.abs(T1[:, :3, 3] - T2[:, :3, 3]).max()
    rot = np.abs(T1[:, :3, :3] - T2[:, :3, :3]).max()
    return Equivalence(float(pos), float(rot), int(q.shape[0]))


def is_trig_zero(expr: sp.Expr) -> bool:
    """Decide whether a polynomial in sines and cosines is identically zero.

    Sines and cosines of sums are expanded into those of single symbols; each pair becomes
    polynomial variables (s, c) and the polynomial is reduced modulo s**2 + c**2 - 1 (a Groebner
    basis, since the pairs share no variable). A zero remainder is a proof; this is much faster
    than ``simplify`` and never gives a false zero.
    """
    if expr == 0:
        return True
    expr = sp.expand(sp.expand_trig(sp.expand(expr)))
    if expr == 0:
        return True
    replace, relations = {}, []
    for f in expr.atoms(sp.sin, sp.cos):
        (arg,) = f.args
        if not arg.is_Symbol:
            return sp.simplify(expr) == 0  # not a plain angle: fall back
        if arg not in {k.args[0] for k in replace}:
            s_, c_ = sp.Dummy(f"s_{arg}"), sp.Dummy(f"c_{arg}")
            replace[sp.sin(arg)] = s_
            replace[sp.cos(arg)] = c_
            relations.append(s_**2 + c_**2 - 1)
    poly = sp.expand(expr.xreplace(replace))
    if not relations:
        return poly == 0
    gens = sorted({g for r in relations for g in r.free_symbols}, key=str)
    others = sorted(poly.free_symbols - set(gens), key=str)
    _, remainder = sp.reduced(poly, relations, *gens, *others)
    return sp.expand(remainder) == 0


def symbolic_rcm_residual(model) -> sp.Matrix:
    """The cross product (P - p_axis) x z_axis with every constant symbolic, simplified.

    A zero vector proves the RCM for all coordinates and all geometry.
    """
    spec = model.rcm
    if spec is None:
        raise ValueError(f"{model.name} declares no remote centre of motion ([rcm] table)")
    frames = symbolic_frames(model)
    joint = model.joints[spec.joint]
    if model.convention.value == "modified":
        T = frames[spec.joint]
    elif joint.parent >= 0:
        T = frames[joint.parent]
    else:
        T = sp.eye(4)
    z, p = T[:3, 2], T[:3, 3]
    residual = (sp.Matrix(spec.point) - p).cross(z)
    return residual.applyfunc(lambda e: 0 if is_trig_zero(e) else e)


def symbolic_pose_difference(model, other) -> sp.Matrix:
    """T_model(q) - T_other(q) for symbolic constants and coordinates (matched by position)."""
    T1 = symbolic_frames(model)[-1]
    T2 = symbolic_frames(other)[-1]
    T2 = T2.subs(dict(zip(other.q, model.q, strict=True)))
    diff = T1 - T2
    return diff.applyfunc(lambda e: 0 if is_trig_zero(e) else e)
