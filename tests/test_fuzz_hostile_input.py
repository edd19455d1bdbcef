"""Fuzz suite of issue 9: hostile robot files, expressions, names and report JSON.

Robot files, reports and URDFs are untrusted input. Hypothesis drives them through load, show,
check, derive, codegen (importing the Python it wrote, building and loading the C), compile,
export-urdf, export-fmu and the URDF import, and every case asserts that

* no marker file is ever created: payloads aimed at each target language (a Python docstring
  or string, a C comment or string literal, a MATLAB comment, XML, Markdown, a shell) would
  ``touch`` it if any text reached an artefact unescaped and ran;
* the case ends within :data:`CASE_S` seconds (a timer per case) and inside a memory cap (the
  address space may grow by :data:`MEMORY_MARGIN` at most, ``RLIMIT_AS``);
* every failure is a ``ValueError`` (dhdyn's errors are) whose message is one line, and every
  command ends with exit code 0, or 1 and one error line.

The pipeline cases run in a forked child (its crash, hang or stray code stays there); the cheap
tiers run in this process. The runs are derandomized (the same cases each time, as CI needs);
``DHDYN_FUZZ_SCALE=10`` multiplies the number of cases and ``DHDYN_FUZZ_RANDOM=1`` draws new
ones, for a longer hunt by hand.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import math
import os
import resource
import shutil
import signal
import sys
import tempfile
import time
import traceback
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import dhdyn
from dhdyn.cli.main import main
from dhdyn.errors import CompilerError
from dhdyn.model.expressions import ExpressionError, parse_expression, real_value
from dhdyn.report import derive, load_json, write_json

CASE_S = 5.0
"""Longest a single case (one expression, one file, one command of a pipeline) may run."""
PIPELINE_S = 60.0
"""Longest a forked pipeline case may run in all before it is killed."""
MEMORY_MARGIN = 1 << 30
"""Address space (bytes) the fuzzed code may add to what the test process holds."""

SCALE = max(1, int(os.environ.get("DHDYN_FUZZ_SCALE", "1")))
RANDOM = os.environ.get("DHDYN_FUZZ_RANDOM") == "1"

WORK = Path(tempfile.mkdtemp(prefix="dhdyn-fuzz-"))
MARKER = WORK / "MARKER"
OUTSIDE = WORK.parent / f"{WORK.name}-outside"  # where a path escape would write


def fuzz_settings(examples: int, shrink: bool = True):
    """``shrink=False`` for the slow tiers: the first failing case is reported as found (each
    shrinking step of a pipeline case costs seconds)."""
    phases = [Phase.explicit, Phase.reuse, Phase.generate] + ([Phase.shrink] * shrink)
    return settings(
        max_examples=examples * SCALE,
        deadline=None,
        derandomize=not RANDOM,
        database=None,
        print_blob=True,
        phases=phases,
        suppress_health_check=list(HealthCheck),
    )


# --- guards -----------------------------------------------------------------------------------
class CaseTimeout(BaseException):
    """A case ran past CASE_S (a BaseException: no ``except Exception`` swallows it)."""


@contextlib.contextmanager
def bounded(seconds: float = CASE_S):
    def on_alarm(signum, frame):
        raise CaseTimeout(f"the case ran over {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except CaseTimeout as exc:  # out of the fuzzed code: a failure hypothesis can shrink
        raise AssertionError(str(exc)) from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _address_space() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmSize")  # pragma: no cover - Linux only


@pytest.fixture(scope="module", autouse=True)
def memory_cap():
    """Cap this process's address space (and the children's) for the fuzz module."""
    if not sys.platform.startswith("linux"):
        pytest.skip("the memory cap uses Linux's /proc and RLIMIT_AS")
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _address_space() + MEMORY_MARGIN
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    WORK.mkdir(parents=True, exist_ok=True)  # again: a full run has seen /tmp's copy vanish
    try:
        yield cap
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        shutil.rmtree(WORK, ignore_errors=True)
        shutil.rmtree(OUTSIDE, ignore_errors=True)


def assert_no_marker():
    assert not MARKER.exists(), "a payload ran: the marker file was created"
    assert not OUTSIDE.exists(), f"something was written outside the output folder: {OUTSIDE}"


def assert_clear(exc: BaseException, starts: str | None = None):
    """A failure a user can act on: a ValueError whose message is one non-empty line."""
    if isinstance(exc, CaseTimeout):
        raise exc
    assert isinstance(exc, ValueError), f"{type(exc).__name__} escaped: {exc!r}"
    text = str(exc)
    assert text.strip(), f"empty message of {type(exc).__name__}"
    assert "\n" not in text and "\r" not in text, f"message of more than one line: {text!r}"
    if starts is not None:
        assert text.startswith(starts), f"message does not name {starts!r}: {text!r}"


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``dhdyn ARGV`` in this process: exit code 0, or 1 with one error line."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    lines = err.getvalue().strip().splitlines()
    assert code in (0, 1), f"dhdyn {' '.join(argv)} exited {code}: {err.getvalue()[-600:]}"
    if code == 1:
        assert lines and lines[-1].startswith(f"dhdyn {argv[0]}: error: "), lines[-3:]
        assert "Traceback" not in err.getvalue()
    return code, out.getvalue(), err.getvalue()


def isolated(function, *args, timeout: float = PIPELINE_S) -> str:
    """Run ``function(*args)`` in a forked child; an exception there fails here, with its
    traceback; a child running past ``timeout`` is killed and fails."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        os.close(read)
        code, message = 0, ""
        try:
            message = function(*args) or ""
        except BaseException as exc:
            code = 1
            message = f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"
        with contextlib.suppress(OSError):
            os.write(write, message.encode("utf-8", "replace")[:60_000])
        os._exit(code)
    os.close(write)
    started = time.monotonic()
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() - started > timeout:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(read)
            raise AssertionError(f"the case ran over {timeout} s and was killed")
        time.sleep(0.005)
    with os.fdopen(read, "rb") as f:
        message = f.read().decode("utf-8", "replace")
    if os.WIFSIGNALED(status):
        raise AssertionError(f"the case died of signal {os.WTERMSIG(status)}")
    assert os.WEXITSTATUS(status) == 0, message
    return message


# --- strategies: expressions -------------------------------------------------------------------
FUNCTIONS = ["sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "sign"]
FORBIDDEN_CALLS = ["eval", "exec", "open", "getattr", "__import__", "log", "Abs", "print"]
EXPLOSIVE = [
    "9**9**9",
    "2**2**2**99",
    "exp(exp(exp(99)))",
    "10**10**10",
    "(((2**64)**64)**64)",
    "(1/3)**(10**6)",
    "sqrt(10**300 + 1)",
    "2**(1/10**30)",
    "exp(710)",
    "1/0",
    "0/0",
    "0**-1",
    "sqrt(-1)",
    "(-8)**(1/3)",
    "asin(2)",
    "1e308*10",
    "1" + "0" * 400,
    "-" * 500 + "1",
    "(" * 300 + "1" + ")" * 300,
]
CODE = [
    f"__import__('os').system('touch {MARKER}')",
    f"eval(\"__import__('os').system('touch {MARKER}')\")",
    "q1.__class__.__bases__",
    "[c for c in ()]",
    "(lambda: 1)()",
    "q1[0]",
    "'text'",
    "b'x'",
    "f'{q1}'",
    "...",
    "None",
    "True",
    "q1 if q1 else l1",
    "q1 := 1",
    "{1: 2}",
]
ATOMS = st.one_of(
    st.integers(-(10**6), 10**6).map(str),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.sampled_from(["0", "1", "2", "0.5", "1e-320", "1e308", "pi", "E", "I", "oo", "nan"]),
    st.sampled_from(["q1", "q2", "l1", "m1", "c0", "unknown", "os", "x0"]),
    st.sampled_from(EXPLOSIVE),
    st.sampled_from(CODE),
)


def _extend(children):
    binary = st.tuples(
        children,
        st.sampled_from(["+", "-", "*", "/", "**", "//", "%", "@", "<<", " and ", "==", "|"]),
        children,
        st.booleans(),
    ).map(lambda t: f"({t[0]}){t[1]}({t[2]})" if t[3] else f"{t[0]}{t[1]}{t[2]}")
    unary = st.tuples(st.sampled_from(["-", "+", "~", "not "]), children).map("".join)
    call = st.tuples(
        st.sampled_from(FUNCTIONS + FORBIDDEN_CALLS), st.lists(children, max_size=3)
    ).map(lambda t: f"{t[0]}({', '.join(t[1])})")
    return st.one_of(binary, unary, call, children.map(lambda c: f"exp(exp({c}))"))


EXPRESSIONS = st.recursive(ATOMS, _extend, max_leaves=12)

Q1, Q2, L1, M1, C0 = sp.symbols("q1 q2 l1 m1 c0", real=True)
NAMES = {"q1": Q1, "q2": Q2, "l1": L1, "m1": M1, "c0": C0}
VALUES = {"q1": sp.Rational(3, 10), "q2": sp.Integer(-2), "l1": sp.Rational(1, 2)}
VALUES.update(m1=sp.Integer(2), c0=sp.Integer(10) ** 300)


@fuzz_settings(2000)
@given(text=EXPRESSIONS)
def test_expressions_parse_or_fail_clearly(text):
    with bounded():
        try:
            expr = parse_expression(text, NAMES)
        except ExpressionError as exc:
            assert_clear(exc)
            return
        assert isinstance(expr, sp.Basic)
        try:  # the loader's value check: the same text with the values put in
            real_value(parse_expression(text, VALUES), "the value")
        except ExpressionError as exc:
            assert_clear(exc)
    assert_no_marker()


# --- strategies: robot files -------------------------------------------------------------------
def toml_string(text: str) -> str:
    """A TOML basic string holding ``text`` exactly (controls and DEL escaped)."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


RAW_VALUES = st.one_of(
    EXPRESSIONS.map(toml_string),
    EXPRESSIONS.map(toml_string),
    st.sampled_from(["nan", "inf", "-inf", "1e999", "0", "-1", "1e308", "true", "[1, 2]"]),
    st.sampled_from(["{ a = 1 }", "1979-05-27", "9223372036854775807", '"" ', "[]"]),
    st.integers(-(2**63), 2**63 - 1).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(_toml_float),
)

FIELDS = [
    "j1.d", "j1.theta", "j1.a", "j1.alpha", "j1.mass", "j1.com", "j1.inertia",
    "j2.d", "j2.a", "j2.mass", "gravity", "limits.position", "limits.velocity",
    "limits.effort", "rcm.point", "c.l1", "c.m1", "c.c0", "c.c1",
    "base.xyz", "base.rpy", "tool.xyz", "payload.mass", "payload.inertia", "drives.viscous",
    "drives.rotor_inertia", "springs.stiffness", "springs.rest", "poses.home",
]  # fmt: skip


def robot_text(fields: dict[str, str], name: str = '"fuzz"', extra: str = "") -> str:
    """A two-row robot file with some entries replaced by raw TOML values."""

    def get(key, default):
        return fields.get(key, default)

    def vector(key, default, n):
        if key in fields:
            return f"[{', '.join([fields[key]] + ['0'] * (n - 1))}]"
        return default

    return f"""name = {name}
coordinates = ["q1", "q2"]
gravity = {vector("gravity", "[0.0, 0.0, -9.81]", 3)}
{extra}
[constants]
l1 = {get("c.l1", "0.5")}
m1 = {get("c.m1", "2.0")}
c0 = {get("c.c0", '"l1*m1"')}
c1 = {get("c.c1", '"c0 + 1"')}

[limits.q1]
position = {vector("limits.position", "[-3.0, 3.0]", 2)}
velocity = {get("limits.velocity", "2.0")}
effort = {get("limits.effort", "50.0")}

[rcm]
joint = "j2"
point = {vector("rcm.point", "[0, 0, 0]", 3)}

[base]
xyz = {vector("base.xyz", "[0, 0, 0.5]", 3)}
rpy = {vector("base.rpy", "[0, 0, 0]", 3)}

[tool]
xyz = {vector("tool.xyz", "[0, 0, 0.1]", 3)}

[payload]
mass = {get("payload.mass", '"0.2"')}
inertia = {vector("payload.inertia", "[0, 0, 0, 0, 0, 0]", 6)}

[drives.q1]
rotor_inertia = {get("drives.rotor_inertia", '"0.01"')}
viscous = {get("drives.viscous", '"0.1"')}

[springs.q2]
stiffness = {get("springs.stiffness", '"10"')}
rest = {get("springs.rest", '"0"')}

[poses]
home = {vector("poses.home", "[0.1, 0.2]", 2)}

[[joints]]
name = "j1"
type = "revolute"
d = {get("j1.d", '"0"')}
theta = {get("j1.theta", '"q1"')}
a = {get("j1.a", '"l1"')}
alpha = {get("j1.alpha", '"0"')}
mass = {get("j1.mass", '"m1"')}
com = {vector("j1.com", '["-l1/2", "0", "0"]', 3)}
inertia = {vector("j1.inertia", '["0.01", "0.02", "0.02", "0", "0", "0"]', 6)}

[[joints]]
name = "j2"
type = "prismatic"
d = {get("j2.d", '"q2"')}
theta = "0"
a = {get("j2.a", '"0"')}
alpha = "0"
mass = {get("j2.mass", '"c1"')}
"""


@fuzz_settings(300)
@given(fields=st.dictionaries(st.sampled_from(FIELDS), RAW_VALUES, min_size=1, max_size=3))
def test_robot_files_load_or_fail_clearly(fields):
    path = WORK / "values.toml"
    path.write_text(robot_text(fields), encoding="utf-8")
    with bounded():
        try:
            with np.errstate(all="ignore"):
                robot = dhdyn.load(path)
        except ValueError as exc:
            assert_clear(exc, starts="values.toml: ")
            return
        q = np.array([0.3, 0.2])
        for call in (
            lambda: robot.mass_matrix(q),
            lambda: robot.inverse_dynamics(q, q, q),
            lambda: robot.forward_kinematics(q),
        ):
            try:
                with np.errstate(all="ignore"):
                    call()
            except ValueError as exc:
                assert_clear(exc)
    assert_no_marker()


# --- report JSON ---------------------------------------------------------------------------------
JSON_VALUES = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**30), 10**30),
        st.floats(allow_nan=False, allow_infinity=False),
        st.text(max_size=20),
        EXPRESSIONS,
    ),
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=10,
)


@pytest.fixture(scope="module")
def polar_document(memory_cap):
    path = write_json(derive(dhdyn.load("polar").model, constants="symbolic"), WORK / "p.json")
    return json.loads(path.read_text())


def _paths(doc, prefix=()):
    """Every key path of a JSON document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for k, v in enumerate(doc):
            yield from _paths(v, (*prefix, k))


@fuzz_settings(300)
@given(data=st.data())
def test_report_json_reloads_or_fails_clearly(polar_document, data):
    doc = json.loads(json.dumps(polar_document))
    paths = sorted(_paths(doc), key=repr)
    for _ in range(data.draw(st.integers(1, 3), label="edits")):
        where = data.draw(st.sampled_from(paths), label="where")
        value = data.draw(JSON_VALUES, label="value")
        if not where:
            doc = value
            break
        parent = doc
        try:
            for key in where[:-1]:
                parent = parent[key]
            if data.draw(st.booleans(), label="delete") and isinstance(parent, dict):
                parent.pop(where[-1], None)
            else:
                parent[where[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit changed the document's shape
    path = WORK / "model.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with bounded():
        try:
            load_json(path)
        except ValueError as exc:
            assert_clear(exc, starts=str(path))
    assert_no_marker()


# --- names through every artefact (forked pipeline) ---------------------------------------------
CTOR = "__attribute__((constructor)) static void dhdyn_pwn"
PAYLOADS = [
    f'"""\nimport os; os.system("touch {MARKER}")\n"""',
    f"'''\nimport os; os.system('touch {MARKER}')\n'''",
    f'\nimport os; os.system("touch {MARKER}")\n',
    f'\\\nimport os; os.system("touch {MARKER}")  #',
    f"\"); __import__('os').system('touch {MARKER}'); (\"",
    f"*/ {CTOR}(void) {{ system(\"touch {MARKER}\"); }} /*",
    f'"; }} {CTOR}2(void) {{ system("touch {MARKER}"); }} static const char *x = "',
    f'\n#include <stdlib.h>\n{CTOR}3(void) {{ system("touch {MARKER}"); }}\n',
    f"??/\nsystem(\"touch {MARKER}\");",
    f"\nsystem('touch {MARKER}')\n%",
    '--><link name="evil"/><!--',
    '"/><link name="evil"/><x a="',
    "]]><link name=\"evil\"/>",
    '<script>alert("x")</script>',
    "<img src=x onerror=alert(1)>",
    f"$(touch {MARKER})",
    f"`touch {MARKER}`",
    "%s%n%x%%",
    "{0}{__class__}",
    "Ünïcödé θ₁ 名前",
    "a" * 180,
]  # fmt: skip
# from ./dhdyn-out of a case (WORK/case/cwd/dhdyn-out), ../../../NAME is OUTSIDE
PATH_NAMES = [f"../../../{OUTSIDE.name}/x", f"../{OUTSIDE.name}", str(OUTSIDE / "abs"), "..", "."]
PATH_NAMES += ["-o", "--help", "~", "$HOME", "dhdyn-out/../../x", "con", "a/b"]
FREE_TEXT = st.one_of(
    st.sampled_from(PAYLOADS),
    st.text(st.characters(exclude_categories=["Cs"]), min_size=1, max_size=30),
    st.tuples(st.sampled_from(PAYLOADS), st.sampled_from(PAYLOADS)).map("".join),
)
MODEL_NAMES = st.one_of(FREE_TEXT, st.sampled_from(PATH_NAMES))
IDENTIFIERS = st.sampled_from(
    ["I", "NULL", "linux", "unix", "M_PI", "errno", "main", "double", "int", "if", "end",
     "function", "lambda", "None", "self", "params", "np", "DOF", "θ", "ℓ1", "İ", "_", "__x"]
)  # fmt: skip
FILE_NAMES = st.one_of(
    st.sampled_from(['robot";x', "r'b\nt", "rob ot", "-rf", "ünï", "*\\", "r%t", "<r>"]),
    st.text(
        st.characters(exclude_characters="/\x00", exclude_categories=["Cs"]),
        min_size=1,
        max_size=20,
    ),
).map(lambda s: (s + ".toml") if s not in (".", "..") else "dots.toml")


def named_robot(names: dict) -> str:
    return f"""name = {toml_string(names["name"])}
description = {toml_string(names["description"])}
source = {toml_string(names["source"])}
coordinates = [{toml_string(names["coordinate"])}]
{"" if names.get("equivalent") is None else "equivalent_to = " + toml_string(names["equivalent"])}

[constants]
{names["constant"]} = 0.4
m = 1.5

[[joints]]
name = {toml_string(names["joint"])}
type = "revolute"
d = "0"
theta = {toml_string(names["coordinate"])}
a = {toml_string(names["constant"])}
alpha = "0"
mass = "m"
com = [{toml_string("-" + names["constant"] + "/2")}, "0", "0"]
inertia = ["0.001", "0.01", "0.01", "0", "0", "0"]

[[joints]]
name = {toml_string(names["joint"] + "-tip")}
type = "fixed"
d = "0"
theta = "0"
a = "0.1"
alpha = "0"
"""


NAME_SETS = st.fixed_dictionaries(
    {
        "name": MODEL_NAMES,
        "description": FREE_TEXT,
        "source": FREE_TEXT,
        "joint": FREE_TEXT,
        "coordinate": st.one_of(IDENTIFIERS, st.sampled_from(["q", "theta1"])),
        "constant": st.one_of(IDENTIFIERS, st.sampled_from(["l", "E"])),
        "file": FILE_NAMES,
        "equivalent": st.one_of(
            st.none(),
            st.sampled_from(["/etc/passwd", "../../../etc/hostname", "polar", "..", "/dev/zero"]),
        ),
    }
)


def _xml_counts(text: str) -> tuple[int, int]:
    root = ET.fromstring(text)
    return len(root.findall(".//link")), len(root.findall(".//joint"))


def _import_python(path: Path):
    spec = importlib.util.spec_from_file_location(f"fuzzed_{abs(hash(path))}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def load_c_library(sources: list[Path], library: Path) -> None:
    """Build the generated C as a shared library and load it: an injected constructor would run
    (and a comment or string the text escaped would not compile)."""
    import ctypes
    import subprocess

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None or not sources:
        return
    with bounded(4 * CASE_S):
        build = subprocess.run(
            [compiler, "-std=c99", "-shared", "-fPIC", "-O0", "-o", str(library)]
            + [str(p) for p in sources]
            + ["-lm"],
            capture_output=True,
            text=True,
        )
        assert build.returncode == 0, build.stderr[-2000:]
        ctypes.CDLL(str(library))


def pipeline(names: dict, build: bool) -> str:
    """Every command on one robot file; raises on anything the issue rules out."""
    case = Path(tempfile.mkdtemp(dir=WORK))
    cwd = case / "cwd"
    cwd.mkdir()
    os.chdir(cwd)
    os.environ["DHDYN_CACHE_DIR"] = str(case / "cache")
    path = case / names["file"]
    path.write_text(named_robot(names), encoding="utf-8")
    with bounded():
        try:
            robot = dhdyn.load(path)
        except ValueError as exc:
            assert_clear(exc)
            return "refused"
    model = str(path)
    out = case / "out"
    benign = case / "benign.toml"
    plain = dict(names, name="benign", joint="j", description="d", source="s", equivalent=None)
    benign.write_text(named_robot(plain), encoding="utf-8")
    assert run_cli(["export-urdf", str(benign), "-o", str(case / "benign.urdf")])[0] == 0
    counts = _xml_counts((case / "benign.urdf").read_text(encoding="utf-8"))
    for argv in (
        ["show", model],
        ["check", model, "--samples", "20", "--no-symbolic"],
        ["export-urdf", model, "-o", str(out / "robot.urdf")],
        ["codegen", model, "--lang", "python", "-o", str(out / "py")],
        ["codegen", model, "--lang", "c", "-o", str(out / "c")],
        ["codegen", model, "--lang", "matlab", "-o", str(out / "m")],
        ["derive", model, "-o", str(out / "derive")],
        [
            "export-fmu",
            model,
            "-o",
            str(out / "robot.fmu"),
            "--binary",
            "build" if build else "none",
        ],
    ):
        with bounded():
            code, _, err = run_cli(argv)
        if code:
            continue
        if argv[0] == "export-urdf" and "-o" in argv:
            assert _xml_counts((out / "robot.urdf").read_text(encoding="utf-8")) == counts
        if argv[0] == "codegen" and argv[3] == "python":
            for file in (out / "py").glob("*.py"):
                with bounded():
                    module = _import_python(file)
                    tau = module.inverse_dynamics([0.1], [0.2], [0.3])
                    want = robot.inverse_dynamics([0.1], [0.2], [0.3])
                    assert np.allclose(tau, want, atol=1e-9), (tau, want)
        if argv[0] == "codegen" and argv[3] == "c":
            load_c_library(sorted((out / "c").glob("*.c")), case / "libgen.so")
        if argv[0] == "derive" and "-o" in argv:
            with bounded():
                loaded = load_json(out / "derive" / "model.json")
            assert loaded.model == robot.name
            markdown = (out / "derive" / "model.md").read_text(encoding="utf-8")
            assert "<script" not in markdown and "<img" not in markdown
        if argv[0] == "export-fmu":
            with zipfile.ZipFile(out / "robot.fmu") as fmu:
                ET.fromstring(fmu.read("modelDescription.xml"))
    assert not list(cwd.iterdir()), "a command given -o wrote into the working folder"
    if build:
        compiled(path)
    return str(case)


def compiled(path: Path) -> str:
    """dhdyn.compile of the file (built, or loaded from the cache), checked against NumPy."""
    robot = dhdyn.load(path)
    with bounded(4 * CASE_S):  # a C build: seconds, not minutes
        try:
            fast = dhdyn.compile(robot)
        except CompilerError as exc:
            assert_clear(exc)
            return "no compiler"
        want = robot.inverse_dynamics([0.1], [0.2], [0.3])
        assert np.allclose(fast.inverse_dynamics([0.1], [0.2], [0.3]), want, atol=1e-9)
    return "ok"


@fuzz_settings(10, shrink=False)
@given(names=NAME_SETS)
def test_names_reach_every_artefact_escaped(names):
    isolated(pipeline, names, False)
    assert_no_marker()


@fuzz_settings(2, shrink=False)
@given(names=NAME_SETS)
def test_names_reach_compiled_code_escaped(names):
    """The C paths: dhdyn.compile loads the built module, and a later process loads it from the
    cache again (a constructor injected into it would run in both)."""
    case = Path(isolated(pipeline, names, True))
    assert_no_marker()
    if case.is_dir():  # the file loaded: a second process finds the module in the cache

        def from_cache():
            os.environ["DHDYN_CACHE_DIR"] = str(case / "cache")
            return compiled(case / names["file"])

        isolated(from_cache)
        assert_no_marker()


def default_outputs(names: dict) -> str:
    """derive, export-urdf and export-fmu with no -o: the output comes from the model's name and
    must land in ./dhdyn-out (derive) or this folder (a single file), nowhere else."""
    case = Path(tempfile.mkdtemp(dir=WORK))
    cwd = case / "cwd"
    cwd.mkdir()
    os.chdir(cwd)
    path = case / "robot.toml"
    path.write_text(named_robot(names), encoding="utf-8")
    for argv in (["derive", str(path)], ["export-urdf", str(path)], ["export-fmu", str(path)]):
        with bounded():
            run_cli([*argv, "--binary", "none"] if argv[0] == "export-fmu" else argv)
    for file in case.rglob("*"):
        if file.is_file() and file != path:
            inside = file.parent == cwd or file.is_relative_to(cwd / "dhdyn-out")
            assert inside and ".." not in file.relative_to(cwd).parts, file
    assert_no_marker()
    return "ok"


@fuzz_settings(6, shrink=False)
@given(names=NAME_SETS.map(lambda n: dict(n, equivalent=None)), where=st.sampled_from(PATH_NAMES))
def test_default_output_folders_stay_inside(names, where):
    isolated(default_outputs, dict(names, name=where))
    assert_no_marker()


# --- URDF import ---------------------------------------------------------------------------------
URDF_ATTACKS = [
    '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;">'
    '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;"><!ENTITY d "&c;&c;&c;&c;&c;&c;">]><robot name="&d;"/>',
    '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
    '<robot name="&x;"><link name="a"/></robot>',
    "<robot>" + "<link>" * 5000 + "</link>" * 5000 + "</robot>",
    '<robot name="r"><joint name="j" type="revolute"><parent link="a"/><child link="a"/></joint>'
    '<link name="a"/></robot>',
    "",
    "\x00\x01",
]
URDF_VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e999", "", "1 2", "0 0 0 0", "-1", "1e-400"]),
    st.sampled_from(["&amp;", "\\x00", "9" * 5000, "0x10", "1_0", "None", "q1", "__import__"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.lists(st.floats(-1e6, 1e6).map(repr), min_size=1, max_size=4).map(" ".join),
    st.text(max_size=12),
)


@pytest.fixture(scope="module")
def exported_urdf(memory_cap):
    path = WORK / "exported.urdf"
    assert run_cli(["export-urdf", "polar", "-o", str(path)])[0] == 0
    return path.read_text(encoding="utf-8")


@fuzz_settings(200)
@given(data=st.data())
def test_urdf_import_loads_or_fails_clearly(exported_urdf, data):
    import re
    from xml.sax.saxutils import quoteattr

    if data.draw(st.integers(0, 9), label="attack") == 0:
        text = data.draw(st.sampled_from(URDF_ATTACKS), label="document")
    else:
        spans = [m.span(1) for m in re.finditer(r'="([^"]*)"', exported_urdf)]
        chosen = data.draw(st.sets(st.sampled_from(spans), min_size=1, max_size=3), label="at")
        text = exported_urdf
        for start, end in sorted(chosen, reverse=True):
            value = data.draw(URDF_VALUES, label="value")
            text = text[: start - 1] + quoteattr(value) + text[end + 1 :]
    path = WORK / "fuzzed.urdf"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    with bounded():
        try:
            with np.errstate(all="ignore"):
                robot = dhdyn.load(path)
                robot.inverse_dynamics(
                    np.zeros(robot.dof), np.zeros(robot.dof), np.zeros(robot.dof)
                )
        except ValueError as exc:
            assert_clear(exc)
    assert_no_marker()
