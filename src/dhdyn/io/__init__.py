"""Robot files in and out: the formats dhdyn reads a model from and writes a model to.

The model layer (:mod:`dhdyn.model`) reads no format; this layer reads files into a
:class:`~dhdyn.model.RobotModel` and writes files from one.

- :mod:`dhdyn.io.formats`: :func:`read_model`, what :func:`dhdyn.load` calls, picks the
  reader by the file's suffix (:data:`~dhdyn.io.formats.READERS`).
- Robot files (TOML): :mod:`dhdyn.io.robot_file_read` reads and checks one
  (:func:`load_model`, :func:`model_from_dict`; its ``[[joints]]`` rows in
  :mod:`dhdyn.io.robot_file_joints`); :mod:`dhdyn.io.model_files` finds the file behind a
  shipped model's name or an ``equivalent_to``; :mod:`dhdyn.io.robot_file_write` is the one
  writer (:func:`dumps`, :func:`write_toml`, :func:`toml_string`), for the identified robot
  file and the URDF import alike.
- URDF: :mod:`dhdyn.io.urdf_read` parses the untrusted XML, :mod:`dhdyn.io.urdf_import`
  builds the DH rows of a robot file from it (``import_urdf``, ``load_urdf``,
  ``write_robot_file``; its tables in :mod:`dhdyn.io.urdf_tables`), :mod:`dhdyn.io.urdf_write`
  writes a robot as URDF (``urdf_from_robot``). They are imported on use (``from
  dhdyn.io.urdf_import import import_urdf``), not by ``import dhdyn``.
"""

from dhdyn.io.formats import READERS, read_model
from dhdyn.io.model_files import resolve_equivalent, resolve_model_path, shipped_models
from dhdyn.io.robot_file_read import load_model, model_from_dict
from dhdyn.io.robot_file_write import dumps, toml_string, write_toml

__all__ = [
    "READERS",
    "dumps",
    "load_model",
    "model_from_dict",
    "read_model",
    "resolve_equivalent",
    "resolve_model_path",
    "shipped_models",
    "toml_string",
    "write_toml",
]
