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


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``piezo: error: ...``), exit 2."""

    def error(self, message: str):
        where = self.prog.removeprefix("piezo").strip()
        self.exit(2, f"piezo: error: {where + ': ' if where else ''}{message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``piezo`` with every subcommand."""
    parser = _Parser(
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
    _add_sweep_command(subparsers)
    _add_spillover_command(subparsers)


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


def _grid_spec(text: str) -> tuple[str, tuple[float, float, int]]:
    """``KEY=START:STOP:NUM`` (``np.linspace``) for ``piezo sweep --vary``."""
    try:
        key, values = text.split("=", 1)
        start, stop, num = values.split(":")
        return key.strip(), (float(start), float(stop), int(num))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(
            f"--vary must be KEY=START:STOP:NUM (e.g. pair1.position=0:0.08:20), got {text!r}"
        ) from exc


def _ratios(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from exc


def _add_sweep_command(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="placement sweep: patch positions and lengths on a grid, one design per point",
        description="Design a gain for every patch placement on a grid of the beam description "
        "and write the closed-loop damping per point (results.csv, figure.png) into a folder. "
        "Runs on Dask, in-process by default or on a dask.distributed cluster (--address); "
        "rerunning into the same folder resumes and repeats no finished design.",
    )
    p.add_argument("beam", type=Path, help="beam description (TOML)")
    p.add_argument("--vary", type=_grid_spec, action="append", required=True,
                   metavar="KEY=START:STOP:NUM",
                   help="a patch key and its values, e.g. pair1.position=0:0.08:20 (m)")
    p.add_argument("--damping-ratios", type=_ratios, default=None,
                   help="modal damping ratios of the first modes, e.g. 0.0178,0.0041")
    p.add_argument("--structure", choices=("full", "diagonal"), default="full")
    p.add_argument("--out", required=True, type=Path, help="sweep folder (resumable)")
    p.add_argument("--address", default=None, help="dask.distributed scheduler address")
    p.add_argument("--workers", type=int, default=None, help="local worker threads")
    p.set_defaults(func=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    import numpy as np

    from ident.description import load_description

    from .sweep import PlacementSweep, run_sweep

    grid = {key: np.linspace(a, b, n) for key, (a, b, n) in args.vary}
    sweep = PlacementSweep.from_description(
        load_description(args.beam), grid, damping_ratios=args.damping_ratios,
        structure=args.structure,
    )
    res = run_sweep(sweep, args.out, address=args.address, workers=args.workers)
    print(f"{res.n_points} designs ({res.n_resumed} resumed, {res.n_evaluated} evaluated) in "
          f"{args.out}; complete: {res.complete}")
    return 0


def _add_spillover_command(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "spillover",
        help="a design case's gain, from the reduced model, closed around a full FE model",
        description="Design the gain of one case of the design file on the (reduced) model, "
        "close it around the full finite element model of the beam description, and list the "
        "closed-loop damping of the designed and the spillover modes and the gain margins. The "
        "full model is the description's FE model (its first modes get the design model's "
        "damping ratios), not an identified one.",
    )
    p.add_argument("model", type=Path, help="model file the gain is designed on")
    p.add_argument("--beam", required=True, type=Path, help="beam description (TOML)")
    p.add_argument("--design", type=Path, default=None, help="design file (default: the paper's)")
    p.add_argument("--case", default="Q(a)", help="case of the design file (%(default)s)")
    p.add_argument("--elements", type=int, default=40, help="elements of the full model")
    p.add_argument("--residual-zeta", type=float, default=0.002,
                   help="damping ratio of the full model's modes beyond the design model's")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_spillover)


def _spillover(args: argparse.Namespace) -> int:
    import json

    import numpy as np

    from ident.atomic import atomic_write_files
    from ident.description import load_description
    from ident.model import StructuralModel
    from ident.provenance import file_sha256, package_version

    from .cases import default_design_file, load_design_file, resolve_case
    from .output_feedback import optimal_output_feedback
    from .plots import figure_png
    from .spillover import full_beam_model, spillover, spillover_table
    from .sweep_plots import plot_spillover
    from .tables import render_table

    model = StructuralModel.load(args.model)
    design = load_design_file(args.design if args.design is not None else default_design_file())
    cases = {c.name: c for c in design.cases}
    if args.case not in cases:
        raise ValueError(f"--case {args.case!r} is not in {design.source} ({', '.join(cases)})")
    A, B, C = model.state_space()
    case = resolve_case(cases[args.case], A.shape[0], B.shape[1], C.shape[0],
                        source=design.source)
    res = optimal_output_feedback(A, B, C, case.Q, case.R, case.X0, method=case.method,
                                  penalty=case.penalty, structure=case.structure)
    if not res.converged:
        raise ValueError(f"case {case.name!r} did not converge: {res.message}")
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    zeta = -lam.real / np.abs(lam)
    full = full_beam_model(load_description(args.beam), n_elements=args.elements,
                           damping_ratios=tuple(np.sort(zeta)[: model.n_dof]),
                           residual_zeta=args.residual_zeta)
    result = spillover(model, full, res.G)
    table = spillover_table(result)
    csv_text, md_text = render_table(table, title=f"Spillover of {case.name}")
    fig = plot_spillover(result)[0].figure
    record = {"producer": "piezo spillover", "version": package_version(),
              "model": model.provenance_dict(), "case": case.name,
              "beam": {"path": args.beam.name, "sha256": file_sha256(args.beam)},
              "elements": args.elements, "residual_zeta": args.residual_zeta,
              "stable": result.stable, "gain_margin": list(result.gain_margin),
              "G [V/V]": res.G.tolist()}
    written = atomic_write_files(args.out, {
        "spillover.csv": csv_text.encode(), "spillover.md": md_text.encode(),
        "spillover.png": figure_png(fig),
        "spillover.json": (json.dumps(record, indent=2, sort_keys=True) + "\n").encode(),
    })
    print(f"{case.name} on the {args.elements}-element model: "
          f"{'stable' if result.stable else 'UNSTABLE'}, least damped designed mode "
          f"{result.min_zeta_designed:.3g}, spillover {result.min_zeta_spillover:.3g}, "
          f"gain margin {result.gain_margin[0]:.3g}..{result.gain_margin[1]:.3g}; "
          f"wrote {len(written)} files to {args.out}")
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
