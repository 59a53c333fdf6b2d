"""Benchmark: trust-region Newton against the Moerder-Calise iteration (the paper's algorithm).

Newton (the default method) uses the exact Hessian from one eigendecomposition per iterate (no
Lyapunov solves; column "newton eig"); its Lyapunov solves are the two of each gradient and one
per trial gain.

Both run to the same stopping rule (``g^T H0^-1 g <= rtol J``) in one process, on the paper's
Q(a) problem and on random lightly damped modal systems of 10-400 states with 2-10 inputs and
outputs. Reported per problem: Lyapunov solves, wall time, final J, and the cost of the Newton
run in units of one Lyapunov solve of that size (``newton time / t_lyap``, where ``t_lyap`` is
the time of one scipy ``solve_continuous_lyapunov`` of the closed-loop matrix, measured in the
same run): a flat column means the cost grows like the Lyapunov solves themselves (n^3).

The reference iteration gets a budget (``--mc-seconds``); when it runs out the row says so and
gives the J it had reached.

Run:  python benchmarks/bench_output_feedback.py [--sizes 10 50 100 200 400] [--mc-seconds 120]
          [--seeds 10]   (the distribution of the ratio over more random systems)

BLAS runs single-threaded (set here before numpy loads, unless the caller set it): the machines
are shared, and threaded BLAS fighting other processes made the timings noisy by 10x.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import sys
import time

import numpy as np
import pandas as pd
import scipy.linalg

from design.solvers.output_feedback import optimal_output_feedback
from design.studies.paper import load_paper_example


def modal_system(n_states: int, n_io: int, seed: int, *, rho: float = 1.0):
    """Lightly damped modes (zeta 0.5-2 %, omega 1-100 rad/s), random B, rate outputs.

    Weights: Q = I, R = rho I, X0 = I (rho = 1e-2 asks for strong control, adding damping).
    """
    rng = np.random.default_rng(seed)
    k = n_states // 2
    omega = np.sort(rng.uniform(1.0, 100.0, k))
    zeta = rng.uniform(0.005, 0.02, k)
    A = np.zeros((n_states, n_states))
    for i, (w, z) in enumerate(zip(omega, zeta, strict=True)):
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-w * w, -2.0 * z * w]]
    B = np.zeros((n_states, n_io))
    B[1::2] = rng.standard_normal((k, n_io))
    C = np.zeros((n_io, n_states))
    C[:, 1::2] = rng.standard_normal((n_io, k))
    return A, B, C, np.eye(n_states), rho * np.eye(n_io), np.eye(n_states)


def lyapunov_time(A: np.ndarray, repeats: int = 3) -> float:
    """Best-of time of one scipy Lyapunov solve with a matrix of A's size."""
    Q = np.eye(A.shape[0])
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        scipy.linalg.solve_continuous_lyapunov(A.T, -Q)
        best = min(best, time.perf_counter() - t)
    return best


def run(name, A, B, C, Q, R, X0, *, rtol, mc_seconds):
    t0 = time.perf_counter()
    newton = optimal_output_feedback(A, B, C, Q, R, X0, method="newton", rtol=rtol)
    t_newton = time.perf_counter() - t0
    # Estimate how many reference iterations fit the budget from a short probe run.
    t0 = time.perf_counter()
    probe = optimal_output_feedback(A, B, C, Q, R, X0, method="moerder-calise", rtol=rtol,
                                    maxiter=20)
    t_probe = time.perf_counter() - t0
    if probe.converged:
        mc, t_mc = probe, t_probe
    else:
        budget = max(20, int(20 * mc_seconds / max(t_probe, 1e-9)))
        t0 = time.perf_counter()
        mc = optimal_output_feedback(A, B, C, Q, R, X0, method="moerder-calise", rtol=rtol,
                                     maxiter=budget)
        t_mc = time.perf_counter() - t0
    t_lyap = lyapunov_time(A - B @ newton.G @ C)
    return {
        "problem": name,
        "n": A.shape[0],
        "m=r": B.shape[1],
        "newton solves": newton.lyapunov_solves,
        "MC solves": mc.lyapunov_solves,
        "solves ratio MC/newton": mc.lyapunov_solves / newton.lyapunov_solves,
        "newton Schur": newton.schur_factorizations,
        "MC Schur": mc.schur_factorizations,
        "newton eig": newton.eigendecompositions,
        "newton iterations": newton.iterations,
        "MC iterations": mc.iterations,
        "newton time [s]": t_newton,
        "MC time [s]": t_mc,
        "time ratio MC/newton": t_mc / t_newton,
        "newton converged": newton.converged,
        "MC converged": mc.converged,
        "(J_MC - J_newton)/J_newton": (mc.J - newton.J) / newton.J,
        "newton cost / t_lyap": t_newton / t_lyap,
    }


def _non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 100, 200, 400])
    parser.add_argument("--mc-seconds", type=float, default=120.0,
                        help="time budget of the reference iteration per problem")
    parser.add_argument("--rtol", type=float, default=1e-10)
    parser.add_argument("--rho", type=float, nargs="+", default=[1.0, 1e-2],
                        help="input weights R = rho I of the random problems")
    parser.add_argument("--seeds", type=_non_negative, default=0,
                        help="also run this many more random systems per size and R (seeds "
                        "1000 + k) and summarize the solve ratios: min, median, max")
    args = parser.parse_args(argv)

    rows = []
    ex = load_paper_example()
    rows.append(run("paper Q(a)", ex.A, ex.B, ex.C, ex.Q["a"], ex.R, ex.X0, rtol=args.rtol,
                    mc_seconds=args.mc_seconds))
    print(rows[-1], file=sys.stderr, flush=True)
    io = {10: 2, 50: 4, 100: 6, 200: 8, 400: 10}
    for n in args.sizes:
        m = io.get(n, max(2, min(10, n // 40)))
        for rho in args.rho:
            rows.append(run(f"modal n={n} R={rho:g}I", *modal_system(n, m, seed=n, rho=rho),
                            rtol=args.rtol, mc_seconds=args.mc_seconds))
            print(rows[-1], file=sys.stderr, flush=True)
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 250, "display.max_columns", 30,
                           "display.float_format", "{:.4g}".format):
        print(table.to_string(index=False))
    print()
    print(table.to_markdown(index=False, floatfmt=".4g"))
    if args.seeds > 0:
        print()
        print(seed_summary(args.sizes, args.rho, args.seeds, io, rtol=args.rtol,
                           mc_seconds=args.mc_seconds).to_markdown(index=False, floatfmt=".3g"))
    return 0


def seed_summary(sizes, rhos, seeds: int, io, *, rtol: float, mc_seconds: float) -> pd.DataFrame:
    """Solve ratios over ``seeds`` random systems per size and R: how typical one seed is.

    ``MC solves min`` shows how easy the easiest problem was for the reference: a method that
    needs the cost and gradient at its final gain (two solves) cannot be 10x below a reference
    that converges in fewer than 20. Newton's other O(n^3) work, one eigendecomposition per
    iterate, is not in the solve count: ``newton eig max`` and the time ratio show it.
    ``all converged`` is False when a reference run hit its budget (its ratio is then a lower
    bound).
    """
    rows = []
    for n in sizes:
        m = io.get(n, max(2, min(10, n // 40)))
        for rho in rhos:
            runs = [run(f"n={n}", *modal_system(n, m, seed=1000 + k, rho=rho), rtol=rtol,
                        mc_seconds=mc_seconds) for k in range(seeds)]
            ratio = np.array([r["solves ratio MC/newton"] for r in runs])
            time_ratio = np.array([r["time ratio MC/newton"] for r in runs])
            rows.append({
                "n": n, "m=r": m, "R": f"{rho:g} I", "seeds": seeds,
                "ratio min": ratio.min(), "ratio median": float(np.median(ratio)),
                "ratio max": ratio.max(), "seeds >= 10x": int(np.sum(ratio >= 10)),
                "time ratio median": float(np.median(time_ratio)),
                "all converged": all(r["newton converged"] and r["MC converged"]
                                     for r in runs),
                "newton solves max": max(r["newton solves"] for r in runs),
                "newton eig max": max(r["newton eig"] for r in runs),
                "MC solves min": min(r["MC solves"] for r in runs),
                "max (J_MC - J_newton)/J_newton": max(r["(J_MC - J_newton)/J_newton"]
                                                      for r in runs),
            })
            print(rows[-1], file=sys.stderr, flush=True)
    return pd.DataFrame(rows)


if __name__ == "__main__":
    sys.exit(main())
