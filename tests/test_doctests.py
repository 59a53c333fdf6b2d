"""The docstring examples of every module of ident and design run and show what they print
(STYLE.md: "a short Examples section that runs").

Modules are found on disk, and one is collected when its text holds an example (``>>>``), so
collection imports nothing; ``__main__`` modules are left out (``design/__main__.py`` runs the
command line when imported, one reason pytest's ``--doctest-modules`` is not used). Each test
imports its module and runs every example doctest finds in it, under the suite's warning
filters (a warning is an error). A module whose ``>>>`` doctest cannot find (in a comment, a
string that is no docstring, a function defined inside another) fails: such an example is not
run.
"""

from __future__ import annotations

import doctest
import importlib
import io
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("ident", "design")


def _modules_with_examples() -> list[str]:
    found = []
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            if path.name == "__main__.py" or ">>>" not in path.read_text(encoding="utf-8"):
                continue
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found.append(".".join(parts))
    return found


MODULES = _modules_with_examples()

def test_examples_are_found():
    # the mechanism collects something; the examples below are the ones known today
    assert {"design.solvers.output_feedback", "ident.update.equation_error",
            "ident.recording.writer"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder().find(module, name) if t.examples]
    assert tests, f"{name}: '>>>' in the file, but no docstring example doctest can run"
    report = io.StringIO()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for test in sorted(tests, key=lambda t: t.lineno or 0):
        runner.run(test, out=report.write)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples fail\n" \
        + report.getvalue()
