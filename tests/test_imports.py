"""The import structure of fdi: no circles between its modules, and a light start.

The graph has one node per module of ``fdi/`` and an edge for every import of
another ``fdi`` module, at module level or inside a function or class body;
imports under ``if TYPE_CHECKING:`` are left out (they never run). An import of
``fdi.a.b`` is an edge to ``fdi.a.b`` only, not to the package ``fdi.a`` whose
``__init__`` Python loads first, so a package may re-export its modules.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fdi"

# Packages that take 0.2 to 1.5 s each to import, loaded only by what uses them:
# figures, datasets, the URDF check, cluster campaigns, the detectors' statistics.
HEAVY = ("matplotlib", "pandas", "pyarrow", "yourdfpy", "trimesh", "dask", "scipy", "numba")


def _modules(root: Path) -> dict[str, Path]:
    mods = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = path
    return mods


def _is_type_checking(node: ast.stmt) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _imported(tree: ast.Module, module: str, is_package: bool, mods: set[str]) -> set[str]:
    """The fdi modules that ``tree`` imports: for ``from a import b`` the module ``a.b``
    when there is one, else ``a`` (or its deepest enclosing module)."""
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()

    def deepest(name: str) -> str:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.stmt) and _is_type_checking(node):
            return
        if isinstance(node, ast.Import):
            found.update(deepest(alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = parts[: len(parts) - (node.level - 1)]
                full = ".".join(base + ([node.module] if node.module else []))
            else:
                full = node.module or ""
            for alias in node.names:
                sub = f"{full}.{alias.name}"
                found.add(sub if sub in mods else deepest(full))
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return {n for n in found if n == "fdi" or n.startswith("fdi.")}


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the fdi modules it imports."""
    mods = _modules(root)
    graph: dict[str, set[str]] = {}
    for module, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        graph[module] = _imported(tree, module, path.name == "__init__.py", set(mods)) - {module}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def strongconnect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return found


def _path_in(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One circular chain of imports through a component, for the failure message."""
    start = component[0]
    members = set(component)
    seen = {start: [start]}
    queue = [start]
    while queue:
        v = queue.pop(0)
        for w in sorted(graph[v] & members):
            if w == start:
                return [*seen[v], start]
            if w not in seen:
                seen[w] = [*seen[v], w]
                queue.append(w)
    return component


def test_graph_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    pkg = tmp_path / "fdi"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from fdi.sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from fdi import sub\n"
        "def f():\n    from . import b\n"
    )
    (pkg / "sub" / "b.py").write_text("class C:\n    import fdi.sub.a\n")
    graph = import_graph(pkg)
    assert graph == {
        "fdi": {"fdi.sub.b"},
        "fdi.sub": set(),
        "fdi.sub.a": {"fdi.sub.b"},
        "fdi.sub.b": {"fdi.sub.a"},
    }
    assert cycles(graph) == [["fdi.sub.a", "fdi.sub.b"]]


def test_no_import_cycles() -> None:
    graph = import_graph()
    found = cycles(graph)
    for component in found:
        print("import cycle:", " -> ".join(_path_in(graph, component)))
    assert found == []


def _loaded_after(statement: str) -> list[str]:
    code = (
        f"import json, sys\n{statement}\n"
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & {set(HEAVY)!r})))"
    )
    env = dict(os.environ, PYTHONPATH=str(PACKAGE.parent))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    return list(json.loads(out.stdout))


_QUIET = "import contextlib, io\nfrom fdi.cli import main\nout = io.StringIO()\n"


@pytest.mark.parametrize(
    "statement",
    [
        "import fdi",
        "import fdi.cli",
        "import fdi.analysis",
        # `fdi --help` and a one-line error (exit 2) build the parser and report at once
        _QUIET
        + "with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):\n"
        + "    main(['--help'])\nassert 'campaign' in out.getvalue()",
        _QUIET
        + "with contextlib.redirect_stderr(out):\n"
        + "    assert main(['run', 'nosuch']) == 2\nassert 'nosuch' in out.getvalue()",
    ],
    ids=["fdi", "fdi.cli", "fdi.analysis", "fdi --help", "fdi run nosuch"],
)
def test_start_leaves_heavy_packages_unloaded(statement: str) -> None:
    assert _loaded_after(statement) == []


def test_the_lazy_names_of_fdi_and_its_subpackages_resolve() -> None:
    code = (
        "import sys, fdi, fdi.analysis, fdi.campaign, fdi.control, fdi.detect, fdi.monitor\n"
        "import fdi.observers\n"
        "for mod in (fdi, fdi.analysis, fdi.campaign, fdi.control, fdi.detect, fdi.monitor,\n"
        "            fdi.observers):\n"
        "    for name in mod.__all__:\n"
        "        getattr(mod, name)\n"
        "from fdi import simulate\n"
        "from fdi.sim.simulate import simulate as direct\n"
        "assert simulate is direct and 'matplotlib' in sys.modules\n"
    )
    env = dict(os.environ, PYTHONPATH=str(PACKAGE.parent))
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr
