"""Shared test configuration: a non-interactive matplotlib backend and the repository paths."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The repository's data/ folder."""
    return DATA


@pytest.fixture
def piezo_error(capsys):
    """Run piezo in-process on ``argv``: exit 2 and exactly one line on stderr, returned."""
    from design.cli import EXIT_INPUT, main

    def run(argv: list[str]) -> str:
        assert main(argv) == EXIT_INPUT
        err = capsys.readouterr().err
        lines = err.splitlines()
        assert len(lines) == 1 and lines[0].startswith("piezo: error: "), err
        assert "Traceback" not in err
        return lines[0]

    return run
