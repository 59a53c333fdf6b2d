"""Benchmark: equation-error identification time against model size (element parameters).

A fixed-free spring-mass chain of n DOFs: one mass element per node, one spring per link, a
damping basis of one stiffness-proportional term per spring and two discrete dampers (3 n
parameters). The truth has scattered element factors and non-proportional damping; the 10 lowest
modes are "measured" at every DOF (noise-free for the exact method, 0.1 % shape noise for the
least-squares one). Each case is solved by the sparse solver and, where its dense constraint
matrix is allowed (``ident.update`` refuses more than 5e7 entries), by the dense SVD/QR
baseline, in the same run; the table gives the best of ``--repeat`` times (one run above 300
DOFs), their ratio, the largest relative eigenvalue error of the identified model against the
truth and the largest difference of the two solvers' K relative to max |K|. (With white shape
noise at every DOF the least-squares eigenvalue error grows with n: the Rayleigh condition,
Eq. U6 of ``ident.update``, is exact to second order in the shape error, but the high-frequency
content of white noise enters that second order amplified by (omega_j / omega_i)^2.)

Run: ``python benchmarks/bench_update.py [--sizes 10 30 100 300 1000] [--repeat 3]``.
BLAS runs single-threaded (set before numpy is imported) so that timings on a shared machine
compare like with like.
"""

from __future__ import annotations

import argparse
import os
import time

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.sparse  # noqa: E402
import scipy.sparse.linalg  # noqa: E402

from ident.update.equation_error import _MAX_DENSE_ENTRIES, update_matrices  # noqa: E402

N_MODES = 10


def chain(n: int, rng: np.random.Generator):
    """Element matrices of the chain and its truth (M, C, K) as sparse matrices."""
    def unit(rows, cols, vals):
        return scipy.sparse.coo_array((vals, (rows, cols)), shape=(n, n))

    Ms = [unit([e], [e], [1.0]) for e in range(n)]
    Ks = [unit([0], [0], [100.0])] + [
        unit([e - 1, e - 1, e, e], [e - 1, e, e - 1, e], 100.0 * np.array([1.0, -1, -1, 1]))
        for e in range(1, n)
    ]
    Ds = [*Ks[1:], unit([0], [0], [1.0]), unit([n // 2], [n // 2], [1.0])]
    a = rng.uniform(0.9, 1.1, n)
    b = rng.uniform(0.8, 1.2, n)
    c = np.concatenate([1e-3 * rng.uniform(0.5, 1.5, n - 1), [0.8, 0.4]])
    truth = tuple(
        sum(x * E for x, E in zip(coef, mats, strict=True)).tocsc()
        for coef, mats in ((a, Ms), (c, Ds), (b, Ks))
    )
    return (Ms, Ks, Ds), truth


def lowest_modes(M, C, K, k: int):
    """The k lowest complex modes, by shift-invert Arnoldi about the undamped frequencies."""
    n = M.shape[0]
    if n <= 50:
        Md, Cd, Kd = (X.toarray() for X in (M, C, K))
        Zd, Id = np.zeros((n, n)), np.eye(n)
        w, V = scipy.linalg.eig(np.block([[Zd, Id], [-Kd, -Cd]]), np.block([[Id, Zd], [Zd, Md]]))
        up = np.flatnonzero(w.imag > 0)
        up = up[np.argsort(np.abs(w[up]))][:k]
        return w[up], V[:n, up]
    w2 = np.sort(scipy.sparse.linalg.eigsh(K, k=k, M=M, sigma=0, return_eigenvectors=False))
    I = scipy.sparse.eye_array(n, format="csc")
    Z = scipy.sparse.csc_array((n, n))
    A = scipy.sparse.block_array([[Z, I], [-K, -C]], format="csc").astype(complex)
    B = scipy.sparse.block_array([[I, Z], [Z, M]], format="csc").astype(complex)
    lam, phi = [], []
    for w in np.sqrt(w2):
        val, vec = scipy.sparse.linalg.eigs(A, k=1, M=B, sigma=1j * w)
        lam.append(val[0])
        phi.append(vec[:n, 0])
    return np.array(lam), np.column_stack(phi)


def run(n: int, method: str, repeat: int) -> dict:
    rng = np.random.default_rng(n)
    (Ms, Ks, Ds), (M, C, K) = chain(n, rng)
    lam, phi = lowest_modes(M, C, K, N_MODES)
    if method == "least-squares":
        phi = phi + 1e-3 * np.abs(phi).max(axis=0) * (
            rng.standard_normal(phi.shape) + 1j * rng.standard_normal(phi.shape)
        )
    M0 = sum(Ms).toarray()
    K0 = sum(Ks).toarray()
    C0 = np.zeros((n, n))
    n_params = len(Ms) + len(Ks) + len(Ds)
    rows = 2 * n * N_MODES
    row = {"n [-]": n, "method": method, "parameters [-]": n_params, "equations [-]": rows}
    results = {}
    for solver in ("sparse", "dense"):
        if solver == "dense" and rows * n_params > _MAX_DENSE_ENTRIES:
            row["dense [s]"] = np.nan
            continue
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = update_matrices(
                M0, C0, K0, lam, phi, parametrization="element", method=method,
                mass_elements=Ms, stiffness_elements=Ks, damping_basis=Ds, solver=solver,
            )
            best = min(best, time.perf_counter() - t0)
        row[f"{solver} [s]"] = best
        results[solver] = res
        if solver == "sparse":
            row["eig error [-]"] = float(np.max(np.abs(res.lam_identified - lam) / np.abs(lam)))
            row["converged"] = res.converged
    row["dense / sparse [-]"] = row["dense [s]"] / row["sparse [s]"]
    if "dense" in results:
        Kd, Ks_ = results["dense"].K, results["sparse"].K
        row["|K dense - K sparse| [-]"] = float(np.abs(Kd - Ks_).max() / np.abs(Kd).max())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 30, 100, 300, 1000])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    rows = [
        run(n, method, args.repeat if n <= 300 else 1)
        for method in ("exact", "least-squares")
        for n in args.sizes
    ]
    table = pd.DataFrame(rows)
    print(table.to_markdown(index=False, floatfmt=".3g"))


if __name__ == "__main__":
    main()
