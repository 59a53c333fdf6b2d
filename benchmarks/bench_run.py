"""Benchmark: ``piezo run`` on the shipped data, idle and beside two busy processes.

``piezo run data/recording/paper_beam_test.mcap --beam data/beam/paper_beam.toml --fmin 10
--fmax 3900 --out TMP``, each run in a fresh interpreter, in six settings interleaved
``--runs`` times, so that whatever else the machine does slows each alike:

- ``one thread``: ``OPENBLAS_NUM_THREADS=1`` (the reference of the ratios);
- ``piezo``: no BLAS variable set, what a user gets (the CLI's one BLAS thread,
  ``ident.foundation.threads``, and its figures drawn in two worker processes beside the
  numerics, forked from a server started before the command imports its numerics,
  ``ident.foundation.figures.FigureDrawer(preload=...)``);
- ``BLAS default``: ``PIEZO_BLAS_THREADS=0``, the BLAS library's own thread count (one per
  core), what piezo ran with before it limited the threads;
- ``figures here``: one BLAS thread and ``PIEZO_FIGURE_PROCESSES=0``, the figures drawn in the
  process itself after the numerics (what piezo did before it overlapped them);
- ``1 figure process``: one BLAS thread, one worker for the figures;
- ``no bytecode cache``: as ``piezo``, but Python compiles every module of the project (31,000
  lines) again, as it does where ``PYTHONDONTWRITEBYTECODE`` is set (this workplace sets it;
  Python's default, and pip's installs, cache the bytecode: every other setting runs with it
  cached, in a temporary ``PYTHONPYCACHEPREFIX``, after one untimed run).

Each condition runs idle and then beside two busy processes (``python -c "while 1: pass"``,
started here and stopped at its end). Printed: median and minimum wall time and the ratio of
the medians to ``one thread`` in the same condition. Targets: ``piezo`` at most 2 s idle, and
within 1.2 x ``one thread`` beside the busy processes.

``--profile`` also times the stages of the run inside one interpreter (imports, then each
step of identification, design (the trade-off sweep runs in a worker meanwhile: its wait is
timed), the figures' hand-over to the workers and the wait for them after the numerics, the
output), idle and loaded, medians of ``--runs``; and, same
interpreter, the four figures drawn again in the process itself: the drawing the workers hide
(the overlap is that time less the wait).

Run:  python benchmarks/bench_run.py [--runs 5] [--profile] [--no-load]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]
RECORDING = REPO / "data" / "recording" / "paper_beam_test.mcap"
BEAM = REPO / "data" / "beam" / "paper_beam.toml"
IDLE_TARGET = 2.0  # s
LOAD_TARGET = 1.2  # x one thread
BLAS_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS", "OMP_NUM_THREADS",
             "PIEZO_BLAS_THREADS", "PIEZO_FIGURE_PROCESSES", "PYTHONDONTWRITEBYTECODE",
             "PYTHONPYCACHEPREFIX")
SETTINGS: dict[str, dict[str, str | None]] = {
    "one thread": {"OPENBLAS_NUM_THREADS": "1"}, "piezo": {},
    "BLAS default": {"PIEZO_BLAS_THREADS": "0"},
    "figures here": {"OPENBLAS_NUM_THREADS": "1", "PIEZO_FIGURE_PROCESSES": "0"},
    "1 figure process": {"OPENBLAS_NUM_THREADS": "1", "PIEZO_FIGURE_PROCESSES": "1"},
    "no bytecode cache": {"PYTHONDONTWRITEBYTECODE": "1", "PYTHONPYCACHEPREFIX": None}}
# the yardstick of the machine's speed at the time, timed between the runs: the issue's
# baseline of start-up (piezo run on an idle machine of the speed: 2 s, about 6 x it)
IMPORTS = [sys.executable, "-c", "import numpy, scipy.linalg"]
# the bytecode cache of the runs (a temporary folder: the checkout is left as it is); None in a
# setting: the variable unset (the installed packages' own caches read, the project's sources,
# which nothing compiled, compiled at every run)
_PYCACHE: dict[str, str] = {}


def base_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in BLAS_VARS}
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    env.setdefault("MPLBACKEND", "Agg")
    env.update(_PYCACHE)
    return env


def setting_env(extra: dict[str, str | None]) -> dict[str, str]:
    env = base_env()
    for key, value in extra.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def run_argv(out: Path) -> list[str]:
    return [sys.executable, "-m", "design", "run", str(RECORDING), "--beam", str(BEAM),
            "--fmin", "10", "--fmax", "3900", "--out", str(out)]


@contextlib.contextmanager
def busy(n: int) -> Iterator[None]:
    """``n`` processes spinning on a core each, for the duration of the block."""
    procs = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]
    try:
        time.sleep(0.5)  # let them reach the scheduler
        yield
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


def wall_times(runs: int, tmp: Path) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {name: [] for name in SETTINGS}
    for i in range(runs):
        for name, extra in SETTINGS.items():
            env = setting_env(extra)
            t = time.perf_counter()
            subprocess.run(run_argv(tmp / f"out{i}"), check=True, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, env=env, cwd=REPO)
            times[name].append(time.perf_counter() - t)
        t = time.perf_counter()
        subprocess.run(IMPORTS, check=True, env=base_env(), cwd=REPO)
        times.setdefault("import numpy, scipy.linalg", []).append(time.perf_counter() - t)
    return times


# The stages of one run inside one interpreter: the functions piezo run calls, wrapped to add
# up their time (nested ones are inside their caller's time), printed as JSON. The figures are
# drawn as piezo run draws them (a FigureDrawer with preload made first thing, its server's
# imports beside this interpreter's, and given to run_workflow; worker processes unless
# PIEZO_FIGURE_PROCESSES=0); "figures: waited for" is what the run waits for them after its
# numerics, "figures drawn here" the same four drawn afterwards in this process (warm), what
# the overlap hides.
_STAGES = r"""
import json, sys, time
T = {}
t0 = time.perf_counter()
def mark(name, since):
    now = time.perf_counter(); T[name] = T.get(name, 0.0) + now - since; return now
t = time.perf_counter()
from ident.foundation.threads import blas_threads, cli_blas_threads
# as piezo run: the BLAS limit first (its variables reach the figure server, whose workers
# run the trade-off sweep), then the drawer, then the numerics' imports
limit = blas_threads(cli_blas_threads())
limit.__enter__()
from ident.foundation.figures import FigureDrawer
drawer = FigureDrawer(preload=("design.studies.study",))
t = mark("start the figure server (its module)", t)
# as piezo run: the imports with the garbage collector off, then frozen
from ident.foundation.collector import imports_uncollected
uncollected = imports_uncollected()
uncollected.__enter__()
import numpy, scipy.linalg
t = mark("import numpy, scipy.linalg", t)
import pandas
t = mark("import pandas", t)
import design.studies.workflow as wf
import ident.update.identification as idn
import ident.modal.extraction as ex
import ident.modal.automatic as am
import design.studies.study as st
import ident.foundation.figures as ff
uncollected.__exit__(None, None, None)
t = mark("import the workflow (project, scipy.optimize, mcap)", t)

def timed(module, name, label):
    f = getattr(module, name, None)
    if f is None:
        return
    def wrapper(*a, **k):
        s = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            mark(label, s)
    setattr(module, name, wrapper)

timed(idn, "build_model", "identify: a-priori FE model")
timed(idn, "frf_from_recording", "identify: read recording + FRFs")
timed(idn, "automatic_modes", "identify: automatic modal extraction (ident/modal)")
timed(am, "lscf_diagram", "identify:   of it LSCF stabilization diagrams")
timed(idn, "update_model", "identify: equation-error update")
timed(idn, "scale_to_residues", "identify: residue scaling")
timed(wf, "identify", "identify (total)")
timed(wf, "design_study", "design (total)")
timed(st, "weight_for_voltage", "design: cases scaled to the voltage limit")
timed(st, "initial_response", "design: time histories")
timed(ff._CallFuture, "result", "design: waited for the trade-off sweep (run in a worker)")
timed(ff.FigureDrawer, "submit", "figures: submit (pickle, send)")
timed(ff.FigureDrawer, "results", "figures: waited for, after the numerics")
timed(wf, "write_workflow", "write outputs (tables, reports, files)")
s = time.perf_counter()
with drawer:
    result = wf.run_workflow(sys.argv[1], sys.argv[2], fmin=10.0, fmax=3900.0,
                             figures=drawer)
written = wf.write_workflow(result, sys.argv[3])
T["run (total, after imports)"] = time.perf_counter() - s
T["process (total)"] = time.perf_counter() - t0
if len(sys.argv) > 4:  # the same figures drawn here, afterwards: what the workers hide
    from ident.foundation.figures import figure_png
    s = time.perf_counter()
    for fig in st.study_figures(result.study).values():
        figure_png(fig)
    T["figures drawn here afterwards (make + draw, warm)"] = time.perf_counter() - s
limit.__exit__(None, None, None)
print(json.dumps(T))
"""


def stage_times(runs: int, tmp: Path) -> pd.DataFrame:
    rows: dict[str, list[float]] = {}
    for i in range(runs):
        proc = subprocess.run([sys.executable, "-c", _STAGES, str(RECORDING), str(BEAM),
                               str(tmp / f"stages{i}"), "figures"], check=True,
                              capture_output=True, text=True, env=base_env(), cwd=REPO)
        for name, t in json.loads(proc.stdout.strip().splitlines()[-1]).items():
            rows.setdefault(name, []).append(t)
    order = [line.split('"')[1] for line in _STAGES.splitlines() if line.startswith("t = mark(")]
    order += [line.split('"')[3] for line in _STAGES.splitlines() if line.startswith("timed(")]
    names = sorted(rows, key=lambda n: order.index(n) if n in order else len(order))
    return pd.DataFrame([{"stage": name, "median [s]": statistics.median(rows[name]),
                          "min [s]": min(rows[name])} for name in names])


def summary(times: dict[str, list[float]]) -> pd.DataFrame:
    ref = statistics.median(times["one thread"])
    imports = statistics.median(times["import numpy, scipy.linalg"])
    return pd.DataFrame([{"BLAS": name, "median [s]": statistics.median(t), "min [s]": min(t),
                          "median / one thread": statistics.median(t) / ref,
                          "median / imports": statistics.median(t) / imports}
                         for name, t in times.items()])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--profile", action="store_true", help="also time the stages")
    parser.add_argument("--no-load", action="store_true", help="idle only")
    args = parser.parse_args()

    conditions = [("idle", 0)] + ([] if args.no_load else [("two busy processes", 2)])
    with tempfile.TemporaryDirectory() as tmp:
        # the file cache and the bytecode
        _PYCACHE["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        subprocess.run(run_argv(Path(tmp) / "warm"), check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, env=base_env(), cwd=REPO)
        for label, n_busy in conditions:
            with busy(n_busy):
                table = summary(wall_times(args.runs, Path(tmp)))
                stages = stage_times(args.runs, Path(tmp)) if args.profile else None
            print(f"\npiezo run, {label}, {args.runs} interleaved runs each "
                  f"({os.cpu_count()} cores)")
            print(table.to_markdown(index=False, floatfmt=".3f"))
            piezo = table.set_index("BLAS").loc["piezo"]
            if n_busy:
                ok = piezo["median / one thread"] <= LOAD_TARGET
                print(f"target: piezo within {LOAD_TARGET:g} x one thread: "
                      f"{'met' if ok else 'NOT met'}")
            else:
                ok = piezo["median [s]"] <= IDLE_TARGET
                print(f"target: piezo at most {IDLE_TARGET:g} s: {'met' if ok else 'NOT met'}")
            if stages is not None:
                print(f"\nstages of piezo run, {label} (one interpreter, medians)")
                print(stages.to_markdown(index=False, floatfmt=".3f"))


if __name__ == "__main__":
    main()
