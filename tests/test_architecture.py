"""Import contracts of the packages (STYLE.md: cheap imports; lower layers never import higher
ones; storage never imports the algorithms).

The static checks read every module's imports from its syntax tree: module-level, function-local
and ``if TYPE_CHECKING:`` imports alike (a typing-only import is still a dependency that mypy and
a reader follow, and a function-local one still runs). Relative imports are resolved against the
importing module. ``from package import name`` counts as an import of ``package.name`` when that
is a module of the project, else of ``package`` itself; a package's parent ``__init__`` is not
counted (it runs on every import of a submodule, and the packages' namespaces are lazy). Lazy
re-exports (``from ident import X``) count as imports of the package, not of the module that
defines ``X``: the layer checks below then refuse them, import from the defining module.

Every failure names the file, the line and the import statement.
"""

from __future__ import annotations

import ast
import itertools
import json
import os
import subprocess
import sys
import textwrap
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("ident", "design")



@dataclass(frozen=True)
class Import:
    """One import of a project module by a project module."""

    source: str  # importing module, dotted
    target: str  # imported project module, dotted
    path: Path  # file of the importing module
    line: int
    statement: str  # the statement as written

    def __str__(self) -> str:
        return (f"{self.path.relative_to(REPO)}:{self.line}: {self.statement}"
                f"  ({self.source} -> {self.target})")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _project_modules() -> dict[str, Path]:
    """Dotted name -> file, for every module of the packages."""
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((REPO / pkg).rglob("*.py"))}


MODULES = _project_modules()


def _is_project(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


def _nearest_module(name: str) -> str:
    """The longest prefix of ``name`` that is a module of the project (``import a.b.c``)."""
    parts = name.split(".")
    while parts and ".".join(parts) not in MODULES:
        parts.pop()
    return ".".join(parts) if parts else name


def _scan(module: str, source: str, *, is_package: bool, path: Path) -> list[Import]:
    """The project imports in ``source``, the text of ``module``, wherever they stand."""
    tree = ast.parse(source, filename=str(path))
    package = module if is_package else module.rpartition(".")[0]
    found: list[Import] = []

    def add(target: str, node: ast.stmt) -> None:
        if any(imp.line == node.lineno and imp.target == target for imp in found):
            return  # from m import a, b: one import of m
        statement = " ".join((ast.get_source_segment(source, node) or ast.unparse(node)).split())
        found.append(Import(module, target, path, node.lineno, statement))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if _is_project(alias.name):
                    add(_nearest_module(alias.name), node)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                if node.level - 1 >= len(base):
                    raise AssertionError(f"{path}:{node.lineno}: relative import beyond the top")
                base = base[:len(base) - (node.level - 1)]
                origin = ".".join([*base, *([node.module] if node.module else [])])
            else:
                origin = node.module or ""
            if not _is_project(origin):
                continue
            for alias in node.names:
                sub = f"{origin}.{alias.name}"
                add(sub if sub in MODULES else _nearest_module(origin), node)
    return sorted(found, key=lambda imp: imp.line)  # ast.walk goes breadth first


def _imports_of(module: str) -> list[Import]:
    path = MODULES[module]
    return _scan(module, path.read_text(encoding="utf-8"), is_package=path.name == "__init__.py",
                 path=path)


IMPORTS = {module: _imports_of(module) for module in MODULES}


def _under(prefix: str) -> list[str]:
    """The modules in package ``prefix`` (its ``__init__`` included), sorted."""
    return sorted(m for m in MODULES if m == prefix or m.startswith(prefix + "."))


def _report(imports: Iterable[Import]) -> str:
    return "\n".join(f"  {imp}" for imp in imports)


# (a) ----------------------------------------------------------------------------------------

HEAVY = ("mcap", "pyuff", "pandas", "matplotlib", "filterpy")

# module -> what importing it must not load: a command pays only for what it uses (the parser
# of every command, design.cli, loads no numerics; piezo run's workflow draws and reads, but
# runs no statistics test, signal filter, Kalman filter or cluster; the virtual test loads its
# filter design only to simulate)
LIGHT = {
    "design.solvers.output_feedback": HEAVY,
    "design.cli": ("numpy", "scipy", "pandas", "matplotlib", "mcap", "pyuff", "filterpy",
                   "dask", "threadpoolctl"),
    "design.studies.workflow": ("scipy.signal", "scipy.stats", "matplotlib", "filterpy",
                                "dask", "distributed", "pyuff"),
    "ident.virtual_test": ("scipy.signal", "scipy.stats", "matplotlib", "dask"),
    # piezo run makes its figure drawer before numpy loads, so that its server starts at once
    "ident.foundation.figures": ("numpy", "matplotlib", "PIL", "pandas", "scipy"),
}


def _loaded_by(module: str, names: tuple[str, ...]) -> list[str]:
    """Which of ``names`` (top-level packages or sub-packages) ``import module`` loads."""
    # a fresh interpreter: this process has long imported all of them
    code = textwrap.dedent(f"""
        import json, sys
        import {module} as m
        loaded = sorted(n for n in {names!r} if n in sys.modules)
        print(json.dumps({{"file": m.__file__, "loaded": loaded}}))
    """)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(REPO), out["file"]  # this checkout's code
    return out["loaded"]


@pytest.mark.parametrize("module", sorted(LIGHT))
def test_a_module_imports_only_what_its_users_need(module):
    loaded = _loaded_by(module, LIGHT[module])
    assert loaded == [], (
        f"import {module} loads {', '.join(loaded)}; "
        f"`python -X importtime -c 'import {module}'` shows who imports them")


# (b) ----------------------------------------------------------------------------------------

def test_ident_never_imports_design():
    bad = [imp for m in _under("ident") for imp in IMPORTS[m]
           if imp.target.split(".")[0] == "design"]
    if bad:
        pytest.fail("ident imports design:\n" + _report(bad), pytrace=False)


# (c) ----------------------------------------------------------------------------------------

def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components of ``graph`` (node -> successors), iteratively."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work: list[tuple[str, Iterator[str]]] = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, successors = work[-1]
            for nxt in successors:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    components.append(sorted(component))
    return components


def _a_cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """A shortest cycle through the component's first module, staying inside the component."""
    start, members = component[0], set(component)
    previous: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for nxt in sorted(graph[node] & members):
                if nxt == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(previous[path[-1]])
                    return [*reversed(path), start]
                if nxt not in previous:
                    previous[nxt] = node
                    following.append(nxt)
        frontier = following
    raise AssertionError(f"no cycle through {start} in {component}")  # not a component then


def _graph() -> dict[str, set[str]]:
    return {m: {imp.target for imp in IMPORTS[m] if imp.target != m} for m in MODULES}


@pytest.mark.parametrize("package", [
    "ident",
    "design",
])
def test_no_import_cycle(package):
    # cycles through any module of the package (the graph spans both packages)
    graph = _graph()
    cycles = [c for c in _strongly_connected(graph)
              if len(c) > 1 and any(m.split(".")[0] == package for m in c)]
    lines = []
    for component in cycles:
        cycle = _a_cycle(graph, component)
        lines.append(f"cycle among {', '.join(component)}:\n  " + " -> ".join(cycle))
        for a, b in itertools.pairwise(cycle):
            lines.append(_report(imp for imp in IMPORTS[a] if imp.target == b))
    if cycles:
        pytest.fail("\n".join(lines), pytrace=False)


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    components = sorted(_strongly_connected(graph))
    assert components == [["a", "b", "c"], ["d"], ["e"]]
    assert _a_cycle(graph, ["a", "b", "c"]) == ["a", "b", "c", "a"]


# (d), (e) -----------------------------------------------------------------------------------

def _disallowed(module: str, allowed: tuple[str, ...], scope: str = "") -> list[Import]:
    """Imports of ``module`` into ``scope`` (a top package, or any project module if empty)
    that are neither one of ``allowed`` nor inside a package of ``allowed``."""
    return [imp for imp in IMPORTS[module]
            if (not scope or imp.target.split(".")[0] == scope)
            and not any(imp.target == a or imp.target.startswith(a + ".") for a in allowed)]


@pytest.mark.parametrize("module", _under("ident.recording"))
def test_storage_imports_only_foundation_and_recording(module):
    bad = _disallowed(module, ("ident.foundation", "ident.recording"))
    if bad:
        pytest.fail(f"{module} imports beyond ident.foundation, ident.recording:\n"
                    + _report(bad), pytrace=False)


CORE = [*_under("design.solvers"), "design.analysis.damping", "design.analysis.simulation",
        *_under("design.compensators")]


@pytest.mark.parametrize("module", CORE)
def test_solvers_and_compensators_take_from_ident_only_foundation_and_the_model(module):
    bad = _disallowed(module, ("ident.foundation", "ident.fe.model"), scope="ident")
    if bad:
        pytest.fail(f"{module} imports from ident beyond ident.foundation, ident.fe.model:\n"
                    + _report(bad), pytrace=False)


def test_the_scan_sees_local_relative_and_typing_imports():
    source = textwrap.dedent("""
        from typing import TYPE_CHECKING
        import numpy as np
        import ident.fe.model
        from . import writer
        from .. import modal
        from ..modal.frf import FRFData
        from ident import build_model

        if TYPE_CHECKING:
            from design.solvers.output_feedback import OutputFeedbackResult

        def f():
            from ident.foundation import errors
            import design.analysis.damping.nothing_here
    """)
    found = _scan("ident.recording.uff", source, is_package=False,
                  path=REPO / "ident" / "recording" / "uff.py")
    assert [(imp.line, imp.target) for imp in found] == [
        (4, "ident.fe.model"),
        (5, "ident.recording.writer"),
        (6, "ident.modal"),
        (7, "ident.modal.frf"),
        (8, "ident"),  # a lazy re-export: the package, not ident.fe.beam
        (11, "design.solvers.output_feedback"),
        (14, "ident.foundation.errors"),
        (15, "design.analysis.damping"),
    ]
    assert str(found[3]) == ("ident/recording/uff.py:7: from ..modal.frf import FRFData"
                             "  (ident.recording.uff -> ident.modal.frf)")
