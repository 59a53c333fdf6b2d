"""The import contract of ident.recording: storage never imports the algorithms."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

import ident.recording

PACKAGE = Path(ident.recording.__file__).parent
ALLOWED = ("ident.foundation", "ident.recording")
HIGHER = ("ident.fe", "ident.modal", "ident.update", "ident.virtual_test", "ident.cli", "design")


def _project_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every import of ``ident`` or ``design`` in a file (any depth, also
    under ``TYPE_CHECKING`` and inside functions)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found += [(node.lineno, n) for n in names if n.split(".")[0] in ("ident", "design")]
    return found


@pytest.mark.parametrize("path", sorted(PACKAGE.glob("*.py")), ids=lambda p: p.name)
def test_recording_modules_import_only_foundation_and_recording(path):
    bad = [(line, n) for line, n in _project_imports(path)
           if not (n in ALLOWED or n.startswith(tuple(f"{a}." for a in ALLOWED)))]
    assert bad == [], f"{path.name} imports a higher layer: {bad}"


def test_recording_namespace_resolves_without_loading_the_algorithms():
    # a fresh interpreter: every public name of ident.recording, and no higher layer loaded
    code = (
        "import sys, ident.recording as r\n"
        "missing = [n for n in r.__all__ if getattr(r, n, None) is None]\n"
        f"loaded = sorted(m for m in sys.modules if m.startswith({HIGHER!r}))\n"
        "print(missing, loaded)\n"
    )
    root = str(PACKAGE.parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True)
    assert out.stdout.strip() == "[] []"
    assert sorted(dir(ident.recording)) == sorted(ident.recording.__all__)
