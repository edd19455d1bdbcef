"""Finding robot files: the shipped models, a name or path resolved to a file, ``equivalent_to``.

:func:`resolve_equivalent` confines the file a model's ``equivalent_to`` may name (a shipped
model, or a ``.toml`` file inside the robot file's own folder). :mod:`dhdyn.io.robot_file_read`
reads the files and re-exports these names.
"""

from __future__ import annotations

import difflib
from pathlib import Path

from dhdyn.errors import RobotFileError
from dhdyn.model.robot_model import RobotModel

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


def shipped_models() -> list[str]:
    """Names of the models shipped with dhdyn, sorted."""
    return sorted(p.stem for p in MODELS_DIR.glob("*.toml"))


def resolve_model_path(name_or_path: str | Path) -> Path:
    """The file behind a shipped model name or a path; a clear error if there is none."""
    text = str(name_or_path)
    if text in shipped_models():
        return MODELS_DIR / f"{text}.toml"
    path = Path(text)
    if path.is_file():
        return path
    raise RobotFileError(
        f"no shipped model or file named '{text}'{did_you_mean(text, shipped_models())}; "
        f"shipped models: {', '.join(shipped_models())}"
    )


def did_you_mean(name: str, choices) -> str:
    """``"; did you mean 'puma560'?"`` for a near miss among ``choices``, else ``""``."""
    close = difflib.get_close_matches(str(name), list(choices), n=3, cutoff=0.6)
    if not close:
        return ""
    return "; did you mean " + " or ".join(f"'{c}'" for c in close) + "?"


def resolve_equivalent(model: RobotModel) -> Path:
    """The robot file a model's ``equivalent_to`` names, confined so that a file cannot make
    dhdyn open an arbitrary path.

    Allowed: a shipped model name (``davinci-xi-reduced``), or a relative path to a ``.toml``
    file inside the robot file's own folder (``reduced.toml``, ``variants/reduced.toml``).
    Refused: absolute paths, paths that leave that folder (``..``, a symbolic link out of it),
    other suffixes; a model without a file may only name shipped models.

    Raises
    ------
    RobotFileError
        Naming the file and the field, for any other value.
    """
    raw = model.equivalent_to
    source = model.source

    def refuse(why: str) -> RobotFileError:
        return RobotFileError(
            f"{why}; equivalent_to names a shipped model ({', '.join(shipped_models())}) or a "
            ".toml file in the robot file's own folder",
            source=source,
            field="equivalent_to",
        )

    if not isinstance(raw, str) or not raw:
        raise refuse(f"{raw!r} is not a model name")
    if raw in shipped_models():
        return MODELS_DIR / f"{raw}.toml"
    if not model.path:
        raise refuse(f"'{raw}' is not a shipped model")
    relative = Path(raw)
    if relative.is_absolute() or relative.drive or relative.suffix != ".toml":
        raise refuse(f"'{raw}' is not a shipped model or a relative .toml path")
    folder = Path(model.path).resolve().parent
    target = (folder / relative).resolve()
    if not target.is_relative_to(folder):
        raise refuse(f"'{raw}' leads outside the folder {folder}")
    if not target.is_file():
        raise refuse(f"'{raw}' is no file in {folder}")
    return target
