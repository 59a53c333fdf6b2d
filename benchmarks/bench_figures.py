"""Benchmark: drawing and encoding ``piezo run``'s four figures, the project's PNG writer
against Pillow's (matplotlib's ``savefig`` writer), and a worker's drawing with what it
inherited frozen or not.

The study is the shipped workflow's (identified model, default design file). In one process,
interleaved ``--runs`` times so that a busy machine slows both alike:

- ``draw``: make each figure and render it with Agg (``FigureCanvasAgg.draw``);
- ``encode, project``: :func:`ident.foundation.figures._encode_png` of the rendered buffers
  (rows unfiltered, deflated by zlib-ng at level 2);
- ``encode, Pillow``: the same buffers as RGB through Pillow at level 3 (what the project
  wrote before: Pillow tries all five PNG filters on every row, then deflates);
- ``worker, collector on`` and ``worker, frozen``: each in a fresh interpreter that imports
  what a figure worker has (the fork server's preload), reads the study and draws the four
  figures once, as a worker does, with or without :func:`gc.freeze` of what it imported
  first (what ``figures._serve`` does): the collections that the figures' garbage triggers
  then skip the long-lived objects of numpy, scipy, pandas and matplotlib.

Printed: medians and minima of the four figures' total per setting, the ratios to the
baselines (Pillow, collector on) and the file sizes. The decoded pixels of both encoders are
compared (they must be equal).

Run:  python benchmarks/bench_figures.py [--runs 7]
"""

from __future__ import annotations

import argparse
import gc
import io
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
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


_WORKER = """
import pickle, sys, time, gc
import ident.foundation.warm_figures, design.studies.study
from design.studies.study import study_figures
from ident.foundation.figures import figure_png
if sys.argv[2] == "frozen":
    gc.freeze()
with open(sys.argv[1], "rb") as f:
    study = pickle.load(f)
start = time.perf_counter()
for fig in study_figures(study).values():
    figure_png(fig)
print(time.perf_counter() - start)
"""


def _worker_like(study_file: Path, setting: str) -> float:
    """The four figures drawn once in a fresh interpreter with a worker's imports."""
    proc = subprocess.run([sys.executable, "-c", _WORKER, str(study_file), setting],
                          check=True, capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, "MPLBACKEND": "Agg"})
    return float(proc.stdout.split()[-1])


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
        "draw", "worker, collector on", "worker, frozen", "encode, Pillow",
        "encode, project")}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        study_file = Path(tmp) / "study.pkl"
        study_file.write_bytes(pickle.dumps(study))
        for run in range(args.runs):
            for setting in (("on", "frozen") if run % 2 == 0 else ("frozen", "on")):
                times[f"worker, {'frozen' if setting == 'frozen' else 'collector on'}"].append(
                    _worker_like(study_file, setting))
    for _ in range(args.runs):
        gc.collect()
        t, buffers = _drawn(study)
        times["draw"].append(t)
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
    baseline = {"draw": "draw", "worker, collector on": "worker, collector on",
                "worker, frozen": "worker, collector on",
                "encode, Pillow": "encode, Pillow", "encode, project": "encode, Pillow"}
    rows = [{"setting": k, "median [s]": statistics.median(v), "min [s]": min(v),
             "median / baseline": statistics.median(v) / statistics.median(times[baseline[k]]),
             "bytes": sizes.get(k, "")} for k, v in times.items()]
    print(f"\nthe four figures of piezo run, {args.runs} runs (the worker rows interleaved, each "
          "in a fresh interpreter)")
    print(pd.DataFrame(rows).to_markdown(index=False, floatfmt=".3f"))


if __name__ == "__main__":
    main()
