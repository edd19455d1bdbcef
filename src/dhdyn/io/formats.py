"""The formats :func:`dhdyn.load` reads, by suffix: the one place a path's suffix picks a reader.

A new format is a reader, ``reader(path, constants=None, gravity=None) -> RobotModel``, in a
module of ``io/``, and its suffix in :data:`READERS` (ARCHITECTURE.md, "Where things go").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

from dhdyn.errors import RobotFileError
from dhdyn.io.model_files import resolve_model_path
from dhdyn.io.robot_file_read import load_model
from dhdyn.lazy import lazy_module
from dhdyn.model.robot_model import RobotModel

urdf_import = lazy_module("dhdyn.io.urdf_import")  # start-up: defusedxml and the URDF checks


def _urdf(path: Path, constants=None, gravity=None) -> RobotModel:
    return urdf_import.load_urdf(path, constants=constants, gravity=gravity)


READERS: dict[str, Callable[..., RobotModel]] = {".toml": load_model, ".urdf": _urdf}
"""Suffix (lower case) -> the reader of files with it."""


def read_model(
    name_or_path: str | Path,
    constants: Mapping[str, float] | None = None,
    gravity: tuple[float, float, float] | None = None,
) -> RobotModel:
    """The model of a shipped model's name or of a file, read by the reader of its suffix.

    Parameters
    ----------
    name_or_path : str or Path
        A shipped model name (``"davinci-xi"``) or the path of a file with a suffix of
        :data:`READERS` (``.toml``, ``.urdf``, in any case).
    constants : mapping of str to float, optional
        Values overriding the file's defaults; an unknown name is an error.
    gravity : sequence of 3 float, optional
        Gravity (m/s^2), overriding the file's.

    Returns
    -------
    RobotModel

    Raises
    ------
    RobotFileError
        For a name that is no shipped model or file, a suffix no reader reads (naming the file
        and the suffixes read), or any problem of the file.
    """
    path = resolve_model_path(name_or_path)
    reader = READERS.get(path.suffix.lower())
    if reader is None:
        suffix = f"the suffix '{path.suffix}'" if path.suffix else "no suffix"
        raise RobotFileError(
            f"a file with {suffix} is no format dhdyn reads; dhdyn.load reads "
            f"{', '.join(READERS)} files and the shipped models by name",
            source=path.name,
        )
    return reader(path, constants=constants, gravity=gravity)
