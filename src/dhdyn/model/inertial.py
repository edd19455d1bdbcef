"""A body's inertial parameters in the two forms dhdyn uses, and the conversions between them.

The robot file gives each link's mass m, centre of mass c and inertia tensor I_C about the centre
of mass, all in the row's own DH frame. The dynamics are linear in the *standard* (barycentric)
parameters of each body, 10 per body, in that same frame:

    pi = (m, m c_x, m c_y, m c_z, Ixx, Iyy, Izz, Ixy, Ixz, Iyz)

where the inertia entries are those of the tensor about the frame's origin (parallel axis
theorem, Siciliano eq. 7.60): I_O = I_C + m (c^T c E - c c^T); off-diagonal entries are tensor
entries, as in the robot file and URDF. The inertia order is the robot file's.

The functions take and return plain numbers, NumPy arrays (a leading batch axis is fine) or
sympy expressions: the arithmetic is written once.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

BODY_FIELDS = ("m", "mx", "my", "mz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
"""Names of the 10 standard parameters of a body, in their order in pi."""

BODY_UNITS = ("kg", "kg m", "kg m", "kg m") + ("kg m^2",) * 6
"""SI units of :data:`BODY_FIELDS`."""


def _is_symbolic(*values) -> bool:
    return any(isinstance(v, sp.Basic) for v in values)


def parameters_from_inertial(mass, com, inertia):
    """The 10 standard parameters of a body from its mass, centre of mass and inertia about it.

    Parameters
    ----------
    mass : float, array of shape (...) or sympy expression
    com : sequence of 3, or array of shape (..., 3)
        Centre of mass in the body's frame.
    inertia : sequence of 6, or array of shape (..., 6)
        ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the centre of mass, in the same frame.

    Returns
    -------
    ndarray, shape (..., 10), or tuple of 10 sympy expressions (for symbolic input)
        ``(m, m cx, m cy, m cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz)``, the inertia about the origin.

    Examples
    --------
    >>> parameters_from_inertial(2.0, [0.0, 0.0, 0.5], [0.1, 0.1, 0.02, 0, 0, 0]).tolist()
    [2.0, 0.0, 0.0, 1.0, 0.6, 0.6, 0.02, 0.0, 0.0, 0.0]
    """
    symbolic = _is_symbolic(mass, *com, *inertia) if not isinstance(com, np.ndarray) else False
    if not symbolic:
        mass = np.asarray(mass, dtype=float)
        com = np.asarray(com, dtype=float)
        inertia = np.asarray(inertia, dtype=float)
        cx, cy, cz = com[..., 0], com[..., 1], com[..., 2]
        xx, yy, zz, xy, xz, yz = (inertia[..., k] for k in range(6))
    else:
        cx, cy, cz = com
        xx, yy, zz, xy, xz, yz = inertia
    # I_O = I_C + m (c^T c E - c c^T)
    entries = (
        mass,
        mass * cx,
        mass * cy,
        mass * cz,
        xx + mass * (cy**2 + cz**2),
        yy + mass * (cx**2 + cz**2),
        zz + mass * (cx**2 + cy**2),
        xy - mass * cx * cy,
        xz - mass * cx * cz,
        yz - mass * cy * cz,
    )
    if symbolic:
        return entries
    return np.stack(np.broadcast_arrays(*entries), axis=-1)


def inertial_from_parameters(pi):
    """Mass, centre of mass and inertia about the centre of mass from the 10 standard parameters.

    Parameters
    ----------
    pi : sequence of 10, or array of shape (..., 10)
        ``(m, m cx, m cy, m cz, Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the frame's origin.

    Returns
    -------
    mass : float or ndarray, shape (...)
    com : ndarray, shape (..., 3)
    inertia : ndarray, shape (..., 6)
        ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)`` about the centre of mass.
        (Symbolic input gives an expression, a tuple of 3 and a tuple of 6.)

    Raises
    ------
    ValueError
        For a zero (or negative) mass with a nonzero first moment m c: no centre of mass.
        A massless body with m c = 0 gets c = 0.

    Examples
    --------
    >>> m, c, I = inertial_from_parameters([2.0, 0, 0, 1.0, 0.6, 0.6, 0.02, 0, 0, 0])
    >>> float(m), c.tolist(), I.round(12).tolist()
    (2.0, [0.0, 0.0, 0.5], [0.1, 0.1, 0.02, 0.0, 0.0, 0.0])
    """
    if _is_symbolic(*pi) if not isinstance(pi, np.ndarray) else False:
        m, hx, hy, hz, xx, yy, zz, xy, xz, yz = pi
        cx, cy, cz = hx / m, hy / m, hz / m
        inertia = (
            xx - m * (cy**2 + cz**2),
            yy - m * (cx**2 + cz**2),
            zz - m * (cx**2 + cy**2),
            xy + m * cx * cy,
            xz + m * cx * cz,
            yz + m * cy * cz,
        )
        return m, (cx, cy, cz), inertia
    pi = np.asarray(pi, dtype=float)
    if pi.shape[-1:] != (10,):
        raise ValueError(f"standard parameters must have shape (..., 10); got {pi.shape}")
    m = pi[..., 0]
    h = pi[..., 1:4]
    massless = m <= 0
    if np.any(massless & np.any(h != 0, axis=-1)):
        raise ValueError(
            "a body with zero or negative mass has a nonzero first moment m*c: "
            "it has no centre of mass"
        )
    c = np.divide(h, np.where(massless, 1.0, m)[..., None])
    c = np.where(massless[..., None], 0.0, c)
    cx, cy, cz = c[..., 0], c[..., 1], c[..., 2]
    inertia = np.stack(
        [
            pi[..., 4] - m * (cy**2 + cz**2),
            pi[..., 5] - m * (cx**2 + cz**2),
            pi[..., 6] - m * (cx**2 + cy**2),
            pi[..., 7] + m * cx * cy,
            pi[..., 8] + m * cx * cz,
            pi[..., 9] + m * cy * cz,
        ],
        axis=-1,
    )
    return m, c, inertia


def pseudo_inertia(pi):
    """The 4x4 pseudo-inertia matrix of a body; positive semidefinite iff physically consistent.

    J = [[Sigma, h], [h^T, m]] with h = m c and Sigma = tr(I_O)/2 E - I_O, the second moment of
    the mass distribution about the frame's origin (Wensing, Kim and Slotine, 2018).

    Parameters
    ----------
    pi : sequence of 10, or array of shape (..., 10)

    Returns
    -------
    ndarray, shape (..., 4, 4) (sympy.Matrix for symbolic input)
    """
    if _is_symbolic(*pi) if not isinstance(pi, np.ndarray) else False:
        m, hx, hy, hz, xx, yy, zz, xy, xz, yz = pi
        inertia = sp.Matrix([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        sigma = inertia.trace() / 2 * sp.eye(3) - inertia
        J = sp.zeros(4, 4)
        J[:3, :3] = sigma
        J[:3, 3] = sp.Matrix([hx, hy, hz])
        J[3, :3] = sp.Matrix([[hx, hy, hz]])
        J[3, 3] = m
        return J
    pi = np.asarray(pi, dtype=float)
    xx, yy, zz, xy, xz, yz = (pi[..., k] for k in range(4, 10))
    inertia = np.stack(
        [np.stack([xx, xy, xz], -1), np.stack([xy, yy, yz], -1), np.stack([xz, yz, zz], -1)], -2
    )
    trace = xx + yy + zz
    J = np.zeros(pi.shape[:-1] + (4, 4))
    J[..., :3, :3] = trace[..., None, None] / 2 * np.eye(3) - inertia
    J[..., :3, 3] = pi[..., 1:4]
    J[..., 3, :3] = pi[..., 1:4]
    J[..., 3, 3] = pi[..., 0]
    return J


def body_parameters(joint) -> tuple:
    """The 10 standard parameters of the link a DH row carries, as sympy expressions.

    Parameters
    ----------
    joint : dhdyn.model.Joint

    Returns
    -------
    tuple of 10 sympy.Expr
        In the model's constant symbols (substitute ``model.constant_values`` for numbers).
    """
    return parameters_from_inertial(joint.mass, tuple(joint.com), tuple(joint.inertia))
