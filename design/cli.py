"""The ``piezo`` command: mounts the ident and design subcommands.

Bad input (a :class:`ValueError`, including file errors raised as such) prints one line,
``piezo: error: ...``, on stderr and exits with status 2; no traceback, no partial output.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import ident.cli
from ident.provenance import package_version

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``piezo`` with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="piezo",
        description="Identification and optimal vibration control of beams with piezoceramic "
        "sensors and actuators.",
    )
    parser.add_argument("--version", action="version", version=f"piezo {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    ident.cli.add_commands(sub)
    add_commands(sub)
    return parser


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the design subcommands."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``piezo``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError) as exc:
        message = " ".join(str(exc).split())
        print(f"piezo: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("piezo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
