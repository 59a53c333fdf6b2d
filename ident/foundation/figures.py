"""Figures: a new axes (or the one given) and a figure as PNG, written atomically.

Every plotting function of the project takes ``ax=None`` and draws on :func:`axes` of it, and
every figure leaves as PNG through :func:`figure_png`: the bytes, for outputs staged with
:func:`ident.foundation.atomic.atomic_write_files`, and with ``path`` also written to that
file atomically. matplotlib is imported here only when a figure is made, so importing a
plotting module costs nothing for a command that draws nothing.

Figures are :class:`matplotlib.figure.Figure` objects, not pyplot figures: no global state, no
GUI backend, nothing to close.
"""

from __future__ import annotations

import io
import os
from typing import TYPE_CHECKING, Any

from ident.foundation.atomic import atomic_write_bytes

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

__all__ = ["axes", "figure_png", "new_figure"]


def new_figure(figsize: tuple[float, float], **kwargs: Any) -> Figure:
    """A new :class:`matplotlib.figure.Figure` of ``figsize`` inches, constrained layout.

    Keyword arguments go to ``Figure`` (``layout`` may be overridden).
    """
    from matplotlib.figure import Figure

    kwargs.setdefault("layout", "constrained")
    return Figure(figsize=figsize, **kwargs)


def axes(ax: Axes | None, *, figsize: tuple[float, float] = (7.0, 4.0)) -> Axes:
    """``ax`` if given, else the one axes of a new figure of ``figsize`` inches."""
    if ax is not None:
        return ax
    return new_figure(figsize).add_subplot()


def figure_png(
    fig: Figure | SubFigure | Axes,
    path: str | os.PathLike[str] | None = None,
    *,
    dpi: int = 150,
) -> bytes:
    """The PNG bytes of ``fig``; with ``path``, also written there atomically.

    Parameters
    ----------
    fig : matplotlib Figure, SubFigure or Axes
        A sub-figure or an axes stands for the figure that holds it.
    path : path-like, optional
        File to write (a temporary file renamed over it once complete).
    dpi : int, keyword-only

    Returns
    -------
    bytes
        The PNG image (the file's content, when ``path`` is given).
    """
    from matplotlib.figure import Figure

    figure: Any = fig
    while not isinstance(figure, Figure):  # an axes or sub-figure: up to the root figure
        figure = figure.figure
    buf = io.BytesIO()
    figure.savefig(buf, format="png", dpi=dpi)
    data = buf.getvalue()
    if path is not None:
        atomic_write_bytes(path, data)
    return data
