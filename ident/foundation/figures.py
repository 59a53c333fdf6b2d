"""Figures: a new axes (or the one given), a figure as PNG (written atomically), and figures
drawn in worker processes beside the caller's own work (:class:`FigureDrawer`).

Every plotting function of the project takes ``ax=None`` and draws on :func:`axes` of it, and
every figure leaves as PNG through :func:`figure_png`: the bytes, for outputs staged with
:func:`ident.foundation.atomic.atomic_write_files`, and with ``path`` also written to that
file atomically. The PNG file is written here (rows unfiltered, deflated by zlib-ng): a third
of the encoding time of matplotlib's writer (Pillow, which tries five filters on every row),
for 0.91 of its bytes and the same pixels (``benchmarks/bench_figures.py``). matplotlib is
imported here only when a figure is made, so importing a plotting module costs nothing for a
command that draws nothing.

Figures are :class:`matplotlib.figure.Figure` objects, not pyplot figures: no global state, no
GUI backend, nothing to close.

Layout: the project's figures are one column of axes, each with tick labels and axis labels of
a line or two, some with a title, a legend inside, or a second y axis on the right
(``twinx``). Their margins are fixed in inches (:data:`MARGINS`, scaled with the font size),
which :func:`new_figure` sets when the figure is drawn (``layout="fixed"``, the default), from
what the axes hold: a title adds a line above its row, a right-hand y label a column on the
right. Measuring every label to place the axes, as constrained layout does, took 2.1 s of the
3.4 s that ``piezo run`` spent on its three figures on a busy machine (issue 15); the fixed
margins cost nothing to compute, and :func:`figure_png` draws a figure once where
``Figure.savefig`` draws a figure with a layout engine twice (``benchmarks/bench_run.py
--profile`` compares both). A figure that needs measured margins (long tick labels, a legend
outside the axes) asks ``new_figure(..., layout="constrained")``.

Drawing beside the numerics: a figure costs CPU in matplotlib (axes, ticks, text, the Agg
rasterizer, the PNG encoder) that nothing else waits for. :class:`FigureDrawer` forks worker
processes that import matplotlib and draw while the caller computes: ``submit`` a function that
makes a figure and its (picklable) arguments as soon as they exist, and ``results`` gives the
PNG bytes, each the same bytes as :func:`figure_png` of the same figure drawn here. With
``processes=0`` (the environment variable ``PIEZO_FIGURE_PROCESSES=0``, one CPU, or no
``fork``) each figure is drawn when it is submitted, in this process. The workers also take
calls (:meth:`FigureDrawer.call`, or any code that takes a :class:`concurrent.futures.Executor`
through :attr:`FigureDrawer.executor`): a piece of numerics whose figure would otherwise come
last runs beside the caller's. ``piezo run`` draws its four figures this way and runs its
trade-off sweep beside the cases, in two workers forked from a server that it starts before it
imports its numerics (``preload``): the server's imports (matplotlib, pandas, scipy, the
study's modules) and its warm-up figure run on the core that the command's own imports leave
idle (issue 15; ``benchmarks/bench_run.py``). Each worker freezes the objects it inherits
(:mod:`ident.foundation.collector`), so that the collections its figures' garbage triggers do
not walk them.
"""

from __future__ import annotations

import functools
import os
import pickle
import queue
import re
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ident.foundation.atomic import atomic_write_bytes
from ident.foundation.collector import freeze_and_resume
from ident.foundation.errors import InputError

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

__all__ = ["DISPLAY_COLUMNS", "FIGURE_PROCESSES_ENV", "MARGINS", "FigureDrawer", "axes",
           "envelope", "figure_png", "figure_processes", "minor_ticks_in_view", "new_figure",
           "plain_log_labels"]

# Fixed margins [in] at a 10 pt font, for axes with tick labels and axis labels on the left
# and at the bottom: room for a y label and tick labels of up to 8 characters ("-0.00025",
# "6 x 10^-3") on the left, an x label below a row of tick labels, half a tick label past the
# right end, and an offset text ("1e-5") above the top row; between rows the x labels of the
# upper one and "gap"; "title" is the line a title adds above its row, "right label" the column
# a right-hand y axis with its label adds (twinx).
MARGINS = {"left": 1.0, "right": 0.2, "bottom": 0.52, "top": 0.2, "gap": 0.12, "title": 0.25,
           "right label": 0.75}


# Columns a line is decimated to for display by :func:`envelope`: more than the pixel columns of
# the widest axes the project draws (about 6.5 in at 150 dpi, 975 px), so that each column of
# the envelope is narrower than a pixel
DISPLAY_COLUMNS = 2000


def envelope(x: Any, y: Any, *, columns: int = DISPLAY_COLUMNS) -> tuple[Any, Any]:
    """A long line decimated for display: the minimum and maximum of ``y`` in each of ``columns``.

    The samples are cut into ``columns`` runs of consecutive samples; of each run the samples
    with the smallest and the largest ``y`` are kept (in their order), and the first and last
    sample of the line. Drawn on axes narrower than ``columns`` pixels, the line covers the
    same pixels as the full one: in every pixel column it spans the same range of ``y`` (the
    extremes are samples of the line, at their own ``x``). Drawing a time history of 27,700
    samples this way took a seventh of the time (issue 15). The data written to files is never
    decimated; only the line drawn is.

    Parameters
    ----------
    x, y : (n,) array_like
        The line's abscissae (increasing) and ordinates.
    columns : int, keyword-only
        Runs to cut the line into (``>= 1``).

    Returns
    -------
    x, y : (k,) ndarray
        The kept samples, ``k <= 2 columns + 2``; the line itself when it has no more than
        ``2 columns + 2`` samples.
    """
    import numpy as np

    x, y = np.asarray(x), np.asarray(y)
    n = y.shape[0]
    if columns < 1:
        raise InputError(f"columns must be a positive integer, got {columns!r}")
    if n <= 2 * columns + 2:
        return x, y
    size = -(-n // columns)  # samples per run, the last run shorter
    full = (n // size) * size
    runs = y[:full].reshape(-1, size)
    start = np.arange(0, full, size)
    keep = [np.array([0, n - 1]), start + np.argmin(runs, axis=1),
            start + np.argmax(runs, axis=1)]
    if full < n:
        keep += [np.array([full + int(np.argmin(y[full:])), full + int(np.argmax(y[full:]))])]
    idx = np.unique(np.concatenate(keep))
    return x[idx], y[idx]


@functools.cache
def _wrapping(kind: type) -> Any:
    """A subclass of matplotlib's ``Locator`` or ``Formatter`` (``kind``) that wraps another
    of its kind, ``base``, and gives it the axis it is set on; :func:`minor_ticks_in_view` and
    :func:`plain_log_labels` derive theirs from it."""

    class Wrapping(kind):  # type: ignore[valid-type, misc]
        def __init__(self, base: Any) -> None:
            self.base = base

        def set_axis(self, axis: Any) -> None:
            super().set_axis(axis)
            self.base.set_axis(axis)

    return Wrapping


def minor_ticks_in_view(ax: Axes) -> None:
    """Make the minor ticks of ``ax``'s log axes only those inside the view.

    A log axis' minor locator also returns the ticks of the decades around the view, and
    matplotlib makes a tick (lines and labels) for each before it draws those in view: of the
    ``tradeoff`` figure's minor ticks a third were never drawn (issue 15). The ticks drawn are
    the same. Call after the axis' scale is set.
    """
    from matplotlib.ticker import Locator

    class InView(_wrapping(Locator)):  # type: ignore[misc]
        def __call__(self) -> Any:
            import numpy as np

            locs = np.asarray(self.base())
            axis: Any = self.axis
            lo, hi = sorted(axis.get_view_interval())
            # a hair beyond the ends: the ticks matplotlib draws at the view's edges stay
            return locs[(locs >= lo * (1 - 1e-9)) & (locs <= hi * (1 + 1e-9))]

    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() == "log":
            axis.set_minor_locator(InView(axis.get_minor_locator()))


def plain_log_labels(ax: Axes) -> None:
    """Label the ticks of ``ax``'s log axes in plain text: ``10⁻³``, ``2×10⁻²``.

    matplotlib's labels of a log axis are math text (``$\\mathdefault{10^{-3}}$``), parsed by
    its math-text parser for every new label: 70 ms of the 0.39 s that a worker took to draw the
    trade-off figure (issue 15). The same labels in Unicode superscripts go through the text
    path; any other label (a negative or a symmetric-log one) stays math text. Call after the
    axis' scale is set.
    """
    plain = _plain_log_formatter()
    for axis in (ax.xaxis, ax.yaxis):
        if axis.get_scale() != "log":
            continue
        for formatter, setter in ((axis.get_major_formatter(), axis.set_major_formatter),
                                  (axis.get_minor_formatter(), axis.set_minor_formatter)):
            if not isinstance(formatter, plain):  # called again on the same axes: as it is
                setter(plain(formatter))


# a log axis' math-text label: 10^{e} or m\times10^{e}
_LOG_LABEL = re.compile(r"^\$\\mathdefault\{(?:(\d+(?:\.\d+)?)\\times)?10\^\{(-?\d+)\}\}\$$")
_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


@functools.cache
def _plain_log_formatter() -> Any:
    """The formatter class of :func:`plain_log_labels` (defined once matplotlib is loaded): it
    wraps an axis' own formatter and rewrites its math-text labels."""
    from matplotlib.ticker import Formatter

    class PlainLog(_wrapping(Formatter)):  # type: ignore[misc]
        def set_locs(self, locs: Any) -> None:
            super().set_locs(locs)
            self.base.set_locs(locs)  # a log formatter picks the labelled minor ticks here

        def __call__(self, x: float, pos: int | None = None) -> str:
            text = self.base(x, pos)
            match = _LOG_LABEL.match(text)
            if match is None:
                return text
            mantissa, exponent = match.groups()
            return (f"{mantissa}×" if mantissa else "") + "10" + exponent.translate(_SUPERSCRIPT)

        def format_data(self, value: float) -> str:
            return self.base.format_data(value)

        def format_data_short(self, value: float) -> str:
            return self.base.format_data_short(value)

        def get_offset(self) -> str:
            return self.base.get_offset()

    return PlainLog


def new_figure(figsize: tuple[float, float], **kwargs: Any) -> Figure:
    """A new :class:`matplotlib.figure.Figure` of ``figsize`` inches, fixed margins.

    Parameters
    ----------
    figsize : (float, float)
        Width and height [in].
    **kwargs
        Passed to ``Figure``. ``layout`` is ``"fixed"`` by default: the margins of
        :data:`MARGINS` (see the module's docstring); any layout of ``Figure``
        (``"constrained"``, ``"tight"``, None) may be given instead.
    """
    from matplotlib.figure import Figure

    if kwargs.get("layout", "fixed") == "fixed":
        kwargs["layout"] = _fixed_layout()
    return Figure(figsize=figsize, **kwargs)


def _fixed_layout() -> Any:
    """A layout engine that sets the figure's subplot margins to :data:`MARGINS` (inches)."""
    return _fixed_margins_engine()()


@functools.cache
def _fixed_margins_engine() -> Any:
    """The layout engine class of :func:`_fixed_layout` (defined once matplotlib is loaded)."""
    import matplotlib as mpl
    from matplotlib.layout_engine import LayoutEngine

    class FixedMargins(LayoutEngine):
        _adjust_compatible = True
        _colorbar_gridspec = True

        def execute(self, fig: Figure) -> None:
            scale = mpl.rcParams["font.size"] / 10.0
            m = {key: value * scale for key, value in MARGINS.items()}
            width, height = fig.get_size_inches()
            specs = {ax: spec for ax in fig.axes if (spec := ax.get_subplotspec()) is not None}
            if not specs:
                return
            placed = list(specs)
            grids = [spec.get_gridspec().get_geometry() for spec in specs.values()]
            nrows, ncols = max(g[0] for g in grids), max(g[1] for g in grids)
            titled = any(ax.get_title(loc=loc) for ax in placed
                         for loc in ("left", "center", "right"))
            over_right, over_top = _overhang(fig, placed)
            right = m["right"] + m["right label"] * any(
                ax.yaxis.get_label_position() == "right" and ax.yaxis.get_label_text()
                for ax in placed) + over_right
            top = m["top"] + m["title"] * titled + over_top
            # x labels above, a title, legends above an axes
            gap_h = m["bottom"] + m["gap"] + m["title"] * titled + over_top
            gap_w = m["left"] + right
            ax_h = (height - m["bottom"] - top - (nrows - 1) * gap_h) / nrows
            ax_w = (width - m["left"] - right - (ncols - 1) * gap_w) / ncols
            if ax_h <= 0 or ax_w <= 0:
                return  # too small for fixed margins: leave the axes where they are
            # the figure's subplot parameters, which every grid of fig.subplots follows
            fig.subplots_adjust(left=m["left"] / width, right=1 - right / width,
                                bottom=m["bottom"] / height, top=1 - top / height,
                                hspace=gap_h / ax_h, wspace=gap_w / ax_w)

    return FixedMargins


def _overhang(fig: Figure, placed: list[Axes]) -> tuple[float, float]:
    """Widths [in] by which legends and texts placed right of or above their axes (a legend's
    ``bbox_to_anchor`` beyond the axes, a text at axes x > 1 or y > 1) stick out beyond them, to
    the right and at the top: the fixed margins grow by them, so that they stay on the figure.
    Only those artists are measured (not every tick label, as constrained layout does)."""
    outside: list[tuple[Axes, Artist]] = []
    for ax in placed:
        legend = ax.get_legend()
        if legend is not None:
            outside.append((ax, legend))
        outside += [(ax, t) for t in ax.texts if t.get_transform() == ax.transAxes
                    and (t.get_position()[0] > 1 or t.get_position()[1] > 1)]
    if not outside:
        return 0.0, 0.0
    try:
        renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    except AttributeError:  # a canvas without a renderer of its own (vector backends)
        renderer = fig._get_renderer()  # type: ignore[attr-defined]
    right = top = 0.0
    for ax, artist in outside:
        box = artist.get_window_extent(renderer)
        right = max(right, box.x1 - ax.bbox.x1)
        top = max(top, box.y1 - ax.bbox.y1)
    pad = 0.05
    return (right / fig.dpi + pad if right > 0 else 0.0,
            top / fig.dpi + pad if top > 0 else 0.0)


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
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure: Any = fig
    while not isinstance(figure, Figure):  # an axes or sub-figure: up to the root figure
        figure = figure.figure
    # drawn once, layout included: Figure.savefig draws twice when the figure has a layout
    # engine (once to lay it out, once to print), which took a third of the drawing time
    canvas = figure.canvas
    if not isinstance(canvas, FigureCanvasAgg):
        canvas = FigureCanvasAgg(figure)
    dpi_before = figure.dpi
    figure.dpi = dpi
    try:
        FigureCanvasAgg.draw(canvas)  # Agg's own draw (a GUI canvas' draw would redraw it)
        data = _encode_png(canvas.buffer_rgba(), dpi)
    finally:
        figure.dpi = dpi_before
    if path is not None:
        atomic_write_bytes(path, data)
    return data


# The PNG files are written here, not by Pillow (matplotlib's writer): Pillow chooses a filter
# for every row by trying all five (libpng's heuristic), which took most of its 0.15 s for
# piezo run's four figures. Rows left unfiltered and deflated at level 2 take a third of that
# and make files 0.91 times the size (benchmarks/bench_figures.py): a figure's rows are long
# runs of one colour, which deflate finds as they are, and a filter's differences break up.
_PNG_LEVEL = 2

try:  # the same deflate format, about twice the stdlib's speed on these rows (issue 15)
    from zlib_ng import zlib_ng as _deflate
except ImportError:  # pragma: no cover - depends on the environment
    import zlib as _deflate  # type: ignore[no-redef]


def _encode_png(rgba: Any, dpi: int) -> bytes:
    """The PNG of a rendered ``(h, w, 4)`` RGBA buffer: 8-bit RGB when it is opaque everywhere
    (a quarter fewer bytes to compress; the same pixels), else RGBA; with matplotlib's
    ``Software`` text and the resolution ``dpi`` (a ``pHYs`` chunk), as ``savefig`` writes
    them (PNG specification, ISO/IEC 15948:2003, sections 5 and 11)."""
    import struct

    import matplotlib as mpl
    import numpy as np

    pixels = np.asarray(rgba)
    height, width = pixels.shape[:2]
    opaque = pixels[..., 3].min(initial=255) == 255
    channels = 3 if opaque else 4
    rows = np.empty((height, 1 + width * channels), np.uint8)
    rows[:, 0] = 0  # filter type 0 (None) on every row
    rows[:, 1:].reshape(height, width, channels)[...] = pixels[..., :channels]

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", _deflate.crc32(body, _deflate.crc32(kind)) & 0xFFFFFFFF))

    per_metre = int(dpi / 0.0254 + 0.5)  # pixels per metre, rounded as Pillow does
    software = f"Matplotlib version{mpl.__version__}, https://matplotlib.org/"
    return b"".join([
        b"\x89PNG\r\n\x1a\n",
        # width, height, bit depth 8, colour type 2 (RGB) or 6 (RGBA), deflate, filter method 0,
        # no interlace
        chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2 if opaque else 6, 0, 0, 0)),
        chunk(b"tEXt", b"Software\x00" + software.encode("latin-1")),
        chunk(b"pHYs", struct.pack(">IIB", per_metre, per_metre, 1)),  # unit: the metre
        chunk(b"IDAT", _deflate.compress(rows, _PNG_LEVEL)),
        chunk(b"IEND", b""),
    ])


FIGURE_PROCESSES_ENV = "PIEZO_FIGURE_PROCESSES"


def figure_processes(environ: Any = None, *, default: int = 1) -> int:
    """The number of worker processes :class:`FigureDrawer` starts (0: draw in this process).

    ``PIEZO_FIGURE_PROCESSES`` (:data:`FIGURE_PROCESSES_ENV`) if set; else ``default``, or 0
    where processes cannot be forked (not POSIX) or the machine has one CPU (the workers would
    only take turns with the caller). :class:`FigureDrawer` asks for one worker forked from the
    caller (on the 2-core machines of issue 15, shared with other work, ``piezo run`` took
    4.3-4.6 s with one, 4.9-5.1 s with two and 5.2-5.8 s with none: each such worker imports
    matplotlib and warms up on its own, which costs more CPU than a second one's drawing saves
    when no core is idle), and two with ``preload`` (forked warm from one server, a second
    worker costs nothing to start: 2.35-2.50 s with two against 2.77 s with one;
    ``benchmarks/bench_run.py``).

    Raises
    ------
    InputError
        ``PIEZO_FIGURE_PROCESSES`` is not a whole number >= 0; the message quotes it.
    """
    environ = os.environ if environ is None else environ
    text = environ.get(FIGURE_PROCESSES_ENV)
    if text is not None and text.strip():
        try:
            value = int(text)
        except ValueError:
            value = -1
        if value < 0:
            raise InputError(f"{FIGURE_PROCESSES_ENV} must be a whole number >= 0 (0: draw the "
                             f"figures in the process itself), got {text!r}")
        return value if _can_fork() else 0
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return default if _can_fork() and (cpus or 1) > 1 else 0


def _can_fork() -> bool:
    import multiprocessing

    return sys.platform != "win32" and "fork" in multiprocessing.get_all_start_methods()


def _can_forkserver() -> bool:
    import multiprocessing

    return _can_fork() and "forkserver" in multiprocessing.get_all_start_methods()


class FigureDrawer:
    """Figures drawn to PNG in worker processes while the caller goes on computing.

    Parameters
    ----------
    processes : int, optional, keyword-only
        Worker processes (default :func:`figure_processes`: one, two with ``preload``); 0
        draws each figure in this process when it is submitted.
    dpi : int, keyword-only
        Of :func:`figure_png`.
    preload : sequence of str, optional, keyword-only
        Start the workers from a fresh interpreter that imports matplotlib, draws a small
        figure once (:mod:`ident.foundation.warm_figures`) and imports these modules (those
        whose functions and data the tasks will carry), beside the caller; the workers are
        forked from it once it is ready, each warm. For a caller that has not imported its
        numerics yet (``piezo run`` makes its drawer first thing): the interpreter's imports
        then run on the core the caller's imports leave idle. Default: fork the workers from
        the caller now. As with every :mod:`multiprocessing` start method but ``fork``, each
        worker imports the caller's main script (unless run as ``python -m``): its work must be
        under ``if __name__ == "__main__":``.

    Notes
    -----
    Without ``preload`` the workers are forked when the drawer is made (they share what the
    caller imported and import matplotlib themselves, while the caller computes). With it they
    are children of a :mod:`multiprocessing` fork server (``forkserver``, whose preload is the
    modules above), started in a thread of the drawer so that making it does not wait; tasks
    submitted before a worker exists wait for it. A task is a function that makes
    a :class:`matplotlib.figure.Figure` from its arguments; function and arguments are pickled
    to the worker (a module-level function, and data that pickle cheaply: pass what the figure
    reads, not more). A call (:meth:`call`) is a function and arguments pickled the same way,
    its value pickled back, and the warnings a task gives in a worker are issued again here
    with its answer (under this process' filters). A task goes to the worker with the fewest
    unfinished tasks and, of those, the fewest unfinished calls (a call is as a rule longer
    than a figure: of two workers holding as many tasks, a figure goes to the one not running
    the sweep). An exception in a worker is raised again by :meth:`results` (a figure's) or by
    the call's future (the same exception, so that an
    :class:`~ident.foundation.errors.InputError` stays one). A worker that dies (killed, out
    of memory) leaves its tasks to this process, which draws its figures and runs its calls
    when it next reads the answers (waiting for a call, :meth:`submit`, :meth:`results`);
    where no worker can be started (a daemonic process may have none) all are done here.
    Leaving the ``with`` block (or :meth:`close`) stops the workers and cancels the calls not
    yet answered (a worker still running one is terminated); on an exception or Ctrl-C the
    workers are terminated at once, and a worker whose caller is gone ends when its pipe
    closes, so none outlives the caller.

    Examples
    --------
    A task's function is pickled by reference: it must be importable (here :func:`axes`, whose
    axes stands for its figure).

    >>> from ident.foundation.figures import FigureDrawer, axes
    >>> with FigureDrawer(processes=1) as drawer:
    ...     drawer.submit("empty", axes, None)
    ...     png = drawer.results()["empty"]
    >>> png[:8] == b"\\x89PNG\\r\\n\\x1a\\n"
    True
    """

    def __init__(self, *, processes: int | None = None, dpi: int = 150,
                 preload: Sequence[str] | None = None) -> None:
        if isinstance(preload, str):
            raise InputError(f"preload must be a sequence of module names, got the string "
                             f"{preload!r} (write ({preload!r},))")
        self.dpi = dpi
        self.preload = None if preload is None else tuple(preload)
        if self.preload is not None and not _can_forkserver():
            self.preload = None  # fork them from here instead
        self.processes = (figure_processes(default=1 if self.preload is None else 2)
                          if processes is None else int(processes))
        if self.processes < 0:
            raise InputError(f"processes must be >= 0, got {processes!r}")
        # set when every worker's start has been tried (at once without preload; by the
        # starter thread with it)
        self._started = threading.Event()
        self._starter: threading.Thread | None = None
        self._closing = False
        self._order: list[str] = []
        self._done: dict[str, bytes] = {}
        # every task sent and not yet answered, by key: a figure's name, a call's number
        self._pending: dict[str | int, _Job] = {}
        self._calls = 0
        self._executor: _DrawerExecutor | None = None
        self._warned: dict = {}  # the registry of the workers' warnings issued here
        self._workers: list[tuple[Any, Any]] = []  # (process, connection)
        # a thread per worker sends its tasks: the caller never waits for a worker to take one
        # (a worker takes its next task when it has drawn the last)
        self._queues: list[Any] = []
        self._feeders: list[Any] = []
        import multiprocessing

        if multiprocessing.current_process().daemon:  # a pool's worker: no children of its own
            self.processes = 0
        if self.processes:
            try:
                self._start()
            except (AssertionError, OSError):  # no processes to be had: drawn here
                self.close(terminate=True)
                self._workers, self._queues, self._feeders = [], [], []

    def _start(self) -> None:
        import multiprocessing

        ctx: Any
        if self.preload is None:
            ctx = multiprocessing.get_context("fork")
            for _ in range(self.processes):
                here, there = ctx.Pipe(duplex=True)
                # the worker closes every connection end of this process it inherits (so that
                # it sees the end of its pipe when this process is gone)
                inherited = [conn for _, conn in self._workers] + [here]
                proc = ctx.Process(target=_serve, args=(there, inherited, self.dpi, True),
                                   daemon=True, name="piezo-figures")
                proc.start()
                there.close()
                self._workers.append((proc, here))
            self._started.set()
        else:
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["ident.foundation.warm_figures", *self.preload])
            ends = []
            for _ in range(self.processes):
                here, there = ctx.Pipe(duplex=True)
                # forked from the server, a worker inherits nothing of this process but its
                # own end, and was warmed up there
                proc = ctx.Process(target=_serve, args=(there, [], self.dpi, False),
                                   daemon=True, name="piezo-figures")
                self._workers.append((proc, here))
                ends.append(there)
            self._starter = threading.Thread(target=self._start_served, args=(ends,),
                                             daemon=True, name="piezo-figures-starter")
            self._starter.start()
        for k, (_, conn) in enumerate(self._workers):
            tasks: queue.SimpleQueue = queue.SimpleQueue()
            # a task that cannot be sent ends its worker: its figures are then drawn here
            feeder = threading.Thread(target=self._feed_worker, args=(k, tasks, conn),
                                      daemon=True, name="piezo-figures-feeder")
            feeder.start()
            self._queues.append(tasks)
            self._feeders.append(feeder)

    def _start_served(self, ends: list[Any]) -> None:
        """The starter thread (with ``preload``): start each worker in turn (each start waits
        for the fork server to have imported its preload) and close this process' copy of the
        worker's end; a worker that cannot be started sees its pipe closed, and its figures
        are drawn here (:meth:`_lost`)."""
        try:
            for (proc, _), there in zip(self._workers, ends, strict=True):
                try:
                    if not self._closing:
                        proc.start()
                except Exception:  # its figures are drawn here (the pipe's end closes)
                    pass
                finally:
                    there.close()
        finally:
            self._started.set()

    def _feed_worker(self, k: int, tasks: queue.SimpleQueue, conn: Any) -> None:
        """Worker ``k``'s feeder thread: once the worker is started, send it its tasks."""
        self._started.wait()
        proc = self._workers[k][0]
        _feed(tasks, conn, True, _send_task,
              lambda: proc.terminate() if proc is not None and proc.pid is not None else None)

    @property
    def submitted(self) -> tuple[str, ...]:
        """The names submitted so far, in order."""
        return tuple(self._order)

    def submit(self, name: str, make: Callable[..., Any], *args: Any) -> None:
        """Draw ``make(*args)`` (a Figure, or an axes of one) to PNG as ``name``.

        Raises
        ------
        InputError
            ``name`` was submitted before.
        pickle.PicklingError, TypeError, AttributeError
            With workers: ``make`` or ``args`` do not pickle (a function defined inside
            another, a lambda).
        """
        if name in self._order:
            raise InputError(f"figure {name!r} was submitted twice")
        self._order.append(name)
        job = _Job(make, args, {}, None)
        if not self._send(name, job):
            self._done[name] = job.draw(self.dpi)

    def call(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        """Run ``fn(*args, **kwargs)`` in a worker; its value (pickled back) in the future.

        For the piece of numerics whose figure comes last (``piezo run``'s trade-off sweep): it
        runs beside the caller's own work. The worker computes with the BLAS threads the
        caller had when the drawer was made (a forked worker shares its libraries; the fork
        server inherits its environment, as :func:`~ident.foundation.threads.blas_threads`
        sets it, when this drawer is the first to start the server in the process), so the
        value is the one computed here.

        Returns
        -------
        concurrent.futures.Future
            Its value, or the exception ``fn`` raised. It is answered while its caller waits
            for it (``result()``, ``exception()``) or calls the drawer (:meth:`submit`,
            :meth:`results`): wait for it in the thread that uses the drawer. Without workers
            (``processes=0``, or all gone) ``fn`` runs here, at once or when its worker is
            found dead; a call unanswered when the drawer closes is cancelled. Waiting for it
            raises the exception of a figure answered meanwhile, as :meth:`results` would
            (the drawer is then closed).

        Raises
        ------
        pickle.PicklingError, TypeError, AttributeError
            With workers: ``fn`` or the arguments do not pickle.
        """
        self._calls += 1
        job = _Job(fn, args, kwargs, _CallFuture(self._settle))
        if not self._send(self._calls, job):
            job.run_here()
        return job.future  # type: ignore[return-value]

    @property
    def executor(self) -> Executor:
        """:meth:`call` as a :class:`concurrent.futures.Executor` (``submit(fn, *args,
        **kwargs)``), for code that submits to an executor and waits with ``result()`` or
        ``exception()`` in the drawer's thread, as :func:`design.studies.study.design_study`
        does. The answers are read only then (or when the drawer is used):
        :func:`concurrent.futures.wait`, ``as_completed`` and done-callbacks do not read them,
        and waiting from another thread is not supported. Its ``shutdown`` does nothing: the
        drawer's owner closes the workers."""
        if self._executor is None:
            self._executor = _DrawerExecutor(self)
        return self._executor

    def _send(self, key: str | int, job: _Job) -> bool:
        """Send ``job`` to the worker with the fewest unanswered tasks (of those, the fewest
        calls: a call is as a rule longer than a figure; then the first); False: no worker,
        run it here."""
        self._collect(timeout=0.0)  # answers in (and workers found dead) before choosing
        live = [k for k, (proc, _) in enumerate(self._workers) if proc is not None]
        if not live:
            return False
        load = {k: [0, 0] for k in live}
        for other in self._pending.values():
            if other.worker in load:
                load[other.worker][0] += 1
                load[other.worker][1] += other.future is not None
        worker = min(live, key=lambda k: (*load[k], k))
        kind = "figure" if job.future is None else "call"
        # here: what does not pickle raises here
        task = _pickle_task((kind, key, job.fn, job.args, job.kwargs))
        job.worker = worker
        self._pending[key] = job
        self._queues[worker].put(task)
        return True

    def _settle(self, future: Future, timeout: float | None) -> None:
        """Collect answers until ``future`` is answered (or ``timeout`` s have passed)."""
        import time

        end = None if timeout is None else time.monotonic() + timeout
        while not future.done() and self._pending:
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                return
            self._collect(timeout=left)

    def results(self) -> dict[str, bytes]:
        """The PNG bytes of every figure submitted, by name in the order submitted (waits for
        the workers, calls too; raises the first exception a figure raised)."""
        while self._pending:
            self._collect(timeout=None)
        return {name: self._done[name] for name in self._order}

    def _collect(self, *, timeout: float | None) -> None:
        from multiprocessing.connection import wait

        conns: dict[Any, int] = {
            conn: k for k, (proc, conn) in enumerate(self._workers)
            if proc is not None and any(job.worker == k for job in self._pending.values())}
        for key, job in list(self._pending.items()):
            if self._workers[job.worker][0] is None:  # sent to a worker since gone: done here
                del self._pending[key]
                self._here(key, job)
        if not conns:
            return
        ready: list[Any] = wait(list(conns), timeout=timeout)
        for conn in ready:
            k = conns[conn]
            try:
                kind, key, value, caught = conn.recv()
            except (EOFError, OSError):
                self._lost(k)
                continue
            job = self._pending.pop(key)
            try:
                self._warn_again(caught)
            except Exception as exc:  # a filter made a warning an error: the task's error
                kind, value = "error", exc
            if job.future is not None:
                _answer(job.future, kind, value)
            elif kind == "ok":
                self._done[key] = value  # type: ignore[index]
            else:
                self.close(terminate=True)
                raise value

    def _warn_again(self, caught: list[tuple]) -> None:
        """Issue a worker's warnings here, under this process' filters (a filter ``"error"``
        raises); ``"default"`` shows each once for the drawer, as for a module."""
        for category, text, filename, lineno in caught:
            warnings.warn_explicit(text, category, filename, lineno,
                                   registry=self._warned)

    def _here(self, key: str | int, job: _Job) -> None:
        """A task whose worker is gone, done in this process."""
        if job.future is None:
            self._done[key] = job.draw(self.dpi)  # type: ignore[index]
        else:
            job.run_here()

    def _lost(self, worker: int) -> None:
        """Worker ``worker`` died: stop it, and do its unanswered tasks here."""
        proc, conn = self._workers[worker]
        if proc is not None:
            if proc.pid is not None:  # started (a worker that could not be, was not)
                proc.join(timeout=1.0)
                if proc.is_alive():
                    proc.terminate()
                    proc.join()
            self._queues[worker].put(None)
            self._feeders[worker].join()
            conn.close()
            self._workers[worker] = (None, conn)
        for key, job in list(self._pending.items()):
            if job.worker == worker:
                del self._pending[key]
                self._here(key, job)

    def close(self, *, terminate: bool = False) -> None:
        """Stop the workers: let them finish (or with ``terminate`` kill them) and wait.

        With ``terminate`` a worker whose start is still waiting for the fork server is not
        waited for: it is started to no task, sees its pipe closed and ends. A worker that
        still holds a call not answered (cancelled here: nobody will read its value) is
        terminated, not waited for."""
        self._closing = True
        computing = set()
        for key, job in list(self._pending.items()):  # no answer will be read
            if job.future is not None:
                del self._pending[key]
                job.future.cancel()
                computing.add(job.worker)
        if self._starter is not None and not terminate:
            self._starter.join()
        # every worker asked to end (or killed) first, then each waited for: they end together
        stopping = []
        for k, (proc, conn) in enumerate(self._workers):
            if proc is None:
                continue
            started = proc.pid is not None
            kill = terminate or k in computing
            if kill and started:
                proc.terminate()
            if k < len(self._feeders):  # the feeder sends it (asks the worker to end), and ends
                self._queues[k].put(None)
            stopping.append((k, proc, conn, started, kill))
        for k, proc, conn, started, kill in stopping:
            if k < len(self._feeders) and (started or not kill):
                self._feeders[k].join(timeout=None if kill else 5.0)
            if started:
                proc.join(timeout=None if kill else 5.0)
                if proc.is_alive():
                    proc.terminate()
                    proc.join()
            conn.close()
            self._workers[k] = (None, conn)

    def __enter__(self) -> FigureDrawer:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(terminate=exc_type is not None)


@dataclass(eq=False)
class _Job:
    """A task of :class:`FigureDrawer`: a figure to draw (``future`` None) or a call."""

    fn: Callable[..., Any]
    args: tuple
    kwargs: dict
    future: Future | None
    worker: int = field(default=-1)

    def draw(self, dpi: int) -> bytes:
        return figure_png(self.fn(*self.args, **self.kwargs), dpi=dpi)

    def run_here(self) -> None:
        future: Any = self.future
        try:
            value = self.fn(*self.args, **self.kwargs)
        except Exception as exc:
            future.set_exception(exc)
        else:
            future.set_result(value)


class _CallFuture(Future):
    """The future of :meth:`FigureDrawer.call`: waiting for it collects the drawer's answers
    (nothing else reads them while the caller waits)."""

    def __init__(self, settle: Callable[[Future, float | None], None]) -> None:
        super().__init__()
        self._settle = settle

    def result(self, timeout: float | None = None) -> Any:
        self._settle(self, timeout)
        return super().result(timeout=0)  # not answered by now: TimeoutError, never a hang

    def exception(self, timeout: float | None = None) -> BaseException | None:
        self._settle(self, timeout)
        return super().exception(timeout=0)


class _DrawerExecutor(Executor):
    """:meth:`FigureDrawer.call` as an :class:`~concurrent.futures.Executor`."""

    def __init__(self, drawer: FigureDrawer) -> None:
        self._drawer = drawer

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self._drawer.call(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """Nothing: the drawer's owner closes it."""


def _answer(future: Future, kind: str, value: Any) -> None:
    """Answer a call's ``future`` with a worker's reply (the pickled value, or the error)."""
    if future.cancelled():
        return
    if kind == "ok":
        try:
            future.set_result(pickle.loads(value))
        except Exception as exc:  # a value that pickles but does not load here
            future.set_exception(exc)
    else:
        future.set_exception(value)


def _feed(items: queue.SimpleQueue, conn: Any, send_end: bool = True,
          send: Callable[[Any, Any], None] | None = None,
          failed: Callable[[], None] | None = None) -> None:
    """Send each item of ``items`` over ``conn`` (by ``send``, default ``conn.send``) up to
    ``None``, the end (sent too with ``send_end``: it asks a worker to end); call ``failed``
    when an item cannot be sent (the other end is gone, or anything else)."""
    while True:
        item = items.get()
        if item is None and not send_end:
            return
        try:
            if send is None or item is None:
                conn.send(item)
            else:
                send(conn, item)
        except Exception:
            if failed is not None:
                failed()
            return
        if item is None:
            return


# Arrays of a task larger than this in all go to the worker through shared memory (a memfd
# the worker maps: the figure reads them where they are), smaller ones inside the pickle.
# Pickled through the pipe, the 94 MB of the time histories of piezo run took 0.3 s to send
# and 0.6 s to receive (issue 15).
_SHARED_BYTES = 1 << 20


def _pickle_task(task: Any) -> tuple[bytes, list[memoryview]]:
    """``task`` pickled (protocol 5), and its large arrays' data (out-of-band buffers, not
    copied) when they add up to :data:`_SHARED_BYTES` or more and shared memory exists."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(task, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    if sum(r.nbytes for r in raws) < _SHARED_BYTES or not hasattr(os, "memfd_create"):
        return pickle.dumps(task, protocol=5), []
    return head, raws


def _send_task(conn: Any, task: tuple[bytes, list[memoryview]]) -> None:
    """Send a task pickled by :func:`_pickle_task`: its large arrays written to a memfd whose
    descriptor goes along (:func:`_receive_task`)."""
    head, raws = task
    if not raws:
        conn.send(("inline", head))
        return
    from multiprocessing import reduction

    size = sum(r.nbytes for r in raws)
    fd = os.memfd_create("piezo-figure", os.MFD_CLOEXEC)
    try:
        os.ftruncate(fd, size)
        spans, offset = [], 0
        for raw in raws:
            done = 0
            while done < raw.nbytes:  # pwrite releases the GIL: the caller computes meanwhile
                done += os.pwrite(fd, raw[done:], offset + done)
            spans.append((offset, raw.nbytes))
            offset += raw.nbytes
        conn.send(("shared", head, spans, size))
        reduction.send_handle(conn, fd, None)
    finally:
        os.close(fd)


def _receive_task(conn: Any, message: Any) -> Any:
    """The task of ``message`` (from :func:`_send_task`), its large arrays read-only views of
    the shared memory."""
    import mmap

    if message[0] == "inline":
        return pickle.loads(message[1])
    from multiprocessing import reduction

    _, head, spans, size = message
    fd = reduction.recv_handle(conn)
    try:
        shared = memoryview(mmap.mmap(fd, size, prot=mmap.PROT_READ))
    finally:
        os.close(fd)
    return pickle.loads(head, buffers=[shared[a: a + n] for a, n in spans])


def _serve(conn: Any, inherited: list[Any], dpi: int, warm_up: bool = True) -> None:
    """A worker of :class:`FigureDrawer`: draw each figure received (or run each call), answer
    with the PNG bytes (the pickled value) or the exception; end when the pipe closes or on
    ``None``.

    The answers are sent by a thread of their own: a worker drawing its next figure never
    waits for the caller to read the last one (nor the caller, sending a task, for a worker
    sending an answer: both would wait forever once the pipe's buffers are full)."""
    try:
        # what the worker inherited (the fork server's preload, or the caller's state) lives
        # as long as it does: frozen, out of the way of the collections that the figures'
        # garbage triggers (0.07 s of piezo run's four figures, ident.foundation.collector)
        freeze_and_resume()
        for other in inherited:
            other.close()
        answers: queue.SimpleQueue = queue.SimpleQueue()
        sender = threading.Thread(target=_feed, args=(answers, conn, False), daemon=True,
                                  name="piezo-figures-answers")
        sender.start()
        if warm_up:  # (a worker of the fork server was warmed up there)
            _warm_up(dpi)  # while the caller computes

        while True:
            try:
                message = conn.recv()
                if message is None:
                    break
                kind, key, fn, args, kwargs = _receive_task(conn, message)
            except (EOFError, OSError):
                return
            # the task's warnings go back with its answer: the caller issues them again,
            # under its own filters, as if the task had run there
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    if kind == "figure":
                        value = figure_png(fn(*args, **kwargs), dpi=dpi)
                    else:  # pickled here: a value that does not pickle is the call's error
                        value = pickle.dumps(fn(*args, **kwargs),
                                             protocol=pickle.HIGHEST_PROTOCOL)
                    reply: tuple = ("ok", key, value)
                except Exception as exc:  # raised again by the caller
                    reply = ("error", key, _picklable(exc))
            answers.put((*reply, _warning_records(caught)))
        answers.put(None)
        sender.join()  # the last answers out before the process ends
    except KeyboardInterrupt:  # Ctrl-C reaches the whole process group: the caller reports it
        return


def _warm_up(dpi: int) -> None:
    """Import matplotlib and draw a small figure of what the project's figures hold (log axes
    with their plain-text tick labels, :func:`plain_log_labels`, markers, a legend, a title):
    the fonts loaded and the caches filled before the first figure of the caller arrives. The
    first figure drawn in a process took 0.3-0.6 s longer than the same drawn again (issue 15).
    Drawing it changes nothing that a later figure shows (the tests compare the bytes)."""
    fig = new_figure((3.0, 2.0))
    ax = fig.add_subplot()
    ax.plot([1e-3, 1.0, 1e2], [1e-2, 2e-2, 1e-1], "o-", ms=3, label="warm")
    ax.plot([1e-2], [3e-2], "x", label="up")
    ax.set_xscale("log")
    ax.set_yscale("log")
    plain_log_labels(ax)
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title("warm up", fontsize=9, loc="left")
    ax.set_xlabel("x [-]")
    ax.set_ylabel("y [-]")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    figure_png(fig, dpi=dpi)


def _warning_records(caught: list[warnings.WarningMessage]) -> list[tuple]:
    """``(category, text, filename, lineno)`` of each warning, the category a picklable one
    (a category that does not pickle: UserWarning, its name in the text)."""
    out = []
    for w in caught:
        category, text = w.category, str(w.message)
        try:
            pickle.loads(pickle.dumps(category))
        except Exception:
            category, text = UserWarning, f"{w.category.__name__}: {text}"
        out.append((category, text, w.filename, w.lineno))
    return out


def _picklable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else a RuntimeError with its type, text and traceback."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        text = "".join(traceback.format_exception(exc))
        return RuntimeError(f"{type(exc).__name__}: {exc} (in a figure process)\n{text}")
