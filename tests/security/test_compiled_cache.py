"""The compiled cache (issue 9, class 7): an unwritable cache is a clear error and the simulator
falls back to NumPy; a truncated or swapped module is never loaded, even when the files beside
it were made to match; threads compiling one model get one source; constants named like C
macros build; a very long model name builds."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import textwrap
import threading
import traceback
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.codegen import compiled, generate
from dhdyn.errors import CompilerError
from dhdyn.io.robot_file_read import model_from_dict

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")

POLAR_PATH = Path(dhdyn.__file__).parent / "models" / "polar.toml"
POLAR = POLAR_PATH.read_text(encoding="utf-8")
RTOL = 1e-10
Q = [0.3, 0.2]


def robot_file(tmp_path: Path, text: str, stem: str = "model") -> dhdyn.Robot:
    path = tmp_path / f"{stem}.toml"
    path.write_text(text, encoding="utf-8")
    return dhdyn.load(path)


# --- an unwritable cache -------------------------------------------------------------------
NOBODY = 65534
"""uid and gid of ``nobody``: root writes into read-only folders, so that case runs as nobody."""


def _unwritable_cache(tmp_path: Path, how: str) -> Path:
    if how == "file in the way":
        (tmp_path / "taken").write_text("not a folder")
        return tmp_path / "taken" / "cache"
    # a folder nobody may write: world-readable, so that an unprivileged child can look
    folder = Path(tempfile.mkdtemp(prefix="dhdyn-ro-"))
    folder.chmod(0o755)
    (folder / "read-only").mkdir(mode=0o555)
    return folder / "read-only" / "cache"


def _unprivileged(function) -> None:
    """Run ``function()`` in a forked child without root's rights (as nobody) when we are root;
    an exception there fails here with its traceback."""
    if os.geteuid() != 0:
        function()
        return
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        os.close(read)
        code, message = 0, b""
        try:
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            function()
        except BaseException:
            code, message = 1, traceback.format_exc().encode()
        os.write(write, message[:60_000])
        os._exit(code)
    os.close(write)
    _, status = os.waitpid(pid, 0)
    with os.fdopen(read, "rb") as f:
        message = f.read().decode()
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, message


@pytest.mark.parametrize("how", ["file in the way", "read-only folder"])
def test_unwritable_cache_is_a_clear_error(tmp_path, how):
    cache = _unwritable_cache(tmp_path, how)
    robot = dhdyn.load("polar")

    def attempt():
        with pytest.raises(CompilerError, match=r"cannot be written .*set DHDYN_CACHE_DIR"):
            dhdyn.compile(robot, cache=cache)

    try:
        _unprivileged(attempt)
    finally:
        if how != "file in the way":
            shutil.rmtree(cache.parents[1], ignore_errors=True)


def test_simulate_auto_falls_back_to_numpy_and_says_so(tmp_path, monkeypatch):
    from dhdyn.simulation.integrate import forward_dynamics_backend

    monkeypatch.setenv("DHDYN_CACHE_DIR", str(_unwritable_cache(tmp_path, "file in the way")))
    robot = dhdyn.load("polar")
    fd, note = forward_dynamics_backend(robot, "auto")
    assert "compiled backend unavailable" in note and "cannot be written" in note
    assert "using numpy" in note
    np.testing.assert_allclose(fd(np.array(Q), np.zeros(2), np.zeros(2)), robot.forward_dynamics(
        Q, [0, 0], [0, 0]))  # fmt: skip
    with pytest.raises(CompilerError, match="cannot be written"):
        forward_dynamics_backend(dhdyn.load("polar"), "compiled")
    result = dhdyn.simulate(dhdyn.load("polar"), 0.01, backend="auto")
    assert result.q.shape[1] == 2


def test_cache_writable_by_everyone_is_refused(tmp_path):
    cache = tmp_path / "shared"
    cache.mkdir()
    cache.chmod(0o777)
    with pytest.raises(CompilerError, match="writable by every user"):
        dhdyn.compile(dhdyn.load("polar"), cache=cache)


# --- a truncated or swapped module ---------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import json, sys
    import dhdyn
    fast = dhdyn.compile(dhdyn.load("polar"), cache=sys.argv[1])
    print(json.dumps({"built": fast.build.built, "g": list(fast.gravity_torques([0.3, 0.2]))}))
    """
)


def run_child(cache: Path) -> dict:
    # in another process: a library this one has mapped must not be truncated under it
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(cache)], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, f"child died ({out.returncode}): {out.stderr[-2000:]}"
    return json.loads(out.stdout.strip().splitlines()[-1])


def _entry(cache: Path) -> tuple[Path, Path]:
    (entry,) = [p for p in cache.iterdir() if (p / "manifest.json").is_file()]
    manifest = json.loads((entry / "manifest.json").read_text())
    return entry, entry / manifest["library"]


def _rewrite_manifests(cache: Path, library: Path) -> None:
    """What a corrupted cache with matching hash files looks like: every manifest agrees with
    the (now broken) library."""
    import hashlib

    data = library.read_bytes()
    for path in [library.parent / "manifest.json", *(cache / "index").iterdir()]:
        manifest = json.loads(path.read_text())
        manifest.update(size=len(data), sha256=hashlib.sha256(data).hexdigest())
        path.write_text(json.dumps(manifest))


@pytest.mark.parametrize("manifests", ["left as built", "rewritten to match"])
def test_truncated_module_is_never_loaded(tmp_path, manifests):
    expected = dhdyn.load("polar").gravity_torques(Q)
    assert run_child(tmp_path)["built"]
    entry, library = _entry(tmp_path)
    size = library.stat().st_size
    with open(library, "r+b") as handle:
        handle.truncate(size // 2)
    if manifests == "rewritten to match":
        _rewrite_manifests(tmp_path, library)
    problem = compiled.library_problem(library, compiled.Manifest.read(entry / "manifest.json"))
    assert problem is not None and ("truncated" in problem or "bytes where" in problem)
    assert compiled._valid_entry(entry) is None
    if manifests == "rewritten to match":
        child = run_child(tmp_path)  # rebuilds instead of loading (and dying of SIGBUS)
        assert child["built"]
        np.testing.assert_allclose(child["g"], expected, rtol=RTOL)
        assert library.stat().st_size == size


def test_swapped_module_with_its_entry_manifest_rewritten_is_refused(tmp_path):
    """The index (written by dhdyn, not beside the module) still holds the built hash."""
    assert run_child(tmp_path)["built"]
    entry, library = _entry(tmp_path)
    data = bytearray(library.read_bytes())
    data[-100] ^= 0xFF  # same size, still an ELF file, other bytes
    library.write_bytes(bytes(data))
    manifest = json.loads((entry / "manifest.json").read_text())
    import hashlib

    manifest["sha256"] = hashlib.sha256(bytes(data)).hexdigest()
    (entry / "manifest.json").write_text(json.dumps(manifest))
    (index,) = (tmp_path / "index").iterdir()
    recorded = compiled.Manifest.read(index)
    assert "SHA-256 differs" in compiled.library_problem(library, recorded)
    fast = dhdyn.compile(dhdyn.load("polar"), cache=tmp_path)
    assert fast.build.built
    np.testing.assert_allclose(fast.gravity_torques(Q), dhdyn.load("polar").gravity_torques(Q))


def test_elf_checks():
    assert compiled._elf_problem(b"#!/bin/sh\n" * 10) == "no ELF header"
    library = Path(compiled.__file__)  # any real shared object of this interpreter will do
    import _ctypes

    data = Path(_ctypes.__file__).read_bytes()
    assert compiled._elf_problem(data) is None
    assert "truncated" in compiled._elf_problem(data[: len(data) // 3])
    assert library.exists()


def test_manifest_cannot_point_outside_its_entry(tmp_path):
    path = tmp_path / "m.json"
    for bad in ({"library": "../../x.so"}, {"key": "../etc"}):
        path.write_text(json.dumps({"key": "0" * 64, "library": "a.so", "size": 1, "sha256": "x"}
                                   | bad))  # fmt: skip
        assert compiled.Manifest.read(path) is None


# --- threads -------------------------------------------------------------------------------
@pytest.mark.slow
def test_four_threads_generate_one_source():
    """Four threads deriving the da Vinci Xi at once (no file: nothing cached) got two
    different C sources before the derivation was serialised."""
    import tomllib

    data = tomllib.loads((POLAR_PATH.parent / "davinci-xi.toml").read_text())
    out: dict[int, dict] = {}

    def work(k):
        robot = dhdyn.Robot(model_from_dict(data))
        out[k] = generate(robot, "c", constants="numeric")

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(out) == 4
    assert len({tuple(sorted(v.items())) for v in out.values()}) == 1


def test_four_threads_compile_one_module(tmp_path):
    robot = robot_file(tmp_path, POLAR.replace('name = "polar"', 'name = "threads"'))
    results, errors = [], []

    def work():
        try:
            results.append(dhdyn.compile(robot, cache=tmp_path / "cache"))
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len({r.build.key for r in results}) == 1
    assert sum(r.build.built for r in results) == 1
    for r in results:
        np.testing.assert_allclose(r.gravity_torques(Q), robot.gravity_torques(Q), rtol=RTOL)


# --- names ---------------------------------------------------------------------------------
MACRO_NAMES = {
    "l1": "I",
    "l2": "linux",
    "m1": "NULL",
    "m2": "M_PI",
    "I1xx": "EOF",
    "I1yy": "unix",
    "I1zz": "DOF",
    "I2xx": "stdin",
    "I2yy": "Py_None",
    "I2zz": "INT_MAX",
}


def _macro_robot(tmp_path):
    text = POLAR.replace('name = "polar"', 'name = "macros"')
    for old, new in MACRO_NAMES.items():
        text = re.sub(rf"\b{old}\b", new, text)
    robot = robot_file(tmp_path, text)
    assert set(robot.constants) == set(MACRO_NAMES.values())
    return robot


def test_constants_named_like_c_macros_build_and_run(tmp_path):
    robot = _macro_robot(tmp_path)
    fast = dhdyn.compile(robot, cache=tmp_path / "cache")
    assert set(fast.params()) == {*MACRO_NAMES.values(), "gravity"}
    assert fast.params()["M_PI"] == robot.constants["M_PI"]
    q, qd, qdd = np.array(Q), np.array([0.1, -0.2]), np.array([0.4, 0.5])
    np.testing.assert_allclose(
        fast.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd), rtol=RTOL
    )
    # the symbolic C (constants as struct fields) with complex.h and stdio.h included too
    files = generate(robot, "c", constants="symbolic")
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    (c_file,) = [n for n in files if n.endswith(".c")]
    driver = tmp_path / "use.c"
    driver.write_text(
        "#include <complex.h>\n#include <stdio.h>\n#include <errno.h>\n#include <limits.h>\n"
        + (tmp_path / c_file).read_text()
    )
    run = subprocess.run(
        ["gcc", "-std=gnu99", "-Wall", "-Wextra", "-Werror", "-c", str(driver), f"-I{tmp_path}"]
        + ["-o", str(tmp_path / "use.o")],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr


def test_constants_named_like_c_macros_in_the_fmu(tmp_path):
    fmpy = pytest.importorskip("fmpy")
    from dhdyn.codegen.fmu import export_fmu

    robot = _macro_robot(tmp_path)
    fmu = export_fmu(robot, tmp_path / "macros.fmu", binary="build")
    result = fmpy.simulate_fmu(
        str(fmu.path), stop_time=0.01, start_values={"NULL": 2.5}, output=["q_theta1"]
    )
    assert np.all(np.isfinite(result["q_theta1"]))


def test_a_180_character_name_builds(tmp_path):
    name = "arm-" + "x" * 176
    robot = robot_file(tmp_path, POLAR.replace('name = "polar"', f'name = "{name}"'), "long")
    fast = dhdyn.compile(robot, cache=tmp_path / "cache")
    assert len(fast._module.__name__) <= 64
    assert fast._module.__doc__ == f"Compiled dynamics of model {name} (dhdyn)."
    np.testing.assert_allclose(fast.gravity_torques(Q), robot.gravity_torques(Q), rtol=RTOL)
