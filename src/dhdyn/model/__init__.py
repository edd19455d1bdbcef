"""Robot descriptions: the safe expression parser and the immutable model.

The model layer reads no file format: the robot-file reader is :mod:`dhdyn.io` (its
``load_model`` and ``model_from_dict``), which builds the models defined here."""

from dhdyn.model.expressions import ExpressionError, parse_expression
from dhdyn.model.robot_model import (
    Convention,
    Coupling,
    Joint,
    JointType,
    Limits,
    RcmSpec,
    RobotModel,
)

__all__ = [
    "Convention",
    "Coupling",
    "ExpressionError",
    "Joint",
    "JointType",
    "Limits",
    "RcmSpec",
    "RobotModel",
    "parse_expression",
]
