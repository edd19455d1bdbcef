"""A hostile robot file runs no code through anything dhdyn generates from it (issue 9, classes 1
and 2).

The model's name, description and source, a joint name and the robot file's own file name carry
payloads for every target language: a docstring-closing ``\"\"\"`` plus Python, a comment-closing
``*/`` and a string-closing ``");`` plus a C constructor, a newline plus MATLAB, ``-->`` and
``"/>`` plus XML, raw HTML for Markdown, template markers, a terminal escape and non-ASCII
letters. Each payload would create the marker file. Every artefact is generated, compiled,
imported and run (C with -Werror, the Python module, Octave, the compiled extension, the FMU
under FMPy, the URDF under ElementTree and Pinocchio, the reports), then: no marker file, the
numbers are dhdyn's, and the name shows escaped.
"""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import generate
from dhdyn.codegen.common import prefix_from_name
from dhdyn.text import c_comment, escape_unicode, matlab_comment, python_text, xml_text

GCC = shutil.which("gcc")
OCTAVE = shutil.which("octave")
CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]
RTOL = ATOL = 1e-10

POLAR = (Path(dhdyn.__file__).parent / "models" / "polar.toml").read_text(encoding="utf-8")


def hostile_text(marker: Path) -> str:
    """One string with a marker-creating payload for each target language."""
    py = f"import pathlib; pathlib.Path({str(marker)!r}).touch()"
    c = f'__attribute__((constructor)) static void pwn(void) {{ fclose(fopen("{marker}", "w")); }}'
    matlab = f"fclose(fopen('{marker}', 'w'));"
    return (
        f'Evil "arm" \'q\' \\ */ {c} /* """\n{py}\n""" '
        f'"); {c} static const char *z = ("'
        f'\n{matlab} % --> <link name="pwn"/> <script>alert(1)</script> [x](javascript:y) -- -'
        "\r\n\u2028é ü 日本 ??/ @MODEL_COMMENT@ @PREFIX@ ${name} $x$ \x1b[31m"
    )


def hostile_joint(marker: Path) -> str:
    return f'j"/><link name="pwn"/><!-- -- {marker} -->\n`|é'


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """(robot, name, marker): polar with hostile free text, a non-ASCII coordinate and constant."""
    folder = tmp_path_factory.mktemp("hostile")
    marker = folder / "MARKER"
    name = hostile_text(marker)
    text = POLAR.replace('name = "polar"', f"name = {json.dumps(name)}")
    text = text.replace('description = "', f"description = {json.dumps(name)}\n#", 1)
    text = text.replace('source = "', f"source = {json.dumps(name)}\n#", 1)
    text = text.replace('name = "joint1"', f"name = {json.dumps(hostile_joint(marker))}")
    text = text.replace("theta1", "θ1").replace("l1 = ", '"λ1" = ').replace('"l1"', '"λ1"')
    path = folder / 'evil "x" *\n% --é ??.toml'  # no "/" in a file name
    path.write_text(text, encoding="utf-8")
    robot = dhdyn.load(path)
    assert robot.name == name and robot.coordinates == ("θ1", "d2")
    yield robot, name, marker
    assert not marker.exists(), "a payload of the hostile model ran"


def states(robot, n=3, seed=9):
    rng = np.random.default_rng(seed)
    return tuple(rng.uniform(-1, 1, size=(n, robot.dof)) for _ in range(3))


def test_the_marker_payloads_would_run_unescaped(hostile, tmp_path):
    """The test can fail: the name pasted raw into a module docstring runs its payload."""
    robot, name, marker = hostile
    probe = tmp_path / "PROBE"
    raw = tmp_path / "raw.py"
    raw.write_text(f'"""{name.replace(str(marker), str(probe))}"""\n', encoding="utf-8")
    subprocess.run([sys.executable, "-W", "ignore", str(raw)], check=True, capture_output=True)
    assert probe.exists()


@pytest.mark.skipif(GCC is None, reason="gcc not installed")
@pytest.mark.parametrize("constants", ["symbolic", "numeric"])
def test_c_compiles_with_werror_and_runs(hostile, tmp_path, constants):
    robot, name, marker = hostile
    files = generate(robot, "c", constants=constants)
    prefix = prefix_from_name(name)
    assert set(files) == {f"{prefix}.h", f"{prefix}.c"}
    assert prefix.isascii() and prefix.isidentifier() and len(prefix) <= 40
    for text in files.values():
        assert c_comment(name) in text  # the name, escaped, on one comment line
        assert text.isascii()
    for file_name, text in files.items():
        (tmp_path / file_name).write_text(text, encoding="utf-8")
    q, qd, qdd = states(robot)
    dof = robot.dof
    driver = "\n".join(
        [
            "#include <stdio.h>",
            f'#include "{prefix}.h"',
            "int main(void)",
            "{",
            f"    {prefix}_params p;",
            f"    double x[{3 * dof}], tau[{dof}];",
            "    int i;",
            f"    {prefix}_default_params(&p);",
            f'    for (i = 0; i < {3 * dof}; ++i) if (scanf("%lf", &x[i]) != 1) return 2;',
            f"    {prefix}_inverse_dynamics(&p, x, x + {dof}, x + {2 * dof}, tau);",
            f'    for (i = 0; i < {dof}; ++i) printf("%.17g\\n", tau[i]);',
            "    return 0;",
            "}",
            "",
        ]
    )
    (tmp_path / "driver.c").write_text(driver)
    exe = tmp_path / "driver"
    build = subprocess.run(
        [GCC, *CFLAGS, "-o", str(exe), str(tmp_path / f"{prefix}.c"), str(tmp_path / "driver.c")]
        + ["-lm"],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    stdin = " ".join(repr(float(v)) for v in np.concatenate([q[0], qd[0], qdd[0]]))
    run = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    got = np.array(run.stdout.split(), dtype=float)
    np.testing.assert_allclose(got, robot.inverse_dynamics(q[0], qd[0], qdd[0]), RTOL, ATOL)
    assert not marker.exists()


def test_python_module_imports_and_runs(hostile, tmp_path):
    robot, name, marker = hostile
    (file_name, text), *_ = generate(robot, "python").items()
    path = tmp_path / file_name
    path.write_text(text, encoding="utf-8")
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert not marker.exists()
    # the docstring shows the name as written, with its line breaks and escapes as escapes
    assert escape_unicode(name, ascii_only=False) in module.__doc__
    assert python_text(name) in text
    assert module.COORDINATES == ("θ1", "d2")
    q, qd, qdd = states(robot)
    np.testing.assert_allclose(
        module.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd), RTOL, ATOL
    )


@pytest.mark.skipif(OCTAVE is None, reason="GNU Octave not installed")
def test_matlab_runs_in_octave(hostile, tmp_path):
    robot, name, marker = hostile
    files = generate(robot, "matlab")
    prefix = prefix_from_name(name)
    for file_name, text in files.items():
        assert file_name.startswith(prefix) and file_name.isascii()
        assert text.isascii()
        for line in text.splitlines():
            if '"arm"' in line:  # the name only ever sits in a comment, on one line
                assert line.startswith("%") and matlab_comment(name) in line
        (tmp_path / file_name).write_text(text, encoding="utf-8")
    q, qd, qdd = (s[0] for s in states(robot))

    def vec(x):
        return "[{}]".format("; ".join(repr(float(v)) for v in x))

    script = (
        f"q = {vec(q)}; qd = {vec(qd)}; qdd = {vec(qdd)};\n"
        f"tau = {prefix}_inverse_dynamics(q, qd, qdd);\n"
        "printf('%.17g\\n', tau);\n"
    )
    (tmp_path / "run_it.m").write_text(script)
    run = subprocess.run(
        [OCTAVE, "--no-gui", "--quiet", "--norc", "run_it.m"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr + run.stdout
    got = np.array(run.stdout.split(), dtype=float)
    np.testing.assert_allclose(got, robot.inverse_dynamics(q, qd, qdd), RTOL, ATOL)
    assert not marker.exists()


@pytest.mark.skipif(GCC is None, reason="gcc not installed")
def test_compiled_extension_builds_loads_and_runs(hostile, tmp_path):
    robot, name, marker = hostile
    fast = dhdyn.compile(robot, cache=tmp_path / "cache")
    assert not marker.exists()
    # the C string literal holds the name's exact UTF-8 bytes
    assert fast._module.__doc__ == f"Compiled dynamics of model {name} (dhdyn)."
    assert set(fast.params()) == {*robot.constants, "gravity"}
    q, qd, qdd = states(robot)
    np.testing.assert_allclose(
        fast.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd), RTOL, ATOL
    )
    np.testing.assert_allclose(
        fast.inverse_dynamics(q[0], qd[0], qdd[0]), robot.inverse_dynamics(q[0], qd[0], qdd[0])
    )
    # a second process loading the cached module runs nothing either
    code = (
        "import dhdyn, sys; r = dhdyn.load(sys.argv[1]); "
        "f = dhdyn.compile(r, cache=sys.argv[2]); assert not f.build.built"
    )
    subprocess.run(
        [sys.executable, "-c", code, str(robot.model.path), str(tmp_path / "cache")], check=True
    )
    assert not marker.exists()


@pytest.mark.skipif(GCC is None, reason="gcc not installed")
def test_fmu_validates_and_simulates(hostile, tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from fmpy.validation import validate_fmu

    from dhdyn.codegen.fmu import export_fmu

    robot, name, marker = hostile
    fmu = export_fmu(robot, tmp_path / "evil.fmu", binary="build")
    assert validate_fmu(str(fmu.path)) == []
    md = fmpy.read_model_description(str(fmu.path))
    assert md.modelName == xml_text(name)
    assert md.description == xml_text(name)
    assert {v.name for v in md.modelVariables} >= {"q_θ1", "tau_d2", "λ1"}
    result = fmpy.simulate_fmu(str(fmu.path), stop_time=0.05, output=["q_θ1", "q_d2"])
    assert np.all(np.isfinite(result["q_θ1"]))
    assert not marker.exists()
    # the FMU's own C sources are warning-free too
    import zipfile

    src = tmp_path / "src"
    with zipfile.ZipFile(fmu.path) as archive:
        for member in archive.namelist():
            if member.startswith("sources/"):
                (src / Path(member).name).parent.mkdir(exist_ok=True)
                (src / Path(member).name).write_bytes(archive.read(member))
    fmu_c = (src / "fmu.c").read_text()
    assert c_comment(name) in fmu_c and fmu_c.isascii()
    build = subprocess.run(
        [GCC, "-Wall", "-Wextra", "-Werror", "-c", "-o", str(tmp_path / "fmu.o")]
        + [str(src / "fmu.c"), f"-I{src}"],
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr


def test_urdf_parses_back_with_the_names(hostile):
    from dhdyn.io.urdf_write import urdf_from_robot

    robot, name, marker = hostile
    doc = urdf_from_robot(robot)
    root = ET.fromstring(doc.text)
    joint = robot.model.joints[0].name
    assert root.get("name") == xml_text(name)
    links = [link.get("name") for link in root.iter("link")]
    assert "pwn" not in links
    assert links == ["base", xml_text(f"{joint}_link"), xml_text(f"{joint}_frame")] + [
        "joint2_link",
        "joint2_frame",
    ]
    assert [j.get("name") for j in root.iter("joint")][0] == xml_text(joint)
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromXML(doc.text)
    assert model.njoints == 1 + robot.dof
    assert list(model.names)[1] == xml_text(joint)


def test_reports_show_the_text_inert(hostile, tmp_path):
    from dhdyn.report import derive, write_latex, write_markdown
    from dhdyn.report.markdown import HEADER

    robot, name, marker = hostile
    derivation = derive(robot.model)
    md = write_markdown(derivation, tmp_path / "model.md").read_text(encoding="utf-8")
    assert "<script>" not in md and "&lt;script" in md
    # outside code spans (where Markdown shows text literally) there is no markup at all
    prose = re.sub(r"(`+).+?\1", "", md.replace(HEADER, ""))
    assert "<" not in prose and "](javascript" not in prose
    header = md.splitlines()[2]
    assert header.startswith("# Evil") and "\n" not in header
    tex = write_latex(derivation, tmp_path / "model.tex").read_text(encoding="utf-8")
    assert r"\$x\$" in tex and "${name}" not in tex and "\x1b" not in tex
    assert r"\textbackslash{}x1b" in tex  # the terminal escape, shown as text


def test_plots_show_the_name_as_text(hostile, tmp_path):
    """A name with $...$ would be parsed as mathtext in a plot title (and fail to draw)."""
    from dhdyn.text import plot_text
    from dhdyn.viz.arm import plot_arm

    robot, name, marker = hostile
    plot_arm(robot, [0.2, 0.1], tmp_path / "hostile.png")
    path = tmp_path / "dollar.toml"
    path.write_text(POLAR.replace('name = "polar"', 'name = "bad $\\\\frac{$ name"'))
    bad = dhdyn.load(path)
    assert bad.name == "bad $\\frac{$ name"
    assert plot_text(bad.name) == r"bad \$\frac{\$ name"
    plot_arm(bad, [0.2, 0.1], tmp_path / "dollar.png")
    assert (tmp_path / "dollar.png").stat().st_size > 0
    assert not marker.exists()
