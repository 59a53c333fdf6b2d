"""Figures of a modal test: stabilization diagram, FRF magnitude and phase, coherence.

Every function takes ``ax=None`` (a new figure is made) and returns what it drew.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ident.foundation.errors import InputError
from ident.foundation.figures import axes, plain_log_labels
from ident.modal.extraction import STATUS_LABELS, StabilizationDiagram
from ident.recording.datasets import FRFData, ModalResult

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.collections import PathCollection
    from matplotlib.lines import Line2D

    from ident.modal.automatic import ModalExtraction

__all__ = ["plot_candidates", "plot_coherence", "plot_frf", "plot_stabilization"]

_STYLE = {
    "o": {"marker": ".", "color": "0.7", "label": "new"},
    "f": {"marker": "x", "color": "tab:blue", "label": "stable frequency"},
    "fd": {"marker": "+", "color": "tab:green", "label": "stable frequency, damping"},
    "fv": {"marker": "^", "color": "tab:orange", "label": "stable frequency, vector"},
    "s": {"marker": "o", "color": "tab:red", "label": "stable"},
}


def _labels(frf: FRFData) -> tuple[tuple[str, ...], ...]:
    """Outputs, inputs and their units of an FRF set (FRFData fills them in on construction)."""
    labels = (frf.outputs, frf.inputs, frf.output_units, frf.input_units)
    if any(v is None for v in labels):
        raise TypeError("frf has no labels or units: not an FRFData as constructed")
    return tuple(v for v in labels if v is not None)


def plot_stabilization(
    diagram: StabilizationDiagram,
    *,
    frf: FRFData | None = None,
    modes: ModalResult | None = None,
    ax: Axes | None = None,
) -> dict[str, object]:
    """Stabilization diagram: poles by model order and frequency, classed by stability.

    Parameters
    ----------
    diagram : StabilizationDiagram
    frf : FRFData, optional, keyword-only
        Adds the sum of ``|H|`` over all FRFs (log scale, right axis) as a mode indicator.
    modes : ModalResult, optional, keyword-only
        Marks the selected modes with vertical lines.
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    dict
        ``"poles"``: the scatter of each stability class (``PathCollection``), ``"frf"``: the
        mode-indicator line or None, ``"modes"``: the mode lines.
    """
    ax = axes(ax, figsize=(7.0, 4.0))
    drawn: dict[str, PathCollection] = {}
    for code, name in enumerate(STATUS_LABELS):
        f, n = [], []
        for order, lam, st in zip(diagram.orders, diagram.lam, diagram.status, strict=True):
            sel = st == code
            f.extend(np.abs(lam[sel]) / (2 * np.pi))
            n.extend([order] * int(sel.sum()))
        style = _STYLE[name]
        drawn[name] = ax.scatter(f, n, s=14, marker=style["marker"], color=style["color"],
                                 label=style["label"], linewidths=0.8)
    ax.set_xlim(diagram.fmin, diagram.fmax)
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel(f"model order ({diagram.method})")
    # above the axes, off the poles (the right side holds the twin axis of the FRF)
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.01), ncols=len(drawn), fontsize="small",
              frameon=False, borderaxespad=0.0)
    line = None
    if frf is not None:
        twin = ax.twinx()
        keep = (frf.f >= diagram.fmin) & (frf.f <= diagram.fmax)
        (line,) = twin.semilogy(frf.f[keep], np.abs(frf.H[keep]).sum(axis=(1, 2)), color="0.3",
                                linewidth=0.8)
        plain_log_labels(twin)
        twin.set_ylabel("sum of |H|")
    mode_lines: list[Line2D] = []
    if modes is not None:
        for f in modes.f:
            mode_lines.append(ax.axvline(f, color="k", linestyle="--", linewidth=0.6))
    return {"poles": drawn, "frf": line, "modes": mode_lines}


def plot_candidates(
    extraction: ModalExtraction,
    *,
    frf: FRFData | None = None,
    ax: Axes | None = None,
) -> dict[str, object]:
    """The stabilization diagrams of an automatic extraction with its selected and rejected
    candidates drawn apart.

    Every sub-band's diagram is drawn on one axis (:func:`plot_stabilization`); the selected
    modes are black dashed lines, the rejected candidates grey dotted lines with a grey cross
    at the top of the axis (their reasons are in ``extraction.candidates``).

    Returns
    -------
    dict
        ``"diagrams"``: what each :func:`plot_stabilization` drew, ``"selected"`` and
        ``"rejected"``: the candidate lines, ``"frf"``: the mode-indicator line (sum of
        ``|H|`` over the FRFs, right axis) or None.
    """
    ax = axes(ax, figsize=(8.0, 5.0))
    drawn = []
    for diagram in extraction.diagrams:
        drawn.append(plot_stabilization(diagram, ax=ax))
        legend = ax.get_legend()
        if legend is not None:
            legend.remove()
    c = extraction.candidates
    sel = [ax.axvline(f, color="k", linestyle="--", linewidth=0.8)
           for f in c.loc[c["selected"], "f [Hz]"]]
    rej = [ax.axvline(f, color="0.6", linestyle=":", linewidth=0.8)
           for f in c.loc[~c["selected"], "f [Hz]"]]
    top = max((max(d.orders) for d in extraction.diagrams), default=1)
    ax.scatter(c.loc[~c["selected"], "f [Hz]"], [top * 1.04] * int((~c["selected"]).sum()),
               marker="x", color="0.5", s=18, label="rejected candidate", clip_on=False)
    lo = min(b[0] for b in extraction.bands) if extraction.bands else 0.0
    hi = max(b[1] for b in extraction.bands) if extraction.bands else 1.0
    ax.set_xlim(lo, hi)
    if hi / max(lo, 1e-12) > 20:
        ax.set_xscale("log")
        plain_log_labels(ax)
    unique: dict[str, Artist] = {}
    for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
        unique.setdefault(label, handle)  # one entry per class over the sub-bands
    # above the axes, off the poles, as plot_stabilization's (the rejected crosses sit on the
    # axis' top edge: the legend leaves them room)
    ax.legend(list(unique.values()), list(unique), loc="lower left", bbox_to_anchor=(0.0, 1.04),
              ncols=3, fontsize="small", frameon=False, borderaxespad=0.0)
    line = None
    if frf is not None:
        twin = ax.twinx()
        keep = (frf.f >= lo) & (frf.f <= hi)
        (line,) = twin.semilogy(frf.f[keep], np.abs(frf.H[keep]).sum(axis=(1, 2)), color="0.3",
                                linewidth=0.8)
        plain_log_labels(twin)
        twin.set_ylabel("sum of |H|")
    return {"diagrams": drawn, "selected": sel, "rejected": rej, "frf": line}


def plot_frf(
    frf: FRFData,
    *,
    output: int = 0,
    input: int = 0,
    modes: ModalResult | None = None,
    ax: Axes | None = None,
    phase_ax: Axes | None = None,
) -> list[Line2D]:
    """Magnitude (and, with ``phase_ax``, phase) of one FRF; optionally the modal synthesis.

    Parameters
    ----------
    frf : FRFData
    output, input : int, keyword-only
        Response and reference index.
    modes : ModalResult, optional, keyword-only
        Overlays ``sum_r R_r / (j w - lam_r) + conj`` of the modes (needs participation factors).
    ax, phase_ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
    """
    if not (0 <= output < frf.n_outputs and 0 <= input < frf.n_inputs):
        raise InputError(
            f"output must be in [0, {frf.n_outputs}) and input in [0, {frf.n_inputs}), got "
            f"{output}, {input}"
        )
    outputs, inputs, out_units, in_units = _labels(frf)
    ax = axes(ax, figsize=(7.0, 4.0))
    h = frf.H[:, output, input]
    name = f"{outputs[output]} / {inputs[input]}"
    lines = ax.semilogy(frf.f, np.abs(h), label=name, linewidth=0.9)
    if modes is not None:
        if modes.L is None or modes.phi.shape[0] != frf.n_outputs:
            raise InputError("the modes need participation factors at the FRF's DOFs to overlay")
        jw = 1j * 2 * np.pi * frf.f[:, None]
        lam = modes.lam[None, :] - frf.window_decay
        R = modes.phi[output] * modes.L[:, input]
        synth = (R / (jw - lam) + R.conj() / (jw - lam.conj())).sum(axis=1)
        lines += ax.semilogy(frf.f, np.abs(synth), "--", label="modal synthesis", linewidth=0.9)
    plain_log_labels(ax)
    ax.set_xlabel("frequency f [Hz]")
    unit = f"{out_units[output]}/{in_units[input]}".strip("/")
    ax.set_ylabel(f"|H| [{unit}]" if unit else "|H|")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    if phase_ax is not None:
        lines += phase_ax.plot(frf.f, np.degrees(np.angle(h)), linewidth=0.9)
        phase_ax.set_xlabel("frequency f [Hz]")
        phase_ax.set_ylabel("phase [deg]")
        phase_ax.grid(True, alpha=0.3)
    return lines


def plot_coherence(frf: FRFData, *, output: int = 0, ax: Axes | None = None) -> Line2D:
    """Multiple coherence of one response."""
    if frf.coherence is None:
        raise InputError("this FRF set has no coherence")
    if not 0 <= output < frf.n_outputs:
        raise InputError(f"output must be in [0, {frf.n_outputs}), got {output}")
    outputs = _labels(frf)[0]
    ax = axes(ax, figsize=(7.0, 4.0))
    (line,) = ax.plot(frf.f, frf.coherence[:, output], linewidth=0.9, label=outputs[output])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("coherence [-]")
    ax.grid(True, alpha=0.3)
    return line
