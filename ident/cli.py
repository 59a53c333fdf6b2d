"""Command-line subcommands of the identification package, mounted by ``piezo``.

Each command is a function ``(args) -> int`` registered with ``set_defaults(func=...)``. Commands
raise :class:`ValueError` (or a subclass) for bad input; ``piezo`` turns that into one line on
stderr and a non-zero exit status. Outputs are written atomically, only once they are complete.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ident.foundation.errors import InputError

__all__ = ["add_commands"]


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register the ident subcommands on ``piezo``'s subparsers."""
    _add_beam_commands(subparsers)
    _add_recording_commands(subparsers)
    _add_identification_commands(subparsers)


# ---------------------------------------------------------------------------------------------
# Beam model commands (piezo beam)
# ---------------------------------------------------------------------------------------------
def _add_beam_commands(subparsers: argparse._SubParsersAction) -> None:
    """``piezo beam``."""
    from ident.fe.beam import REDUCTIONS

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
    from ident.fe.beam import build_fe, build_model, frequency_table, patch_table
    from ident.fe.description import load_description

    if args.frequencies < 1:
        raise InputError(f"--frequencies must be at least 1, got {args.frequencies}")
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
    """``piezo ingest``, ``info``, ``simulate-test``, ``frf``, ``modes``, ``export-uff``,
    ``repair``."""
    p = subparsers.add_parser(
        "ingest", help="lab files (UFF, DAQ CSV) into one MCAP recording",
        description="Stream UFF 58/58b, 55, 15/2411, 151, 164 and DAQ CSV files into a recording "
        "(docs/recording-profile.md). The originals are attached byte for byte with their "
        "SHA-256. Written atomically; bad input leaves no output.",
    )
    p.add_argument("inputs", nargs="+", metavar="FILE", help="UFF (.uff, .unv) or CSV files")
    p.add_argument("-o", "--output", required=True, metavar="REC.mcap")
    p.add_argument("--channel-map", metavar="MAP", help="channel map (.json or .csv) to use")
    p.add_argument("--fs", type=float, metavar="HZ", help="sample rate of CSV inputs")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64",
                   help="storage type of CSV samples (default: %(default)s)")
    p.add_argument("--structure", help="what was tested")
    p.add_argument("--operator", help="who tested")
    p.add_argument("--date", help="when (ISO 8601)")
    p.add_argument("--preview-rate", type=float, metavar="HZ",
                   help="add a min/max preview topic at this rate (Foxglove)")
    p.set_defaults(func=_cmd_ingest)

    p = subparsers.add_parser("info", help="summary of a recording",
                              description="Setup, channel map, time groups, FRF and mode sets "
                              "and attachments of a recording. Damage found is an error.")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("--verify", action="store_true",
                   help="check the CRC-32 of every chunk and the SHA-256 of every attachment")
    p.set_defaults(func=_cmd_info)

    p = subparsers.add_parser(
        "simulate-test", help="virtual modal test of a model, written as a recording",
        description="Excite a model (a model file, or A, B, C as CSV) the way a lab does: impact, "
        "random, burst or chirp, averages, noise at an SNR, anti-alias filter, ADC quantization. "
        "Reproducible from --seed.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--model", metavar="MODEL.npz", help="structural model file")
    src.add_argument("--abc", nargs=3, metavar=("A.csv", "B.csv", "C.csv"),
                     help="state-space matrices (np.loadtxt, comma separated)")
    p.add_argument("-o", "--output", required=True, metavar="REC.mcap")
    p.add_argument("--rate-outputs", action="store_true",
                   help="with --abc: also measure the state rates q' (state x = (q, q'))")
    p.add_argument("--force-at", nargs="+", default=(), metavar="DOF",
                   help="with --model: recovery DOFs excited by a force (hammer, shaker)")
    p.add_argument("--excitation", choices=("impact", "random", "burst", "chirp"),
                   default="burst", help="(default: %(default)s)")
    p.add_argument("--fs", type=float, default=12800.0, help="sample rate [Hz] (%(default)s)")
    p.add_argument("--frame-length", type=float, default=4.0,
                   help="frame length [s] (%(default)s)")
    p.add_argument("--averages", type=int, default=8, help="number of frames (%(default)s)")
    p.add_argument("--snr-db", type=float, help="signal-to-noise ratio [dB] (none by default)")
    p.add_argument("--adc-bits", type=int, default=24, help="ADC resolution (%(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed (%(default)s)")
    p.add_argument("--dtype", choices=("float32", "float64"), default="float64")
    p.add_argument("--uff", metavar="OUT.uff", help="also write the time data as UFF 58b")
    p.set_defaults(func=_cmd_simulate)

    p = subparsers.add_parser(
        "frf", help="H1/H2 FRFs and coherence of a recording's time data",
        description="Welch-averaged FRFs from the references to the responses of a time group, "
        "stored as topic /frf/NAME in the recording (rewritten atomically).",
    )
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("--group", help="time group (default: the only one)")
    p.add_argument("--references", nargs="+", metavar="CH", help="default: role 'reference'")
    p.add_argument("--responses", nargs="+", metavar="CH", help="default: role 'response'")
    p.add_argument("--nperseg", type=int, help="segment length [samples] (default: the frame "
                   "length of a virtual test, else required)")
    p.add_argument("--overlap", type=float, help="segment overlap fraction (default 0.5 for hann, "
                   "0 otherwise)")
    p.add_argument("--window", choices=("hann", "rectangular", "exponential"),
                   help="default: rectangular for burst/chirp tests, exponential for impact, "
                   "else hann")
    p.add_argument("--estimator", choices=("H1", "H2"), default="H1")
    p.add_argument("--exponential-end", type=float, default=0.01,
                   help="value of the exponential window at the segment end (%(default)s)")
    p.add_argument("--name", default="H1", help="FRF set name (default: %(default)s)")
    p.add_argument("--into", metavar="OUT.mcap", help="write the recording with the FRFs here "
                   "instead of updating REC.mcap")
    p.add_argument("--plot", metavar="FRF.png", help="figure of the first FRF and its coherence")
    p.set_defaults(func=_cmd_frf)

    p = subparsers.add_parser(
        "modes", help="modal parameters (LSCF/PolyMAX + LSFD or ERA) of a recording's FRFs",
        description="Stabilization sweep, automatic selection of stable physical poles, mode "
        "shapes; one row per mode in MODES.csv (f [Hz], omega [rad/s], zeta [-], ...), stored "
        "as topic /modes/NAME in the recording.",
    )
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("-o", "--output", required=True, metavar="MODES.csv")
    p.add_argument("--frf", help="FRF set (default: the only one)")
    p.add_argument("--method", choices=("lscf", "era"), default="lscf")
    p.add_argument("--fmin", type=float, metavar="HZ", help="band start")
    p.add_argument("--fmax", type=float, metavar="HZ", help="band end")
    p.add_argument("--max-order", type=int, default=60, help="highest model order (%(default)s)")
    p.add_argument("--no-refine", action="store_true", help="LSCF poles without refinement")
    p.add_argument("--name", help="mode set name (default: the method)")
    p.add_argument("--into", metavar="OUT.mcap", help="write the recording with the modes here")
    p.add_argument("--no-save", action="store_true", help="do not store the modes in a recording")
    p.add_argument("--plot", metavar="STAB.png", help="stabilization diagram figure")
    p.set_defaults(func=_cmd_modes)

    p = subparsers.add_parser("export-uff", help="time data and FRFs of a recording as UFF 58",
                              description="UFF 58b (default, bit exact) or ASCII 58 of the time "
                              "groups and FRF sets of a recording.")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("-o", "--output", required=True, metavar="OUT.uff")
    p.add_argument("--ascii", action="store_true", help="ASCII dataset 58 instead of 58b")
    p.add_argument("--group", nargs="+", help="time groups (default: all)")
    p.add_argument("--frf", nargs="+", help="FRF sets (default: all)")
    p.add_argument("--only", choices=("time", "frf"), help="export only time data or only FRFs")
    p.set_defaults(func=_cmd_export_uff)

    p = subparsers.add_parser("repair", help="recover a damaged or cut-off recording",
                              description="Copy every intact record (setup, blocks, "
                              "attachments) of a damaged recording into a new one, and say "
                              "what was lost.")
    p.add_argument("recording", metavar="REC.mcap")
    p.add_argument("-o", "--output", required=True, metavar="FIXED.mcap")
    p.set_defaults(func=_cmd_repair)


def _progress(total: int, desc: str):
    """A tqdm bar on stderr (silent when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="sample", unit_scale=True, disable=None,
                leave=False)


def _cmd_ingest(args: argparse.Namespace) -> int:
    from ident.recording.ingest import detect_format, ingest
    from ident.recording.uff import read_uff

    total = 0
    for path in args.inputs:
        if detect_format(path) == "uff":
            total += sum(g.n_samples for g in read_uff(path).groups)
    setup = {k: getattr(args, k) for k in ("structure", "operator", "date")
             if getattr(args, k) is not None}
    with _progress(total or None, "ingest") as bar:
        out = ingest(args.inputs, args.output, channel_map=args.channel_map, setup=setup,
                     fs=args.fs, dtype=args.dtype, preview_rate=args.preview_rate,
                     progress=bar.update)
    print(f"wrote {out}")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    import pandas as pd

    from ident.recording.reader import Recording

    with Recording(args.recording) as rec:
        s = rec.setup
        print(f"recording: {rec.path} (profile piezo-modal-test)")
        print(f"structure: {s.structure or '-'}; date: {s.date or '-'}; operator: "
              f"{s.operator or '-'}")
        if s.excitation:
            print(f"excitation: {s.excitation.get('excitation', s.excitation.get('type', '-'))}")
        chans = pd.DataFrame([{k: v for k, v in c.to_dict().items() if k != "attributes"}
                              for c in s.channels])
        print("channels:")
        print(chans.to_string(index=False))
        print("time groups:")
        for g in rec.groups.values():
            print(f"  {g.name}: {len(g.channels)} channels, fs {g.fs:g} Hz, {g.n_samples} "
                  f"samples ({g.duration:g} s), t0 {g.t0:g} s, {g.dtype}")
        print(f"FRF sets: {', '.join(rec.frf_names) or '-'}")
        print(f"mode sets: {', '.join(rec.mode_names) or '-'}")
        print("attachments:")
        damage = []
        for a in rec.attachments:
            line = f"  {a.name} ({a.media_type}, {a.size} bytes) sha256 {a.sha256}"
            if args.verify:
                ok = rec.attachment_sha256(a.name) == a.sha256
                line += " verified" if ok else " MISMATCH"
                if not ok:
                    damage.append(f"attachment {a.name} fails its SHA-256 check")
            print(line)
        bad = rec.verify_chunks() if args.verify else ()
        damage += [str(d) for d in bad]
        print(f"chunks: {rec.chunk_count}, " + (
            "CRC-32 not checked (--verify checks it)" if not args.verify
            else f"{len(bad)} damaged" if bad else "CRC-32 verified"))
        if damage:
            raise InputError(f"{rec.path} is damaged: {'; '.join(damage)}; 'piezo repair "
                             f"{rec.path.name} -o FIXED.mcap' recovers the rest")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from ident.fe.model import StructuralModel
    from ident.recording.uff import export_uff
    from ident.virtual_test import TestSystem, simulate_test

    if args.model:
        model = StructuralModel.load(args.model)
        system = TestSystem.from_model(model, force_at=args.force_at, source=Path(args.model).name)
    else:
        mats = []
        for path in args.abc:
            try:
                mats.append(np.loadtxt(path, delimiter=",", ndmin=2))
            except (OSError, ValueError) as exc:
                raise InputError(f"{path}: not a readable matrix ({exc})") from exc
        system = TestSystem.from_state_space(*mats, rate_outputs=args.rate_outputs,
                                             source=", ".join(Path(p).name for p in args.abc))
    test = simulate_test(system, excitation=args.excitation, fs=args.fs,
                         frame_length=args.frame_length, n_averages=args.averages,
                         snr_db=args.snr_db, adc_bits=args.adc_bits, seed=args.seed)
    test.write(args.output, dtype=args.dtype)
    print(f"wrote {args.output}: {test.data.shape[0]} samples x {test.data.shape[1]} channels "
          f"at {test.fs:g} Hz ({args.excitation}, {args.averages} averages)")
    if args.uff:
        export_uff(args.output, args.uff, binary=True)
        print(f"wrote {args.uff}")
    return 0


def _cmd_frf(args: argparse.Namespace) -> int:
    from ident.modal.frf import frf_from_recording
    from ident.recording.reader import Recording
    from ident.recording.repair import add_to_recording

    with Recording(args.recording) as rec:
        frf = frf_from_recording(
            rec, group=args.group, references=args.references, responses=args.responses,
            window=args.window, nperseg=args.nperseg, overlap=args.overlap,
            estimator=args.estimator, exponential_end=args.exponential_end, progress=True,
        )
    window = frf.window
    out = add_to_recording(args.recording, frfs={args.name: frf}, output=args.into)
    print(f"FRF set {args.name!r}: {frf.n_outputs} responses x {frf.n_inputs} references, "
          f"{frf.f.size} lines to {frf.f[-1]:g} Hz, {frf.n_averages} averages ({window}); "
          f"stored in {out}")
    if args.plot:
        from matplotlib.figure import Figure

        from ident.modal.plots import plot_coherence, plot_frf, save_figure

        fig = Figure(figsize=(7, 6), layout="constrained")
        ax1, ax2 = fig.subplots(2, 1, sharex=True)
        plot_frf(frf, ax=ax1)
        plot_coherence(frf, ax=ax2)
        save_figure(fig, args.plot)
    return 0


def _cmd_modes(args: argparse.Namespace) -> int:
    from ident.modal.extraction import era, lscf
    from ident.recording.reader import Recording
    from ident.recording.repair import add_to_recording

    with Recording(args.recording) as rec:
        frf = rec.read_frf(args.frf)
    if args.method == "lscf":
        res = lscf(frf, fmin=args.fmin, fmax=args.fmax, max_order=args.max_order,
                   refine=not args.no_refine)
    else:
        res = era(frf, fmin=args.fmin, fmax=args.fmax, max_order=args.max_order, start=1)
    if res.n_modes == 0:
        raise InputError(
            f"no stable physical poles found between {res.options['fmin']:g} and "
            f"{res.options['fmax']:g} Hz up to order {args.max_order}; raise --max-order or "
            "change the band"
        )
    res.to_csv(args.output)
    table = res.to_dataframe(shapes=False)[["mode", "f [Hz]", "omega [rad/s]", "zeta [-]",
                                            "mpc [-]"]]
    print(table.to_string(index=False, float_format=lambda v: f"{v:.6g}"))
    print(f"wrote {args.output}")
    if not args.no_save:
        out = add_to_recording(args.recording, modes={args.name or args.method: res},
                               output=args.into)
        print(f"stored as /modes/{args.name or args.method} in {out}")
    if args.plot:
        from matplotlib.figure import Figure

        from ident.modal.plots import plot_stabilization, save_figure

        fig = Figure(figsize=(8, 5), layout="constrained")
        plot_stabilization(res.stabilization, frf=frf, modes=res, ax=fig.add_subplot())
        save_figure(fig, args.plot)
    return 0


def _cmd_export_uff(args: argparse.Namespace) -> int:
    from ident.recording.reader import Recording
    from ident.recording.uff import export_uff

    with Recording(args.recording) as rec:
        groups = [] if args.only == "frf" else (args.group or list(rec.groups))
        frfs = [] if args.only == "time" else (args.frf or list(rec.frf_names))
        total = sum(rec.group(g).n_samples * len(rec.group(g).channels) for g in groups)
    with _progress(total, "export") as bar:
        export_uff(args.recording, args.output, binary=not args.ascii, groups=groups,
                   frfs=frfs, progress=bar.update)
    print(f"wrote {args.output}")
    return 0


def _cmd_repair(args: argparse.Namespace) -> int:
    from ident.recording.repair import repair_recording

    report = repair_recording(args.recording, args.output)
    state = "intact (nothing lost)" if report.complete else "damaged"
    if report.cut_off:
        state = f"cut off: {report.lost_bytes} bytes after the last complete record dropped"
    print(f"{args.recording}: {state}")
    for d in report.damage:
        print(f"  damage: {d}")
    for g, n in report.samples.items():
        lost, gaps = report.lost_samples[g], len(report.lost_blocks[g])
        line = f"  group {g}: {report.blocks[g]} blocks, {n} samples recovered; lost: "
        line += (f"{gaps} blocks, {lost} samples" if lost is not None else
                 (f"{gaps} blocks, and " if gaps else "") + "whatever followed the last block "
                 "recovered (the group's closing record is lost)")
        print(line)
    for name, (g, k) in report.segments.items():
        if name != g:
            print(f"  group {name}: {g} from sample {k} on (after lost blocks)")
    for a in report.attachments:
        print(f"  attachment {a} recovered")
    for a in report.lost_attachments:
        print(f"  attachment {a} lost")
    print(f"wrote {report.output}")
    return 0


# ---------------------------------------------------------------------------------------------
# Identification (piezo identify)
# ---------------------------------------------------------------------------------------------
def add_identification_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments shared by ``piezo identify`` and ``piezo run``: the beam and the bands."""
    p.add_argument("--beam", required=True, type=Path,
                   help="beam description (TOML), the a-priori model")
    p.add_argument("--band", nargs=2, type=float, action="append", metavar=("FMIN", "FMAX"),
                   help="extraction band in Hz; repeat for several bands (default: one band, "
                   "--fmin..--fmax)")
    p.add_argument("--fmin", type=float, default=None, help="lowest frequency, Hz")
    p.add_argument("--fmax", type=float, default=None, help="highest frequency, Hz")


def _add_identification_commands(subparsers: argparse._SubParsersAction) -> None:
    """``piezo identify``."""
    p = subparsers.add_parser(
        "identify",
        help="equation-error identification of M, C, K from a recording and a beam description",
        description="Extract modes from the recording's FRFs, update the a-priori beam model by "
        "the equation-error method and scale it to the measured actuator residues; write the "
        "identified model file and a report.",
    )
    p.add_argument("recording", type=Path, help="MCAP recording of the modal test")
    add_identification_arguments(p)
    p.add_argument("-o", "--output", required=True, type=Path, help="identified model file")
    p.add_argument("--report", type=Path, default=None,
                   help="identification report (Markdown; default: beside the model)")
    p.set_defaults(func=_cmd_identify)


def _cmd_identify(args: argparse.Namespace) -> int:
    from ident.foundation.atomic import atomic_write_bytes, atomic_write_text
    from ident.update.identification import identification_report, identify

    result = identify(args.recording, args.beam, bands=args.band, fmin=args.fmin,
                      fmax=args.fmax)
    report = identification_report(result)
    data = result.model.to_bytes()
    report_path = args.report or args.output.with_suffix(".md")
    atomic_write_bytes(args.output, data)
    atomic_write_text(report_path, report)
    print(result.tables.modes[["f measured [Hz]", "f identified [Hz]", "zeta measured [-]",
                               "zeta identified [-]", "MAC identified [-]"]].to_string())
    print(f"wrote {args.output} and {report_path}")
    return 0
