"""A design study: every case of a design file on one structural model.

The model (identified, or a-priori) gives ``A, B, C`` (Eqs. 50-52); each case gives a gain by
:func:`design.solvers.output_feedback.optimal_output_feedback`. The study holds the gains, the
damping
table (Tables 6-7 layout), time histories from a pluck (tip velocity through the model's recovery
matrix, and the actuator inputs ``u = -G y``) and their figures. :func:`write_study` writes them.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from design.analysis.damping import lqg_damping_table
from design.analysis.mode_matching import match_modes
from design.analysis.plots import plot_damping, plot_response, plot_tradeoff
from design.analysis.residual import model_residual, with_residual
from design.analysis.simulation import (
    TimeResponse,
    initial_response,
    pluck_state,
    response_point,
)
from design.analysis.tables import render_table, wrap_lines
from design.analysis.tradeoff import (
    ActuatorVoltage,
    TradeOff,
    actuator_voltage,
    limits_table,
    tradeoff,
    tradeoff_table,
    weight_for_voltage,
)
from design.solvers.output_feedback import OutputFeedbackResult, optimal_output_feedback
from design.studies.cases import DesignFile, ResolvedCase, resolve_case
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.figures import figure_png, new_figure
from ident.foundation.outputs import write_files
from ident.foundation.provenance import package_version

if TYPE_CHECKING:
    from concurrent.futures import Executor

    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "STUDY_FIGURES",
    "DesignStudy",
    "actuator_inputs_figure",
    "band_warnings",
    "case_table",
    "damping_figure",
    "design_study",
    "gain_table",
    "study_figures",
    "study_summary",
    "study_tables",
    "tip_velocity_figure",
    "tradeoff_figure",
    "write_study",
]


@dataclass(frozen=True, eq=False)
class DesignStudy:
    """Results of :func:`design_study`.

    Attributes
    ----------
    cases : tuple of ResolvedCase
    results : dict of str to OutputFeedbackResult
        By case name.
    damping : pandas.DataFrame
        No control and every case (MultiIndex columns ``(case, quantity)``).
    responses : dict of str to TimeResponse
        ``"no control"`` and every case, from the same pluck.
    record : dict
        Provenance: version, model provenance, design file SHA-256, settings.
    point : str
        Recovery row the pluck deflects and the tip-velocity figure shows.
    voltages : dict of str to ActuatorVoltage
        Every case's actuator voltages under the trade-off's excitation (the pluck unless the
        design file's ``[tradeoff]`` says ``"X0"``) over the record.
    tradeoff : TradeOff or None
        Damping against voltage along ``R = rho R`` of the ``[tradeoff]`` case (None without
        a ``[tradeoff]`` table).
    limits : pandas.DataFrame or None
        :func:`design.analysis.tradeoff.limits_table` at the voltage limit.
    voltage_limit : float or None
        The ``[tradeoff]`` voltage limit, V rms.
    zeta_matched : dict of str to ndarray
        Each case's damping ratio of every open-loop mode, matched by eigenvector
        (:func:`design.analysis.mode_matching.match_modes`), as the trade-off lists them.
    """

    cases: tuple[ResolvedCase, ...]
    results: dict[str, OutputFeedbackResult]
    damping: pd.DataFrame
    responses: dict[str, TimeResponse]
    record: dict
    point: str = "tip"
    voltages: dict[str, ActuatorVoltage] | None = None
    tradeoff: TradeOff | None = None
    limits: pd.DataFrame | None = None
    voltage_limit: float | None = None
    zeta_matched: dict[str, np.ndarray] | None = None


def design_study(
    model: StructuralModel,
    design: DesignFile,
    *,
    point: str | None = None,
    dt: float | None = None,
    use_residual: bool = True,
    on_cases: Callable[[DesignStudy], None] | None = None,
    executor: Executor | None = None,
) -> DesignStudy:
    """Design a gain for every case of ``design`` on ``model`` and analyse the closed loops.

    Parameters
    ----------
    model : StructuralModel
    design : DesignFile
    point : str, optional, keyword-only
        Recovery row whose velocity is plotted and which the pluck deflects (default: the
        design file's ``point``, else :func:`design.analysis.simulation.response_point`, the
        translation a static force deflects most).
    dt : float, optional, keyword-only
        Sample interval of the time histories (default: 20 samples per period of the fastest
        closed-loop mode).
    use_residual : bool, keyword-only
        Where ``piezo identify`` measured the residual of the modes above the model's band,
        evaluate the closed loops (the static gains' damping in the tables and the trade-off,
        the time histories) on the model with them put back as pseudo-modes
        (:mod:`design.analysis.residual`: a strong collocated gain feels them); the gains, the
        voltages and the LQG stay on the model's own modes, the design model (a design on the
        pseudo-modes would trust their lumped phase, which the real modes above the band do
        not have: on the lab example such a full gain destabilizes the truth). False:
        everything on the model's modes.
    on_cases : callable, optional, keyword-only
        Called with the study as it stands before the trade-off sweep (the cases, damping,
        time histories and voltages; ``tradeoff`` and ``limits`` None, ``record`` without
        ``"tradeoff"``), e.g. to draw the figures that need only those while the sweep runs.
    executor : concurrent.futures.Executor, optional, keyword-only
        Where the trade-off sweep runs: submitted before the cases are designed, it runs
        beside them (and beside ``on_cases``); e.g. the workers of
        :attr:`ident.foundation.figures.FigureDrawer.executor`, as ``piezo run`` does, or a
        :class:`~concurrent.futures.ProcessPoolExecutor`. The sweep is the same either way
        (given the same BLAS); default: here, after the cases.

    Raises
    ------
    ValueError
        A case does not fit the model, a design does not converge, or the point is not a
        recovery row of the model or does not move.
    """
    plant = model.state_space()
    A, B, C = plant.A, plant.B, plant.C
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    n_modes = n // 2
    point = response_point(model, point if point is not None else design.point)
    x0 = pluck_state(model, tip_label=point, deflection=design.tip_deflection)
    cases = tuple(resolve_case(c, n, m, r, source=design.source) for c in design.cases)
    spec = design.tradeoff
    excitation = np.outer(x0, x0)
    if spec is not None and spec.excitation == "X0":
        excitation = next(c for c in cases if c.name == spec.case).X0
    # the evaluation plant: the modes above the band put back, as identify measured them
    # (design.analysis.residual); the gains are designed on the model's own modes
    residual = model_residual(model) if use_residual else None
    Ae, Be, Ce = (A, B, C) if residual is None else with_residual(A, B, C, residual)
    pad = _padding(Ae.shape[0] - n)
    unscaled = {c.name: c for c in cases}
    evaluation = None if residual is None else (Ae, Be, Ce)
    sweep = None
    if spec is not None:
        base = unscaled[spec.case]
        sweep = functools.partial(tradeoff, A, B, C, base.Q, base.R, base.X0,
                                  excitation=excitation, duration=design.duration,
                                  evaluation=evaluation)
    swept = None if sweep is None or executor is None else executor.submit(sweep)
    results: dict[str, OutputFeedbackResult] = {}
    limited: dict[str, dict] = {}
    resolved = []
    for case in cases:
        if case.at_voltage_limit and spec is not None:
            vd = weight_for_voltage(
                A, B, C, case.Q, case.R, case.X0, excitation=excitation,
                duration=design.duration, limit=spec.voltage_limit,
                structure="diagonal" if not case.structure.all() else "full",
            )
            res = vd.result
            case = replace(case, R=vd.rho * case.R)
            limited[case.name] = {"rho": vd.rho, "reached": vd.reached,
                                  "u rms [V]": vd.voltage.rms.tolist()}
        else:
            res = optimal_output_feedback(
                A, B, C, case.Q, case.R, case.X0, method=case.method, penalty=case.penalty,
                structure=case.structure,
            )
        if not res.converged:
            raise InputError(f"case {case.name!r} did not converge: {res.message}")
        results[case.name] = res
        resolved.append(case)
    cases = tuple(resolved)
    # modes matched by eigenvector: a case at high gain makes pairs overdamped, and matching by
    # rank in frequency (the paper's tables) would then shift every mode above them
    damping = lqg_damping_table(Ae, Be, Ce, {name: res.G for name, res in results.items()})
    damping = damping.iloc[:n_modes]  # the pseudo-modes, above every mode, are not reported
    recovery_labels = model.recovery_labels or ()  # a tuple once the model is constructed
    Z = pad(model.recovery_outputs(quantity="velocity")[[recovery_labels.index(point)]])
    if dt is None:
        dt = min(_step(Ae - Be @ res.G @ Ce) for res in results.values())
        dt = min(dt, _step(Ae))
    gains = {"no control": None, **{name: res.G for name, res in results.items()}}
    responses = {
        name: initial_response(Ae, Be, Ce, G, pad(x0), duration=design.duration, dt=dt, Z=Z,
                               z_labels=(f"{point} velocity [m/s]",))
        for name, G in gains.items()
    }
    voltages = {name: actuator_voltage(A - B @ res.G @ C, -res.G @ C, excitation,
                                       duration=design.duration)
                for name, res in results.items()}
    zeta_matched = {name: match_modes(Ae, Ae - Be @ res.G @ Ce).zeta[:n_modes]
                    for name, res in results.items()}
    record = {
        "producer": "piezo design",
        "version": package_version(),
        "model": model.provenance_dict(),
        "design file": {"name": design.source, "sha256": design.sha256},
        "duration [s]": design.duration,
        "dt [s]": dt,
        "initial state": f"pluck: static {design.tip_deflection:g} m {point} deflection, "
                         "from rest",
        "point": point,
        "out-of-band residual": (
            None if residual is None else
            {"D1 [V s/V]": residual.D1.tolist(), "pseudo-modes": residual.n_pseudo,
             "at [Hz]": residual.omega / (2 * np.pi), "zeta [-]": residual.zeta,
             "note": "gains, voltages and the LQG on the model's modes (the design model); "
                     "the static gains' closed-loop damping (tables, trade-off) and the time "
                     "histories on them with pseudo-modes for the modes above the band (the "
                     "evaluation plant)"}),
        "cases": {
            name: {"J": res.J, "converged": res.converged, "iterations": res.iterations,
                   "lyapunov_solves": res.lyapunov_solves, "G [V/V]": res.G.tolist(),
                   "u rms [V]": voltages[name].rms.tolist(),
                   "u peak [V]": voltages[name].peak.tolist(),
                   **({"voltage limit": limited[name]} if name in limited else {}),
                   **({"note": c.note} if c.note else {})}
            for (name, res), c in zip(results.items(), cases, strict=True)
        },
    }
    study = DesignStudy(cases=cases, results=results, damping=damping, responses=responses,
                        record=record, point=point, voltages=voltages,
                        voltage_limit=None if spec is None else spec.voltage_limit,
                        zeta_matched=zeta_matched)
    if on_cases is not None:
        on_cases(study)
    if spec is None or sweep is None:  # no [tradeoff] (the two are None together)
        return study
    trade = sweep() if swept is None else swept.result()
    record = {**record, "tradeoff": {
        "case": spec.case, "voltage limit [V rms]": spec.voltage_limit,
        "excitation": spec.excitation if spec.excitation == "X0" else
        f"pluck ({design.tip_deflection:g} m at {point})", "record [s]": design.duration}}
    return replace(study, record=record, tradeoff=trade,
                   limits=limits_table(trade, limit=spec.voltage_limit))


def _padding(k: int):
    """Zero-pad a state vector, or the columns of an output matrix, by ``k`` pseudo-states
    (they start at rest and no recovery row reads them)."""
    def pad(x: np.ndarray) -> np.ndarray:
        if k == 0:
            return x
        if x.ndim == 1:
            return np.concatenate([x, np.zeros(k)])
        return np.hstack([x, np.zeros((x.shape[0], k))])
    return pad


def _step(Ac: np.ndarray) -> float:
    """20 samples per period of the fastest oscillating mode of ``Ac`` (zeta below 1/sqrt 2).

    The histories are propagated exactly (the matrix exponential) at any step; the step only
    sets what they resolve. A pole that only decays does not oscillate: on the shipped beam
    the voltage-limited cases make one of 6.8e4 Hz, a transient of 2 us, which at 20 samples
    per "period" made 368,549 samples a history where 24,000 resolve every oscillation."""
    lam = np.linalg.eigvals(Ac)
    waves = lam[np.abs(lam.imag) > np.abs(lam.real)]
    fastest = float(np.max(np.abs(waves if waves.size else lam)))
    return 2 * np.pi / (20 * fastest)


def gain_table(study: DesignStudy) -> pd.DataFrame:
    """One row per gain element: case, element, G, and the case's J and convergence."""
    rows = []
    for name, res in study.results.items():
        for (i, j), g in np.ndenumerate(res.G):
            rows.append({
                "case": name, "element": f"g{i + 1}{j + 1}", "G [V/V]": g, "J [-]": res.J,
                "iterations": res.iterations, "lyapunov solves": res.lyapunov_solves,
            })
    return pd.DataFrame(rows)


def case_table(study: DesignStudy) -> pd.DataFrame:
    """One row per case: its note, the weight factor of a voltage-limited case, voltages, J.

    Voltages are the largest actuator's under the study's excitation (``study.record``).
    """
    rows = []
    for case in study.cases:
        res, volt = study.results[case.name], (study.voltages or {}).get(case.name)
        info = study.record["cases"][case.name].get("voltage limit")
        rows.append({
            "case": case.name,
            "note": case.note or ("R scaled to the voltage limit" if info else ""),
            "R factor rho [-]": info["rho"] if info else np.nan,
            "limit reached": (bool(info["reached"]) if info else None),
            "u rms max [V]": float(np.max(volt.rms)) if volt is not None else np.nan,
            "u peak max [V]": float(np.max(volt.peak)) if volt is not None else np.nan,
            "J [-]": res.J,
        })
    return pd.DataFrame(rows)


def study_figures(study: DesignStudy) -> dict[str, Figure]:
    """Response-point velocity of each case against no control, actuator inputs, damping bars
    and (with a trade-off) damping against voltage per mode: :data:`STUDY_FIGURES` of the
    study, by name."""
    return {name: make(study) for name, make in STUDY_FIGURES.items()
            if name != "tradeoff" or study.tradeoff is not None}


def tip_velocity_figure(study: DesignStudy) -> Figure:
    """The response point's velocity of each case (a panel each) over no control's."""
    names = [n for n in study.responses if n != "no control"]
    open_loop = study.responses["no control"]
    rms_open = float(np.sqrt(np.mean(open_loop.z[:, 0] ** 2)))
    fig = new_figure((7.5, 1.7 * len(names) + 0.8))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for k, (ax, name) in enumerate(zip(axes, names, strict=True)):
        # no control as a wide light band under the case's thin line: both stay visible
        plot_response(open_loop, quantity="z", ax=ax, color="0.75", lw=2.2, label="no control",
                      ylabel="")
        resp = study.responses[name]
        plot_response(resp, quantity="z", ax=ax, lw=0.7, color=f"C{k % 10}", label=name,
                      ylabel="")
        ratio = float(np.sqrt(np.mean(resp.z[:, 0] ** 2))) / rms_open if rms_open > 0 else 1.0
        ax.text(1.01, 0.05, f"rms / no control\n{ratio:.3g}", transform=ax.transAxes,
                fontsize=7, va="bottom")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    fig.supylabel(open_loop.z_labels[0], fontsize=9)
    return fig


def actuator_inputs_figure(study: DesignStudy) -> Figure:
    """The actuator inputs ``u = -G y`` of each case (a panel each)."""
    names = [n for n in study.responses if n != "no control"]
    fig = new_figure((7.5, 1.7 * len(names) + 0.8))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=True):
        resp = study.responses[name]
        for k in range(resp.u.shape[1]):
            plot_response(resp, quantity="u", channel=k, ax=ax, lw=0.8 if k == 0 else 0.6,
                          ls="-" if k == 0 else "--", label=f"actuator {k + 1}",
                          ylabel="")
        ax.set_title(name, fontsize=8, loc="left")
        if ax is axes[0]:  # the same two entries in every panel: one legend, at the top
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    fig.supylabel("actuator input u [V]", fontsize=9)
    return fig


def damping_figure(study: DesignStudy) -> Figure:
    """The damping ratio of each mode, a bar per case (:func:`plot_damping`)."""
    fig = new_figure((8.0, 3.6))
    plot_damping(study.damping, ax=fig.add_subplot())
    return fig


def tradeoff_figure(study: DesignStudy) -> Figure:
    """One panel per mode: damping against the largest actuator's rms voltage, cases marked."""
    trade = study.tradeoff
    if trade is None:
        raise InputError("the study has no trade-off (the design file has no [tradeoff])")
    p = trade.zeta.shape[2]
    cols = 2
    rows = (p + 1) // cols
    fig = new_figure((8.0, 2.4 * rows + 0.6))
    grid = fig.subplots(rows, cols, squeeze=False)
    for k in range(p, rows * cols):
        grid.flat[k].set_axis_off()
    limit = study.voltage_limit or 120.0
    for j in range(p):
        ax = grid.flat[j]
        marks = {name: (float(np.max(v.rms)), float(study.zeta_matched[name][j]))
                 for name, v in (study.voltages or {}).items() if study.zeta_matched}
        plot_tradeoff(trade, mode=j + 1, band=(100.0, max(120.0, limit)), marks=marks, ax=ax)
        if j % cols:
            ax.set_ylabel("")
    handles, labels = grid.flat[0].get_legend_handles_labels()
    where: Axes | None = grid.flat[p] if p < rows * cols else None  # type: ignore[assignment]
    if where is not None:
        where.legend(handles, labels, loc="center", fontsize=7, frameon=False)
    else:
        fig.legend(handles, labels, loc="outside lower center", ncols=4, fontsize=7)
    fig.suptitle(f"damping against actuator voltage ({study.record['tradeoff']['excitation']}, "
                 f"rms over {trade.duration:g} s)", fontsize=9)
    return fig


# The figures of a study, by name (file stem), in the order written; each is drawn from the
# study alone, so that one may be drawn as soon as its data exist (``tradeoff`` needs the
# study's trade-off, the others only the cases and their time histories)
STUDY_FIGURES: dict[str, Callable[[DesignStudy], Figure]] = {
    "tip_velocity": tip_velocity_figure,
    "actuator_inputs": actuator_inputs_figure,
    "damping": damping_figure,
    "tradeoff": tradeoff_figure,
}


def study_summary(study: DesignStudy, *, cases: int = 3, modes: int = 6,
                  width: int = 100) -> str:
    """The console summary of a study: the damping of the first ``cases`` cases (rows) for the
    first ``modes`` modes, each case's largest rms voltage, in at most ``width`` columns; the full
    tables are in the files."""
    names = ["no control", *[c.name for c in study.cases[:cases]]]
    n_modes = len(study.damping)
    k = min(modes, n_modes)
    rows = {}
    for name in names:
        zeta = (study.damping[(name, "zeta [-]")].to_numpy() if name == "no control"
                or study.zeta_matched is None else study.zeta_matched[name])
        row = {f"zeta {j + 1}": zeta[j] for j in range(k)}
        volt = (study.voltages or {}).get(name)
        row["u rms [V]"] = float(np.max(volt.rms)) if volt is not None else 0.0
        rows[name[:24]] = row
    table = pd.DataFrame.from_dict(rows, orient="index")
    more = "" if k == n_modes else f" (first {k} of {n_modes} modes)"
    rest = len(study.cases) - min(cases, len(study.cases))
    head = (f"damping of the first {min(cases, len(study.cases))} cases{more}; "
            f"{'+' + str(rest) + ' more cases ' if rest else ''}in damping.csv, cases.csv"
            + (", limits.csv" if study.limits is not None else ""))
    lines = [head, table.to_string(float_format="{:.4g}".format)]
    if study.limits is not None:
        lines.append("limited by: " + "; ".join(
            f"mode {j}: {v}" for j, v in study.limits["limited by"].items()))
    return "\n".join(wrap_lines(line, width) for line in lines)


def study_tables(study: DesignStudy) -> list[tuple[str, pd.DataFrame, str]]:
    """``(file stem, table, title)`` of every table a study writes."""
    tables = [
        ("gains", gain_table(study), "Optimal output-feedback gains"),
        ("damping", study.damping, "Frequency and damping without and with control"),
        ("cases", case_table(study), f"Design cases and their actuator voltages "
         f"({study.record.get('tradeoff', {}).get('excitation', 'pluck')}, rms over the "
         f"{study.record['duration [s]']:g} s record)"),
    ]
    if study.tradeoff is not None and study.limits is not None:
        tables += [
            ("tradeoff", tradeoff_table(study.tradeoff),
             "Damping against actuator voltage along R = rho R"),
            ("limits", study.limits.reset_index(),
             f"What limits each mode (voltage limit {study.voltage_limit:g} V rms)"),
        ]
    return tables


def write_study(study: DesignStudy, out: str | os.PathLike[str]) -> list[Path]:
    """Write ``gains``, ``damping``, ``cases`` (and with a trade-off ``tradeoff``, ``limits``),
    as CSV + Markdown, the figures and ``design.json``.

    Everything is rendered in memory first, then the files are written together (all or none).
    """
    files: dict[str, bytes] = {}
    for stem, table, title in study_tables(study):
        csv_text, md_text = render_table(table, title=title)
        files[f"{stem}.csv"] = csv_text.encode()
        files[f"{stem}.md"] = md_text.encode()
    for name, fig in study_figures(study).items():
        files[f"{name}.png"] = figure_png(fig)
    files["design.json"] = (json.dumps(study.record, indent=2, sort_keys=True) + "\n").encode()
    return write_files(out, files)


def band_warnings(study: DesignStudy, model: StructuralModel) -> tuple[str, ...]:
    """Closed loops that move a mode outside the band in which an identified model is trusted.

    Parameters
    ----------
    study : DesignStudy
        The gains designed on ``model`` (its ``damping`` table).
    model : StructuralModel
        An identified model (``piezo identify``): its provenance's ``"trusted band [Hz]"``, the
        band of the modes the test measured. Other models (no such entry) give no warnings.

    Returns
    -------
    tuple of str
        One sentence per case that moves a mode out of the band (modes numbered from 1),
        naming the mode, its closed-loop frequency [Hz] and the band.
    """
    band = (model.provenance or {}).get("trusted band [Hz]")
    if not band:
        return ()
    lo, hi = (float(v) for v in band)
    out = []
    for case in study.results:
        f = np.asarray(study.damping[(case, "omega [rad/s]")], dtype=float) / (2 * np.pi)
        moved = [(int(mode), float(v)) for mode, v in zip(study.damping.index, f, strict=True)
                 if not lo <= v <= hi]
        if moved:
            where = ", ".join(f"mode {m} to {v:.4g} Hz" for m, v in moved)
            out.append(f"case {case}: the closed loop moves {where}, outside {lo:g}-{hi:g} Hz, "
                       "the band in which the identified model is trustworthy (the test did "
                       "not measure it there): the prediction there is an extrapolation")
    return tuple(out)

