"""Symbolic forward kinematics: the same composition of DH transforms, on sympy."""

from __future__ import annotations

import sympy as sp

from dhdyn.kinematics.forward import base_transforms, local_transforms
from dhdyn.model.parameters import symbolic_parameters
from dhdyn.model.robot_model import RobotModel
from dhdyn.ops import SYMPY
from dhdyn.simplify import display_matrix


def symbolic_frames(model: RobotModel, substitute: bool = False) -> list[sp.Matrix]:
    """Homogeneous transforms (4x4 sympy) of frames 1..n in frame 0, in the coordinates.

    Parameters
    ----------
    substitute : bool
        Replace the constants by their values.
    """
    params = symbolic_parameters(model, substitute=substitute)
    values = model.coupling.values
    if substitute:
        values = values.xreplace(model.constant_values)
    world = base_transforms(model, local_transforms(model, params, list(values), SYMPY), SYMPY)
    out = []
    for R, p in world:
        T = sp.eye(4)
        T[:3, :3] = R
        T[:3, 3] = p
        out.append(T)
    return out


def symbolic_forward_kinematics(
    model: RobotModel, substitute: bool = False, simplify: bool = True
) -> sp.Matrix:
    """Pose (4x4 sympy) of the tool in the world (the last frame in frame 0 without
    ``[base]`` and ``[tool]``); ``simplify`` gives display forms
    (:func:`dhdyn.simplify.display_matrix`)."""
    T = symbolic_frames(model, substitute)[-1]
    if model.base is not None or model.tool is not None:
        subs = model.constant_values if substitute else {}
        for transform, left in ((model.tool, False), (model.base, True)):
            if transform is not None:
                M = transform.substituted(subs).matrix
                T = M * T if left else T * M
    return display_matrix(T) if simplify else T
