"""Figures (ident.foundation.figures): fixed margins that hold the project's labels, and PNGs
drawn once that equal matplotlib's own ``savefig``.

The layout check is matplotlib's own measure of what each axes drew (``Axes.get_tightbbox``:
tick labels, axis labels, titles, legends, offset texts), taken after drawing: every axes (with
its twins) inside the figure, and no two rows overlapping. The figures copy the kinds the
commands draw: a column of time histories with a legend each, titled rows, a log axis with
``6 x 10^-3`` tick labels, a second y axis on the right (the stabilization diagram).
"""

from __future__ import annotations

import io
import itertools

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.transforms import Bbox
from PIL import Image

from ident.foundation.figures import MARGINS, figure_png, new_figure


def _layout_problems(fig: Figure) -> list[str]:
    """What of the drawn figure lies outside it, or overlaps another row (1 px of slack)."""
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    boxes: dict[tuple[float, ...], Bbox] = {}
    for ax in fig.axes:  # twins share a position: one box
        key = tuple(np.round(ax.get_position().bounds, 4))
        box = ax.get_tightbbox(renderer)
        boxes[key] = Bbox.union([boxes[key], box]) if key in boxes else box
    frame = fig.bbox
    found = [f"outside the figure: {box.extents.round(1)} not in {frame.extents.round(1)}"
             for box in boxes.values()
             if box.x0 < frame.x0 - 1 or box.y0 < frame.y0 - 1 or box.x1 > frame.x1 + 1
             or box.y1 > frame.y1 + 1]
    for a, b in itertools.combinations(boxes.values(), 2):
        if min(a.x1, b.x1) - max(a.x0, b.x0) > 1 and min(a.y1, b.y1) - max(a.y0, b.y0) > 1:
            found.append(f"overlap: {a.extents.round(1)} and {b.extents.round(1)}")
    return found


def _time_histories(rows: int, *, title: bool = False, scale: float = 0.4) -> Figure:
    """Like piezo run's tip_velocity.png: rows of time histories with a legend each."""
    fig = new_figure((7.5, 1.9 * rows + 0.6))
    t = np.linspace(0.0, 250.0, 2000)
    for i, ax in enumerate(fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]):
        ax.plot(t, -scale * np.exp(-t / 100) * np.sin(t / 3), lw=0.8, label="no control")
        ax.plot(t, -scale * np.exp(-t / 80) * np.sin(t / 3), lw=0.8, label=f"G_p({i})")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel(f"u [V], G_d({i})")
        ax.legend(loc="upper right", fontsize=8)
        if title:
            ax.set_title(f"segment {i + 1}: Q = 71.96, dof = 80, p = 0.727", fontsize=9)
    return fig


def _outside_legends(rows: int) -> Figure:
    """Like tip_velocity.png and damping.png: legends and a note right of the axes."""
    fig = _time_histories(rows)
    for i, ax in enumerate(fig.axes):
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                  title="diagonal G, max 120 V" if i == 0 else None)
        ax.text(1.01, 0.1, "rms / no control\n0.825", transform=ax.transAxes, fontsize=8)
    return fig


def _legend_above() -> Figure:
    """Like the stabilization diagram of piezo modes: a three-column legend above the axes."""
    fig = _twin()
    ax = fig.axes[0]
    for k in range(5):
        ax.plot([100, 200], [k, k], label=f"stable frequency, class {k}")
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.04), ncols=3, fontsize="small",
              frameon=False, borderaxespad=0.0)
    return fig


def _log_bars() -> Figure:
    """Like damping.png: bars on a log axis whose tick labels read 6 x 10^-3."""
    fig = new_figure((7.5, 3.5))
    ax = fig.add_subplot()
    ax.bar(np.arange(1, 6), [0.017, 0.0042, 0.0038, 0.0022, 0.0023])
    ax.set_yscale("log")
    ax.set_ylim(0.002, 0.02)
    ax.set_xlabel("mode")
    ax.set_ylabel("damping ratio zeta [-]")
    return fig


def _twin() -> Figure:
    """Like the stabilization diagram: model order on the left, a log FRF sum on the right."""
    fig = new_figure((8.0, 5.0))
    ax = fig.add_subplot()
    ax.plot(np.linspace(10, 3900, 50), np.arange(50), ".", label="stable")
    ax.set_xlabel("frequency f [Hz]")
    ax.set_ylabel("model order (lscf)")
    ax.legend(loc="upper left", fontsize="small")
    twin = ax.twinx()
    twin.semilogy(np.linspace(10, 3900, 400), np.logspace(0, 3.6, 400), color="0.3")
    twin.set_ylabel("sum of |H|")
    return fig


@pytest.mark.parametrize("make", [
    lambda: _time_histories(1), lambda: _time_histories(2), lambda: _time_histories(5),
    lambda: _time_histories(3, title=True), lambda: _time_histories(2, scale=4e-4),
    _log_bars, _twin, lambda: _outside_legends(1), lambda: _outside_legends(3), _legend_above,
], ids=["1 row", "2 rows", "5 rows", "titled rows", "tick labels -0.0004", "log bars",
        "twin y axes", "legend outside", "legends outside, 3 rows", "legend above"])
def test_fixed_margins_hold_the_labels(make):
    assert _layout_problems(make()) == []


def test_the_check_sees_what_fixed_margins_cannot_hold():
    # tick labels of 13 characters are beyond MARGINS["left"]: the check must say so (such a
    # figure asks for layout="constrained", which measures them)
    def long_labels(layout):
        fig = _time_histories(2, scale=1.234567e-9)
        fig.axes[0].yaxis.set_major_formatter(lambda v, pos: f"{v:.12f}")
        if layout != "fixed":
            fig.set_layout_engine(layout)
        return fig

    problems = _layout_problems(long_labels("fixed"))
    assert problems and problems[0].startswith("outside the figure")
    assert _layout_problems(long_labels("constrained")) == []


def test_the_margins_are_the_documented_inches():
    fig = _time_histories(2, title=True)
    fig.draw(FigureCanvasAgg(fig).get_renderer())
    width, height = fig.get_size_inches()
    top, bottom = (ax.get_position() for ax in fig.axes)
    assert top.x0 * width == pytest.approx(MARGINS["left"])
    assert (1 - top.x1) * width == pytest.approx(MARGINS["right"])
    assert bottom.y0 * height == pytest.approx(MARGINS["bottom"])
    assert (1 - top.y1) * height == pytest.approx(MARGINS["top"] + MARGINS["title"])
    gap = (top.y0 - bottom.y1) * height
    assert gap == pytest.approx(MARGINS["bottom"] + MARGINS["gap"] + MARGINS["title"])


def _savefig_png(fig: Figure, dpi: int) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _decoded(png: bytes) -> tuple[str, dict, np.ndarray]:
    image = Image.open(io.BytesIO(png))
    return image.mode, image.info, np.asarray(image.convert("RGBA"))


@pytest.mark.parametrize(("layout", "facecolor"), [
    ("fixed", "white"), ("constrained", "white"), (None, "white"), ("fixed", "none")])
def test_figure_png_is_what_savefig_writes(layout, facecolor):
    """The same pixels, text and resolution as Figure.savefig (figure_png draws once, savefig
    lays out in a first draw and prints in a second), stored as RGB where the figure is opaque
    (savefig stores RGBA) and as RGBA where it is not."""
    make = lambda: new_figure((5.0, 3.0), layout=layout, facecolor=facecolor)  # noqa: E731
    figs = []
    for _ in range(2):
        fig = make()
        ax = fig.subplots(2, 1)[0]
        ax.plot(np.sin(np.arange(200) / 7.0), label="sin")
        ax.set_xlabel("x [m]")
        ax.set_title("a title")
        ax.legend()
        figs.append(fig)
    png = figure_png(figs[0], dpi=120)  # written by ident.foundation.figures, not Pillow
    Image.open(io.BytesIO(png)).verify()  # Pillow checks each chunk's length and CRC
    mode, info, pixels = _decoded(png)
    ref_mode, ref_info, ref_pixels = _decoded(_savefig_png(figs[1], dpi=120))
    assert np.array_equal(pixels, ref_pixels)
    assert info == ref_info  # matplotlib's "Software" text and the dpi
    assert ref_mode == "RGBA" and mode == ("RGB" if facecolor == "white" else "RGBA")
    assert figs[0].dpi == figs[1].dpi  # the figure's own dpi is put back


def test_the_png_without_zlib_ng_is_the_same_image(monkeypatch):
    """Where zlib-ng is not installed the stdlib's zlib deflates the same rows."""
    import zlib

    import ident.foundation.figures as figures

    pytest.importorskip("zlib_ng", reason="the PNG files are deflated by zlib already")

    fig = new_figure((3.0, 2.0))
    fig.add_subplot().plot([0.0, 1.0, 0.5], label="a line")
    with_ng = figure_png(fig, dpi=80)
    monkeypatch.setattr(figures, "_deflate", zlib)
    with_zlib = figure_png(fig, dpi=80)
    Image.open(io.BytesIO(with_zlib)).verify()
    assert _decoded(with_zlib)[:2] == _decoded(with_ng)[:2]  # mode, text and resolution
    assert np.array_equal(_decoded(with_zlib)[2], _decoded(with_ng)[2])  # the same pixels


def test_envelope_keeps_every_column_extremes():
    from ident.foundation.figures import envelope

    rng = np.random.default_rng(3)
    n, columns = 27_700, 500
    x = np.linspace(0.0, 1.0, n)
    y = np.sin(40 * np.pi * x) + 0.3 * rng.standard_normal(n)
    xe, ye = envelope(x, y, columns=columns)
    assert xe.size <= 2 * columns + 2
    assert np.all(np.diff(xe) > 0)  # samples of the line, in order
    assert np.array_equal(ye, y[np.searchsorted(x, xe)])
    assert (xe[0], xe[-1]) == (x[0], x[-1])
    # any interval of x wider than one run of samples: the same extremes, computed directly
    size = -(-n // columns)
    for a in range(0, n - 3 * size, 997):
        b = a + 2 * size
        inside = (xe >= x[a]) & (xe <= x[b - 1])
        full = y[a:b]
        assert ye[inside].min() >= full.min() and ye[inside].max() <= full.max()
        run = (a // size + 1) * size  # a whole run inside [a, b): its own min and max kept
        assert y[run:run + size].min() in ye[inside] and y[run:run + size].max() in ye[inside]


def test_envelope_short_line_unchanged_and_bad_columns():
    from ident.foundation.figures import envelope

    x, y = np.arange(10.0), np.arange(10.0) ** 2
    xe, ye = envelope(x, y, columns=4)
    assert np.array_equal(xe, x) and np.array_equal(ye, y)
    with pytest.raises(ValueError, match="columns must be a positive integer"):
        envelope(x, y, columns=0)


def test_minor_ticks_in_view_draw_the_same_figure():
    from ident.foundation.figures import minor_ticks_in_view

    def figure(clip):
        fig = new_figure((4.0, 3.0))
        ax = fig.add_subplot()
        ax.plot([3e-4, 360.0], [0.017, 0.031])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both")
        if clip:
            minor_ticks_in_view(ax)
        return fig, ax

    (before, ax0), (after, ax1) = figure(False), figure(True)
    png0, png1 = figure_png(before), figure_png(after)
    assert png0 == png1
    for axis0, axis1 in ((ax0.xaxis, ax1.xaxis), (ax0.yaxis, ax1.yaxis)):
        lo, hi = axis1.get_view_interval()
        locs0, locs1 = axis0.get_minorticklocs(), axis1.get_minorticklocs()
        assert np.array_equal(locs1, locs0[(locs0 >= lo) & (locs0 <= hi)])
        assert len(locs1) < len(locs0)  # the decades around the view: ticks never drawn


def test_plain_log_labels_are_the_math_text_labels_in_unicode(monkeypatch):
    """The same ticks, each label the math-text one written out (10^{-3} -> 10⁻³, 2\\times10^{-2}
    -> 2×10⁻², unlabelled minor ticks stay empty), and no math text parsed to draw them; a
    linear axis keeps its formatter."""
    import matplotlib.mathtext

    from ident.foundation.figures import plain_log_labels

    def figure(plain):
        fig = new_figure((4.0, 3.0))
        ax = fig.add_subplot()
        ax.plot([3e-4, 360.0], [0.017, 0.031])  # x: six decades; y: one, minor ticks labelled
        ax.set_xscale("log")
        ax.set_yscale("log")
        linear = ax.twinx()
        linear.plot([3e-4, 360.0], [-2.0, 5.0])
        if plain:
            plain_log_labels(ax)
            plain_log_labels(linear)
        fig.canvas = FigureCanvasAgg(fig)
        fig.canvas.draw()
        return ax, linear

    (ax0, lin0), (ax1, lin1) = figure(False), figure(True)
    sup = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")

    def written_out(text):
        if not text:
            return text
        body = text.removeprefix("$\\mathdefault{").removesuffix("}$")
        mantissa, _, power = body.rpartition("10^{")
        return mantissa.replace("\\times", "×") + "10" + power.rstrip("}").translate(sup)

    for axis0, axis1 in ((ax0.xaxis, ax1.xaxis), (ax0.yaxis, ax1.yaxis)):
        for which in ("major", "minor"):
            ticks0 = axis0.get_ticklabels(which=which)
            ticks1 = axis1.get_ticklabels(which=which)
            assert [t.get_position() for t in ticks1] == [t.get_position() for t in ticks0]
            assert [t.get_text() for t in ticks1] == [written_out(t.get_text()) for t in ticks0]
    labelled = [t.get_text() for t in ax1.yaxis.get_ticklabels(which="minor") if t.get_text()]
    assert labelled and all("×10⁻" in text for text in labelled)
    assert [t.get_text() for t in lin1.get_yticklabels()] == [
        t.get_text() for t in lin0.get_yticklabels()]
    parsed = []
    monkeypatch.setattr(matplotlib.mathtext.MathTextParser, "parse",
                        lambda self, s, *a, **k: parsed.append(s))
    fig = ax1.figure
    fig.canvas.draw()
    assert parsed == []


def test_plain_log_labels_twice_wraps_once():
    from ident.foundation.figures import _plain_log_formatter, plain_log_labels

    ax = new_figure((3.0, 2.0)).add_subplot()
    ax.set_yscale("log")
    plain_log_labels(ax)
    plain_log_labels(ax)
    wrapper = _plain_log_formatter()
    formatter = ax.yaxis.get_major_formatter()
    assert isinstance(formatter, wrapper) and not isinstance(formatter.base, wrapper)
    assert not isinstance(ax.xaxis.get_major_formatter(), wrapper)  # linear: left alone
