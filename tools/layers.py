"""The layers of dhdyn and the imports between them (ARCHITECTURE.md draws them).

    python tools/layers.py [SRC]       # lists every import against the layers, the cycles,
                                       # and every use of the facade's private attributes

Reads every module under ``SRC/dhdyn`` with the ``ast`` module (nothing is imported or run),
including imports inside functions (not those under ``if TYPE_CHECKING:``, which only serve
annotations) and the lazy declarations of ``dhdyn.lazy`` (``x = lazy_module("dhdyn.x")``, an
import made on first use: it counts as an import of ``dhdyn.x``, flagged ``lazy``), and maps
each module to its layer. A module may import its own layer and the layers below it; an import
of a higher layer is a violation, and an import cycle is one whatever kind of import closes it.
A lazy declaration must name a module of the package by a literal string (else ``imports``
raises ``ValueError``), so that the import it declares is checked like any other. Each import
carries its ``reason``: the comment on its line or the comment line just above it; an import
inside a function, or a lazy one, says there why it is not an import at the top
(ARCHITECTURE.md, "Imports"). The test ``tests/test_architecture.py`` runs this on the
repository and keeps the imports inside functions outside ``cli/`` at most
``MAX_IN_FUNCTION``.

The facade's private attributes (``_name``, one leading underscore, of ``dhdyn.robot.Robot``)
are its own: :func:`private_uses` finds every ``<expr>._name`` outside the facade's modules
(``robot.py``, ``robot_kinematics.py``, ``robot_dynamics.py``: :data:`FACADE`) with such a
name, every ``getattr``/``hasattr``/``setattr``/``delattr`` of such a name given as a string,
and every ``<expr>.__dict__`` entry of such a name given as a string (``d["_name"]``,
``d.get("_name")``, ``d.update(_name=...)``, ``"_name" in d``). Without types, the rule is by
name: a class that has an attribute of the same name itself may use it on its ``self``.
"""

from __future__ import annotations

import ast
import io
import sys
import tokenize
from dataclasses import dataclass
from pathlib import Path

# Lowest first. A module belongs to the first layer with a prefix that matches its name.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "base",
        (
            "dhdyn.errors",
            "dhdyn.lazy",
            "dhdyn.version",
            "dhdyn.states",
            "dhdyn.text",
            "dhdyn.tables",
            "dhdyn.ops",
            "dhdyn.simplify",
        ),
    ),
    ("model", ("dhdyn.model",)),
    ("io", ("dhdyn.io",)),
    ("kinematics", ("dhdyn.kinematics",)),
    ("dynamics", ("dhdyn.dynamics",)),
    (
        "codegen",
        (
            "dhdyn.codegen",
            "dhdyn.report",
            "dhdyn.casadi_functions",
            "dhdyn.jax_functions",
        ),
    ),
    ("facade", ("dhdyn.robot", "dhdyn.robot_kinematics", "dhdyn.robot_dynamics")),
    ("simulation and viz", ("dhdyn.simulation", "dhdyn.viz")),
    ("identification", ("dhdyn.identification",)),
    ("api", ("dhdyn.__init__",)),
    ("cli", ("dhdyn.cli", "dhdyn.__main__")),
)


@dataclass(frozen=True)
class Import:
    source: str  # importing module, dotted
    target: str  # imported dhdyn module, dotted
    line: int
    in_function: bool
    lazy: bool = False  # a declaration `x = lazy_module("dhdyn.x")`, imported on first use
    reason: str = ""  # the comment on its line or the comment line above ("" without one)


MAX_IN_FUNCTION = 2
"""The most dhdyn-internal imports inside functions outside ``cli/``: today's count, to be
lowered as they leave and never raised (issue 19 asks for at most 15). The others are at the
top of their modules, or declared lazily there (``dhdyn.lazy``)."""

_LAZY = "lazy_module"
_NOT_REASONS = ("noqa", "type:", "fmt:", "pragma")


def layer_of(module: str) -> int:
    """Index of ``module``'s layer in LAYERS; the package ``dhdyn`` itself is the API."""
    name = "dhdyn.__init__" if module == "dhdyn" else module
    for k, (_, prefixes) in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") or name.startswith(p + "_") for p in prefixes):
            return k
    raise ValueError(f"{module} belongs to no layer of tools/layers.py: add it to LAYERS")


def modules(src: Path) -> dict[str, Path]:
    """Dotted name -> file, for every module of the ``dhdyn`` package under ``src``."""
    out = {}
    for path in sorted((src / "dhdyn").rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports(src: Path) -> list[Import]:
    """Every dhdyn-internal import, at module level or inside a function."""
    mods = modules(src)
    found = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        functions = [
            n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)
        ]
        inner = {id(n) for f in functions for n in ast.walk(f)}
        # imports under `if TYPE_CHECKING:` are for annotations only: no dependency at run time
        typing_only = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and _is_type_checking(block.test)
            for stmt in block.body
            for n in ast.walk(stmt)
        }
        comments = _comments(path)
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            reason = _reason(comments, node)
            if _is_lazy_declaration(node):
                target = _lazy_target(node, name)
                if target.partition(".")[0] != "dhdyn":
                    continue  # an optional dependency declared lazily: not a dhdyn import
                if target not in mods:
                    raise ValueError(
                        f"{name}:{node.lineno}: lazy_module({target!r}) names no module of dhdyn"
                    )
                if target != name:
                    found.append(Import(name, target, node.lineno, id(node) in inner, True, reason))
                continue
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                candidates = [f"{target}.{a.name}" for a in node.names] + [target]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            seen = set()
            for cand in candidates:
                t = cand
                while t not in mods and "." in t:
                    t = t.rpartition(".")[0]
                if t in mods and t != name and t not in seen:
                    seen.add(t)
                    found.append(Import(name, t, node.lineno, id(node) in inner, False, reason))
    return found


def in_function_imports(src: Path) -> list[Import]:
    """The dhdyn-internal imports inside functions outside ``cli/`` (and ``__main__``), each
    with its reason (at most :data:`MAX_IN_FUNCTION` of them; the CLI imports its commands'
    modules on use, which is its own start-up, not the library's)."""
    return [
        i
        for i in imports(src)
        if i.in_function and not i.lazy and layer_of(i.source) != len(LAYERS) - 1
    ]


def _is_lazy_declaration(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    f = node.func
    return (isinstance(f, ast.Name) and f.id == _LAZY) or (
        isinstance(f, ast.Attribute) and f.attr == _LAZY
    )


def _lazy_target(node: ast.Call, module: str) -> str:
    """The module a ``lazy_module(...)`` call names; it must be one literal string."""
    args = node.args
    if (
        len(args) != 1
        or node.keywords
        or not isinstance(args[0], ast.Constant)
        or not isinstance(args[0].value, str)
    ):
        raise ValueError(
            f"{module}:{node.lineno}: {ast.unparse(node)} must name its module by one literal "
            f'string (lazy_module("dhdyn.x")) so that tools/layers.py can check the import'
        )
    return args[0].value


def _comments(path: Path) -> dict[int, tuple[str, bool]]:
    """Line -> (its comment without the ``#``, whether the line holds nothing else)."""
    out = {}
    text = path.read_text(encoding="utf-8")
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            alone = not tok.line[: tok.start[1]].strip()
            out[tok.start[0]] = (tok.string.lstrip("#").strip(), alone)
    return out


def _reason(comments: dict[int, tuple[str, bool]], node: ast.AST) -> str:
    """The comment that gives ``node``'s reason: one on its lines (not a ``noqa`` or other
    tool's directive), else the comment lines just above it."""
    if not hasattr(node, "lineno"):
        return ""
    for line in range(node.lineno, (node.end_lineno or node.lineno) + 1):
        text = comments.get(line, ("", False))[0]
        if text and not text.startswith(_NOT_REASONS):
            return text
    above = []
    line = node.lineno - 1
    while line in comments and comments[line][1]:
        above.insert(0, comments[line][0])
        line -= 1
    return " ".join(above)


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


@dataclass(frozen=True)
class PrivateUse:
    module: str  # dotted
    line: int
    text: str  # the expression, as written (ast.unparse)
    name: str  # the private attribute
    how: str  # "attribute" (x._name), "by name" (getattr(x, "_name")) or "__dict__"


FACADE = (
    ("robot.py", "Robot"),
    ("robot_kinematics.py", "KinematicsMethods"),
    ("robot_dynamics.py", "DynamicsMethods"),
)
"""Where the facade lives under ``SRC/dhdyn``: each module and its class (``Robot`` and the
two bases it is split into, by what they compute); their private attributes are one set."""


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _own_names(cls: ast.ClassDef) -> set[str]:
    """Attributes a class has: what its body defines or assigns, and what its methods store
    on ``self`` (their first parameter)."""
    names = set()
    for node in cls.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            names.update(t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    for method, me in _methods(cls):
        for node in ast.walk(method):
            if _on(node, me) and isinstance(node.ctx, ast.Store):
                names.add(node.attr)
            names.update(key for key, owner in _dict_entries(node) if _is_name(owner, me))
    return names


_DICT_METHODS = ("get", "pop", "setdefault")


def _dict_entries(node: ast.AST) -> list[tuple[str, ast.expr]]:
    """(key, X) for each entry that ``node`` names by a string in ``X.__dict__``:
    ``X.__dict__["k"]``, ``X.__dict__.get("k")`` (``pop``, ``setdefault``),
    ``X.__dict__.update(k=...)`` and ``"k" in X.__dict__``."""

    def owner(expr):
        if isinstance(expr, ast.Attribute) and expr.attr == "__dict__":
            return expr.value
        return None

    def key(expr):
        if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
            return expr.value
        return None

    if isinstance(node, ast.Subscript) and owner(node.value) is not None:
        k = key(node.slice)
        return [] if k is None else [(k, owner(node.value))]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
        x = owner(node.func.value)
        if x is None:
            return []
        if node.func.attr in _DICT_METHODS and node.args and key(node.args[0]) is not None:
            return [(key(node.args[0]), x)]
        if node.func.attr == "update":
            return [(kw.arg, x) for kw in node.keywords if kw.arg is not None]
        return []
    if isinstance(node, ast.Compare) and key(node.left) is not None:
        return [
            (key(node.left), owner(c))
            for op, c in zip(node.ops, node.comparators, strict=True)
            if isinstance(op, ast.In | ast.NotIn) and owner(c) is not None
        ]
    return []


_BY_NAME = ("getattr", "hasattr", "setattr", "delattr")


def _by_name(node: ast.AST) -> str | None:
    """The attribute that ``getattr(x, "name", ...)`` (and ``hasattr``, ``setattr``,
    ``delattr``) names by a string, else None."""
    if (
        isinstance(node, ast.Call)
        and isinstance(node.func, ast.Name)
        and node.func.id in _BY_NAME
        and len(node.args) >= 2
        and isinstance(node.args[1], ast.Constant)
        and isinstance(node.args[1].value, str)
    ):
        return node.args[1].value
    return None


def _is_name(expr: ast.expr, name: str) -> bool:
    return isinstance(expr, ast.Name) and expr.id == name


def _methods(cls: ast.ClassDef):
    """(method, name of its first parameter) for the functions of a class body."""
    for node in cls.body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            params = node.args.posonlyargs + node.args.args
            if params:
                yield node, params[0].arg


def _on(node: ast.AST, name: str) -> bool:
    """Whether ``node`` is ``name.<attribute>``."""
    return isinstance(node, ast.Attribute) and _is_name(node.value, name)


def facade_privates(src: Path) -> set[str]:
    """The private attribute names of the facade's classes (see :data:`FACADE`); none for a
    tree without the facade's modules."""
    names = set()
    for file, class_name in FACADE:
        path = src / "dhdyn" / file
        if not path.exists():
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and node.name == class_name:
                names |= {n for n in _own_names(node) if _is_private(n)}
                break
        else:
            raise ValueError(f"{path} defines no class {class_name}: update FACADE in {__file__}")
    return names


def private_uses(src: Path) -> list[PrivateUse]:
    """Every ``<expr>._name`` outside the facade's module whose name is one of the facade's
    private attributes, every ``getattr(<expr>, "_name")`` (``hasattr``, ``setattr``,
    ``delattr``) and every ``<expr>.__dict__`` entry of such a name given as a string, except
    a class's use of its own attribute of that name on ``self``."""
    private = facade_privates(src)
    facade = {(src / "dhdyn" / file).resolve() for file, _ in FACADE}
    found = []
    for name, path in modules(src).items():
        if path.resolve() in facade:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        own = set()  # (node id, name): a class's use of its own attribute on its self
        for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
            names = _own_names(cls)
            for method, me in _methods(cls):
                for n in ast.walk(method):
                    if _on(n, me) and n.attr in names:
                        own.add((id(n), n.attr))
                    own.update((id(n), k) for k, x in _dict_entries(n) if _is_name(x, me))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute):
                uses = [(node.attr, "attribute")]
            elif _by_name(node) is not None:
                uses = [(_by_name(node), "by name")]
            else:
                uses = [(k, "__dict__") for k, _ in _dict_entries(node)]
            for key, how in uses:
                if key in private and (id(node), key) not in own:
                    found.append(PrivateUse(name, node.lineno, ast.unparse(node), key, how))
    return sorted(found, key=lambda u: (u.module, u.line, u.text, u.name))


def violations(src: Path) -> list[Import]:
    """Imports of a higher layer than the importer's (every module must have a layer)."""
    for name in modules(src):
        layer_of(name)
    return [i for i in imports(src) if layer_of(i.target) > layer_of(i.source)]


def cycles(src: Path) -> list[list[str]]:
    """Strongly connected groups of modules (size > 1) of the import graph, each sorted.

    A package's ``__init__`` importing its own submodules (to re-export them) is not a cycle
    by itself, so an import of a package counts as an import of the package's ``__init__``
    only where the importer is outside that package."""
    graph: dict[str, set[str]] = {m: set() for m in modules(src)}
    for i in imports(src):
        if i.source.startswith(i.target + "."):
            continue  # a submodule importing its own package's __init__
        graph[i.source].add(i.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10 * len(graph)))
    try:
        for v in sorted(graph):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return sorted(groups)


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    src = Path(args[0]) if args else Path(__file__).resolve().parent.parent / "src"
    bad = violations(src)
    for i in bad:
        where = "inside a function" if i.in_function else "module level"
        where += ", lazy" if i.lazy else ""
        print(
            f"{i.source}:{i.line} imports {i.target} ({LAYERS[layer_of(i.source)][0]} -> "
            f"{LAYERS[layer_of(i.target)][0]}, {where})"
        )
    groups = cycles(src)
    for g in groups:
        print("cycle:", " <-> ".join(g))
    uses = private_uses(src)
    for u in uses:
        print(f"{u.module}:{u.line} uses {u.name}, a private attribute of the facade: {u.text}")
    deferred = in_function_imports(src)
    unexplained = [i for i in imports(src) if (i.lazy or i in deferred) and not i.reason]
    for i in unexplained:
        print(f"{i.source}:{i.line} imports {i.target} on use without a comment saying why")
    print(
        f"{len(bad)} imports against the layers, {len(groups)} import cycles, "
        f"{len(uses)} uses of the facade's private attributes, "
        f"{len(deferred)} imports inside functions outside cli/ (at most {MAX_IN_FUNCTION}), "
        f"{len(unexplained)} of them or of the lazy ones without a reason"
    )
    failed = bad or groups or uses or unexplained or len(deferred) > MAX_IN_FUNCTION
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
