"""Command-line subcommands of the identification package, mounted by ``piezo``.

Each command is a function ``(args) -> int`` registered with ``set_defaults(func=...)``. Commands
raise :class:`ValueError` (or a subclass) for bad input; ``piezo`` turns that into one line on
stderr and a non-zero exit status. Outputs are written atomically, only once they are complete.
"""

from __future__ import annotations

import argparse

__all__ = ["add_commands"]


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the ident subcommands on ``piezo``'s subparsers."""
    _add_beam_commands(subparsers)
    _add_recording_commands(subparsers)


# ---------------------------------------------------------------------------------------------
# Beam model commands (piezo beam)
# ---------------------------------------------------------------------------------------------
def _add_beam_commands(subparsers: argparse._SubParsersAction) -> None:
    """``piezo beam``."""


# ---------------------------------------------------------------------------------------------
# Recording commands (piezo ingest, info, simulate-test, frf, modes, export-uff, repair)
# ---------------------------------------------------------------------------------------------
def _add_recording_commands(subparsers: argparse._SubParsersAction) -> None:
    """``piezo ingest``, ``info``, ``simulate-test``, ``frf``, ``modes``, ``export-uff``."""
