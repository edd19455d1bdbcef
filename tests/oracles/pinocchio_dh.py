"""A Pinocchio model built by hand from a DH table, for comparing dhdyn with Pinocchio.

Each DH row is split as ``pre * joint motion * post``:

- standard, revolute:  [] Rz(theta) [Tz(d) Tx(a) Rx(alpha)]
- standard, prismatic: [Rz(theta)] Tz(d) [Tx(a) Rx(alpha)]
- modified, revolute:  [Rx(alpha) Tx(a)] Rz(theta) [Tz(d)]
- modified, prismatic: [Rx(alpha) Tx(a) Rz(theta)] Tz(d) []

so the Pinocchio joint frame of row i is the parent's DH frame times ``pre`` (for standard DH
that is frame i-1: the joint turns about z_{i-1}), the joint placement is the parent row's
``post`` times this row's ``pre``, and the link's inertia (given in DH frame i) is placed by
``post``. A fixed row adds no joint: its link joins its parent's body, placed by the parent's
``post`` times the whole fixed transform. The Pinocchio configuration is the rows' joint
variables q_joint (``robot.joint_values(q)``), one per non-fixed row, in row order.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def _rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _rot_x(t):
    c, s = np.cos(t), np.sin(t)
    return pin.SE3(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))


def _trans(x, y, z):
    return pin.SE3(np.eye(3), np.array([x, y, z], dtype=float))


def _product(parts):
    out = pin.SE3.Identity()
    for p in parts:
        out = out * p
    return out


def _split(kind, convention, d, theta, a, alpha):
    """(pre, post) placements around the joint motion of one row (see the module text)."""
    if convention == "standard":
        if kind == "revolute":
            return pin.SE3.Identity(), _product([_trans(0, 0, d), _trans(a, 0, 0), _rot_x(alpha)])
        if kind == "prismatic":
            return _rot_z(theta), _product([_trans(a, 0, 0), _rot_x(alpha)])
        full = [_rot_z(theta), _trans(0, 0, d), _trans(a, 0, 0), _rot_x(alpha)]
    else:
        if kind == "revolute":
            return _product([_rot_x(alpha), _trans(a, 0, 0)]), _trans(0, 0, d)
        if kind == "prismatic":
            return _product([_rot_x(alpha), _trans(a, 0, 0), _rot_z(theta)]), pin.SE3.Identity()
        full = [_rot_x(alpha), _trans(a, 0, 0), _rot_z(theta), _trans(0, 0, d)]
    return pin.SE3.Identity(), _product(full)


def pinocchio_from_dh(model) -> tuple[pin.Model, list[int]]:
    """A ``pin.Model`` of a dhdyn RobotModel (constants substituted), and its moving rows.

    See :func:`pinocchio_with_frames`, which also returns where each row's frame is.
    """
    pm, moving, _ = pinocchio_with_frames(model)
    return pm, moving


def pinocchio_with_frames(model) -> tuple[pin.Model, list[int], list[tuple[int, pin.SE3]]]:
    """A ``pin.Model`` of a dhdyn RobotModel (constants substituted), and its moving rows.

    Parameters
    ----------
    model : dhdyn.model.RobotModel
        Standard or modified DH, chain or tree.

    Returns
    -------
    pin_model : pinocchio.Model
        Gravity set to the model's.
    moving : list of int
        The non-fixed rows, in the order of the Pinocchio joints (configuration entries):
        depth first, which is the rows' order for a chain but not always for a tree.
    frames : list of (int, pinocchio.SE3)
        Per row: the Pinocchio joint its DH frame moves with, and that frame in the joint's.
    """
    subs = model.constant_values
    convention = str(model.convention)
    pm = pin.Model()
    pm.gravity = pin.Motion(np.array(model.gravity, dtype=float), np.zeros(3))
    # Per row: (Pinocchio joint the row's frame moves with, that frame in the joint frame).
    frames: list[tuple[int, pin.SE3] | None] = [None] * model.n_joints
    moving = []
    for index in _depth_first(model):
        joint = model.joints[index]
        kind = str(joint.type)
        entries = {}
        for field in ("d", "theta", "a", "alpha"):
            expr = getattr(joint, field).subs(subs)
            entries[field] = None if expr.free_symbols else float(expr)
        parent_joint, parent_frame = (
            frames[joint.parent] if joint.parent >= 0 else (0, pin.SE3.Identity())
        )
        pre, post = _split(kind, convention, **entries)
        if kind == "fixed":
            frames[index] = (parent_joint, parent_frame * post)
        else:
            model_type = pin.JointModelRZ() if kind == "revolute" else pin.JointModelPZ()
            jid = pm.addJoint(parent_joint, model_type, parent_frame * pre, joint.name)
            frames[index] = (jid, post)
            moving.append(index)
        jid, placement = frames[index]
        mass = float(joint.mass.subs(subs))
        com = np.array([float(c.subs(subs)) for c in joint.com])
        inertia = np.array(joint.inertia_matrix.subs(subs), dtype=float)
        pm.appendBodyToJoint(jid, pin.Inertia(mass, com, inertia), placement)
    return pm, moving, frames


def _depth_first(model) -> list[int]:
    """Rows in depth-first order, each subtree contiguous: Pinocchio's algorithms (crba) assume
    that a joint's subtree is the run of joints after it, which a tree's file order (parents
    before children, siblings interleaved) need not be."""
    order: list[int] = []

    def visit(i):
        order.append(i)
        for child in model.children[i]:
            visit(child)

    for i, joint in enumerate(model.joints):
        if joint.parent < 0:
            visit(i)
    return order


def full_mass_matrix(pin_model: pin.Model, q_joint: np.ndarray) -> np.ndarray:
    """``pin.crba`` fills the upper triangle; return the full symmetric matrix."""
    data = pin_model.createData()
    M = np.array(pin.crba(pin_model, data, q_joint))
    return np.triu(M) + np.triu(M, 1).T
