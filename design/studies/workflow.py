"""The whole workflow: recording -> modes -> identified model -> gains -> tables and figures.

:func:`run_workflow` joins :func:`ident.update.identification.identify` (steps 1-3) and
:func:`design.studies.study.design_study` (steps 4-5) and adds the paper's Table 6 beside the
regenerated one (no control and the Q(a) gain on the identified model). :func:`write_workflow`
renders every output in memory and only then writes the folder.

With ``figures=True`` (or a drawer) :func:`run_workflow` also draws the study's figures, each as
soon as its data exist and in worker processes beside the numerics
(:class:`ident.foundation.figures.FigureDrawer`), and runs the trade-off sweep in one of them
(``design_study(..., executor=drawer.executor)``) while this process designs the cases: the
time histories' and the damping figures are drawn while the sweep runs, the trade-off's as
soon as it is done, while the tables are made. ``piezo run`` does so in workers it started
before importing this module (``FigureDrawer(preload=...)``); the PNG bytes and the sweep are
those computed in the process itself (``PIEZO_FIGURE_PROCESSES=0``: the sweep first, then the
cases and the figures, in this process).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from design.analysis.tables import flatten_columns, paper_comparison, render_table, wrap_lines
from design.studies.cases import DesignFile, default_design_file, load_design_file
from design.studies.paper import load_paper_example
from design.studies.study import (
    STUDY_FIGURES,
    DesignStudy,
    design_study,
    gain_table,
    study_figures,
    study_summary,
    study_tables,
)
from ident.foundation.figures import FigureDrawer, figure_png
from ident.foundation.outputs import write_files
from ident.foundation.provenance import file_sha256, package_version
from ident.update.identification import Identification, identification_report, identify

__all__ = [
    "WorkflowResult",
    "authority_table",
    "run_workflow",
    "table6_comparison",
    "table6_paragraph",
    "workflow_summary",
    "write_workflow",
]


@dataclass(frozen=True, eq=False)
class WorkflowResult:
    """Everything :func:`run_workflow` computed.

    Attributes
    ----------
    identification : Identification
    study : DesignStudy
    table6 : pandas.DataFrame or None
        Table 6 beside the regenerated one (None when the design has no ``"Q(a)"`` case or the
        model has other than the paper's 5 modes).
    record : dict
        Provenance of the run.
    authority : pandas.DataFrame or None
        :func:`authority_table` (None when the model is not in Table 2's coordinates).
    figures : dict of str to bytes or None
        The study's figures as PNG by name, drawn during the run (``run_workflow(...,
        figures=True)``); None: :func:`write_workflow` draws them.
    """

    identification: Identification
    study: DesignStudy
    table6: pd.DataFrame | None
    record: dict
    authority: pd.DataFrame | None = None
    figures: dict[str, bytes] | None = None


def authority_table(identification: Identification) -> pd.DataFrame | None:
    """Actuator authority and sensor sensitivity of Table 2 against the identified and a-priori
    models: column norms of ``B`` (per actuator) and row norms of ``C`` (per sensor), and
    their ratios.

    Returns None when the models are not in Table 2's coordinates (other than 10 states, 2
    actuators and 2 sensors).
    """
    paper = load_paper_example()
    models = {"identified": identification.model.state_space(),
              "a-priori": identification.a_priori.state_space()}
    if any(ss.A.shape != paper.A.shape or ss.B.shape != paper.B.shape
           or ss.C.shape != paper.C.shape for ss in models.values()):
        return None
    rows = []
    for kind, norms in (("B column", lambda M: np.linalg.norm(M, axis=0)),
                        ("C row", lambda M: np.linalg.norm(M, axis=1))):
        get = (lambda ss: ss.B) if kind == "B column" else (lambda ss: ss.C)
        ref = norms(paper.B if kind == "B column" else paper.C)
        for i, value in enumerate(ref):
            row = {"matrix": f"{kind} {i + 1}", "Table 2 norm": value}
            for name, ss in models.items():
                v = norms(get(ss))[i]
                row[f"{name} norm"] = v
                row[f"Table 2 / {name} [-]"] = value / v
            rows.append(row)
    return pd.DataFrame(rows)


def table6_paragraph(result: WorkflowResult, *, short: bool = False) -> str:
    """What of Table 6 the identified model reproduces, what it cannot and why (measured), and
    what the voltage-limited cases achieve; ``short``: one line for the console."""
    table6, study, auth = result.table6, result.study, result.authority
    if table6 is None:
        return ""
    f_open = table6["no control omega [rad/s] rel. diff [-]"].abs().max()
    z_open = table6["no control zeta [-] rel. diff [-]"].abs().max()
    z_ctrl = table6["Q(a) zeta [-] rel. diff [-]"]
    b_ratio = "" if auth is None else " and ".join(
        f"{v:.0f}x" for v in auth.loc[auth["matrix"].str.startswith("B"),
                                      "Table 2 / identified [-]"])
    c_dev = None if auth is None else float(
        (auth.loc[auth["matrix"].str.startswith("C"), "Table 2 / identified [-]"] - 1).abs().max())
    b_apriori = "" if auth is None else " and ".join(
        f"{v:.0f}x" for v in auth.loc[auth["matrix"].str.startswith("B"),
                                      "Table 2 / a-priori [-]"])
    limited = [c.name for c in study.cases if c.at_voltage_limit]
    best = None
    matched = study.zeta_matched
    if limited and matched is not None:
        best = max(limited, key=lambda n: float(matched[n][0]))
    if short:
        line = (f"Table 6: no control matches (|rel. diff| <= {max(f_open, z_open):.1g}); with "
                f"Q(a) it cannot (zeta {z_ctrl.min():+.2f} to {z_ctrl.max():+.2f})")
        if b_ratio:
            line += f": Table 2's B is {b_ratio} the identified B"
        if best is not None and study.voltages is not None:
            z = study.zeta_matched[best]  # type: ignore[index]
            z_open = study.damping.iloc[0][("no control", "zeta [-]")]
            line += (f"; {best}: mode 1 zeta {z_open:.4f} -> {z[0]:.4f} at "
                     f"{np.max(study.voltages[best].rms):.3g} V rms")
        return line
    text = [
        f"**What matches, what cannot.** Without control the identified model reproduces Table "
        f"6 (frequencies within {f_open:.1e}, damping within {z_open:.1e}, relative): the beam "
        "was identified from the test. With the paper's Q(a) it cannot: the damping with "
        f"control differs by {z_ctrl.min():+.2f} to {z_ctrl.max():+.2f} (relative)."
    ]
    if b_ratio and c_dev is not None:
        text.append(
            f" The measured reason is the actuator authority: the column norms of Table 2's B "
            f"are {b_ratio} those of the identified model's B ({b_apriori} those of the "
            f"a-priori model built from Table 1's constants), while its C agrees within "
            f"{100 * c_dev:.2g} % (`authority.csv`). The same weights on so much weaker "
            "actuators, whose moment per volt is two orders of magnitude smaller, buy little "
            "damping; Table 1's k_d and the beam's mass cannot produce Table 2's B "
            "(data/recording/README.md).")
    if limited and study.voltages is not None and study.zeta_matched is not None:
        parts = []
        for name in limited:
            z = study.zeta_matched[name]
            info = study.record["cases"][name].get("voltage limit", {})
            reached = "" if info.get("reached", True) else (
                f" ({study.voltage_limit:g} V is not reached: this is the largest gain "
                f"tried, rho = {info['rho']:.3g}, where the voltage levels off)")
            parts.append(f"{name}: zeta " + ", ".join(f"{v:.3g}" for v in z) +
                         f" at {np.max(study.voltages[name].rms):.3g} V rms{reached}")
        text.append(f" **What the actuators can buy** at {study.voltage_limit:g} V rms "
                    f"({study.record['tradeoff']['excitation']}, rms over "
                    f"{study.record['duration [s]']:g} s): " + "; ".join(parts) + ".")
        if study.limits is not None:
            text.append(" What limits each mode (`limits.csv`, `tradeoff.png`): "
                        + "; ".join(_limit_text(k, row) for k, row in study.limits.iterrows())
                        + ".")
    return "".join(text)


def table6_comparison(study: DesignStudy, *, case: str = "Q(a)") -> pd.DataFrame | None:
    """The paper's Table 6 beside no control and ``case`` on the study's model."""
    if case not in study.results or len(study.damping) != 5:
        return None
    damping = study.damping[["no control", case]]
    mapping = {
        ("no control", "omega [rad/s]"): "omega_open", ("no control", "zeta [-]"): "zeta_open",
        (case, "omega [rad/s]"): "omega_Ga", (case, "zeta [-]"): "zeta_Ga",
    }
    return paper_comparison(damping, load_paper_example().table6, mapping)


def run_workflow(
    recording: str | os.PathLike[str],
    beam: str | os.PathLike[str],
    *,
    design: str | os.PathLike[str] | DesignFile | None = None,
    bands: Sequence[tuple[float, float]] | None = None,
    fmin: float | None = None,
    fmax: float | None = None,
    point: str | None = None,
    figures: bool | FigureDrawer = False,
    **identify_options: Any,
) -> WorkflowResult:
    """Identify the beam from the recording, then design every case of the design file on it.

    Parameters
    ----------
    recording : path-like
        MCAP recording of the modal test.
    beam : path-like
        Beam description (TOML), the a-priori model.
    design : path-like or DesignFile, optional, keyword-only
        Design cases (default: the paper's, ``data/design/paper_cases.toml``).
    bands, fmin, fmax : keyword-only
        Extraction bands [Hz] (see :func:`ident.update.identification.identify`).
    point : str, optional, keyword-only
        Recovery row of the time histories (see :func:`design.studies.study.design_study`).
    figures : bool or FigureDrawer, keyword-only
        Also draw the study's figures (``WorkflowResult.figures``), each as soon as its data
        exist, in worker processes beside the numerics (the module notes): True forks a
        :class:`~ident.foundation.figures.FigureDrawer` for the run; a drawer given is used
        (its workers perhaps started before the caller imported this module, as ``piezo run``
        does) and left open, the caller's to close.
    **identify_options
        Further keyword arguments of :func:`ident.update.identification.identify` (runs,
        measured DOFs, FRF estimation).
    """
    if isinstance(design, DesignFile):
        cases = design
    else:
        cases = load_design_file(design if design is not None else default_design_file())
    if isinstance(figures, FigureDrawer):
        drawer: FigureDrawer | None = figures
        owned: Any = contextlib.nullcontext()
    else:
        drawer = FigureDrawer() if figures else None
        owned = drawer if drawer is not None else contextlib.nullcontext()
    with owned:
        ident_result = identify(recording, beam, bands=bands, fmin=fmin, fmax=fmax,
                                **identify_options)

        def draw(study: DesignStudy) -> None:  # every figure whose data exist, not drawn yet
            if drawer is None:
                return
            for name in STUDY_FIGURES:
                if name not in drawer.submitted and (name != "tradeoff"
                                                     or study.tradeoff is not None):
                    drawer.submit(name, STUDY_FIGURES[name], _figure_study(study, name))

        # the trade-off sweep in a worker beside the cases: its figure, the last to be drawn,
        # then starts as soon as the cases' are handed over (issue 15)
        study = design_study(ident_result.model, cases, point=point, on_cases=draw,
                             executor=None if drawer is None else drawer.executor)
        draw(study)
        record = {
            "producer": "piezo run",
            "version": package_version(),
            "inputs": {
                "recording": {"path": Path(recording).name, "sha256": file_sha256(recording)},
                "beam": {"path": Path(beam).name, "sha256": file_sha256(beam)},
                "design": {"path": cases.source, "sha256": cases.sha256},
            },
            "bands [Hz]": [list(b) for b in bands] if bands else [[fmin, fmax]],
            "identified model": ident_result.model.provenance_dict(),
            "design": study.record,
        }
        table6, authority = table6_comparison(study), authority_table(ident_result)
        pngs = None if drawer is None else drawer.results()
    return WorkflowResult(identification=ident_result, study=study, table6=table6,
                          record=record, authority=authority, figures=pngs)


def _figure_study(study: DesignStudy, name: str) -> DesignStudy:
    """``study`` as figure ``name`` of :data:`~design.studies.study.STUDY_FIGURES` reads it,
    cheap to pickle to a worker: of the time histories only the time and the quantity the
    figure draws (``tip_velocity``: ``z``, ``actuator_inputs``: ``u``; the others none)."""
    drawn = {"tip_velocity": "z", "actuator_inputs": "u"}.get(name)
    if drawn is None:
        return replace(study, responses={})
    return replace(study, responses={
        key: replace(r, **{q: getattr(r, q)[:, :0] for q in ("x", "y", "u", "z") if q != drawn})
        for key, r in study.responses.items()})


def _report(result: WorkflowResult) -> str:
    study = result.study
    inputs = result.record["inputs"]
    lines = [
        "# Workflow report",
        "",
        f"Recording `{inputs['recording']['path']}` (SHA-256 "
        f"`{inputs['recording']['sha256'][:16]}...`), beam `{inputs['beam']['path']}`, design "
        f"`{inputs['design']['path']}`, piezo-vibration {result.record['version']}.",
        "",
    ]
    if result.table6 is not None:
        lines += [
            "## Table 6 of the paper beside the regenerated one",
            "No control and Q(a) on the identified model; `paper` columns are the printed values.",
            "",
            result.table6.to_markdown(floatfmt=".5g"),
            "",
            table6_paragraph(result),
            "",
        ]
    lines += [
        "## Frequency and damping, all cases (identified model)",
        "",
        flatten_columns(study.damping).to_markdown(floatfmt=".5g"),
        "",
        "## Gains",
        "",
        gain_table(study).to_markdown(index=False, floatfmt=".5g"),
        "",
        "Figures: `tip_velocity.png`, `actuator_inputs.png`, `damping.png`"
        + (", `tradeoff.png`" if study.tradeoff is not None else "") + ". Identification "
        "details: `identification.md`.",
        "",
    ]
    return "\n".join(lines)


def _limit_text(mode: object, row: pd.Series) -> str:
    why = row["limited by"]
    if why == "pole-zero spacing":
        return (f"mode {mode}: pole-zero spacing (the collocated loop's zero is "
                f"{100 * row['pole-zero spacing [-]']:+.2g} % from the pole: a cap of about "
                f"+{row['spacing cap [-]']:.2g} on zeta)")
    return f"mode {mode}: {why}"


def workflow_summary(result: WorkflowResult, *, width: int = 100) -> str:
    """The console summary of ``piezo run``: modes found, identified against measured, the
    Table 6 line and the first cases' damping, in at most ``width`` columns."""
    ident_result = result.identification
    modes = ident_result.tables.modes
    cols = {"f measured [Hz]": "f meas. [Hz]", "f identified [Hz]": "f ident. [Hz]",
            "zeta measured [-]": "zeta meas.", "zeta identified [-]": "zeta ident.",
            "MAC identified [-]": "MAC ident."}
    table = modes[[c for c in cols if c in modes.columns]].rename(columns=cols)
    f_rel = (modes["f identified [Hz]"] / modes["f measured [Hz]"] - 1).abs().max()
    z_rel = (modes["zeta identified [-]"] / modes["zeta measured [-]"] - 1).abs().max()
    lines = [
        f"identification: {len(modes)} modes found; identified against measured: f within "
        f"{f_rel:.1e}, zeta within {z_rel:.1e} (relative); identification.md, modes.csv",
        "",
        table.to_string(float_format="{:.5g}".format),
        "",
    ]
    para = table6_paragraph(result, short=True)
    if para:
        lines += [para, ""]
    lines.append(study_summary(result.study))
    return "\n".join(wrap_lines(line, width) for line in lines)


def write_workflow(result: WorkflowResult, out: str | os.PathLike[str]) -> list[Path]:
    """Write the identified model, reports, tables, figures and ``run.json`` into ``out``."""
    ident_result, study = result.identification, result.study
    files: dict[str, bytes] = {"identified_model.npz": ident_result.model.to_bytes()}
    files["identification.md"] = identification_report(ident_result).encode()
    modes_csv, _ = render_table(ident_result.tables.modes)
    files["modes.csv"] = modes_csv.encode()
    tables = [(stem, table) for stem, table, _ in study_tables(study)]
    if result.authority is not None:
        tables.append(("authority", result.authority))
    for stem, table in tables:
        csv_text, md_text = render_table(table)
        files[f"{stem}.csv"] = csv_text.encode()
        files[f"{stem}.md"] = md_text.encode()
    if result.table6 is not None:
        csv_text, md_text = render_table(result.table6, title="Table 6 beside the regenerated")
        files["table6.csv"] = csv_text.encode()
        files["table6.md"] = md_text.encode()
    pngs = result.figures if result.figures is not None else {
        name: figure_png(fig) for name, fig in study_figures(study).items()}
    for name, png in pngs.items():
        files[f"{name}.png"] = png
    files["report.md"] = _report(result).encode()
    files["run.json"] = (json.dumps(result.record, indent=2, sort_keys=True) + "\n").encode()
    return write_files(out, files, stale=("table6.csv", "table6.md", "authority.csv",
                                          "authority.md", "tradeoff.csv", "tradeoff.md",
                                          "limits.csv", "limits.md", "tradeoff.png"))
