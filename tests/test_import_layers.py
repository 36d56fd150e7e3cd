"""No import circle between the project's subpackages.

Every module of ``weatherfit``, ``training``, ``evaluation`` and ``reports`` is parsed (not
imported) and every import statement counted, those inside functions and under
``TYPE_CHECKING`` too: a lazy import is still a dependency. A *part* is a subpackage
(``training.env``) or a module directly in a package (``weatherfit.sources``); a package's
``__init__`` is the part named like the package. The parts must form layers: no part may
reach itself through the imports of others.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("weatherfit", "training", "evaluation", "reports")


def project_modules(root: Path = REPO) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's ``__init__``) for every module of :data:`PACKAGES`."""
    modules = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            is_init = parts[-1] == "__init__"
            modules[".".join(parts[:-1] if is_init else parts)] = (path, is_init)
    return modules


def _owner(name: str, modules: dict) -> str | None:
    """The project module an imported dotted name lives in (None: not the project's)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imported_modules(module: str, modules: dict) -> dict[str, int]:
    """The project modules ``module`` imports anywhere in its file -> the first line doing so."""
    path, is_init = modules[module]
    package = module if is_init else module.rpartition(".")[0]
    found: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            # `from pkg import sub` imports the module pkg.sub; `from mod import name` imports mod.
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
        else:
            continue
        for target in targets:
            owner = _owner(target, modules)
            if owner is not None and owner != module:
                found.setdefault(owner, node.lineno)
    return found


def part(module: str) -> str:
    """The layer a module belongs to: its package and the next component (``training.env``)."""
    return ".".join(module.split(".")[:2])


def part_graph(root: Path = REPO) -> dict[str, dict[str, tuple[str, str, int]]]:
    """part -> imported part -> one (importing file, imported module, line) that makes the edge."""
    modules = project_modules(root)
    graph: dict[str, dict[str, tuple[str, str, int]]] = {}
    for module in modules:
        for target, line in imported_modules(module, modules).items():
            a, b = part(module), part(target)
            if a != b:
                where = modules[module][0].relative_to(root).as_posix()
                graph.setdefault(a, {}).setdefault(b, (where, target, line))
    return graph


def find_cycle(graph: dict[str, dict[str, object]]) -> list[str] | None:
    """One cycle of ``graph`` as a path whose first and last nodes are the same, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, {})):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)) is not None:
            return cycle
    return None


def describe(cycle: list[str], graph: dict[str, dict[str, tuple[str, str, int]]]) -> str:
    """The cycle, one edge a line, each with the import that makes it."""
    lines = [" -> ".join(cycle)]
    for a, b in zip(cycle, cycle[1:], strict=False):
        where, target, line = graph[a][b]
        lines.append(f"  {a} -> {b}: {where}:{line} imports {target}")
    return "\n".join(lines)


def test_the_walk_sees_the_project_and_its_lazy_imports():
    modules = project_modules()
    assert {"weatherfit.sources", "training.runs.callbacks", "evaluation.runner", "reports.build"} <= set(modules)
    # scenarios imports source_spec inside a function only: the walk must still see it.
    assert "weatherfit.source_spec" in imported_modules("weatherfit.scenarios", modules)
    graph = part_graph()
    assert "training.learning" in graph["training.runs"]  # the allowed direction is there


def test_find_cycle_reports_the_path(tmp_path):
    for name, body in {"a/__init__.py": "", "a/x/__init__.py": "", "a/x/m.py": "from a.y import n\n",
                       "a/y/__init__.py": "", "a/y/n.py": "def f():\n    from a.x import m\n"}.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(body)
    modules = {f"a.{p}": (tmp_path / "a" / f, f.endswith("__init__.py"))
               for p, f in (("x", "x/__init__.py"), ("x.m", "x/m.py"), ("y", "y/__init__.py"), ("y.n", "y/n.py"))}
    edges: dict[str, dict] = {}
    for m, (path, _) in modules.items():
        for t, line in imported_modules(m, modules).items():
            if part(t) != part(m):
                edges.setdefault(part(m), {})[part(t)] = (path.relative_to(tmp_path).as_posix(), t, line)
    cycle = find_cycle(edges)
    assert cycle == ["a.x", "a.y", "a.x"]
    assert "a/y/n.py:2 imports a.x.m" in describe(cycle, edges)
    assert find_cycle({"p": {"q": ()}, "q": {}}) is None


def test_no_import_circle_between_subpackages():
    graph = part_graph()
    cycle = find_cycle(graph)
    if cycle is not None:
        pytest.fail("import circle between subpackages:\n" + describe(cycle, graph))
