"""Benchmark: beam FE assembly and the first 10 modes, sparse against dense, 10 to 10,000 elements.

The paper's beam (data/beam/paper_beam.toml) without its patches, so that N equal elements
(``max_element_length = L / N``) mesh it exactly. Per size, in one run:

- ``build [s]``: :func:`ident.fe.beam.build_fe` (mesh, vectorized element matrices, K_s, K_D);
- ``assemble sparse / dense [s]``: :meth:`BeamFE.assemble` into CSR (COO triplets summed) and
  into dense arrays (``np.add.at``);
- ``modes sparse / dense [s]``: the first 10 modes by ``scipy.sparse.linalg.eigsh`` in
  shift-invert mode (sigma below the first eigenvalue, :meth:`BeamFE.shift`) and by
  ``scipy.linalg.eigh(subset_by_index=[0, 9])`` on the dense matrices (the baseline);
- ratios dense/sparse, and the accuracy of each solver: the largest relative error of the 10
  frequencies against the Euler-Bernoulli cantilever. The discretization error falls as h^4 while
  the round-off grows as N^4 (the stiffness of a fourth-order operator has a condition number
  ~N^4, and its entries ~EI/h^3 cancel down to ~EI/L^4 on the smooth modes), so beyond a few
  hundred elements the error is round-off: a modest mesh is also the most accurate one.

Dense matrices of 10,000 elements (20,000 DOFs) take 2 x 3.2 GB and an O(n^3) eigensolution;
sizes above ``--dense-max`` elements skip the dense path (reported as such).

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/bench_beam.py [--sizes 10 100 1000 10000]
      [--dense-max 1000]
(one BLAS thread: SuperLU, behind the shift-invert, is single-threaded, and on a shared machine a
threaded dense eigensolver of a small matrix spends its time in thread contention).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg
from scipy.optimize import brentq

from ident.fe.beam import build_fe
from ident.fe.description import load_description, parse_description
from ident.fe.reduction import normal_modes

PAPER = Path(__file__).resolve().parents[1] / "data" / "beam" / "paper_beam.toml"
N_MODES = 10


def best_time(fn, repeats: int):
    """(best wall time over repeats, last result)."""
    best, out = np.inf, None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def cantilever_omega(desc, n: int) -> np.ndarray:
    """Euler-Bernoulli cantilever frequencies, rad/s (roots of cos x cosh x + 1 = 0)."""
    seg = desc.segments[0]
    EI = seg.material.modulus * seg.width * seg.thickness**3 / 12
    rhoA = seg.material.density * seg.width * seg.thickness
    f = lambda x: math.cos(x) * math.cosh(x) + 1  # noqa: E731
    roots = [brentq(f, (k + 0.5) * math.pi - 0.6, (k + 0.5) * math.pi + 0.6) for k in range(n)]
    return np.array(roots) ** 2 * math.sqrt(EI / (rhoA * desc.length**4))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 1000, 10000])
    parser.add_argument("--dense-max", type=int, default=1000)
    args = parser.parse_args()

    base = load_description(PAPER)
    raw = {k: v for k, v in base.to_dict().items() if k != "patches"}
    exact = cantilever_omega(base, N_MODES)
    rows = []
    for n in args.sizes:
        desc = parse_description({**raw, "mesh": {"max_element_length": base.length / n}})
        repeats = 5 if n <= 1000 else 2
        t_build, fe = best_time(lambda d=desc: build_fe(d), repeats)
        t_as, (Ms, Ks) = best_time(lambda f=fe: f.assemble(sparse=True), repeats)
        sigma = fe.shift()
        t_ms, sparse = best_time(
            lambda M=Ms, K=Ks, s=sigma: normal_modes(M, K, n_modes=N_MODES, sigma=s), repeats
        )
        row = {
            "elements": fe.n_elements, "DOFs": fe.n_dof, "build [s]": t_build,
            "assemble sparse [s]": t_as, "modes sparse [s]": t_ms,
        }
        if fe.n_elements <= args.dense_max:
            t_ad, (Md, Kd) = best_time(lambda f=fe: f.assemble(sparse=False), repeats)
            t_md, lam = best_time(
                lambda M=Md, K=Kd: scipy.linalg.eigh(
                    K, M, subset_by_index=[0, N_MODES - 1], eigvals_only=True
                ), repeats,
            )
            row.update({
                "assemble dense [s]": t_ad, "modes dense [s]": t_md,
                "assemble dense/sparse": t_ad / t_as, "modes dense/sparse": t_md / t_ms,
                "error dense [-]": float(np.max(np.abs(np.sqrt(lam) / exact - 1))),
            })
        else:
            row.update({"assemble dense [s]": np.nan, "modes dense [s]": np.nan,
                        "assemble dense/sparse": np.nan, "modes dense/sparse": np.nan,
                        "error dense [-]": np.nan})
        row["error sparse [-]"] = float(np.max(np.abs(sparse.omega / exact - 1)))
        rows.append(row)
        print(f"done: {fe.n_elements} elements", flush=True)
    table = pd.DataFrame(rows)
    print()
    print(f"First {N_MODES} modes of the paper's cantilever (dense path skipped above "
          f"{args.dense_max} elements: NaN)")
    print(table.to_markdown(index=False, floatfmt=".3g"))


if __name__ == "__main__":
    main()
