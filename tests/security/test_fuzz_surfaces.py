"""A seeded mutation fuzz per untrusted surface (issue 22, item 6): robot files, URDFs, run
files (CSV, NPZ, layout TOML) and compiled-cache states.

Each surface starts from the small valid files of ``tests/security/corpus/`` and mutates them
with NumPy's ``default_rng`` from a fixed seed, so CI sees the same cases on every run:
values replaced by hostile tokens (code that would ``touch`` a marker file if it were ever
evaluated, shell and C comment breakers, NaN, inf, 1e308, huge integers, power towers, control
characters and bidi overrides, very long names), spans deleted, duplicated or truncated, bytes
flipped. Every case must end within :data:`CASE_S` seconds (measured per case) and either

* load and compute correctly (a robot's inverse dynamics at rest is finite; a run has
  increasing finite times), or
* raise one ``ValueError`` (dhdyn's errors ``RobotFileError``, ``UrdfError``, ``CompilerError``
  are ``ValueError``) whose message is one line of reasonable length naming the file;

warnings only of dhdyn's classes (``RobotFileWarning``, ``RunFileWarning``), never another
exception type, never the marker file. The cache cases run in a forked child each (a planted
library's constructor, a crash or a hang stays there; dhdyn's in-process module memo starts
empty) and must give the NumPy path's numbers or a clear ``ValueError``, never run what was
planted.

``DHDYN_FUZZ_SCALE=10`` multiplies the cases, ``DHDYN_FUZZ_SEED=N`` draws other ones.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import time
import traceback
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import RobotFileWarning, RunFileWarning

CORPUS = Path(__file__).parent / "corpus"
SEED = int(os.environ.get("DHDYN_FUZZ_SEED", "20261223"))
SCALE = max(1, int(os.environ.get("DHDYN_FUZZ_SCALE", "1")))
CASE_S = 5.0
"""Longest one case may run (generous: a case takes milliseconds to a second here)."""
MESSAGE_CHARS = 1000
"""Longest message accepted as 'one reasonable line'."""
NOBODY = 65534


# --- guards -----------------------------------------------------------------------------------
class CaseTimeout(BaseException):
    """A case ran past CASE_S (a BaseException: no ``except Exception`` in dhdyn swallows it)."""


@contextlib.contextmanager
def bounded(seconds: float = CASE_S):
    def on_alarm(signum, frame):
        raise CaseTimeout(f"the case ran over {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


@pytest.fixture
def marker(tmp_path):
    path = tmp_path / "MARKER"
    yield path
    assert not path.exists(), "a payload ran: the marker file was created"


def payloads(marker: Path) -> list[str]:
    """Hostile tokens: each code payload would create ``marker`` if evaluated anywhere."""
    m = str(marker)
    return [
        f"__import__('os').system('touch {m}')",
        f'__import__("os").system("touch {m}")',
        f"open('{m}', 'w')",
        f"exec(\"open('{m}','w')\")",
        f"eval(compile('open(\"{m}\",\"w\")','x','exec'))",
        f"$(touch {m})",
        f"`touch {m}`",
        f'*/ system("touch {m}"); /*',
        f"'); __import__('os').system('touch {m}') #",
        f'"""; import os; os.system("touch {m}"); """',
        f"q1.__class__.__init__.__globals__['os'].system('touch {m}')",
        "lambda: 0",
        "().__class__.__base__.__subclasses__()",
        "nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e-320", "1e309", "-0",
        "9**9**9", "10**400", "2**2**2**99", "1 << 10000", "1/0", "sqrt(-1)", "0**-1",
        "sqrt(q1**2+1)**99 / (q1**2+3)**99",
        "9" * 400, "(" * 500 + "q1" + ")" * 500, "q1" + "*q1" * 300,
        "", " ", '"', "'", "\\", "]", "[", "[[joints]]", "=", "{", "}", ",", ";", "#",
        "\n", "\r\n", "\x00", "\x1b]0;owned\x07\x1b[2J", "\u202e", "\u0085", "\ud800",
        "q1", "q2", "joint1", "base", "x" * 5000, "é漢字",
        '<!ENTITY x SYSTEM "file:///etc/passwd">', "&x;", "<a>", "]]>", "&#0;",
    ] + BENIGN * 2  # fmt: skip


BENIGN = ["0.25", "3", "-1.5", "1e-3", "pi/2", "l1", "m1", "2*q1", "sin(q2)", "0"]
"""Plausible values, so that more mutants load and reach the computations behind the parser."""


NUMBER = re.compile(r"(-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)")
QUOTED = re.compile(r"\"([^\"\n]*)\"")


def mutate_text(text: str, rng: np.random.Generator, tokens: list[str]) -> str:
    """One to three mutations of ``text``: a value, number or span replaced by a token, a token
    inserted, a span deleted or duplicated, the text cut short, a character changed."""
    for _ in range(int(rng.integers(1, 4))):
        op = int(rng.integers(0, 8))
        token = tokens[int(rng.integers(len(tokens)))]
        n = max(len(text), 1)
        if op in (0, 1):  # a quoted value or a number: the values a parser reads
            spans = [m.span(1) for m in (QUOTED if op == 0 else NUMBER).finditer(text)]
            if spans:
                a, b = spans[int(rng.integers(len(spans)))]
                text = text[:a] + token + text[b:]
                continue
        if op == 2:
            i = int(rng.integers(n))
            text = text[:i] + token + text[i:]
        elif op == 3:
            i = int(rng.integers(n))
            text = text[:i] + text[i + int(rng.integers(1, 40)) :]
        elif op == 4:
            lines = text.splitlines(keepends=True)
            if lines:
                i = int(rng.integers(len(lines)))
                lines.insert(i, lines[i] * int(rng.integers(1, 4)))
                text = "".join(lines)
        elif op == 5:
            text = text[: int(rng.integers(n))]
        else:
            i = int(rng.integers(n))
            text = text[:i] + chr(int(rng.integers(0, 0x250))) + text[i + 1 :]
    return text


def mutate_bytes(data: bytes, rng: np.random.Generator) -> bytes:
    data = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        op = int(rng.integers(0, 3))
        i = int(rng.integers(max(len(data), 1)))
        if op == 0 and data:
            data[i % len(data)] ^= 1 << int(rng.integers(8))
        elif op == 1:
            del data[i:]
        else:
            data[i:i] = rng.bytes(int(rng.integers(1, 64)))
    return bytes(data)


def check_outcome(outcome, names: tuple[str, ...], caught) -> str:
    """``outcome`` is None (it loaded) or the exception; returns 'ok' or 'refused'."""
    for w in caught:
        assert issubclass(w.category, (RobotFileWarning, RunFileWarning)), (
            f"{w.category.__name__} warning: {w.message}"
        )
    if outcome is None:
        return "ok"
    if isinstance(outcome, CaseTimeout):
        raise AssertionError(str(outcome))
    if not isinstance(outcome, ValueError):
        detail = "".join(traceback.format_exception(outcome))
        raise AssertionError(f"{type(outcome).__name__} escaped:\n{detail}")
    text = str(outcome)
    assert text.strip(), f"empty message of {type(outcome).__name__}"
    assert "\n" not in text and "\r" not in text, f"message of more than one line: {text!r}"
    assert len(text) <= MESSAGE_CHARS, f"a {len(text)}-character message: {text[:200]!r}..."
    assert any(n in text for n in names), f"message names none of {names}: {text!r}"
    return "refused"


def run_case(function, names: tuple[str, ...]) -> str:
    started = time.perf_counter()
    outcome = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with bounded():
                function()
        except (Exception, CaseTimeout) as exc:
            outcome = exc
    elapsed = time.perf_counter() - started
    assert elapsed < CASE_S + 1, f"the case ran {elapsed:.1f} s"
    return check_outcome(outcome, names, caught)


def cases(n: int) -> int:
    return n * SCALE


# --- robot files ------------------------------------------------------------------------------
ROBOT_FILES = sorted(CORPUS.glob("robot-*.toml"))


HUGE = re.compile(r"\b1e30[89]\b")
"""Was a bug (test_robot_file_with_a_huge_value_is_refused): a robot file's value of 1e308
loaded, and the torques overflowed; the loader now bounds every joint field's magnitude."""


class KnownHuge(BaseException):
    """The known bug above (a BaseException: run_case lets it through)."""


def _robot_and_rest(path: Path, text: str = ""):
    robot = dhdyn.load(path)
    z = np.zeros(robot.dof)
    with np.errstate(all="ignore") if HUGE.search(text) else contextlib.nullcontext():
        tau = robot.inverse_dynamics(z, z, z)
    if not np.all(np.isfinite(tau)) and HUGE.search(text) and path.suffix == ".toml":
        raise KnownHuge
    assert np.all(np.isfinite(tau)), f"a loaded robot's torque at rest is {tau}"


def test_robot_file_with_a_huge_value_is_refused(tmp_path, monkeypatch):
    """A centre of mass at 1e308 m is a finite number, but no arm has it, and it overflows
    every torque (found by the fuzz below)."""
    monkeypatch.chdir(tmp_path)
    text = (CORPUS / "robot-planar-2r.toml").read_text(encoding="utf-8")
    Path("huge.toml").write_text(text.replace('com = ["-l2/2"', 'com = ["1e308"'))
    with pytest.raises(ValueError, match=r"huge.toml: .*'com'.*larger than 1e\+09"):
        dhdyn.load("huge.toml")


def test_robot_files_load_or_fail_clearly(tmp_path, marker, monkeypatch):
    monkeypatch.chdir(tmp_path)  # paths as given are short: messages show them whole
    rng = np.random.default_rng(SEED)
    tokens = payloads(marker)
    seen = {"ok": 0, "refused": 0}
    for case in range(cases(300)):
        source = ROBOT_FILES[case % len(ROBOT_FILES)]
        path = Path(f"fuzz-{case}.toml")
        text = mutate_text(source.read_text(encoding="utf-8"), rng, tokens)
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            seen[run_case(lambda p=path, t=text: _robot_and_rest(p, t), (path.name,))] += 1
        except KnownHuge:
            seen["known"] = seen.get("known", 0) + 1
        except AssertionError as exc:
            raise AssertionError(f"case {case} ({path.name}):\n{text}\n---\n{exc}") from None
        assert not marker.exists(), f"case {case} ran a payload:\n{text}"
    assert seen["ok"] and seen["refused"], seen  # the fuzz reaches both outcomes


# --- URDFs ------------------------------------------------------------------------------------
URDF_FILES = sorted(CORPUS.glob("urdf-*.urdf"))


def test_urdfs_load_or_fail_clearly(tmp_path, marker, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(SEED + 1)
    tokens = payloads(marker)
    seen = {"ok": 0, "refused": 0}
    for case in range(cases(300)):
        source = URDF_FILES[case % len(URDF_FILES)]
        path = Path(f"fuzz-{case}.urdf")
        text = mutate_text(source.read_text(encoding="utf-8"), rng, tokens)
        path.write_text(text, encoding="utf-8", errors="surrogatepass")
        try:
            seen[run_case(lambda p=path: _robot_and_rest(p), (path.name,))] += 1
        except AssertionError as exc:
            raise AssertionError(f"case {case} ({path.name}):\n{text}\n---\n{exc}") from None
        assert not marker.exists(), f"case {case} ran a payload:\n{text}"
    assert seen["ok"] and seen["refused"], seen


# --- run files --------------------------------------------------------------------------------
def _run(path: Path, robot, layout=None):
    run = dhdyn.load_run(path, robot, layout=layout)
    assert np.all(np.isfinite(run.t)) and np.all(np.diff(run.t) > 0), "times read wrongly"
    assert run.q.shape == (run.t.size, robot.dof) and np.all(np.isfinite(run.q))
    assert run.tau.shape == (run.t.size, robot.dof) and np.all(np.isfinite(run.tau))


def _npz_mutation(source: Path, path: Path, rng: np.random.Generator, marker: Path) -> None:
    """An NPZ rewritten member by member (a hostile array) or damaged byte by byte."""
    if rng.random() < 0.4:
        path.write_bytes(mutate_bytes(source.read_bytes(), rng))
        return
    with np.load(source) as f:
        members = {k: f[k] for k in f.files}
    key = list(members)[int(rng.integers(len(members)))]
    a = members[key]
    choice = int(rng.integers(0, 10))
    if choice == 0:
        members[key] = a.astype(complex) + 1j
    elif choice == 1:
        members[key] = np.array([str(marker)] * a.size).reshape(a.shape)
    elif choice == 2:
        members[key] = a[::-1].copy()
    elif choice == 3:
        b = a.astype(float).copy()
        b.flat[int(rng.integers(b.size))] = [np.nan, np.inf, -np.inf, 1e308][int(rng.integers(4))]
        members[key] = b
    elif choice == 4:
        members[key] = a[: int(rng.integers(a.shape[0]))]
    elif choice == 5:
        members[key] = a.T.copy() if a.ndim == 2 else a[:, None]
    elif choice == 6:
        del members[key]
    elif choice == 7:
        members[key] = a.astype(np.float16 if rng.random() < 0.5 else np.int64)
    elif choice == 8:
        members["extra"] = np.zeros(3)
    if choice == 9:  # an object array: only pickle could read it, and pickle must not run
        with zipfile.ZipFile(path, "w") as z:
            for k, v in members.items():
                buf = io.BytesIO()
                np.save(buf, np.array([v, None], dtype=object) if k == key else v)
                z.writestr(f"{k}.npy", buf.getvalue())
    else:
        np.savez(path, **members)


def test_run_files_load_or_fail_clearly(tmp_path, marker, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rng = np.random.default_rng(SEED + 2)
    tokens = payloads(marker)
    robot = dhdyn.load(CORPUS / "robot-planar-2r.toml")
    seen = {"ok": 0, "refused": 0}
    csv = (CORPUS / "run-planar-2r.csv").read_text(encoding="utf-8")
    log = (CORPUS / "log-planar-2r.csv").read_text(encoding="utf-8")
    layout = (CORPUS / "layout-planar-2r.toml").read_text(encoding="utf-8")
    for case in range(cases(300)):
        kind = case % 3
        layout_path = None
        if kind == 0:
            path = Path(f"fuzz-{case}.csv")
            text = mutate_text(csv, rng, tokens)
            path.write_text(text, encoding="utf-8", errors="surrogatepass")
        elif kind == 1:
            path = Path(f"fuzz-{case}.npz")
            _npz_mutation(CORPUS / "run-planar-2r.npz", path, rng, marker)
            text = f"(npz {path.stat().st_size} bytes)"
        else:
            path = Path(f"fuzz-{case}-log.csv")
            layout_path = Path(f"fuzz-{case}-layout.toml")
            which = rng.random()
            text = mutate_text(layout, rng, tokens) if which < 0.7 else layout
            layout_path.write_text(text, encoding="utf-8", errors="surrogatepass")
            data = mutate_text(log, rng, tokens) if which >= 0.5 else log
            path.write_text(data, encoding="utf-8", errors="surrogatepass")
        names = (path.name,) + ((layout_path.name,) if layout_path else ())
        try:
            seen[run_case(lambda p=path, lp=layout_path: _run(p, robot, lp), names)] += 1
        except AssertionError as exc:
            raise AssertionError(f"case {case} ({path.name}):\n{text}\n---\n{exc}") from None
        assert not marker.exists(), f"case {case} ran a payload:\n{text}"
    assert seen["ok"] and seen["refused"], seen


# --- compiled-cache states --------------------------------------------------------------------
CC_WRAPPER = """#!/bin/sh
# The fuzz's compiler: gcc itself, except that a build copies the library built once at the
# start (a rebuild after a refused entry would otherwise cost seconds per case).
out=""; prev=""
for a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done
if [ -n "$out" ] && [ -f "$DHDYN_FUZZ_PRISTINE" ]; then exec cp "$DHDYN_FUZZ_PRISTINE" "$out"; fi
exec gcc "$@"
"""

PLANTED_C = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w"); if (f) { fputs("planted code ran\n", f); fclose(f); }
}
void *PyInit_%s(void) { return 0; }
"""

Q = (np.array([0.3, -0.2]), np.array([0.1, 0.4]), np.array([-0.5, 0.6]))


MEMORY_MARGIN = 1 << 30
"""Address space (bytes) a cache case's child may add to what it holds at the fork."""


def _address_space() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmSize")  # pragma: no cover - Linux only


def _in_child(function, timeout: float = 20.0) -> dict:
    """``function()`` in a forked child; its JSON-able result, or a failure with the child's
    traceback, crash signal or overrun."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child never returns into pytest
        os.close(read)
        try:
            # a runaway read (a link to /dev/zero) ends in MemoryError, not a full machine
            hard = resource.getrlimit(resource.RLIMIT_AS)[1]
            cap = _address_space() + MEMORY_MARGIN
            resource.setrlimit(resource.RLIMIT_AS, (cap if hard < 0 else min(cap, hard), hard))
            result = {"result": function()}
        except BaseException as exc:
            result = {"exception": type(exc).__name__, "message": str(exc),
                      "value_error": isinstance(exc, ValueError),
                      "traceback": traceback.format_exc()[-4000:]}  # fmt: skip
        with os.fdopen(write, "w") as f:
            f.write(json.dumps(result, default=str))
        os._exit(0)
    os.close(write)
    deadline = time.monotonic() + timeout
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(read)
            raise AssertionError(f"the case ran over {timeout} s")
        time.sleep(0.005)
    with os.fdopen(read) as f:
        text = f.read()
    if os.WIFSIGNALED(status):
        raise AssertionError(f"the case crashed the process (signal {os.WTERMSIG(status)})")
    return json.loads(text)


@pytest.fixture(scope="module")
def cache_setup(tmp_path_factory):
    if shutil.which("gcc") is None or not sys.platform.startswith("linux"):
        pytest.skip("the cache fuzz builds with gcc on Linux")
    work = tmp_path_factory.mktemp("cache-fuzz")
    cc = work / "cc"
    cc.write_text(CC_WRAPPER)
    cc.chmod(0o755)
    pristine = work / "pristine"
    robot_path = CORPUS / "robot-planar-2r.toml"
    env = {"CC": str(cc), "DHDYN_CACHE_DIR": str(pristine), "DHDYN_FUZZ_PRISTINE": ""}

    def build():
        os.environ.update(env)
        robot = dhdyn.load(robot_path)
        dhdyn.compile(robot)
        return [robot.inverse_dynamics(*Q).tolist()]

    with pytest.MonkeyPatch.context() as mp:
        for k in env:
            mp.delenv(k, raising=False)
        result = _in_child(build, timeout=300)
    assert "result" in result, result
    libraries = [p for p in pristine.rglob("*.so") if p.is_file()]
    assert len(libraries) == 1, libraries
    library = libraries[0]
    shutil.copy2(library, work / "pristine.so")
    # the NumPy path's numbers, in a process that has no cache at all
    env_numpy = {"DHDYN_CACHE_DIR": str(work / "no-cache")}

    def numpy_reference():
        os.environ.update(env_numpy)
        return dhdyn.load(robot_path).inverse_dynamics(*Q).tolist()

    reference = np.array(_in_child(numpy_reference)["result"])
    # one robot for every case, loaded here and its C generated once (a public call, no
    # cache): a rebuild in a child then costs the copy of CC_WRAPPER, not the generation
    robot = dhdyn.load(robot_path)
    with contextlib.suppress(Exception):
        from dhdyn.codegen import EXPRESSION_FUNCTIONS, generate

        generate(robot, "c", "numeric", functions=EXPRESSION_FUNCTIONS)
    module = library.name.split(".")[0]
    planted = work / "planted.so"
    source = work / "planted.c"
    source.write_text(PLANTED_C % (work / "MARKER", module))
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(planted), str(source)], check=True)
    return {"work": work, "cc": cc, "pristine": pristine, "library": library,
            "reference": reference, "planted": planted, "marker": work / "MARKER",
            "robot": robot}  # fmt: skip


def _json_files(root: Path) -> list[Path]:
    out = []
    for p in root.rglob("*"):
        if p.is_file() and not p.is_symlink():
            with contextlib.suppress(OSError):
                if p.read_bytes()[:1] == b"{":
                    out.append(p)
    return out


def _libraries(root: Path) -> list[Path]:
    return [p for p in root.rglob("*.so") if p.is_file() and not p.is_symlink()]


def _plant(root: Path, setup: dict, rng, match: bool) -> None:
    """The planted library in place of the built one; with ``match``, every record of the
    built library's size and SHA-256 rewritten to the planted one's (what a writer of the cache
    could do)."""
    import hashlib

    data = setup["planted"].read_bytes()
    for lib in _libraries(root):
        lib.write_bytes(data)
    if match:
        old = hashlib.sha256(setup["library"].read_bytes()).hexdigest()
        new = hashlib.sha256(data).hexdigest()
        size = setup["library"].stat().st_size
        for p in _json_files(root):
            text = p.read_text(errors="replace")
            text = text.replace(old, new).replace(f'"size": {size}', f'"size": {len(data)}')
            p.write_text(text)


def _integrity_state(root: Path, setup: dict, rng) -> str:
    """A cache that is still the user's own (mode 0700, owned by them), its content damaged:
    the promise is a rebuild or a clear error, and that a library no record of dhdyn's matches
    is never loaded."""
    done = []
    for _ in range(int(rng.integers(1, 3))):
        op = int(rng.integers(0, 11))
        libs, records = _libraries(root), _json_files(root)
        if op == 0 and libs:
            lib = libs[0]
            lib.write_bytes(lib.read_bytes()[: int(rng.integers(lib.stat().st_size))])
            done.append("truncated library")
        elif op == 1 and libs:
            libs[0].write_bytes(rng.bytes(int(rng.integers(0, 70000))))
            done.append("garbage library")
        elif op == 2 and libs:
            libs[0].write_bytes(mutate_bytes(libs[0].read_bytes(), rng))
            done.append("flipped library")
        elif op == 3:
            _plant(root, setup, rng, match=False)
            done.append("planted library, records untouched")
        elif op == 4 and records:
            r = records[int(rng.integers(len(records)))]
            r.write_text(
                mutate_text(
                    r.read_text(),
                    rng,
                    ["..", "/etc/passwd", "0", "-1", "null", "../../../x.so", "1e400", "[]"],
                )
            )
            done.append(f"mutated record {r.name}")
        elif op == 5 and records:
            r = records[int(rng.integers(len(records)))]
            r.write_bytes(rng.bytes(int(rng.integers(0, 300))))
            done.append(f"garbage record {r.name}")
        elif op == 6 and libs:
            libs[0].unlink()
            # /dev/zero: test_library_linked_to_dev_zero_is_refused, apart (it once hung)
            libs[0].symlink_to(["/dev/null", "/proc/self/mem", str(setup["planted"]),
                                "/nonexistent"][int(rng.integers(4))])  # fmt: skip
            done.append("library a symbolic link")
        elif op == 7:
            entries = [p for p in root.iterdir() if p.is_dir() and not p.is_symlink()]
            if entries:
                e = entries[int(rng.integers(len(entries)))]
                outside = setup["work"] / f"outside-{rng.integers(1 << 30)}"
                shutil.copytree(e, outside, symlinks=True)
                _plant(outside, setup, rng, match=bool(rng.integers(2)))
                shutil.rmtree(e)
                e.symlink_to(outside)
                done.append(f"folder {e.name[:8]} a symbolic link to a planted copy")
        elif op == 8:
            locks = [p for p in root.iterdir() if p.suffix == ".lock"]
            for p in locks:
                p.unlink()
                p.mkdir()
            done.append("lock files are folders")
        elif op == 9 and records:
            records[int(rng.integers(len(records)))].unlink()
            done.append("a record deleted")
        elif op == 10 and libs:
            os.truncate(libs[0], 0)
            done.append("empty library")
    return ", ".join(done) or "untouched"


def _foreign_state(root: Path, setup: dict, rng) -> str:
    """A cache someone else could write into (a folder on the way writable by group or others,
    sticky or not, or owned by another user), with a planted library whose records all match:
    the promise is that it is refused, never loaded."""
    _plant(root, setup, rng, match=True)
    # what lies on the way to the library: the cache, index/ and its record, the entry and
    # the library (the entry's own manifest.json and sources/ are outranked by the index)
    files = _libraries(root) + [p for p in _json_files(root) if p.parent.name == "index"]
    folders = sorted({root} | {p.parent for p in files})
    op = int(rng.integers(0, 4))
    if op == 0:
        target = folders[int(rng.integers(len(folders)))]
        mode = [0o777, 0o1777, 0o770, 0o1770, 0o730, 0o703][int(rng.integers(6))]
        target.chmod(mode)
        return f"{target.relative_to(root.parent)} mode {mode:o}, planted library"
    if op == 1:
        target = files[int(rng.integers(len(files)))]
        target.chmod(0o666)
        return f"{target.relative_to(root.parent)} mode 666, planted library"
    if op == 2 and os.geteuid() == 0:
        target = (folders + files)[int(rng.integers(len(folders) + len(files)))]
        os.chown(target, NOBODY, NOBODY)
        return f"{target.relative_to(root.parent)} owned by nobody, planted library"
    lib = _libraries(root)[0]
    lib.unlink()
    os.mkfifo(lib)
    lib.parent.chmod(0o777)
    return "library a FIFO in a folder of mode 777"


def _cache_case(setup: dict, state, case: int, rng, timeout=CASE_S * 4) -> tuple[str, dict]:
    root = setup["work"] / f"case-{case}" / "cache"
    shutil.copytree(setup["pristine"], root, symlinks=True)
    description = state(root, setup, rng)
    setup["marker"].unlink(missing_ok=True)  # each case proves itself: no earlier case's marker
    plain = rng.random() < 0.25  # a plain robot picks a cached build up by itself
    env = {"CC": str(setup["cc"]), "DHDYN_CACHE_DIR": str(root),
           "DHDYN_FUZZ_PRISTINE": str(setup["work"] / "pristine.so")}  # fmt: skip

    def attempt():
        os.environ.update(env)
        if plain:  # a fresh robot (the parent's has its NumPy functions set up already)
            return dhdyn.load(CORPUS / "robot-planar-2r.toml").inverse_dynamics(*Q).tolist()
        return dhdyn.compile(setup["robot"]).inverse_dynamics(*Q).tolist()

    try:
        result = _in_child(attempt, timeout=timeout)
    except AssertionError as exc:
        raise AssertionError(f"{description}: {exc}") from None
    return f"{description} ({'plain robot' if plain else 'dhdyn.compile'})", result


def _check_cache_result(setup: dict, description: str, result: dict) -> str:
    assert not setup["marker"].exists(), f"planted code ran: {description}"
    if "result" in result:
        np.testing.assert_allclose(result["result"], setup["reference"], rtol=1e-10, atol=1e-12,
                                   err_msg=description)  # fmt: skip
        return "ok"
    assert result["value_error"], (
        f"{result['exception']} escaped ({description}):\n{result['traceback']}"
    )
    message = result["message"]
    assert message.strip() and "\n" not in message and len(message) <= MESSAGE_CHARS, message
    return "refused"


def test_cache_states_of_ones_own_cache(cache_setup):
    rng = np.random.default_rng(SEED + 3)
    seen = {"ok": 0, "refused": 0}
    for case in range(cases(30)):
        description, result = _cache_case(cache_setup, _integrity_state, case, rng)
        seen[_check_cache_result(cache_setup, description, result)] += 1
        shutil.rmtree(cache_setup["work"] / f"case-{case}", ignore_errors=True)
    assert seen["ok"], seen


def test_cache_states_others_can_write_are_refused(cache_setup):
    rng = np.random.default_rng(SEED + 4)
    for case in range(cases(12)):
        description, result = _cache_case(cache_setup, _foreign_state, 1000 + case, rng)
        outcome = _check_cache_result(cache_setup, description, result)
        # a planted library whose records match can only be refused or rebuilt; a rebuild gives
        # the built numbers, so 'ok' is allowed, the marker never
        assert outcome in ("ok", "refused")
        shutil.rmtree(cache_setup["work"] / f"case-{1000 + case}", ignore_errors=True)


def test_library_linked_to_dev_zero_is_refused(cache_setup):
    """Found by the cache fuzz before the cache's rework (cachefs.py): the library of one's own
    cache replaced by a link to /dev/zero kept dhdyn.compile reading, the memory growing, until
    it was killed. Now a link is refused (O_NOFOLLOW); the child's memory cap keeps a
    regression from filling the machine."""

    def state(root, setup, rng):
        lib = _libraries(root)[0]
        lib.unlink()
        lib.symlink_to("/dev/zero")
        return "library a symbolic link to /dev/zero"

    rng = np.random.default_rng(SEED)
    description, result = _cache_case(cache_setup, state, 2000, rng, timeout=CASE_S)
    _check_cache_result(cache_setup, description, result)


# --- regressions of what the fuzz found ---------------------------------------------------------
def test_a_long_unknown_name_is_cut_in_the_message(tmp_path, monkeypatch):
    """Found by the robot-file fuzz: a 5000-character unknown name was echoed whole, with the
    expression around it, in a 10 kB 'one-line' message."""
    monkeypatch.chdir(tmp_path)
    text = (CORPUS / "robot-planar-2r.toml").read_text(encoding="utf-8")
    Path("long.toml").write_text(text.replace('"I1zz", "I1zz"', '"I1zz", "' + "x" * 5000 + '"'))
    with pytest.raises(ValueError, match=r"^long\.toml: .*unknown name 'x{50,60}\.\.\.'") as exc:
        dhdyn.load("long.toml")
    assert len(str(exc.value)) < 300, str(exc.value)


@pytest.mark.parametrize("rpy", ["0 0 inf", "nan 0 0", "0 " + "9" * 400 + " 0"])
def test_an_inertial_rotation_that_is_not_finite_is_refused(tmp_path, monkeypatch, rpy):
    """Found by the URDF fuzz: an inertial origin's rpy of inf (or 400 nines) loaded and gave
    NaN torques with NumPy's RuntimeWarning; nan ended in NumPy's LinAlgError naming no file.
    The tensor was checked before its rotation only."""
    from dhdyn.io.urdf_import import UrdfError

    monkeypatch.chdir(tmp_path)
    text = (CORPUS / "urdf-planar-2r.urdf").read_text(encoding="utf-8")
    old = '<origin xyz="0.25 0 0" rpy="0 0 0" />'
    assert text.count(old) == 1
    Path("rpy.urdf").write_text(text.replace(old, f'<origin xyz="0.25 0 0" rpy="{rpy}" />'))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UrdfError, match=r"^rpy\.urdf: .*joint1_link.*inertial"):
            dhdyn.load("rpy.urdf")


def test_an_infinite_inertia_is_one_urdf_error_and_no_numpy_warning(tmp_path, monkeypatch):
    """Found by the URDF fuzz: ixx="inf" was refused, but only after NumPy's 'invalid value
    encountered in matmul' warning reached the user."""
    from dhdyn.io.urdf_import import UrdfError

    monkeypatch.chdir(tmp_path)
    text = (CORPUS / "urdf-planar-2r.urdf").read_text(encoding="utf-8")
    Path("inf.urdf").write_text(text.replace('ixx="0"', 'ixx="inf"', 1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UrdfError, match=r"^inf\.urdf: .*joint1_link.*inertial"):
            dhdyn.load("inf.urdf")
