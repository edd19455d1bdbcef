"""Finite differences: derivatives of any function of batched states, sharing no dhdyn code."""

from __future__ import annotations

import numpy as np


def central(f, x, h):
    """d f / d x by five-point central differences: f maps (N, dof) -> (N, m); returns
    (N, m, dof). Truncation ~h^4 f^(5) / 30, rounding ~eps |f| / h."""
    cols = []
    for e in np.eye(x.shape[1]):
        d1 = f(x + h * e) - f(x - h * e)
        d2 = f(x + 2 * h * e) - f(x - 2 * h * e)
        cols.append((8 * d1 - d2) / (12 * h))
    return np.stack(cols, axis=-1)
