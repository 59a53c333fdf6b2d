"""Each stage package re-exports exactly its modules' public names, and every one resolves.

The lazy tables of the stage ``__init__`` files are written by hand; a name that moves or
goes (``save_figure`` when ident.foundation.figures took over) must leave them too.
"""

from __future__ import annotations

import importlib
import pkgutil

import pytest

STAGES = ["ident.foundation", "ident.fe", "ident.modal", "ident.update", "design.analysis",
          "design.compensators", "design.solvers", "design.studies"]


@pytest.mark.parametrize("name", STAGES)
def test_a_stage_exports_its_modules_public_names(name):
    package = importlib.import_module(name)
    public: set[str] = set()
    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{name}.{info.name}")
        public |= set(module.__all__)
    assert sorted(package.__all__) == sorted(public)
    assert [n for n in package.__all__ if getattr(package, n, None) is None] == []
