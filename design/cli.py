"""The ``piezo`` command: mounts the ident and design subcommands.

Exit status and what is printed on stderr:

* 0: done (``piezo validate --strict``: 1 when the model fails the test);
* 2 (:data:`EXIT_INPUT`): bad input, one line ``piezo: error: ...`` saying what to change, no
  traceback and no partial output. That is a usage error of the command line (argparse), a
  :class:`~ident.foundation.errors.PiezoError` (an :class:`InputError` about an argument or
  a file, or a :class:`NumericalError` about what in the input made a computation fail) or
  an :class:`OSError` (a file that cannot be read or written);
* 70 (:data:`EXIT_INTERNAL`, ``EX_SOFTWARE`` of sysexits.h): any other exception, a defect
  in piezo: one line ``piezo: internal error: TYPE: message (...)``; ``piezo --debug ...``
  lets the exception through with its full traceback (also for the errors above);
* 130 (:data:`EXIT_INTERRUPTED`): interrupted (Ctrl-C), ``piezo: interrupted``.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import ident.cli
from ident.foundation.errors import InputError, PiezoError
from ident.foundation.threads import blas_threads, cli_blas_threads

if TYPE_CHECKING:
    import pandas as pd

    from design.analysis.innovations import InnovationsResult
    from ident.fe.model import StructuralModel

__all__ = ["EXIT_BROKEN_PIPE", "EXIT_INPUT", "EXIT_INTERNAL", "EXIT_INTERRUPTED", "build_parser",
           "console_main", "main"]

EXIT_INPUT = 2
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command killed by it

_EPILOG = (
    "exit status: 0 done; 2 bad input (one line 'piezo: error: ...'); 70 internal error, a "
    "defect in piezo (one line; --debug shows the traceback); 130 interrupted; 141 stdout "
    "closed early (a pipe to head). A setting estimated to need more memory than 8 GiB (a "
    "mesh, a model order, a simulated test, a time history, a sweep) is bad input; the "
    "environment variable PIEZO_MAX_MEMORY (e.g. 32G) raises the limit. BLAS runs on one "
    "thread (faster for these small matrices on a busy machine); PIEZO_BLAS_THREADS=N sets N "
    "threads, 0 the BLAS library's default (also when OPENBLAS_NUM_THREADS or OMP_NUM_THREADS "
    "is set). piezo run draws its figures in worker processes beside the numerics; "
    "PIEZO_FIGURE_PROCESSES=N sets N workers, 0 draws them in the process itself."
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``piezo: error: ...``), exit 2."""

    def error(self, message: str):
        where = self.prog.removeprefix("piezo").strip()
        self.exit(2, f"piezo: error: {where + ': ' if where else ''}{message}\n")


class _Version(argparse.Action):
    """``--version``: the installed version, looked up only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("default", argparse.SUPPRESS)
        super().__init__(option_strings, dest, nargs=0, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from ident.foundation.provenance import package_version

        print(f"piezo {package_version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``piezo`` with every subcommand."""
    parser = _Parser(
        prog="piezo",
        description="Identification and optimal vibration control of beams with piezoceramic "
        "sensors and actuators.",
        epilog=_EPILOG,
    )
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    parser.add_argument("--debug", action="store_true",
                        help="let an error through with its full traceback (for reporting "
                        "an internal error)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    ident.cli.add_commands(sub)
    add_commands(sub)
    for command in sub.choices.values():  # also after the command: piezo modes ... --debug
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help=argparse.SUPPRESS)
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
    p.add_argument("--point", default=None,
                   help="recovery row the time histories pluck and plot (default: the design "
                   "file's point, else the translation a static force deflects most)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_design)
    _add_run_command(subparsers)
    _add_sweep_command(subparsers)
    _add_spillover_command(subparsers)
    _add_validate_command(subparsers)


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
    p.add_argument("--point", default=None,
                   help="recovery row the time histories pluck and plot (default: the design "
                   "file's point, else the translation a static force deflects most)")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_run)


# what the folder commands write into --out (an input there with such a suffix is refused)
_FOLDER_FILES = (".csv", ".md", ".png", ".json")


def _check_folder(args: argparse.Namespace, suffixes: Sequence[str] = _FOLDER_FILES,
                  **inputs: Any) -> None:
    """Refuse, before any work, an ``--out`` folder that is an input or could overwrite one.

    Each keyword is the attribute of an input option on ``args`` and its value how the message
    names it (``model="the model file MODEL"``); ``suffixes`` are those of the files written.
    """
    from ident.foundation.outputs import check_outputs

    check_outputs(inputs={label: getattr(args, attr) for attr, label in inputs.items()},
                  folders={"--out": (args.out, suffixes)})


def _run(args: argparse.Namespace) -> int:
    from ident.foundation.collector import imports_uncollected
    from ident.foundation.figures import FigureDrawer

    _check_folder(args, (*_FOLDER_FILES, ".npz"), recording="the input recording RECORDING",
                  beam="the beam description --beam", design="the design file --design")
    options = ident.cli.identification_options(args)
    # the figure workers before the numerics are imported: their server imports matplotlib
    # and what the figures carry on the core that this process' own imports leave idle
    # (PIEZO_FIGURE_PROCESSES=0: drawn here)
    with FigureDrawer(preload=("design.studies.study",)) as drawer:
        with imports_uncollected():  # 0.05 s of collections less (ident.foundation.collector)
            from design.studies.workflow import run_workflow

        result = ident.cli.warn_lines(lambda: run_workflow(args.recording, args.beam,
                                                           design=args.design, point=args.point,
                                                           figures=drawer, **options))
    from design.studies.workflow import workflow_summary, write_workflow

    written = write_workflow(result, args.out)
    print(workflow_summary(result))  # fits 100 columns; the full tables are in the files
    from design.analysis.tables import wrap_lines

    for note in result.identification.notes:
        print(wrap_lines(f"note: {note}"))
    _print_band_warnings(result.study, result.identification.model)
    print(f"\nwrote {len(written)} files to {args.out}")
    return 0


def _print_band_warnings(study, model) -> None:
    """``piezo: warning:`` for each case whose closed loop leaves the trusted band."""
    import sys

    from design.studies.study import band_warnings

    for line in band_warnings(study, model):
        print(f"piezo: warning: {line}", file=sys.stderr)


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

    from design.studies.sweep import PlacementSweep, check_sweep_size, run_sweep
    from ident.fe.description import load_description

    _check_folder(args, (".json", ".csv", ".png"), beam="the beam description BEAM")
    check_sweep_size(math.prod(n for _, (_, _, n) in args.vary), "--vary")  # before linspace
    grid = {key: np.linspace(a, b, n).tolist() for key, (a, b, n) in args.vary}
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

    from design.analysis.tables import render_table
    from design.compensators.spillover import spillover, spillover_table
    from design.solvers.output_feedback import optimal_output_feedback
    from design.studies.cases import default_design_file, load_design_file, resolve_case
    from design.studies.sweep_plots import plot_spillover
    from ident.fe.description import load_description
    from ident.fe.full_model import full_beam_model
    from ident.fe.model import StructuralModel
    from ident.foundation.figures import axes, figure_png
    from ident.foundation.outputs import write_files
    from ident.foundation.provenance import file_sha256, package_version

    _check_folder(args, model="the model file MODEL", beam="the beam description --beam",
                  design="the design file --design")
    model = StructuralModel.load(args.model)
    design = load_design_file(args.design if args.design is not None else default_design_file())
    cases = {c.name: c for c in design.cases}
    if args.case not in cases:
        raise InputError(f"--case {args.case!r} is not in {design.source} ({', '.join(cases)})")
    plant = model.state_space()
    A, B, C = plant.A, plant.B, plant.C
    case = resolve_case(cases[args.case], A.shape[0], B.shape[1], C.shape[0],
                        source=design.source)
    res = optimal_output_feedback(A, B, C, case.Q, case.R, case.X0, method=case.method,
                                  penalty=case.penalty, structure=case.structure)
    if not res.converged:
        raise InputError(f"case {case.name!r} did not converge: {res.message}")
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]  # mode 1 first: the full model's modes are in this order
    zeta = -lam.real / np.abs(lam)
    full = full_beam_model(load_description(args.beam), n_elements=args.elements,
                           damping_ratios=tuple(zeta[: model.n_dof]),
                           residual_zeta=args.residual_zeta)
    result = spillover(model, full, res.G)
    table = spillover_table(result)
    csv_text, md_text = render_table(table, title=f"Spillover of {case.name}")
    ax = axes(None, figsize=(7.0, 3.6))
    plot_spillover(result, ax=ax)
    record = {"producer": "piezo spillover", "version": package_version(),
              "model": model.provenance_dict(), "case": case.name,
              "beam": {"path": args.beam.name, "sha256": file_sha256(args.beam)},
              "elements": args.elements, "residual_zeta": args.residual_zeta,
              "stable": result.stable, "gain_margin": list(result.gain_margin),
              "G [V/V]": res.G.tolist()}
    written = write_files(args.out, {
        "spillover.csv": csv_text.encode(), "spillover.md": md_text.encode(),
        "spillover.png": figure_png(ax),
        "spillover.json": (json.dumps(record, indent=2, sort_keys=True) + "\n").encode(),
    })
    print(f"{case.name} on the {args.elements}-element model: "
          f"{'stable' if result.stable else 'UNSTABLE'}, least damped designed mode "
          f"{result.min_zeta_designed:.3g}, spillover {result.min_zeta_spillover:.3g}, "
          f"gain margin {result.gain_margin[0]:.3g}..{result.gain_margin[1]:.3g}; "
          f"wrote {len(written)} files to {args.out}")
    return 0


def _channel_list(text: str) -> tuple[str, ...]:
    """``NAME,NAME,...`` (no empty names) for ``piezo validate --sensors/--references``."""
    names = tuple(n.strip() for n in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected comma-separated channel names, got {text!r}")
    return names


def _measured_pair(text: str) -> tuple[str, str]:
    """``LABEL=CHANNEL`` for ``piezo validate --measured``."""
    label, sep, channel = (part.strip() for part in text.partition("="))
    if not (sep and label and channel):
        raise argparse.ArgumentTypeError(
            f"--measured must be LABEL=CHANNEL (e.g. tip=v_tip), got {text!r}")
    return label, channel


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _number(low: float, high: float, *, closed_low: bool = False):
    """An argparse type: a finite number in ``(low, high)`` (``[low, high)`` if closed_low)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        inside = (low <= value if closed_low else low < value) and value < high
        if not inside:
            bracket = "[" if closed_low else "("
            raise argparse.ArgumentTypeError(
                f"expected a number in {bracket}{low:g}, {high:g}), got {text!r}")
        return value
    return parse


def _add_validate_command(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "validate",
        help="validate a model on a recording: are its Kalman filter's innovations white?",
        description="Run the model's Kalman filter on the free decays of a recording (the "
        "parts after each burst or impact, found from the reference channels) and test its "
        "innovations: whiteness (Hosking's portmanteau test) and the normalized innovation "
        "squared (NIS) against its chi-square interval. Writes the summary table, figures, "
        "the virtual-sensing table (--measured) and a record with the inputs' SHA-256 into "
        "--out. The exit status is 0 whether the model passes or fails (it is a report); "
        "with --strict it is 1 when the model fails.",
    )
    p.add_argument("model", type=Path, help="model file (piezo beam -o, piezo identify -o)")
    p.add_argument("recording", type=Path, help="MCAP recording (an impact or burst test)")
    p.add_argument("--sensors", type=_channel_list, default=None, metavar="CH,CH",
                   help="channels holding the model's sensor voltages, in its sensor order "
                   "(default: the model's sensor labels, if the recording has them)")
    p.add_argument("--references", type=_channel_list, default=None, metavar="CH,CH",
                   help="excitation channels, to find the free decays (default: the "
                   "recording's channels with role 'reference')")
    p.add_argument("--measured", type=_measured_pair, action="append", default=[],
                   metavar="LABEL=CHANNEL",
                   help="a recovery label of the model and the channel measuring its velocity "
                   "in m/s or rad/s (e.g. tip=v_tip), for virtual sensing; repeatable")
    noise = p.add_mutually_exclusive_group(required=True)
    noise.add_argument("--snr-db", type=_number(-math.inf, math.inf), default=None,
                       help="signal-to-noise ratio of the sensor channels, dB (noise rms = "
                       "channel rms x 10^(-snr/20))")
    noise.add_argument("--noise-std", type=_ratios, default=None, metavar="V[,V]",
                       help="sensor-noise standard deviation, V: one value, or one per sensor")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--group", default=None,
                       help="one time group (acquisition) (default: every run, see --run)")
    where.add_argument("--run", action="append", default=None, metavar="NAME",
                       help="a run of the test (piezo info lists them), its acquisitions "
                       "validated together; repeatable (default: every run, each judged "
                       "separately)")
    p.add_argument("--lags", type=_positive_int, default=20,
                   help="lags of the whiteness test (%(default)s)")
    p.add_argument("--alpha", type=_number(0.0, 1.0), default=0.01,
                   help="significance level of both tests (%(default)s)")
    p.add_argument("--threshold", type=_number(0.0, 1.0), default=0.01,
                   help="a reference is on above this fraction of its peak (%(default)s)")
    p.add_argument("--settle", type=_number(0.0, math.inf, closed_low=True), default=0.005,
                   help="margin left out around the excitation, s (%(default)s)")
    p.add_argument("--band-settle", action=argparse.BooleanOptionalAction, default=True,
                   help="judge the model in its own band: leave out the start of each free "
                   "decay until the content above the model's highest mode has decayed from "
                   "its innovations (default: on)")
    p.add_argument("--strict", action="store_true",
                   help="exit with status 1 when the model fails the test")
    p.add_argument("--out", required=True, type=Path, help="output folder")
    p.set_defaults(func=_validate)


_VIRTUAL_SENSING_FILES = ("virtual_sensing.csv", "virtual_sensing.md", "virtual_sensing.png")


def _validate_channels(
    model: StructuralModel, recording: Path, args: argparse.Namespace, group: str | None,
    run_references: Sequence[str] = (),
) -> tuple[str, tuple[str, ...], tuple[str, ...], dict[str, str], dict[str, str]]:
    """Sensors, references and measured channels of ``piezo validate``, checked and defaulted.

    ``group`` is the time group whose channels are checked (a run's first acquisition);
    ``run_references`` the references the run states (default for ``--references``).
    Returns the group name, sensors, references, the measured mapping (label to channel) and
    the measured channels' units (label to unit); raises ValueError naming the option (and what
    to pass) when a channel is not in the recording's time group.
    """
    from ident.recording.reader import Recording

    with Recording(recording) as rec:
        g = rec.group(group)
        setup = rec.setup
    sensor_labels, recovery_labels = model.sensor_labels, model.recovery_labels
    if sensor_labels is None or recovery_labels is None:  # filled in on construction
        raise TypeError("model has no sensor or recovery labels: not a StructuralModel as "
                        "constructed")
    where = f"time group {g.name!r} of {recording}"
    available = f"(channels: {', '.join(g.channels)})"

    def check(option: str, names: Sequence[str]) -> None:
        missing = [n for n in names if n not in g.channels]
        if missing:
            raise InputError(f"{option}: {', '.join(map(repr, missing))} not in {where} "
                             f"{available}")
        dup = sorted({n for n in names if list(names).count(n) > 1})
        if dup:
            raise InputError(f"{option}: {', '.join(map(repr, dup))} given more than once")

    if args.sensors is None:
        sensors = tuple(sensor_labels)
        if any(n not in g.channels for n in sensors):
            raise InputError(f"the model's sensors ({', '.join(sensors)}) are not all channels "
                             f"of {where}; pass --sensors with the {model.n_sensors} channels "
                             f"holding them, in the model's order {available}")
    else:
        sensors = args.sensors
        check("--sensors", sensors)
        if len(sensors) != model.n_sensors:
            raise InputError(f"--sensors must name {model.n_sensors} channels (the model's "
                             f"sensors {', '.join(sensor_labels)}), got {len(sensors)}")
    y_unit = model.units.get("y")
    for n in sensors:
        unit = setup.channel(n).unit
        if y_unit is not None and unit != y_unit:
            raise InputError(f"sensor channel {n!r} is in {unit}, the model's sensor outputs "
                             f"are in {y_unit} (the samples are not converted)")
    if args.references is None:
        references = tuple(n for n in run_references if n in g.channels) or tuple(
            c.name for c in setup.references if c.name in g.channels)
        if not references:
            raise InputError(f"{where} has no channel with role 'reference'; pass --references "
                             f"with the excitation channels {available}")
    else:
        references = args.references
        check("--references", references)
    measured, units = dict(args.measured), {}
    labels = [label for label, _ in args.measured]
    dup = sorted({label for label in labels if labels.count(label) > 1})
    if dup:
        raise InputError(f"--measured: {', '.join(map(repr, dup))} given more than once")
    for label, channel in measured.items():
        if label not in recovery_labels:
            raise InputError(f"--measured: {label!r} is not a recovery label of the model "
                             f"({', '.join(recovery_labels)})")
        check("--measured", [channel])
        unit = setup.channel(channel).unit
        if unit not in ("m/s", "rad/s"):
            raise InputError(f"--measured {label}={channel}: the channel is in {unit}; the "
                             "model's velocity estimates are in m/s or rad/s (the samples are "
                             "not converted)")
        units[label] = unit
    return g.name, tuple(sensors), tuple(references), measured, units


def _validation_runs(args: argparse.Namespace) -> list[tuple[str, tuple[str, ...],
                                                              tuple[str, ...]]]:
    """``(name, time groups, stated references)`` of each run ``piezo validate`` judges: the
    ``--group``, the ``--run`` runs, or every run of the recording (one group: that group)."""
    from ident.recording.reader import Recording

    with Recording(args.recording) as rec:
        if args.group is not None:
            rec.group(args.group)  # exists (else the reader's message)
            return [(args.group, (args.group,), ())]
        groups = list(rec.groups)
        setup = rec.setup
    if args.run is None:
        if len(groups) == 1:
            return [(groups[0], (groups[0],), ())]
        runs = setup.resolve_runs(groups)
        if not runs:
            raise InputError(f"{args.recording} has {len(groups)} time groups and no runs; "
                             "name one with --group")
    else:
        dup = sorted({n for n in args.run if args.run.count(n) > 1})
        if dup:
            raise InputError(f"--run: {', '.join(map(repr, dup))} given more than once")
        try:
            runs = tuple(setup.run(name, groups) for name in args.run)
        except InputError as exc:
            raise InputError(f"--run: {exc}") from exc
    return [(r.name, tuple(r.groups), tuple(r.references)) for r in runs]


def _validate(args: argparse.Namespace) -> int:
    import json

    import numpy as np
    import pandas as pd

    from design.analysis.innovations import innovations_from_recording, virtual_sensing_table
    from design.analysis.plots import (
        plot_innovation_autocorrelation,
        plot_nis,
        plot_virtual_sensing,
    )
    from design.analysis.tables import innovations_table, nis_blocks_table, render_table
    from ident.fe.model import StructuralModel
    from ident.foundation.figures import axes, figure_png, new_figure
    from ident.foundation.outputs import write_files
    from ident.foundation.provenance import provenance_record

    _check_folder(args, model="the model file MODEL", recording="the input recording RECORDING")
    model = StructuralModel.load(args.model)
    runs = _validation_runs(args)
    V = None
    if args.noise_std is not None:
        std = np.asarray(args.noise_std, dtype=float)
        if std.size not in (1, model.n_sensors) or not np.all(np.isfinite(std) & (std > 0)):
            raise InputError(f"--noise-std must be one positive value or {model.n_sensors} (one "
                             f"per sensor), V; got {','.join(f'{v:g}' for v in std)}")
        with np.errstate(over="ignore", under="ignore"):
            var = np.broadcast_to(std, (model.n_sensors,)) ** 2
        if not np.all(np.isfinite(var) & (var >= np.finfo(float).tiny)):
            raise InputError(f"--noise-std {','.join(f'{v:g}' for v in std)} V: its square, the "
                             "noise variance, over- or underflows double precision")
        V = np.diag(var)
    noise = ({"snr_db": args.snr_db} if V is None
             else {"noise_std [V]": np.sqrt(np.diag(V)).tolist()})
    several = len(runs) > 1
    files: dict[str, bytes] = {}
    rows, vs_tables, run_records, verdicts = [], [], [], []
    for run_name, groups, run_refs in runs:
        group, sensors, references, measured, units = _validate_channels(
            model, args.recording, args, groups[0], run_refs)
        try:
            result, zm = innovations_from_recording(
                model, args.recording, sensors=sensors, references=references,
                group=list(groups), measured=measured, V=V, snr_db=args.snr_db,
                threshold=args.threshold, settle=args.settle, band_settle=args.band_settle,
                lags=args.lags, alpha=args.alpha,
            )
        except InputError as exc:
            raise InputError(f"run {run_name!r}: {exc}" if several else str(exc)) from exc
        ex = result.exclusions
        if ex is None:  # innovations_from_recording always states them
            raise TypeError("innovations_from_recording returned no exclusions")
        decay = ex.out_of_band
        cutoff = None if decay is None else decay.cutoff
        row = innovations_table(result)
        row.insert(0, "run", run_name)
        row["settle [s]"] = ex.settle
        row["band settle [s]"] = ex.band_settle
        row["out-of-band cutoff [Hz]"] = np.nan if cutoff is None else cutoff
        row["ignored references"] = " ".join(ex.ignored_references)
        rows.append(row)
        suffix = f"_{run_name}" if several else ""
        vs = None
        if measured:
            # rms columns in each output's unit, named in the "unit" column
            vs = virtual_sensing_table(result, zm).rename(columns={
                "rms measured": "rms measured [unit]", "rms error": "rms error [unit]"})
            vs.insert(0, "run", run_name)
            vs.insert(2, "channel", list(measured.values()))
            vs.insert(3, "unit", [units[label] for label in measured])
            vs_tables.append(vs)
            fig = new_figure((7.0, 2.6 * len(measured) + 0.6))
            for i, ax in enumerate(fig.subplots(len(measured), 1, squeeze=False)[:, 0]):
                plot_virtual_sensing(result, zm, output=i, segment=0, duration=0.1,
                                     unit=units[result.z_labels[i]], ax=ax)
            files[f"virtual_sensing{suffix}.png"] = figure_png(fig)
        ax = axes(None, figsize=(7.0, 3.2))
        plot_innovation_autocorrelation(result.whiteness, ax=ax)
        files[f"autocorrelation{suffix}.png"] = figure_png(ax)
        ax = axes(None, figsize=(7.0, 3.2))
        plot_nis(nis_blocks_table(result), result.nis_test, ax=ax)
        files[f"nis{suffix}.png"] = figure_png(ax)
        w, nt = result.whiteness, result.nis_test
        first = next(a for a, b in result.segments if result.used[a:b].any())
        run_records.append({
            "run": run_name, "groups": list(groups), "group": group, "sensors": list(sensors),
            "references": list(references), "measured": measured,
            "ignored references": list(ex.ignored_references),
            "settle [s]": ex.settle, "band settle [s]": ex.band_settle,
            "out of band": None if decay is None else {
                "model f_max [Hz]": decay.f_max, "cutoff [Hz]": cutoff,
                "settle [s]": decay.settle, "decayed": decay.decayed},
            "skip [samples]": int(np.argmax(result.used[first:])),
            "segments": [list(seg) for seg in result.segments],
            "whiteness": {"Q": w.statistic, "dof": w.dof, "p_value": w.p_value,
                          "white": w.white, "n_samples": w.n_samples},
            "nis": {"mean": nt.mean, "dof": nt.dof, "interval": list(nt.interval),
                    "consistent": nt.consistent},
            "passed": result.passed,
            "virtual sensing": None if vs is None else vs.to_dict(orient="records"),
        })
        verdicts.append((run_name, result, ex))
    summary = pd.concat(rows, ignore_index=True)
    csv_text, md_text = render_table(summary, title=f"Innovations test of {args.model.name} "
                                     f"on {args.recording.name}")
    files["validation.csv"], files["validation.md"] = csv_text.encode(), md_text.encode()
    tables = {"innovations test": summary}
    if vs_tables:
        vs_all = pd.concat(vs_tables, ignore_index=True)
        csv_text, md_text = render_table(vs_all, title="Virtual sensing: estimated against "
                                         "measured velocity, on the samples used")
        files["virtual_sensing.csv"], files["virtual_sensing.md"] = (csv_text.encode(),
                                                                     md_text.encode())
        tables["virtual sensing"] = vs_all
    passed = all(result.passed for _, result, _ in verdicts)
    # one run: its record at the top level (as before runs); several: one record per run
    body = run_records[0] if not several else {"runs": run_records, "passed": passed}
    record = provenance_record({"model": args.model, "recording": args.recording}, **{
        "command": "piezo validate", "model provenance": model.provenance_dict(),
        "noise": noise, "lags": args.lags, "alpha": args.alpha,
        "threshold": args.threshold, "band settle": args.band_settle, **body,
    })
    record["files"] = [*files, "validation.json"]
    files["validation.json"] = (json.dumps(record, indent=2, sort_keys=True) + "\n").encode()
    # an earlier report's figures that this one does not write (other runs, or one run)
    earlier = [p.name for stem in ("autocorrelation", "nis", "virtual_sensing")
               for p in (args.out.glob(f"{stem}*.png") if args.out.is_dir() else ())]
    stale = [*_VIRTUAL_SENSING_FILES, *earlier]
    written = write_files(args.out, files, stale=[n for n in stale if n not in files])
    _print_tables(tables)
    print()
    for run_name, result, ex in verdicts:
        print(f"{run_name}: {_exclusions_line(ex)}" if several else _exclusions_line(ex))
        print(f"{run_name}: {_verdict(result)}" if several else _verdict(result))
    if several:
        print(f"{sum(r.passed for _, r, _ in verdicts)} of {len(verdicts)} runs pass")
    print(f"wrote {len(written)} files to {args.out}")
    return 1 if args.strict and not passed else 0


def _exclusions_line(ex) -> str:
    """What ``piezo validate`` left out of the test, in one line."""
    parts = [f"left out {ex.settle:g} s around each excitation"]
    decay = ex.out_of_band
    if ex.band_settle > 0 and decay is not None:
        parts.append(f"the first {ex.band_settle:.3g} s of each free decay (content above the "
                     f"model's band, > {decay.cutoff:.4g} Hz, still decaying)")
    elif decay is not None and decay.cutoff is None:
        parts.append(f"no out-of-band content to wait for (the model's highest mode, "
                     f"{decay.f_max:.4g} Hz, is near Nyquist)")
    elif decay is not None and not decay.decayed:
        parts.append(f"nothing more, although the content above {decay.cutoff:.4g} Hz did not "
                     "decay to the noise floor within the free decays")
    if ex.ignored_references:
        parts.append(f"ignored references at their noise floor: "
                     f"{', '.join(ex.ignored_references)}")
    return "; ".join(parts)


def _verdict(result: InnovationsResult) -> str:
    """The one line ``piezo validate`` ends with: does the model pass, and why not."""
    w, nt = result.whiteness, result.nis_test
    from design.analysis.innovations import format_p_value

    p = format_p_value(w.p_value)
    if result.passed:
        return (f"model passes the innovations test (white: {p} >= alpha = "
                f"{w.alpha:g}; NIS mean {nt.mean:.4g} in [{nt.interval[0]:.4g}, "
                f"{nt.interval[1]:.4g}])")
    reasons = []
    if not w.white:
        reasons.append(f"innovations not white, {p} < alpha = {w.alpha:g}")
    if not nt.consistent:
        scale = nt.scale
        reasons.append(f"NIS mean {nt.mean:.4g} outside [{nt.interval[0]:.4g}, "
                       f"{nt.interval[1]:.4g}]: innovations {100 * abs(scale - 1):.3g} % "
                       f"{'larger' if scale > 1 else 'smaller'} than the filter expects")
    return f"model fails the innovations test ({'; '.join(reasons)})"


def _design(args: argparse.Namespace) -> int:
    from design.studies.cases import default_design_file, load_design_file
    from design.studies.study import design_study, study_summary, write_study
    from ident.fe.model import StructuralModel

    _check_folder(args, model="the model file MODEL", design="the design file --design")
    model = StructuralModel.load(args.model)
    design = load_design_file(args.design if args.design is not None else default_design_file())
    study = design_study(model, design, point=args.point)
    written = write_study(study, args.out)
    print(study_summary(study))  # fits 100 columns; the full tables are in the files
    _print_band_warnings(study, model)
    print(f"\nwrote {len(written)} files to {args.out}")
    return 0


def _print_tables(tables: dict[str, pd.DataFrame]) -> None:
    import pandas as pd

    from design.analysis.tables import flatten_columns

    with pd.option_context("display.width", 200, "display.max_columns", 30,
                           "display.float_format", "{:.5g}".format):
        for name, table in tables.items():
            print(f"\n{name}\n{flatten_columns(table).to_string()}")


def _reproduce(args: argparse.Namespace) -> int:
    from design.studies.paper import default_data_dir
    from design.studies.reproduce import (
        DEFAULT_NU,
        default_beam_description,
        reproduce_paper,
        write_reproduction,
    )
    from ident.fe.model import StructuralModel
    from ident.foundation.outputs import check_outputs

    data = args.data if args.data is not None else default_data_dir()
    check_outputs(inputs={"a paper data file of --data": sorted(
                              p for p in data.iterdir() if p.is_file()) if data.is_dir() else [],
                          "the beam description --beam": args.beam,
                          "the beam model --beam-model": args.beam_model,
                          "the paper data folder --data": data},
                  folders={"--out": (args.out, _FOLDER_FILES)})
    if args.beam_model is not None:
        beam = StructuralModel.load(args.beam_model)
    else:
        from ident.fe.beam import build_model
        from ident.fe.description import load_description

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
    """Run ``piezo``; returns the exit status (:data:`EXIT_INPUT`, :data:`EXIT_INTERNAL` ...)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with blas_threads(cli_blas_threads()):  # one BLAS thread (ident.foundation.threads)
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("piezo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of stdout went away (``piezo info REC | head``): stop quietly, as a command
        # killed by SIGPIPE does; nothing staged was committed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except (PiezoError, OSError) as exc:
        if args.debug:
            raise
        print(f"piezo: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:
        if args.debug:
            raise
        print(f"piezo: internal error: {type(exc).__name__}: {_one_line(exc)} (a defect in "
              f"piezo, not in the input; run 'piezo --debug {args.command} ...' for the "
              f"traceback and report it)", file=sys.stderr)
        return EXIT_INTERNAL


def console_main() -> NoReturn:
    """The ``piezo`` command and ``python -m design``: :func:`main` on ``sys.argv``, then exit
    with its status.

    Before the interpreter shuts down, the objects still alive are moved out of the garbage
    collector's reach (:func:`gc.freeze`): the collections of the shutdown then skip the
    hundreds of thousands of objects that numpy, scipy and pandas leave, which took 0.12-0.25 s
    of every ``piezo run`` after its last output (issue 15; 0.05 s with them frozen, the
    process' end returns their memory at once). The shutdown is otherwise the usual one:
    atexit handlers run and the streams are flushed. Tests call :func:`main`, which leaves the
    collector alone.
    """
    status = main()
    gc.freeze()
    sys.exit(status)


def _one_line(exc: BaseException) -> str:
    """The exception's message on one line (an OSError without a message: its class)."""
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":
    console_main()
