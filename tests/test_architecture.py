"""The architecture as law, read from the source (``ast``; nothing here imports the code).

The rules (docs/ARCHITECTURE.md §4), over every module of ``carnav_env``,
``controllers``, ``hw`` and ``benchmarks``:

1. No import cycle. Runtime imports count, at module level or inside a function;
   imports under ``if TYPE_CHECKING:`` are annotations only and do not.
2. Packages import one way: ``carnav_env`` imports none of the others;
   ``controllers`` and ``hw`` import only ``carnav_env`` (and not each other);
   ``benchmarks`` may import all three.
3. No private name crosses a module boundary: no ``from m import _x``, no
   ``m._x`` on an imported module, and no ``obj._x`` on another module's object (an
   ``_x`` that the module itself never defines; a NamedTuple's ``_replace`` and
   friends are public API).
4. Only ``carnav_env/world.py`` imports pymunk.
5. No module over :data:`MAX_LINES` lines (pure protocol tables may be listed in
   :data:`LONG_MODULES` with the reason).

``tests/test_imports.py`` and ``tests/hw/test_hw_imports.py`` cover the other half
of the import law (which heavy third-party stacks an entry point loads), in fresh
interpreters.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("carnav_env", "controllers", "hw", "benchmarks")
ALLOWED: dict[str, set[str]] = {
    "carnav_env": set(),
    "controllers": {"carnav_env"},
    "hw": {"carnav_env"},
    "benchmarks": {"carnav_env", "controllers", "hw"},
}
"""The packages each package may import (besides itself)."""
PYMUNK_HOME = "carnav_env.world"
"""The one module that imports pymunk."""
MAX_LINES = 700
LONG_MODULES: dict[str, str] = {}
"""Modules allowed over :data:`MAX_LINES` (path → why); only pure protocol tables."""
NAMEDTUPLE_API = frozenset({"_replace", "_asdict", "_fields", "_make", "_field_defaults"})


@dataclass(frozen=True)
class Module:
    """One source module of the packages."""

    name: str
    path: Path
    tree: ast.Module

    @property
    def package(self) -> str:
        """The top-level package."""
        return self.name.split(".")[0]


def load_modules(root: Path = ROOT) -> dict[str, Module]:
    """Every ``.py`` file of :data:`PACKAGES` under ``root``, by dotted module name."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
            out[".".join(parts)] = Module(".".join(parts), path, tree)
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def runtime_nodes(node: ast.AST) -> list[ast.AST]:
    """Every node under ``node`` except the bodies of ``if TYPE_CHECKING:`` blocks."""
    out: list[ast.AST] = []
    todo = list(ast.iter_child_nodes(node))
    while todo:
        child = todo.pop()
        if isinstance(child, ast.If) and _is_type_checking(child.test):
            todo += child.orelse
            continue
        out.append(child)
        todo += ast.iter_child_nodes(child)
    return out


def import_source(mod: Module, node: ast.ImportFrom) -> str:
    """The absolute module a ``from … import`` reads from (relative imports resolved)."""
    if not node.level:
        return node.module or ""
    base = mod.name.split(".")
    if mod.path.name != "__init__.py":
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


@dataclass(frozen=True)
class Import:
    """One runtime import: the module it loads, the line, the name taken (if any)."""

    target: str
    line: int
    name: str | None = None


_IMPORTS: dict[Path, list[Import]] = {}
"""Imports by module file (each file is parsed once per run)."""


def imports(mod: Module, mods: dict[str, Module]) -> list[Import]:
    """The runtime imports of ``mod``; targets outside :data:`PACKAGES` keep their name."""
    key = mod.path
    if key not in _IMPORTS:
        _IMPORTS[key] = _find_imports(mod, mods)
    return _IMPORTS[key]


def _find_imports(mod: Module, mods: dict[str, Module]) -> list[Import]:
    out = []
    for node in runtime_nodes(mod.tree):
        if isinstance(node, ast.Import):
            out += [Import(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            src = import_source(mod, node)
            for a in node.names:
                sub = f"{src}.{a.name}"
                out.append(
                    Import(sub, node.lineno) if sub in mods else Import(src, node.lineno, a.name)
                )
    return sorted(out, key=lambda i: i.line)


def graph(mods: dict[str, Module]) -> dict[str, set[str]]:
    """Module → the modules of the packages it imports at run time."""
    return {
        m: {i.target for i in imports(mod, mods) if i.target in mods} for m, mod in mods.items()
    }


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (or a self-import)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in edges.get(v, ()):
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def direction_breaks(mods: dict[str, Module]) -> list[str]:
    """``module:line imports target`` for every import against :data:`ALLOWED`."""
    out = []
    for m, mod in mods.items():
        for i in imports(mod, mods):
            pkg = i.target.split(".")[0]
            if pkg in PACKAGES and pkg != mod.package and pkg not in ALLOWED[mod.package]:
                out.append(f"{m}:{i.line} imports {i.target}")
    return out


def defined_names(tree: ast.Module) -> set[str]:
    """Every name the module defines, or mentions as a string (attributes, args, fields)."""
    names = set()
    for n in ast.walk(tree):
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(n.name)
        elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store):
            names.add(n.id)
        elif isinstance(n, ast.Attribute) and isinstance(n.ctx, (ast.Store, ast.Del)):
            names.add(n.attr)
        elif isinstance(n, ast.arg):
            names.add(n.arg)
        elif isinstance(n, ast.keyword) and n.arg:
            names.add(n.arg)
        elif isinstance(n, ast.Constant) and isinstance(n.value, str) and n.value.isidentifier():
            names.add(n.value)  # __slots__, NamedTuple fields, getattr(obj, "_x")
    return names


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_crossings(mods: dict[str, Module]) -> list[str]:
    """``module:line why`` for each private name used across a module boundary."""
    out = []
    for m, mod in mods.items():
        for i in imports(mod, mods):
            if i.name and _private(i.name) and i.target in mods and i.target != m:
                out.append(f"{m}:{i.line} imports {i.name} from {i.target}")
        own = defined_names(mod.tree)
        for n in ast.walk(mod.tree):
            if not (isinstance(n, ast.Attribute) and _private(n.attr)):
                continue
            if isinstance(n.value, ast.Name) and n.value.id in ("self", "cls"):
                continue
            if n.attr in own or n.attr in NAMEDTUPLE_API:
                continue
            out.append(f"{m}:{n.lineno} reads {ast.unparse(n)} (not defined in {m})")
    return out


def pymunk_importers(mods: dict[str, Module]) -> list[str]:
    """The modules that import pymunk."""
    return sorted(
        m
        for m, mod in mods.items()
        if any(i.target.split(".")[0] == "pymunk" for i in imports(mod, mods))
    )


def long_modules(mods: dict[str, Module], root: Path = ROOT) -> list[str]:
    """``path: lines`` of each module over :data:`MAX_LINES` and not in :data:`LONG_MODULES`."""
    out = []
    for mod in mods.values():
        rel = mod.path.relative_to(root).as_posix()
        n = len(mod.path.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and rel not in LONG_MODULES:
            out.append(f"{rel}: {n} lines")
    return out


MODULES = load_modules()


def test_the_packages_are_all_there():
    assert {m.split(".")[0] for m in MODULES} == set(PACKAGES)
    assert {"carnav_env.world", "controllers.base", "hw.adapter", "benchmarks.cli"} <= set(MODULES)


def test_no_import_cycles():
    assert cycles(graph(MODULES)) == []


def test_packages_import_one_way():
    assert direction_breaks(MODULES) == []


def test_no_private_name_crosses_a_module_boundary():
    assert private_crossings(MODULES) == []


def test_only_the_world_imports_pymunk():
    assert pymunk_importers(MODULES) == [PYMUNK_HOME]


def test_no_module_is_too_long():
    assert long_modules(MODULES) == []


# --- each rule seen failing on a small tree that breaks it ---------------------------


def _tree(tmp_path: Path, files: dict[str, str]) -> dict[str, Module]:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    for rel, text in files.items():
        (tmp_path / rel).write_text(text)
    return load_modules(tmp_path)


def test_a_cycle_is_found_and_type_only_imports_are_not_one(tmp_path):
    mods = _tree(
        tmp_path,
        {
            "carnav_env/a.py": "from carnav_env import b\n",
            "carnav_env/b.py": "def f():\n    from . import c\n",
            "carnav_env/c.py": "import carnav_env.a\n",
            "controllers/x.py": "from typing import TYPE_CHECKING\n"
            "if TYPE_CHECKING:\n    from controllers.y import Y\n",
            "controllers/y.py": "from controllers.x import X\n",
        },
    )
    assert cycles(graph(mods)) == [["carnav_env.a", "carnav_env.b", "carnav_env.c"]]


def test_an_import_against_the_direction_is_found(tmp_path):
    mods = _tree(
        tmp_path,
        {
            "carnav_env/a.py": "def f():\n    import controllers.base\n",
            "hw/m.py": "from controllers import registry\nfrom carnav_env import a\n",
            "controllers/base.py": "from benchmarks.cli import main\nimport hw\n",
            "benchmarks/cli.py": "import carnav_env, controllers, hw\n",
        },
    )
    assert direction_breaks(mods) == [
        "carnav_env.a:2 imports controllers.base",
        "controllers.base:1 imports benchmarks.cli",
        "controllers.base:2 imports hw",
        "hw.m:1 imports controllers",
    ]


def test_a_private_name_across_modules_is_found(tmp_path):
    mods = _tree(
        tmp_path,
        {
            "carnav_env/grid.py": "_K = 3\nclass G:\n    def __init__(self):\n"
            "        self._counts = 0\n    def same(self, other):\n"
            "        return other._counts == self._counts\n",
            "carnav_env/pipe.py": "from carnav_env.grid import _K, G\nfrom carnav_env import grid\n"
            "from typing import NamedTuple\n"
            "def f(g: G, t: NamedTuple):\n    return g._counts + grid._K + t._replace(a=1).a\n",
        },
    )
    assert private_crossings(mods) == [
        "carnav_env.pipe:1 imports _K from carnav_env.grid",
        "carnav_env.pipe:5 reads g._counts (not defined in carnav_env.pipe)",
        "carnav_env.pipe:5 reads grid._K (not defined in carnav_env.pipe)",
    ]


def test_pymunk_outside_the_world_and_a_long_module_are_found(tmp_path):
    mods = _tree(
        tmp_path,
        {
            "carnav_env/world.py": "import pymunk\n",
            "hw/plant.py": "def f():\n    from pymunk import Space\n",
            "controllers/big.py": "x = 1\n" * (MAX_LINES + 1),
            "controllers/ok.py": "x = 1\n" * MAX_LINES,
        },
    )
    assert pymunk_importers(mods) == ["carnav_env.world", "hw.plant"]
    assert long_modules(mods, tmp_path) == [f"controllers/big.py: {MAX_LINES + 1} lines"]


def test_the_real_tree_gives_every_check_something_to_check():
    assert sum(len(e) for e in graph(MODULES).values()) > 100
    assert len(direction_breaks({})) == 0 and any(
        i.target.startswith("carnav_env") for i in imports(MODULES["hw.adapter"], MODULES)
    )
    assert "controllers.registry" in graph(MODULES)["controllers"]
