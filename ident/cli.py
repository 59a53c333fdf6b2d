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
    from .beam import REDUCTIONS

    p = subparsers.add_parser(
        "beam",
        help="build the a-priori FE model of a beam description",
        description="Read a beam description (TOML, docs/beam-description.md), build its finite "
        "element model, print a summary (DOFs, patches, first frequencies) and write the model "
        "file. A bad description is reported in one line and nothing is written.",
    )
    p.add_argument("description", metavar="BEAM.toml", help="the beam description")
    p.add_argument("-o", "--output", metavar="MODEL", help="model file to write (.npz)")
    p.add_argument(
        "--reduction", choices=REDUCTIONS, default="guyan",
        help="guyan: condense the translations onto the rotations (the paper, Eq. 40); serep: "
        "onto the rotations with the lowest modes; none: all DOFs (default: %(default)s)",
    )
    p.add_argument(
        "--frequencies", type=int, default=5, metavar="N",
        help="how many frequencies to print (default: %(default)s)",
    )
    p.set_defaults(func=_cmd_beam)


def _cmd_beam(args: argparse.Namespace) -> int:
    """``piezo beam BEAM.toml [-o MODEL]``: summary on stdout, model file written atomically."""
    from .beam import build_fe, build_model, frequency_table, patch_table
    from .description import load_description

    if args.frequencies < 1:
        raise ValueError(f"--frequencies must be at least 1, got {args.frequencies}")
    description = load_description(args.description)
    fe = build_fe(description)
    model = build_model(description, reduction=args.reduction)
    freqs = frequency_table(model, n_modes=min(args.frequencies, model.n_dof))
    patches = patch_table(fe)
    lines = [
        f"beam: {description.source} ({description.name or 'unnamed'}), "
        f"length {description.length:g} m, {fe.n_elements} elements, {fe.n_nodes} nodes",
        f"DOFs: {fe.n_dof} physical (free), {model.n_dof} in the model "
        f"({args.reduction}: {', '.join(model.dof_labels)})",
        f"sensors: {model.n_sensors}, actuators: {model.n_actuators}, "
        f"recovered outputs: {len(model.recovery_labels)}",
        "patches:",
        patches.to_string(index=False, float_format=lambda v: f"{v:.6g}") if len(patches)
        else "  (none)",
        "frequencies:",
        freqs.to_string(index=False, float_format=lambda v: f"{v:.6g}"),
    ]
    if args.output:
        model.save(args.output)  # atomic: a temporary file renamed over the target
        lines.append(f"wrote {args.output}")
    print("\n".join(lines))
    return 0


# ---------------------------------------------------------------------------------------------
# Recording commands (piezo ingest, info, simulate-test, frf, modes, export-uff, repair)
# ---------------------------------------------------------------------------------------------
def _add_recording_commands(subparsers: argparse._SubParsersAction) -> None:
    """``piezo ingest``, ``info``, ``simulate-test``, ``frf``, ``modes``, ``export-uff``."""
