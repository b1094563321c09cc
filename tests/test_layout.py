"""The package's shape: no import circles, modules of a readable size, kernels as code."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import scalesync

ROOT = Path(scalesync.__file__).parent
#: The largest module, in lines (about 400, with room for a docstring's growth).
MOST_LINES = 450


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path
    return out


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The scalesync modules ``name`` imports, at the top or inside functions, leaving out
    imports only for type checking and the package's re-exports."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip |= {id(n) for n in ast.walk(node)}
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(tree):
        if id(node) in skip or not isinstance(node, ast.ImportFrom):
            continue
        base = package.split(".")
        base = base[: len(base) - node.level + 1] if node.level else []
        target = ".".join([*base, *([node.module] if node.module else [])])
        for alias in node.names:
            sub = f"{target}.{alias.name}"
            found.add(sub if sub in modules else target)
    return {m for m in found if m in modules and m != name}


def test_no_import_circles():
    """Following every import (lazy ones too), no module comes back to itself; package
    ``__init__`` modules, which only re-export, are left out."""
    modules = _modules()
    graph = {
        name: {m for m in _imports(name, path, modules) if modules[m].name != "__init__.py"}
        for name, path in modules.items()
        if path.name != "__init__.py"
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_design_imports_neither_the_tuner_nor_the_simulator():
    modules = _modules()
    for name, path in modules.items():
        if name.startswith("scalesync._design"):
            deps = _imports(name, path, modules)
            assert not {
                d for d in deps if d.startswith(("scalesync._tuning", "scalesync._simulate"))
            }


@pytest.mark.parametrize("path", sorted(_modules().values()), ids=lambda p: p.name)
def test_modules_stay_readable(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MOST_LINES, f"{path.name} has {lines} lines; split it by idea"


def test_every_compiled_method_has_kernel_code_and_a_registry_entry():
    """Each compiled method is one module with a kernel section, named in the registry."""
    numba_dir = ROOT / "_simulate" / "_engines" / "_numba"
    for name, info in scalesync.ENGINES["numba"].methods.items():
        module = info.target.partition(":")[0].rpartition(".")[2]
        text = (numba_dir / f"{module}.py").read_text()
        assert "\n# --- kernel ---\n" in text, module
        assert info.compiled().name == name
