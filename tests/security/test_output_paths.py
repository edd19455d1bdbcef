"""Where a robot file can make dhdyn write or read (issue 9, class 3): default outputs stay in
one sanitised folder or file named after the model, a replaced output is announced on stderr,
and ``equivalent_to`` opens only shipped models or files beside the robot file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import dhdyn
from dhdyn.cli.common import OUTPUT_ROOT, default_file, default_output
from dhdyn.cli.main import main
from dhdyn.errors import RobotFileError
from dhdyn.io.robot_file_read import resolve_equivalent
from dhdyn.text import file_component

MODELS = Path(dhdyn.__file__).parent / "models"
POLAR = (MODELS / "polar.toml").read_text(encoding="utf-8")
HOSTILE_NAMES = ["../escaped", "../../escaped", "/tmp/dhdyn-absolute", "a/../../b", "..", "NUL"]


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """An empty working folder inside tmp_path (so an escape lands in tmp_path, visibly)."""
    work = tmp_path / "deep" / "work"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    return work


def _model(folder: Path, name: str, stem: str = "robot") -> Path:
    path = folder / f"{stem}.toml"
    path.write_text(POLAR.replace('name = "polar"', f"name = {json.dumps(name)}"))
    return path


def _files_outside(root: Path, allowed: Path) -> list[Path]:
    return [
        p
        for p in root.rglob("*")
        if p.is_file() and allowed not in p.parents and p.suffix != ".toml"
    ]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_default_outputs_are_one_component(name):
    component = file_component(name)
    assert "/" not in component and "\\" not in component and not component.startswith(".")
    assert default_output(name, "sim") == OUTPUT_ROOT / component / "sim"
    assert default_file(name, ".fmu") == Path(component + ".fmu")
    assert default_file(name, ".fmu").parent == Path(".")


@pytest.mark.parametrize("name", ["../escaped", "/tmp/dhdyn-absolute-x"])
def test_exports_write_only_where_they_should(tmp_path, workdir, name):
    model = _model(tmp_path, name)
    assert main(["export-urdf", str(model)]) == 0
    assert main(["export-fmu", str(model), "--binary", "none"]) == 0
    component = file_component(name)
    written = sorted(str(p.relative_to(workdir)) for p in workdir.rglob("*") if p.is_file())
    assert written == [f"{component}.fmu", f"{component}.urdf"]
    assert _files_outside(tmp_path, workdir) == []
    assert not Path("/tmp/dhdyn-absolute-x.urdf").exists()


def test_replaced_output_is_announced_on_stderr(workdir, capsys):
    assert main(["export-urdf", "polar"]) == 0
    assert "replacing" not in capsys.readouterr().err
    assert main(["export-urdf", "polar"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["dhdyn: replacing polar.urdf"]


def test_simulate_writes_into_its_folder_and_announces_a_replacement(tmp_path, workdir, capsys):
    model = _model(tmp_path, "../escaped")
    sim = OUTPUT_ROOT / file_component("../escaped") / "sim"
    sim.mkdir(parents=True)
    (sim / "run.csv").write_text("an earlier run")
    command = ["simulate", str(model), "--t-final", "0.01", "--no-animation"]
    assert main([*command, "--backend", "numpy"]) == 0
    assert f"dhdyn: replacing the files in {sim}/" in capsys.readouterr().err
    outside = [
        p for p in workdir.rglob("*") if p.is_file() and sim not in p.relative_to(workdir).parents
    ]
    assert outside == []
    assert _files_outside(tmp_path, workdir) == []


# --- equivalent_to -------------------------------------------------------------------------
def _with_equivalent(folder: Path, value: str) -> Path:
    text = (MODELS / "davinci-xi.toml").read_text(encoding="utf-8")
    path = folder / "xi.toml"
    path.write_text(
        text.replace('equivalent_to = "davinci-xi-reduced"', f"equivalent_to = {json.dumps(value)}")
    )
    return path


def test_equivalent_to_a_shipped_model_or_a_file_beside_it(tmp_path):
    assert resolve_equivalent(dhdyn.load("davinci-xi").model) == MODELS / "davinci-xi-reduced.toml"
    (tmp_path / "variants").mkdir()
    sibling = tmp_path / "variants" / "reduced.toml"
    sibling.write_text((MODELS / "davinci-xi-reduced.toml").read_text())
    path = _with_equivalent(tmp_path, "variants/reduced.toml")
    assert resolve_equivalent(dhdyn.load(path).model) == sibling.resolve()


@pytest.mark.parametrize(
    "value, why",
    [
        ("/etc/passwd", "not a shipped model or a relative .toml path"),
        ("../outside.toml", "leads outside the folder"),
        ("inner/../../outside.toml", "leads outside the folder"),
        ("link.toml", "leads outside the folder"),
        ("missing.toml", "is no file in"),
        ("notes.txt", "not a shipped model or a relative .toml path"),
    ],
)
def test_equivalent_to_cannot_open_any_path(tmp_path, capsys, value, why):
    folder = tmp_path / "robots"
    folder.mkdir()
    (tmp_path / "outside.toml").write_text((MODELS / "davinci-xi-reduced.toml").read_text())
    (folder / "link.toml").symlink_to(tmp_path / "outside.toml")
    path = _with_equivalent(folder, value)
    with pytest.raises(RobotFileError, match=rf"field 'equivalent_to': .*{why}"):
        resolve_equivalent(dhdyn.load(path).model)
    assert main(["check", str(path), "--samples", "10", "--no-symbolic"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len([line for line in err if "error" in line]) == 1
    assert "equivalent_to" in err[-1]


def test_against_is_the_users_choice(tmp_path, capsys):
    reduced = tmp_path / "elsewhere.toml"
    reduced.write_text((MODELS / "davinci-xi-reduced.toml").read_text())
    path = MODELS / "davinci-xi.toml"
    assert (
        main(["check", str(path), "--against", str(reduced), "--samples", "10", "--no-symbolic"])
        == 0
    )
