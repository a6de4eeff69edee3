"""The package's structure: a layered module graph (no import cycle, imports inside functions
included), functions and modules of a readable size, lines of at most 110 characters.

The imports are read with :mod:`ast` from the sources, not by importing: every ``import``
and ``from ... import`` between modules of ``pmill_rs``, at module level and inside
functions, except those under ``if TYPE_CHECKING:`` (type hints only, never executed). A
package is its ``__init__``."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "pmill_rs"
ROOT = "pmill_rs"
MAX_FUNCTION_LINES = 120
MAX_MODULE_LINES = 800
MAX_LINE = 110


def _sources() -> dict[str, Path]:
    """Module name -> source file, packages by their ``__init__.py``."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement of ``tree``, at any depth, outside ``if TYPE_CHECKING:``
    blocks (their ``else`` branches do run)."""
    found: list[ast.Import | ast.ImportFrom] = []

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found


def _base(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    """The absolute name of what ``from <base> import ...`` in ``module`` names."""
    if node.level == 0:
        return node.module or ""
    parts = module.split(".")
    package = parts if is_package else parts[:-1]
    up = package[: len(package) - (node.level - 1)]
    return ".".join(up + ([node.module] if node.module else []))


def _compiled() -> set[str]:
    """Modules without Python source (the compiled ``_core``, known by its stub): leaves."""
    return {".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts) for p in PACKAGE.rglob("*.pyi")}


def _graph() -> dict[str, dict[str, int]]:
    """Module -> {imported module of the package: line of the first such import}."""
    sources = _sources()
    known = set(sources) | _compiled()
    graph: dict[str, dict[str, int]] = {m: {} for m in known}
    for module, path in sources.items():
        is_package = path.name == "__init__.py"
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                base = _base(module, is_package, node)
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    # ``from pkg import sub`` imports the submodule; ``from pkg import name``
                    # runs the package's ``__init__``.
                    targets.append(sub if sub in known else base)
            for target in targets:
                # ``import pmill_rs.a.b`` binds what the innermost known module defines.
                while target not in known and "." in target:
                    target = target.rsplit(".", 1)[0]
                if target in known and target != module and (target == ROOT or target.startswith(ROOT + ".")):
                    graph[module].setdefault(target, node.lineno)
    return graph


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One cycle (a closed path of modules) per strongly connected component with more
    than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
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
            if len(comp) > 1:
                components.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return [_cycle_in(graph, set(comp), comp[0]) for comp in components]


def _cycle_in(graph: dict[str, dict[str, int]], comp: set[str], start: str) -> list[str]:
    """A shortest closed path from ``start`` back to it inside ``comp`` (breadth first)."""
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w not in comp:
                    continue
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [start, *reversed(path[:-1]), start]
                if w not in previous:
                    previous[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no cycle through {start}")


def _describe(graph: dict[str, dict[str, int]], cycle: list[str]) -> str:
    sources = _sources()
    steps = []
    for a, b in zip(cycle, cycle[1:]):
        path = sources[a].relative_to(PACKAGE.parent)
        steps.append(f"{a} -> {b} ({path}:{graph[a][b]})")
    return "\n  ".join(steps)


def test_no_import_cycle() -> None:
    graph = _graph()
    assert len(graph) > 10 and "pmill_rs.comparison" in graph
    cycles = _cycles(graph)
    assert not cycles, "import cycles in pmill_rs:\n" + "\n".join(
        f"- {' -> '.join(c)}:\n  {_describe(graph, c)}" for c in cycles
    )


def test_the_cycle_finder_sees_imports_inside_functions_and_skips_type_checking() -> None:
    code = (
        "from typing import TYPE_CHECKING\n"
        "from . import a\n"
        "if TYPE_CHECKING:\n    from .b import X\n"
        "def f():\n    from .c import y\n"
    )
    nodes = _imports(ast.parse(code))
    froms = [n for n in nodes if isinstance(n, ast.ImportFrom)]
    assert [(n.module, n.level) for n in froms] == [("typing", 0), (None, 1), ("c", 1)]
    graph = {"p.a": {"p.b": 1}, "p.b": {"p.c": 1}, "p.c": {"p.a": 1}, "p.d": {"p.a": 1}}
    assert _cycles(graph) == [["p.a", "p.b", "p.c", "p.a"]]
    assert _cycles({"p.a": {"p.b": 1}, "p.b": {}}) == []


def _top_functions(tree: ast.AST) -> list[ast.FunctionDef | ast.AsyncFunctionDef]:
    """Functions not nested in another function (methods included): a nested function
    counts as part of its parent."""
    out: list[ast.FunctionDef | ast.AsyncFunctionDef] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                out.append(child)
            else:
                visit(child)

    visit(tree)
    return out


def test_functions_are_at_most_120_lines() -> None:
    long = []
    for path in _sources().values():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for fn in _top_functions(tree):
            n = (fn.end_lineno or fn.lineno) - fn.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append((n, f"{path.relative_to(PACKAGE.parent)}:{fn.lineno} {fn.name} ({n} lines)"))
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(
        d for _, d in sorted(long)[::-1]
    )


def test_modules_are_at_most_800_lines() -> None:
    big = []
    for path in _sources().values():
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_MODULE_LINES:
            big.append(f"{path.relative_to(PACKAGE.parent)} ({n} lines)")
    assert not big, f"modules over {MAX_MODULE_LINES} lines:\n" + "\n".join(big)


def test_lines_are_at_most_110_characters() -> None:
    wide = []
    for path in _sources().values():
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if len(line) > MAX_LINE:
                wide.append(f"{path.relative_to(PACKAGE.parent)}:{i} ({len(line)} characters)")
    assert not wide, f"{len(wide)} lines over {MAX_LINE} characters:\n" + "\n".join(wide[:200])
