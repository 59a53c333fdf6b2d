"""Figures of the design sweeps, spillover, actuator limits and compensator comparisons.

Drawing only: the numbers come from :mod:`design.studies.sweep`,
:mod:`design.compensators.spillover`, :mod:`design.compensators.limits` and
:mod:`design.compensators.lqg`. Every function takes ``ax=None`` (a new figure is made) and
returns what it drew.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from ident.foundation.errors import InputError
from ident.foundation.figures import axes, new_figure, plain_log_labels

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.container import BarContainer
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    from design.analysis.simulation import TimeResponse
    from design.compensators.limits import ActuatorLimitCheck
    from design.compensators.spillover import SpilloverResult

__all__ = [
    "plot_actuator_voltage",
    "plot_robustness",
    "plot_spillover",
    "plot_sweep",
    "sweep_figure",
]

_ROLE_COLOURS = {"designed": "tab:blue", "spillover": "tab:red", "compensator": "tab:gray"}


_FIGSIZE = (7.0, 3.6)


def plot_sweep(
    table: pd.DataFrame,
    x: str,
    *,
    y: str = "min zeta [-]",
    by: str | None = None,
    ax: Axes | None = None,
) -> list[Line2D]:
    """A sweep's result (closed-loop damping) against one parameter (e.g. a patch position).

    With ``by``, one line per value of that parameter; other parameters are reduced to the best
    (largest) ``y`` at each ``x``. Points that are not ``ok`` (invalid placements, failed
    designs) are left out.

    Parameters
    ----------
    table : pandas.DataFrame
        :attr:`design.studies.sweep.SweepResult.table`.
    x : str
        Parameter column (e.g. ``"pair1.position [m]"``).
    y : str, keyword-only
        Result column (default the least damping ratio of the reported modes).
    by : str, optional, keyword-only
    ax : matplotlib.axes.Axes, optional, keyword-only

    Returns
    -------
    list of matplotlib.lines.Line2D
    """
    for col in (x, y, by):
        if col is not None and col not in table.columns:
            raise InputError(f"the table has no column {col!r}")
    ax = axes(ax, figsize=_FIGSIZE)
    ok = table[table["status"] == "ok"] if "status" in table else table
    groups = [(None, ok)] if by is None else list(ok.groupby(by))
    lines = []
    for value, part in groups:
        best = part.groupby(x)[y].max()
        label = None if by is None else f"{by} = {cast(float, value):.4g}"
        (line,) = ax.plot(best.index.to_numpy(), best.to_numpy(), marker=".", label=label)
        lines.append(line)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.grid(True, alpha=0.3)
    if by is not None and len(groups) <= 12:
        ax.legend(fontsize=7)
    return lines


def plot_robustness(table: pd.DataFrame, *, bins: int = 40, ax: Axes | None = None
                    ) -> BarContainer:
    """Histogram of the least closed-loop damping over Monte Carlo samples.

    Returns
    -------
    matplotlib.container.BarContainer
    """
    ax = axes(ax, figsize=_FIGSIZE)
    z = table["min zeta [-]"].to_numpy(float)
    _, _, bars = ax.hist(z, bins=bins, color="tab:blue", alpha=0.8)  # histtype "bar"
    ax.axvline(0.0, color="tab:red", lw=1)
    unstable = int(np.sum(z < 0))
    ax.set_xlabel("least closed-loop damping ratio zeta [-]")
    ax.set_ylabel("samples")
    ax.set_title(f"{len(z)} samples, {unstable} unstable", fontsize=9)
    ax.grid(True, alpha=0.3)
    return cast("BarContainer", bars)


def plot_spillover(result: SpilloverResult, *, n_modes: int | None = None,
                   ax: Axes | None = None) -> list[Line2D]:
    """Closed-loop against open-loop damping per mode, coloured designed / spillover.

    Returns
    -------
    list of matplotlib.lines.Line2D
        Open-loop markers, then one closed-loop series per role present.
    """
    ax = axes(ax, figsize=_FIGSIZE)
    k = result.omega_open.size if n_modes is None else min(n_modes, result.omega_open.size)
    role = np.array(result.role[:k])
    (open_line,) = ax.plot(result.omega_open[:k], result.zeta_open[:k], "o", mfc="none",
                           color="k", label="open loop")
    lines = [open_line]
    for name, colour in _ROLE_COLOURS.items():
        sel = role == name
        if sel.any():
            (line,) = ax.plot(result.omega_open[:k][sel], result.zeta[:k][sel], "x",
                              color=colour, label=f"closed loop, {name}")
            lines.append(line)
    ax.axhline(0.0, color="tab:red", lw=0.8)
    ax.set_xscale("log")
    plain_log_labels(ax)
    ax.set_xlabel("open-loop frequency omega [rad/s]")
    ax.set_ylabel("damping ratio zeta [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return lines


def plot_actuator_voltage(
    response: TimeResponse,
    check: ActuatorLimitCheck,
    *,
    channel: int = 0,
    ax: Axes | None = None,
) -> list[Line2D]:
    """One actuator's voltage against time with its peak and rms limits.

    Returns
    -------
    list of matplotlib.lines.Line2D
        The voltage, then the limit lines drawn (rms limit, and peak limit when given).
    """
    if not 0 <= channel < response.u.shape[1]:
        raise InputError(f"channel must be in [0, {response.u.shape[1]}), got {channel}")
    ax = axes(ax, figsize=_FIGSIZE)
    t = response.t * 1e3
    (u_line,) = ax.plot(t, response.u[:, channel], lw=0.8, label=check.labels[channel])
    lines = [u_line]
    rms = check.limit_rms
    for sign in (1, -1):
        (line,) = ax.plot(t[[0, -1]], [sign * rms * np.sqrt(2)] * 2, "--", color="tab:orange",
                          label="rms limit x sqrt(2)" if sign > 0 else None)
        lines.append(line)
    if check.limit_peak is not None:
        for sign in (1, -1):
            (line,) = ax.plot(t[[0, -1]], [sign * check.limit_peak] * 2, ":", color="tab:red",
                              label="peak limit" if sign > 0 else None)
            lines.append(line)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("actuator voltage [V]")
    ax.set_title(
        f"peak {check.u_peak[channel]:.3g} V, rms {check.u_rms[channel]:.3g} V "
        f"(limit {rms:g} V rms)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return lines


def sweep_figure(table: pd.DataFrame, sweep) -> Figure | None:
    """The figure a sweep writes: damping vs its first parameter, or the robustness histogram."""
    if sweep.kind == "robustness":
        fig = new_figure(_FIGSIZE)
        plot_robustness(table, ax=fig.add_subplot())
        return fig
    x, by = sweep.figure_axes()
    if x is None or x not in table or "min zeta [-]" not in table:
        return None
    ok = table[table.get("status", "ok") == "ok"]
    if by is not None and ok[by].nunique() > 12:
        by = None
    fig = new_figure(_FIGSIZE)
    ax = fig.add_subplot()
    plot_sweep(table, x, by=by, ax=ax)
    ax.set_title(f"{sweep.kind} sweep: {len(ok)} designs", fontsize=9)
    return fig
