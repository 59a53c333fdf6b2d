"""Noise robustness of the identification, and the end-to-end time of the main command.

1. For 20 noise seeds, the shipped virtual test (data/recording/generate.py settings, 40 dB SNR)
   is simulated again, written as a recording, and identified with `piezo run`'s defaults; the
   bias and spread of the identified no-control frequencies and damping ratios against the
   truth are tabulated (relative errors, per mode), with the Q(a) closed-loop damping of the
   identified-model gain on the truth against the truth-designed gain.
2. The README's main command (`piezo run` on the shipped recording), timed end to end in a
   subprocess, three times (best and median).

Run:  python benchmarks/bench_identification.py [--seeds 20]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "data" / "recording"))

from generate import TEST, truth_model  # noqa: E402

from design.analysis.damping import modal_properties  # noqa: E402
from design.solvers.output_feedback import optimal_output_feedback  # noqa: E402
from design.studies.paper import load_paper_example  # noqa: E402
from ident.update.identification import identify  # noqa: E402
from ident.virtual_test import simulate_test  # noqa: E402

BAND = {"fmin": 10.0, "fmax": 3900.0}
BEAM = ROOT / "data" / "beam" / "paper_beam.toml"


def robustness(seeds: int, snr_db: float) -> pd.DataFrame:
    truth = truth_model()
    ex = load_paper_example()
    truth_plant = truth.state_space()
    At, Bt, Ct = truth_plant.A, truth_plant.B, truth_plant.C
    true = modal_properties(At)
    G_truth = optimal_output_feedback(At, Bt, Ct, ex.Q["a"], ex.R, ex.X0).G
    cl_true = modal_properties(At - Bt @ G_truth @ Ct)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            path = Path(tmp) / f"test{seed}.mcap"
            simulate_test(truth, snr_db=snr_db, seed=1000 + seed, **TEST).write(
                path, dtype="float32", include_truth=False)
            model = identify(path, BEAM, **BAND).model
            plant = model.state_space()
            A, B, C = plant.A, plant.B, plant.C
            ident = modal_properties(A)
            G = optimal_output_feedback(A, B, C, ex.Q["a"], ex.R, ex.X0).G
            cl = modal_properties(At - Bt @ G @ Ct)
            for mode in true.index:
                rows.append({
                    "seed": seed, "mode": mode,
                    "f err [-]": ident.loc[mode, "omega [rad/s]"] / true.loc[mode, "omega [rad/s]"]
                    - 1,
                    "zeta err [-]": ident.loc[mode, "zeta [-]"] / true.loc[mode, "zeta [-]"] - 1,
                    "CL zeta err [-]": cl.loc[mode, "zeta [-]"] / cl_true.loc[mode, "zeta [-]"]
                    - 1,
                })
            print(f"seed {seed} done", file=sys.stderr, flush=True)
    df = pd.DataFrame(rows)
    stats = df.groupby("mode").agg(
        **{"f bias [-]": ("f err [-]", "mean"), "f std [-]": ("f err [-]", "std"),
           "f max |err| [-]": ("f err [-]", lambda x: np.abs(x).max()),
           "zeta bias [-]": ("zeta err [-]", "mean"), "zeta std [-]": ("zeta err [-]", "std"),
           "zeta max |err| [-]": ("zeta err [-]", lambda x: np.abs(x).max()),
           "CL zeta max |err| [-]": ("CL zeta err [-]", lambda x: np.abs(x).max())}
    )
    return stats


def end_to_end(repeats: int = 3) -> list[float]:
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "design", "run",
               str(ROOT / "data" / "recording" / "paper_beam_test.mcap"), "--beam", str(BEAM),
               "--fmin", "10", "--fmax", "3900", "--out", str(Path(tmp) / "out")]
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            times.append(time.perf_counter() - t)
    return times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--snr-db", type=float, default=40.0)
    args = parser.parse_args(argv)
    stats = robustness(args.seeds, args.snr_db)
    print(f"Identification over {args.seeds} noise seeds at {args.snr_db:g} dB "
          "(relative errors against the truth)")
    print(stats.to_markdown(floatfmt=".2e"))
    times = end_to_end()
    print(f"\nEnd to end, `piezo run` on the shipped recording: best {min(times):.2f} s, "
          f"median {sorted(times)[1]:.2f} s (3 runs, including interpreter start)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
