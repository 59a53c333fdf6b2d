"""Figures: time histories (Figs. 5-8) and damping with and without control.

Every function takes ``ax=None`` (a new figure is made) and returns what it drew.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from design.analysis.simulation import TimeResponse
from ident.foundation.errors import InputError
from ident.foundation.figures import axes, envelope, minor_ticks_in_view, plain_log_labels
from ident.foundation.validation import check_choice

if TYPE_CHECKING:
    from collections.abc import Mapping

    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.container import BarContainer
    from matplotlib.lines import Line2D

    from design.analysis.innovations import InnovationsResult, NISTest, WhitenessTest
    from design.analysis.tradeoff import TradeOff

__all__ = [
    "plot_damping",
    "plot_innovation_autocorrelation",
    "plot_nis",
    "plot_response",
    "plot_tradeoff",
    "plot_virtual_sensing",
]

_DESIGN_STYLE = {"full G": ("tab:blue", "-", "o"), "diagonal G": ("tab:orange", "--", "s"),
                 "LQG": ("tab:green", ":", "^")}
_MARKS = ("x", "+", "D", "v", "*", "P", "X", "<", ">", "h")

_QUANTITIES = ("z", "y", "u")
_YLABEL = {"z": "{label}", "y": "sensor output {label} [V]", "u": "actuator input {label} [V]"}


_FIGSIZE = (7.0, 3.2)


def plot_response(
    response: TimeResponse,
    *,
    quantity: Literal["z", "y", "u"] = "z",
    channel: int = 0,
    label: str | None = None,
    ylabel: str | None = None,
    ax: Axes | None = None,
    **line_kwargs,
) -> Line2D:
    """Plot one channel of a time history against time in ms.

    Parameters
    ----------
    response : TimeResponse
    quantity : {"z", "y", "u"}, keyword-only
        Extra output (e.g. tip velocity), sensor output or actuator input.
    channel : int, keyword-only
        Column of that quantity.
    label, ylabel : str, optional, keyword-only
        Legend entry and axis label.
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    matplotlib.lines.Line2D
        Of a solid line of a record longer than twice
        :data:`ident.foundation.figures.DISPLAY_COLUMNS`, the line holds its min/max envelope
        (:func:`ident.foundation.figures.envelope`).
    """
    check_choice(quantity, "quantity", _QUANTITIES)
    data = getattr(response, quantity)
    if not 0 <= channel < data.shape[1]:
        raise InputError(
            f"channel must be in [0, {data.shape[1]}) for quantity {quantity!r}, got {channel}"
        )
    ax = axes(ax, figsize=_FIGSIZE)
    # a long record drawn as its min/max envelope per pixel column: it looks the same; a
    # dashed line keeps every sample (its dashes follow the length of the path drawn)
    t, y = response.t * 1e3, data[:, channel]
    if line_kwargs.get("ls", line_kwargs.get("linestyle", "-")) in ("-", "solid"):
        t, y = envelope(t, y)
    (line,) = ax.plot(t, y, label=label, **line_kwargs)
    name = response.z_labels[channel] if quantity == "z" else str(channel + 1)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel(ylabel if ylabel is not None else _YLABEL[quantity].format(label=name))
    ax.grid(True, alpha=0.3)
    return line


def plot_damping(table: pd.DataFrame, *, ax: Axes | None = None) -> list[BarContainer]:
    """Bar chart of the damping ratio of each mode, one bar group per case.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`design.analysis.damping_table`.
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.container.BarContainer
    """
    ax = axes(ax, figsize=_FIGSIZE)
    cases = list(dict.fromkeys(table.columns.get_level_values(0)))
    width = 0.8 / max(len(cases), 1)
    modes = np.arange(len(table))
    bars = []
    for k, case in enumerate(cases):
        bars.append(
            ax.bar(modes + (k - (len(cases) - 1) / 2) * width, table[(case, "zeta [-]")],
                   width, label=case)
        )
    ax.set_xticks(modes, [str(i) for i in table.index])
    ax.set_xlabel("mode")
    ax.set_ylabel("damping ratio zeta [-]")
    ax.set_yscale("log")
    plain_log_labels(ax)
    values = np.concatenate([np.asarray(b.datavalues, dtype=float) for b in bars])
    values = values[np.isfinite(values) & (values > 0)]
    if values.size:  # room above the tallest bar (a factor 2 on the log axis)
        ax.set_ylim(values.min() / 2, values.max() * 2)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, title="case")
    ax.grid(True, axis="y", alpha=0.3)
    return bars


def plot_innovation_autocorrelation(
    whiteness: WhitenessTest, *, ax: Axes | None = None
) -> list[Line2D]:
    """Normalized innovation autocorrelation ``rho(j)`` against lag, with its confidence band.

    Parameters
    ----------
    whiteness : WhitenessTest
        :attr:`design.analysis.innovations.InnovationsResult.whiteness`.
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
        ``rho(j)``, then the upper and lower band ``+-z_{1-alpha/2} / sqrt(N r)``.
    """
    from design.analysis.innovations import format_p_value

    ax = axes(ax, figsize=_FIGSIZE)
    lags = np.arange(1, whiteness.lags + 1)
    rho = np.asarray(whiteness.autocorrelation)
    ax.vlines(lags, 0.0, rho, color="tab:blue", lw=1)
    (line,) = ax.plot(lags, rho, "o", color="tab:blue", ms=4, label="rho(j)")
    level = f"{100 * (1 - whiteness.alpha):g} % band"
    upper = ax.axhline(whiteness.bound, color="tab:red", ls="--", lw=1, label=level)
    lower = ax.axhline(-whiteness.bound, color="tab:red", ls="--", lw=1)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("lag j [samples]")
    ax.set_ylabel("normalized autocorrelation rho(j) [-]")
    ax.set_title(f"Q = {whiteness.statistic:.4g}, dof = {whiteness.dof}, "
                 f"{format_p_value(whiteness.p_value)} "
                 f"({'white' if whiteness.white else 'not white'} "
                 f"at alpha = {whiteness.alpha:g})", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return [line, upper, lower]


def plot_nis(table: pd.DataFrame, nis: NISTest, *, ax: Axes | None = None) -> list[Line2D]:
    """Normalized innovation squared over time (block means) with each block's interval.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`design.analysis.tables.nis_blocks_table`.
    nis : NISTest
        The test over all samples (its mean, interval and ``r`` are drawn and named).
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
        Per segment the block means, then its lower and upper interval; last the expected
        value ``r``.
    """
    for col in ("segment", "t [s]", "NIS mean [-]", "NIS low [-]", "NIS high [-]"):
        if col not in table.columns:
            raise InputError(f"the table has no column {col!r} (from nis_blocks_table)")
    ax = axes(ax, figsize=_FIGSIZE)
    lines = []
    for k, (_, part) in enumerate(table.groupby("segment", sort=True)):
        t = part["t [s]"].to_numpy(float)
        (mean,) = ax.plot(t, part["NIS mean [-]"], ".-", color="tab:blue", lw=0.8, ms=3,
                          label="block mean" if k == 0 else None)
        (lo,) = ax.plot(t, part["NIS low [-]"], "--", color="tab:red", lw=0.8,
                        label="block interval" if k == 0 else None)
        (hi,) = ax.plot(t, part["NIS high [-]"], "--", color="tab:red", lw=0.8)
        lines += [mean, lo, hi]
    lines.append(ax.axhline(nis.dof, color="k", lw=0.6, label=f"r = {nis.dof}"))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NIS nu^T S^-1 nu [-]")
    ax.set_title(f"mean {nis.mean:.4g} over {nis.n_samples} samples, interval "
                 f"[{nis.interval[0]:.4g}, {nis.interval[1]:.4g}] "
                 f"({'consistent' if nis.consistent else 'not consistent'})", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return lines


def plot_virtual_sensing(
    result: InnovationsResult,
    measured: np.ndarray,
    *,
    output: int = 0,
    segment: int = 0,
    duration: float | None = None,
    unit: str = "m/s",
    ax: Axes | None = None,
) -> list[Line2D]:
    """An estimated extra output (e.g. the tip velocity) against the measured one, one segment.

    Parameters
    ----------
    result : InnovationsResult
        With the extra outputs ``z`` (:func:`design.analysis.innovations.innovations_test`, ``Z``).
    measured : (N, p) array_like
        The measured outputs, in the order of ``result.z_labels``.
    output : int, keyword-only
        Column of ``z``.
    segment : int, keyword-only
        Index into ``result.segments``.
    duration : float, optional, keyword-only
        Only the segment's first ``duration`` seconds (default: all of it).
    unit : str, keyword-only
        Unit of the output, for the axis label.
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
        Measured, then estimated.
    """
    measured = np.asarray(measured, dtype=float)
    if measured.shape != result.z.shape:
        raise InputError(f"measured must have shape {result.z.shape}, got {measured.shape}")
    if not 0 <= output < result.z.shape[1]:
        raise InputError(f"output must be in [0, {result.z.shape[1]}), got {output}")
    if not 0 <= segment < len(result.segments):
        raise InputError(f"segment must be in [0, {len(result.segments)}), got {segment}")
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    ax = axes(ax, figsize=_FIGSIZE)
    a, b = result.segments[segment]
    if duration is not None:
        b = min(b, a + max(2, round(duration / result.dt)))
    t = np.arange(a, b) * result.dt
    label = result.z_labels[output]
    (m_line,) = ax.plot(t, measured[a:b, output], color="tab:gray", lw=1.2, label="measured")
    (e_line,) = ax.plot(t, result.z[a:b, output], color="tab:blue", lw=0.7,
                        label="estimated (Kalman filter)")
    first = np.flatnonzero(result.used[a:b])
    if first.size:
        ax.axvline(t[first[0]], color="k", lw=0.6, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{label} velocity [{unit}]")
    ax.set_title(f"{label}: segment {segment + 1} of {len(result.segments)}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return [m_line, e_line]


def plot_tradeoff(
    result: TradeOff,
    *,
    mode: int,
    band: tuple[float, float] | None = (100.0, 120.0),
    marks: Mapping[str, tuple[float, float]] | None = None,
    ax: Axes | None = None,
) -> list[Line2D]:
    """Damping ratio of one mode against the largest actuator's rms voltage, per design.

    Parameters
    ----------
    result : TradeOff
        From :func:`design.analysis.tradeoff.tradeoff`.
    mode : int, keyword-only
        Mode number, from 1.
    band : (float, float) or None, keyword-only
        Voltage band shaded (default the paper's 100-120 V rms).
    marks : mapping of str to (float, float), optional, keyword-only
        Named points ``(u rms [V], zeta [-])`` drawn as crosses (e.g. the design cases).
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
        One curve per design, then one per mark.
    """
    if not 1 <= mode <= result.zeta.shape[2]:
        raise InputError(f"mode must be in [1, {result.zeta.shape[2]}], got {mode}")
    ax = axes(ax, figsize=_FIGSIZE)
    lines = []
    u = result.u_rms_max
    for d, name in enumerate(result.designs):
        color, ls, marker = _DESIGN_STYLE.get(name, ("k", "-", "."))
        (line,) = ax.plot(u[d], result.zeta[d, :, mode - 1], ls=ls, marker=marker, ms=3,
                          color=color, lw=1.0, label=name)
        lines.append(line)
    ax.axhline(result.zeta_open[mode - 1], color="0.4", lw=0.8, ls="-.", label="no control")
    if band is not None:
        ax.axvspan(*band, color="tab:red", alpha=0.15, lw=0,
                   label=f"{band[0]:g}-{band[1]:g} V rms (paper)")
    for k, (name, (uv, zv)) in enumerate((marks or {}).items()):
        # a marker shape per case: cases at the same point stay distinguishable
        (line,) = ax.plot([uv], [zv], _MARKS[k % len(_MARKS)], ms=7, mew=1.4,
                          color=f"C{(k + 3) % 10}", mfc="none", label=name, ls="none")
        lines.append(line)
    ax.set_xscale("log")
    if band is not None:
        ax.set_xlim(right=max(ax.get_xlim()[1], 1.6 * band[1]))
    ax.set_yscale("log")
    f = result.omega_open[mode - 1] / (2 * np.pi)
    # the title where matplotlib would put it: above the axes (log axes have no offset text to
    # dodge), unless ticks or a label sit on top; given, it is not placed again at every draw
    # (measuring the axis' tick labels, a sixth of the trade-off figure's drawing, issue 15)
    top = (ax.xaxis.get_ticks_position() in ("top", "unknown")
           or ax.xaxis.get_label_position() == "top")
    ax.set_title(f"mode {mode} ({f:.4g} Hz)", fontsize=9, y=None if top else 1.0)
    ax.set_xlabel("largest actuator rms voltage [V]")
    ax.set_ylabel("zeta [-]")
    ax.grid(True, which="both", alpha=0.25)
    minor_ticks_in_view(ax)
    plain_log_labels(ax)
    # the voltage spans five or more decades: a minor tick (and grid line) at 2..9 of each adds
    # 48 lines a panel that tell nothing the decades do not, and were two fifths of the
    # trade-off figure's drawing (issue 15); the damping axis keeps its minor ticks (one or two
    # decades, labelled where there is a single one)
    from matplotlib.ticker import NullLocator

    ax.xaxis.set_minor_locator(NullLocator())
    return lines
