"""Benchmark: drawing and encoding ``piezo run``'s four figures, the project's PNG writer
against Pillow's (matplotlib's ``savefig`` writer), and the collector's share of the drawing.

The study is the shipped workflow's (identified model, default design file). In one process,
interleaved ``--runs`` times so that a busy machine slows both alike:

- ``draw``: make each figure and render it with Agg (``FigureCanvasAgg.draw``);
- ``encode, project``: :func:`ident.foundation.figures._encode_png` of the rendered buffers
  (rows unfiltered, deflated by zlib-ng at level 2);
- ``encode, Pillow``: the same buffers as RGB through Pillow at level 3 (what the project
  wrote before: Pillow tries all five PNG filters on every row, then deflates with zlib);
- ``draw, collector frozen``: as ``draw`` after :func:`gc.freeze` (what a figure worker does
  with what it inherited): the collections that the figures' garbage triggers then skip the
  long-lived objects of numpy, scipy, pandas and matplotlib. The two drawings take turns, each
  after a full collection.

Printed: medians and minima of the four figures' total per setting, the ratios to the
baselines (Pillow, collector on) and the file sizes. The decoded pixels of both encoders are
compared (they must be equal).

Run:  python benchmarks/bench_figures.py [--runs 7]
"""

from __future__ import annotations

import argparse
import gc
import io
import statistics
import time
from pathlib import Path

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]


def _study():
    from design.studies.workflow import run_workflow

    return run_workflow(REPO / "data" / "recording" / "paper_beam_test.mcap",
                        REPO / "data" / "beam" / "paper_beam.toml", fmin=10.0,
                        fmax=3900.0).study


def _drawn(study) -> tuple[float, list[np.ndarray]]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from design.studies.study import study_figures

    start = time.perf_counter()
    buffers = []
    for fig in study_figures(study).values():
        fig.dpi = 150
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        buffers.append(np.asarray(canvas.buffer_rgba()).copy())
    return time.perf_counter() - start, buffers


def _pillow(rgba: np.ndarray) -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(rgba[..., :3]).save(out, format="png", compress_level=3)
    return out.getvalue()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    from PIL import Image

    from ident.foundation.figures import _encode_png

    study = _study()
    _drawn(study)  # warm: fonts, caches
    times: dict[str, list[float]] = {k: [] for k in (
        "draw", "draw, collector frozen", "encode, Pillow", "encode, project")}
    sizes: dict[str, int] = {}
    for run in range(args.runs):
        # the two drawings in turns, each after a full collection (no garbage of the other)
        for frozen in ((False, True) if run % 2 == 0 else (True, False)):
            gc.collect()
            if frozen:
                gc.freeze()
            t, buffers = _drawn(study)
            if frozen:
                gc.unfreeze()
            times["draw, collector frozen" if frozen else "draw"].append(t)
        for name, encode in (("encode, Pillow", _pillow),
                             ("encode, project", lambda b: _encode_png(b, 150))):
            start = time.perf_counter()
            pngs = [encode(b) for b in buffers]
            times[name].append(time.perf_counter() - start)
            sizes[name] = sum(len(p) for p in pngs)
            for png, rgba in zip(pngs, buffers, strict=True):
                decoded = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
                if not np.array_equal(decoded, rgba[..., :3]):
                    raise SystemExit(f"{name}: the decoded pixels differ from the rendered ones")
    baseline = {"draw": "draw", "draw, collector frozen": "draw",
                "encode, Pillow": "encode, Pillow", "encode, project": "encode, Pillow"}
    rows = [{"setting": k, "median [s]": statistics.median(v), "min [s]": min(v),
             "median / baseline": statistics.median(v) / statistics.median(times[baseline[k]]),
             "bytes": sizes.get(k, "")} for k, v in times.items()]
    print(f"\nthe four figures of piezo run, {args.runs} interleaved runs (one process)")
    print(pd.DataFrame(rows).to_markdown(index=False, floatfmt=".3f"))


if __name__ == "__main__":
    main()
