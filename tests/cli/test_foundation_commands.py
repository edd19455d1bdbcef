"""`dhdyn models`, `show`, `check`: readable output, exit codes, one-line errors."""

import re
import subprocess
import sys

import pytest

from dhdyn.cli.main import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_models_lists_every_shipped_model(capsys):
    code, out, _ = run(capsys, "models")
    assert code == 0
    for name in ("polar", "davinci-xi", "davinci-xi-reduced", "planar-2r", "puma560"):
        assert name in out
    header = out.splitlines()[0].split()
    assert header[:4] == ["model", "dof", "DH", "rows"]


def test_show_prints_the_coupled_table(capsys):
    code, out, _ = run(capsys, "show", "davinci-xi")
    assert code == 0
    assert "-gamma + sigma - theta2 - pi/2" in out  # the parallelogram's joint 3
    assert "b*cos(gamma) + d5" in out  # the insertion offset of ERRATA.md point 1
    assert "coupled joints" in out
    assert "constants (54)" in out


def test_show_with_override(capsys):
    code, out, _ = run(capsys, "show", "puma560", "--set", "d3=0.2")
    assert code == 0
    assert re.search(r"^d3\s+0\.2$", out, re.MULTILINE)
    assert not re.search(r"^d3\s+0\.15005$", out, re.MULTILINE)


def test_check_davinci_passes_all_checks(capsys):
    code, out, err = run(capsys, "check", "davinci-xi", "--samples", "500")
    assert code == 0, out + err
    # 4 generic checks (B symmetric, B positive definite, forward of inverse, triangle
    # inequality: davinci-xi has no [poses]), its declared [ik] closed form reproducing the
    # kinematics, the RCM error and the tool position and orientation
    assert out.count(" ok\n") == 8 and out.count("proved") == 2
    assert "[ik] closed form davinci-xi reproduces the kinematics" in out
    assert "FAILED" not in out and "warning" not in out
    assert "RCM error" in err  # progress lines go to stderr


def test_check_fails_on_a_broken_parallelogram(capsys, tmp_path):
    from dhdyn.io.robot_file_read import resolve_model_path

    text = resolve_model_path("davinci-xi").read_text().replace('a = "e"', 'a = "1.1*e"')
    path = tmp_path / "broken.toml"
    path.write_text(text)
    code, out, _ = run(capsys, "check", str(path), "--samples", "200", "--no-symbolic")
    assert code == 1
    assert "FAILED" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["show", "nope"], "dhdyn show: error: no shipped model or file named 'nope'"),
        (["check", "davinci-xi", "--set", "b"], "dhdyn check: error: --set takes NAME=VALUE"),
        (
            ["check", "davinci-xi", "--set", "b=x"],
            "dhdyn check: error: --set b: 'x' is not a number",
        ),
        (["check", "davinci-xi", "--set", "zz=1"], r"unknown constant(s) ['zz']"),
    ],
)
def test_errors_are_one_line(capsys, argv, message):
    code, out, err = run(capsys, *argv)
    assert code == 1
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_help_has_examples(capsys):
    for command in ("models", "show", "check"):
        with pytest.raises(SystemExit) as info:
            main([command, "--help"])
        assert info.value.code == 0
        assert "example" in capsys.readouterr().out


def test_installed_entry_point():
    out = subprocess.run(
        [sys.executable, "-m", "dhdyn.cli.main", "show", "polar"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "theta1" in out and "d2" in out


def test_an_internal_error_is_one_line_too(capsys, monkeypatch):
    import dhdyn.cli.models as models

    def broken(args):
        raise KeyError("boom")

    monkeypatch.setattr(models, "run", broken)
    monkeypatch.delenv("DHDYN_DEBUG", raising=False)
    code, _, err = run(capsys, "models")
    assert code == 2
    assert "dhdyn models: internal error: KeyError: 'boom'" in err
    assert "DHDYN_DEBUG=1" in err and "Traceback" not in err
    monkeypatch.setenv("DHDYN_DEBUG", "1")
    with pytest.raises(KeyError, match="boom"):
        main(["models"])
