"""Robot files in and out: the formats dhdyn reads a model from and writes a model to.

The model layer (:mod:`dhdyn.model`) reads no format; this layer reads files into a
:class:`~dhdyn.model.RobotModel` and writes files from one.

- Robot files (TOML): :mod:`dhdyn.io.robot_file_read` reads and checks one
  (:func:`load_model`, :func:`model_from_dict`; its ``[[joints]]`` rows in
  :mod:`dhdyn.io.robot_file_joints`); :mod:`dhdyn.io.model_files` finds the file behind a
  shipped model's name or an ``equivalent_to``.
- URDF: :mod:`dhdyn.io.urdf_read` parses the untrusted XML, :mod:`dhdyn.io.urdf_import`
  builds the DH rows of a robot file from it, :mod:`dhdyn.io.urdf_write` writes a robot as
  URDF.
"""

from dhdyn.io.model_files import resolve_equivalent, resolve_model_path, shipped_models
from dhdyn.io.robot_file_read import load_model, model_from_dict

__all__ = [
    "load_model",
    "model_from_dict",
    "resolve_equivalent",
    "resolve_model_path",
    "shipped_models",
]
