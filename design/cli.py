"""The ``piezo`` command: mounts the ident and design subcommands.

Bad input (a :class:`ValueError`, including file errors raised as such) prints one line,
``piezo: error: ...``, on stderr and exits with status 2; no traceback, no partial output.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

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
    p = subparsers.add_parser(
        "reproduce",
        help="regenerate the paper's Tables 4-7 and Figs. 5-8",
        description="Regenerate Tables 4-7 (beside the printed values, with relative "
        "differences) and Figs. 5-8 of the paper from the data files, into an output folder.",
    )
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.add_argument("--data", type=Path, default=None,
                   help="folder of the paper's data files (default: data/paper)")
    beam = p.add_mutually_exclusive_group()
    beam.add_argument("--beam", type=Path, default=None,
                      help="beam description (TOML) in the Table 2 coordinates, for the tip "
                      "velocity and the initial deflection of Figs. 5-8 "
                      "(default: data/beam/paper_beam.toml)")
    beam.add_argument("--beam-model", type=Path, default=None,
                      help="the same as a model file (piezo beam -o)")
    p.add_argument("--nu", type=float, default=None,
                   help="off-diagonal penalty weight of Eq. 59 for Table 5 (default 1e17)")
    p.add_argument("--duration", type=float, default=0.25, help="time history length, s")
    p.set_defaults(func=_reproduce)


    p = subparsers.add_parser(
        "design",
        help="optimal output-feedback gains for every case of a design file on a model",
        description="Design a gain for every case (Q, R, X0, penalty, structure) of a design "
        "file on a model file, and write gains, damping table, time histories and figures.",
    )
    p.add_argument("model", type=Path, help="model file (piezo beam -o, piezo identify -o)")
    p.add_argument("--design", type=Path, default=None,
                   help="design file (TOML; default: the paper's cases, "
                   "data/design/paper_cases.toml)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_design)
    _add_run_command(subparsers)


def _add_run_command(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="the whole workflow: recording -> identified model -> gains, tables, figures",
        description="Identify the beam from a modal test recording (piezo identify), design "
        "the gains of every case of the design file on the identified model (piezo design) and "
        "write the identified model, reports, damping tables (Table 6 beside the regenerated "
        "one), time histories and figures into one folder.",
    )
    p.add_argument("recording", type=Path, help="MCAP recording of the modal test")
    ident.cli.add_identification_arguments(p)
    p.add_argument("--design", type=Path, default=None,
                   help="design file (TOML; default: the paper's cases)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from .workflow import run_workflow, write_workflow

    result = run_workflow(args.recording, args.beam, design=args.design, bands=args.band,
                          fmin=args.fmin, fmax=args.fmax)
    written = write_workflow(result, args.out)
    tables = {"identification": result.identification.tables.modes}
    if result.table6 is not None:
        tables["table6"] = result.table6
    _print_tables(tables)
    print(f"\nwrote {len(written)} files to {args.out}")
    return 0


def _design(args: argparse.Namespace) -> int:
    from ident.model import StructuralModel

    from .cases import default_design_file, load_design_file
    from .study import design_study, write_study

    model = StructuralModel.load(args.model)
    design = load_design_file(args.design if args.design is not None else default_design_file())
    study = design_study(model, design)
    written = write_study(study, args.out)
    _print_tables({"damping": study.damping})
    print(f"\nwrote {len(written)} files to {args.out}")
    return 0


def _print_tables(tables: dict[str, pd.DataFrame]) -> None:
    from .tables import flatten_columns

    with pd.option_context("display.width", 200, "display.max_columns", 30,
                           "display.float_format", "{:.5g}".format):
        for name, table in tables.items():
            print(f"\n{name}\n{flatten_columns(table).to_string()}")


def _reproduce(args: argparse.Namespace) -> int:
    from ident.model import StructuralModel

    from .reproduce import (
        DEFAULT_NU,
        default_beam_description,
        reproduce_paper,
        write_reproduction,
    )

    if args.beam_model is not None:
        beam = StructuralModel.load(args.beam_model)
    else:
        from ident.beam import build_model
        from ident.description import load_description

        path = args.beam if args.beam is not None else default_beam_description()
        beam = build_model(load_description(path), reduction="guyan")
    result = reproduce_paper(
        data_dir=args.data, beam=beam, nu=DEFAULT_NU if args.nu is None else args.nu,
        duration=args.duration,
    )
    written = write_reproduction(result, args.out)
    _print_tables(result.tables)
    print(f"\nwrote {len(written)} files to {args.out}")
    return 0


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
