"""dhdyn.lazy: a declared import is made on first use, once, and names itself when it fails;
`import dhdyn` leaves the lazily declared modules unloaded."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from dhdyn.lazy import LazyModule, lazy_module

ROOT = Path(__file__).resolve().parent.parent
THREADS = 8


@pytest.fixture
def modules(tmp_path, monkeypatch):
    """Write modules into a folder on sys.path; they leave sys.modules after the test."""
    monkeypatch.syspath_prepend(str(tmp_path))
    written = []

    def write(files: dict[str, str]) -> None:
        for name, text in files.items():
            (tmp_path / f"{name}.py").write_text(text)
            written.append(name)
        importlib.invalidate_caches()

    yield write
    for name in written:
        sys.modules.pop(name, None)


TARGET = (
    "import lazy_counter\nimport time\nlazy_counter.RUNS.append(1)\ntime.sleep(0.2)\nVALUE = 42\n"
)
DECLARER = (
    "from dhdyn.lazy import lazy_module\n"
    "target = lazy_module('lazy_target')  # a test\n"
    "also = target\n"
    "def use():\n"
    "    return target.VALUE\n"
)


def test_the_module_is_imported_on_first_use_and_then_is_the_global(modules):
    modules({"lazy_counter": "RUNS = []\n", "lazy_target": TARGET, "lazy_declarer": DECLARER})
    import lazy_declarer

    proxy = lazy_declarer.target
    assert isinstance(proxy, LazyModule)
    assert "lazy_target" not in sys.modules  # declaring imports nothing
    assert repr(proxy) == "<lazy module 'lazy_target' of lazy_declarer, not imported yet>"
    assert not hasattr(proxy, "__wrapped__")  # introspection does not import it
    assert "lazy_target" not in sys.modules
    assert lazy_declarer.use() == 42
    module = sys.modules["lazy_target"]
    assert lazy_declarer.target is module and lazy_declarer.also is module  # rebound
    assert repr(proxy) == "<lazy module 'lazy_target' of lazy_declarer, imported>"
    assert proxy.VALUE == 42 and proxy.__name__ == "lazy_target"  # a kept stand-in still works
    proxy.VALUE = 7  # an attribute set through the stand-in is the module's
    assert module.VALUE == 7 and "VALUE" in dir(proxy)
    assert sys.modules["lazy_counter"].RUNS == [1]


def test_first_uses_from_many_threads_import_it_once(modules):
    modules({"lazy_counter": "RUNS = []\n", "lazy_target": TARGET})
    proxy = lazy_module("lazy_target")
    start = threading.Barrier(THREADS)
    seen = []

    def use():
        start.wait()
        seen.append((proxy.VALUE, proxy._lazy_load()))

    threads = [threading.Thread(target=use) for _ in range(THREADS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    module = sys.modules["lazy_target"]
    assert seen == [(42, module)] * THREADS
    assert sys.modules["lazy_counter"].RUNS == [1]


def test_an_import_that_fails_names_the_module_and_its_declarer(modules):
    modules(
        {
            "lazy_broken": "import lazy_not_installed_dependency\n",
            "lazy_declarer": "from dhdyn.lazy import lazy_module\n"
            "broken = lazy_module('lazy_broken')\n"
            "missing = lazy_module('lazy_no_such_module')\n",
        }
    )
    import lazy_declarer

    with pytest.raises(ModuleNotFoundError, match="lazy_no_such_module") as missing:
        lazy_declarer.missing.anything  # noqa: B018
    assert "lazy_no_such_module (imported lazily by lazy_declarer) could not be imported" in str(
        missing.value
    )
    with pytest.raises(
        ModuleNotFoundError,
        match=r"lazy_broken \(imported lazily by lazy_declarer\).*"
        "lazy_not_installed_dependency",
    ) as broken:
        lazy_declarer.broken.anything  # noqa: B018
    assert broken.value.name == "lazy_not_installed_dependency"  # what `pip install` needs
    assert isinstance(lazy_declarer.broken, LazyModule)  # not rebound: a later use tries again


def test_an_attribute_the_module_lacks_is_named(modules):
    modules({"lazy_counter": "RUNS = []\n", "lazy_target": TARGET})
    with pytest.raises(AttributeError, match="module 'lazy_target' has no attribute 'nothing'"):
        lazy_module("lazy_target").nothing  # noqa: B018


def test_the_stand_in_hides_none_of_the_modules_names(modules):
    """A module's private helpers (``compiled._load``) are reached through the stand-in."""
    modules({"lazy_private": "def _load():\n    return 'the module'\n_module = 1\n"})
    proxy = lazy_module("lazy_private")
    assert proxy._load() == "the module" and proxy._module == 1


@pytest.mark.parametrize("name", ["", ".relative", 3])
def test_a_name_that_is_not_an_absolute_module_name_is_refused(name):
    with pytest.raises(ValueError, match="lazy_module takes an absolute dotted module name"):
        lazy_module(name)


def _layers():
    if "layers" not in sys.modules:  # tests/test_architecture.py may have loaded it
        spec = importlib.util.spec_from_file_location("layers", ROOT / "tools" / "layers.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["layers"] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules["layers"]


def test_import_dhdyn_leaves_the_lazily_declared_modules_alone():
    """What ``import dhdyn`` loads has no lazy declaration of a module it loads anyway (that
    import belongs at the top), and it loads none of SciPy, matplotlib, codegen, the dynamics,
    simulation or identification (issue 19: the start-up of issue 21 stays where it is)."""
    code = "import json, sys, dhdyn; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    loaded = set(json.loads(out))
    heavy = ("scipy", "matplotlib", "dhdyn.codegen", "dhdyn.dynamics", "dhdyn.simulation")
    heavy += ("dhdyn.identification", "dhdyn.io.urdf", "dhdyn.casadi_functions")
    assert not [m for m in loaded if m.startswith(heavy)]
    lazy = [i for i in _layers().imports(ROOT / "src") if i.lazy and i.source in loaded]
    assert lazy, "import dhdyn loads no module with a lazy declaration"
    needless = [f"{i.source}:{i.line} {i.target}" for i in lazy if i.target in loaded]
    assert not needless, "lazy declarations of modules `import dhdyn` loads anyway: " + "; ".join(
        needless
    )
