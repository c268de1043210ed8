"""The floors only look down: every import of every module, read from the source (those inside
functions too), goes to its own floor or a lower one, and no folder imports one that imports it back.

The floors (docs/architecture.md draws them):

0. ``vo_core`` — the shared types and inputs: errors, pose, camera, frame, the front-end interface,
   trajectory, calibration, presets, sources, the synthetic world.
1. the methods and metrics, each standing on ``vo_core`` only (and on each other without a cycle):
   ``baselines``, ``jointgeo``, ``eval``, ``vo_app.frontends``, ``vo_app.backend``.
2. composition: ``vo_app.registry``, ``vo_app.pipeline``, ``vo_app.suite``, ``vo_app.run_outputs``,
   and ``vo_app.testing`` (the test doubles; nothing in the product imports it).
3. the commands: ``vo_app.cli`` — nothing imports them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGES = ("vo_core", "baselines", "jointgeo", "eval", "vo_app")
#: Module prefix → floor; the longest matching prefix wins.
FLOORS = {
    "vo_core": 0,
    "baselines": 1, "jointgeo": 1, "eval": 1, "vo_app.frontends": 1, "vo_app.backend": 1,
    "vo_app": 2, "vo_app.testing": 2,
    "vo_app.cli": 3,
}


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(root: Path, path: Path) -> list[tuple[str, int]]:
    """(imported module, line) of every import statement in ``path``, at any depth."""
    mod = _module_name(root, path)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            # `from pkg import mod` imports pkg.mod when mod is a module: count the deepest real one
            subs = [f"{target}.{a.name}" for a in node.names]
            found += [(s if _is_module(root, s) else target, node.lineno) for s in subs]
    return [(t, ln) for t, ln in found if t.split(".")[0] in PACKAGES]


def _is_module(root: Path, name: str) -> bool:
    p = root.joinpath(*name.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def floor_of(module: str) -> int:
    best = max((p for p in FLOORS if module == p or module.startswith(p + ".")), key=len)
    return FLOORS[best]


def folder_of(root: Path, module: str) -> str:
    """The package (folder) a module lives in: ``vo_core.sources.video`` → ``vo_core.sources``."""
    return module if (root.joinpath(*module.split(".")) / "__init__.py").is_file() else module.rpartition(".")[0]


@pytest.fixture(scope="module")
def graph(repo_root):
    edges = []  # (importer, imported, line)
    for pkg in PACKAGES:
        for path in sorted((repo_root / pkg).rglob("*.py")):
            importer = _module_name(repo_root, path)
            edges += [(importer, target, line) for target, line in _imports(repo_root, path)]
    assert len(edges) > 300, "the import reader found too few imports: it is broken, not the code clean"
    return edges


def test_no_module_imports_a_higher_floor(graph):
    upward = [f"{a} (floor {floor_of(a)}) imports {b} (floor {floor_of(b)}) at line {ln}"
              for a, b, ln in graph if floor_of(b) > floor_of(a)]
    assert not upward, "\n".join(upward)


def _cycle(edges: set[tuple[str, str]]) -> list[str] | None:
    nodes = {n for e in edges for n in e}
    succ = {n: sorted(b for a, b in edges if a == n) for n in nodes}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in succ[n]:
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        state[n] = 2
        stack.pop()
        return None

    for n in sorted(nodes):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_folder_imports_a_folder_that_imports_it_back(graph, repo_root):
    folders = {(folder_of(repo_root, a), folder_of(repo_root, b)) for a, b, _ in graph}
    folders = {(a, b) for a, b in folders if a != b}
    cycle = _cycle(folders)
    assert cycle is None, " → ".join(cycle)


def test_no_top_level_package_cycle(graph):
    """With vo_app's floors 1-3 inside one package, its sub-packages are counted on their own."""
    def unit(m):
        head = m.split(".")[0]
        return ".".join(m.split(".")[:2]) if head == "vo_app" else head

    cycle = _cycle({(unit(a), unit(b)) for a, b, _ in graph if unit(a) != unit(b)})
    assert cycle is None, " → ".join(cycle)


def test_nothing_imports_the_commands_and_the_product_not_the_test_doubles(graph):
    bad = [f"{a} imports {b} (line {ln})" for a, b, ln in graph
           if (b.startswith("vo_app.cli") and not a.startswith("vo_app.cli"))
           or (b.startswith("vo_app.testing") and not a.startswith("vo_app.testing"))]
    assert not bad, "\n".join(bad)


def test_the_reader_sees_upward_and_cyclic_imports(tmp_path):
    """The checks above can fail: a planted upward import inside a function is found."""
    (tmp_path / "vo_core").mkdir()
    (tmp_path / "vo_core" / "__init__.py").write_text("")
    (tmp_path / "vo_core" / "low.py").write_text("def f():\n    from vo_app.cli import run\n")
    (tmp_path / "vo_app" / "cli").mkdir(parents=True)
    (tmp_path / "vo_app" / "__init__.py").write_text("")
    (tmp_path / "vo_app" / "cli" / "__init__.py").write_text("")
    (tmp_path / "vo_app" / "cli" / "run.py").write_text("from vo_core import low\n")
    found = _imports(tmp_path, tmp_path / "vo_core" / "low.py")
    assert found == [("vo_app.cli.run", 2)]
    assert floor_of("vo_app.cli.run") > floor_of("vo_core.low")
    assert _cycle({("vo_core", "vo_app.cli"), ("vo_app.cli", "vo_core")}) is not None
