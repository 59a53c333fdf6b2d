"""Figures: time histories (Figs. 5-8) and damping with and without control.

Every function takes ``ax=None`` (a new figure is made) and returns what it drew.
"""

from __future__ import annotations

import io
import os
from typing import Literal

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ident.atomic import atomic_write_bytes
from ident.validation import check_choice

from .simulation import TimeResponse

__all__ = ["figure_png", "plot_damping", "plot_response", "save_figure"]

_QUANTITIES = ("z", "y", "u")
_YLABEL = {"z": "{label}", "y": "sensor output {label} [V]", "u": "actuator input {label} [V]"}


def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    return fig.add_subplot()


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
    """
    check_choice(quantity, "quantity", _QUANTITIES)
    data = getattr(response, quantity)
    if not 0 <= channel < data.shape[1]:
        raise ValueError(
            f"channel must be in [0, {data.shape[1]}) for quantity {quantity!r}, got {channel}"
        )
    ax = _axes(ax)
    (line,) = ax.plot(response.t * 1e3, data[:, channel], label=label, **line_kwargs)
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
    ax = _axes(ax)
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
    ax.legend()
    ax.grid(True, axis="y", alpha=0.3)
    return bars


def figure_png(fig: Figure, *, dpi: int = 150) -> bytes:
    """``fig`` rendered as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 150) -> None:
    """Save ``fig`` as PNG (atomically: rendered in memory, then renamed into place)."""
    atomic_write_bytes(path, figure_png(fig, dpi=dpi))
