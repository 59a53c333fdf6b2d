"""Benchmark: ``piezo beam`` from 1,000 to 10,000 elements against a plain sparse baseline, and
where round-off overtakes discretization error (issue 15).

Three parts, in one run:

1. **Scale** (``--sizes``, default 1k, 2k, 5k, 10k elements). The paper's beam
   (data/beam/paper_beam.toml) meshed with ``max_element_length = L / N`` (the patch edges add
   two nodes), run as ``python -m design beam FILE [--reduction R]`` in a subprocess, against the
   baseline in a subprocess of its own: ``python bench_beam.py --baseline N``, a plain
   scipy.sparse assembly of N Hermite elements of the same cantilever and ``eigsh`` for five
   modes (the numbers any FE script would compute; it reads no file and prints no table). Wall
   time (best of ``--repeats``) and peak resident memory (``os.wait4``'s ru_maxrss, which
   includes the interpreter and its imports) of each; the ratio piezo/baseline; and, for the
   growth from 1k to 10k, the increase of time and memory per added element. The same work
   in-process (``build_fe`` + ``model_modes`` against the baseline function), without the
   interpreter's start, shows the time per element.
2. **Acceptance A** (``--acceptance-sizes``, default 500 to 10,000). The first five
   frequencies of ``piezo beam`` on the paper's beam (``model_modes`` on its description, the
   function the command prints; checked once against its printed table), of the baseline, and
   of the baseline refined by this file's own Rayleigh-Ritz (:func:`baseline_refined`, the
   stiffness from element curvatures), each against an accurate reference: the Euler-Bernoulli
   closed form, which at these sizes is the exact FE frequency to the h^4 discretization error
   printed beside it (under 3e-11 from 1,000 elements on). The rounding of an assembled Hermite
   stiffness moves the first eigenvalue by ~2e-17 N^4 in either code; the refined frequencies
   are free of it.
3. **Crossover** (``--accuracy-sizes``). The uniform cantilever (the paper's beam without
   patches) from 10 to 10,000 elements, full model: the error of the first five frequencies
   against the closed form, unrefined and refined (``model_modes(refine=...)``). The
   discretization error falls as h^4; round-off grows as N^4 unrefined and as N^8 refined (the
   Ritz values are second order in the eigenvectors' error); the size with the smallest error
   is where one overtakes the other, mode by mode.

Run:  OPENBLAS_NUM_THREADS=1 python benchmarks/bench_beam.py [--sizes 1000 2000 5000 10000]
      [--repeats 3] [--reductions guyan none] [--only scale|accuracy]
(one BLAS thread for both sides: SuperLU and ARPACK are single-threaded, and on a shared machine
threads spend their time in contention). ``--baseline N`` runs the baseline alone.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "data" / "beam" / "paper_beam.toml"
N_MODES = 5

# the paper's beam: aluminium 6061-T6, 22.86 x 1.65 x 0.44 cm (data/beam/paper_beam.toml)
E, RHO, B, H, LENGTH = 68.9e9, 2700.0, 0.0165, 0.0044, 0.2286


def baseline(n_elements: int, *, vectors: bool = False):
    """Plain scipy.sparse Hermite assembly of the clamped-free beam + eigsh: omega [rad/s].

    ``vectors=True``: ``(omega, phi, M)``, phi on the free DOFs (w_1, theta_1, ...), for
    :func:`baseline_refined`.
    """
    import scipy.sparse
    import scipy.sparse.linalg

    EI, rhoA, h = E * B * H**3 / 12, RHO * B * H, LENGTH / n_elements
    k = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                              [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    m = rhoA * h / 420 * np.array([[156, 22 * h, 54, -13 * h],
                                   [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                   [54, 13 * h, 156, -22 * h],
                                   [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    dofs = 2 * np.arange(n_elements)[:, None] + np.arange(4)
    rows, cols = np.repeat(dofs, 4, axis=1).ravel(), np.tile(dofs, 4).ravel()
    n = 2 * (n_elements + 1)
    K = scipy.sparse.coo_array((np.tile(k.ravel(), n_elements), (rows, cols)), shape=(n, n))
    M = scipy.sparse.coo_array((np.tile(m.ravel(), n_elements), (rows, cols)), shape=(n, n))
    K, M = K.tocsc()[2:, 2:], M.tocsc()[2:, 2:]
    out = scipy.sparse.linalg.eigsh(K, k=N_MODES, M=M, sigma=-EI / (rhoA * LENGTH**4),
                                    which="LM", return_eigenvectors=vectors)
    if not vectors:
        return np.sqrt(np.sort(out))
    lam, phi = out
    order = np.argsort(lam)
    return np.sqrt(lam[order]), phi[:, order], M


def baseline_refined(n_elements: int) -> np.ndarray:
    """The baseline's eigenvectors refined by Rayleigh-Ritz, the stiffness from curvatures.

    Written here, independent of ident.fe.refinement (another formula for the same energy):
    on an element of length h the curvature of the Hermite cubic is linear between its end
    values ``k_a = (6 (w_b - w_a) - h (4 theta_a + 2 theta_b)) / h^2`` and
    ``k_b = (-6 (w_b - w_a) + h (2 theta_a + 4 theta_b)) / h^2``, so
    ``phi_e^T k_e phi_e = EI h (k_a^2 + k_a k_b + k_b^2) / 3``: a sum of positive terms computed
    from differences of neighbouring DOFs, without the cancellation of the assembled K (whose
    rounding alone moves the first eigenvalue by ~2e-17 N^4). The Ritz values on the span of
    the computed vectors are second order in their error.
    """
    import scipy.linalg

    _, phi, M = baseline(n_elements, vectors=True)
    EI, h = E * B * H**3 / 12, LENGTH / n_elements
    full = np.vstack([np.zeros((2, N_MODES)), phi])  # clamped node 0
    w, t = full[0::2], full[1::2]
    dw, ta, tb = w[1:] - w[:-1], t[:-1], t[1:]
    k_a = (6 * dw - h * (4 * ta + 2 * tb)) / h**2
    k_b = (-6 * dw + h * (2 * ta + 4 * tb)) / h**2
    K_hat = EI * h / 3 * (np.einsum("ei,ej->ij", k_a, k_a) + np.einsum("ei,ej->ij", k_b, k_b)
                          + 0.5 * (np.einsum("ei,ej->ij", k_a, k_b)
                                   + np.einsum("ei,ej->ij", k_b, k_a)))
    M_hat = phi.T @ (M @ phi)
    return np.sqrt(scipy.linalg.eigh(K_hat, 0.5 * (M_hat + M_hat.T), eigvals_only=True))


def cantilever_omega(n: int) -> np.ndarray:
    """Euler-Bernoulli cantilever frequencies, rad/s (roots of cos x cosh x + 1 = 0)."""
    from scipy.optimize import brentq

    f = lambda x: math.cos(x) * math.cosh(x) + 1  # noqa: E731
    # to full precision (brentq's default xtol, 2e-12 absolute, is 1e-12 relative on mode 1)
    roots = [brentq(f, (k + 0.5) * math.pi - 0.6, (k + 0.5) * math.pi + 0.6, xtol=1e-15,
                    rtol=4 * np.finfo(float).eps) for k in range(n)]
    EI, rhoA = E * B * H**3 / 12, RHO * B * H
    return np.array(roots) ** 2 * math.sqrt(EI / (rhoA * LENGTH**4))


def run(argv: list[str], repeats: int) -> tuple[float, float]:
    """(best wall time [s], largest peak RSS [MB]) of a subprocess over repeats."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
    best, peak = math.inf, 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t
        err = proc.stderr.read().decode() if proc.stderr else ""
        proc.stderr.close() if proc.stderr else None
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({proc.returncode}): {err}")
        best = min(best, wall)
        peak = max(peak, usage.ru_maxrss / 1024)  # Linux: kilobytes
    return best, peak


def scale(sizes: list[int], repeats: int, reductions: list[str]) -> None:
    import pandas as pd

    text = PAPER.read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            path = Path(tmp) / f"beam{n}.toml"
            path.write_text(text.replace(
                "[boundary.left]", f"[mesh]\nmax_element_length = {LENGTH / n!r}\n\n"
                "[boundary.left]", 1))
            t_b, m_b = run([sys.executable, __file__, "--baseline", str(n)], repeats)
            row = {"elements": n, "baseline [s]": t_b, "baseline [MB]": m_b}
            for red in reductions:
                t, m = run([sys.executable, "-m", "design", "beam", str(path),
                            "--reduction", red], repeats)
                row.update({f"{red} [s]": t, f"{red} [MB]": m, f"{red}/baseline time": t / t_b})
            rows.append(row)
            print(f"done: {n} elements", flush=True)
    table = pd.DataFrame(rows)
    print("\n## piezo beam against the plain sparse baseline (wall time best of "
          f"{repeats}, peak RSS)\n")
    print(table.to_markdown(index=False, floatfmt=".3g"))
    first = table.iloc[0]
    growth = []
    for _, row in table.iloc[1:].iterrows():
        dn = row["elements"] - first["elements"]
        g = {"from - to": f"{int(first['elements'])} - {int(row['elements'])}"}
        for red in ["baseline", *reductions]:
            g[f"{red} [ms / 1k el]"] = 1e6 * (row[f"{red} [s]"] - first[f"{red} [s]"]) / dn
            g[f"{red} [KB / el]"] = 1024 * (row[f"{red} [MB]"] - first[f"{red} [MB]"]) / dn
        growth.append(g)
    print("\n## Growth above the smallest size: time and memory per added element "
          "(constant = linear)\n")
    print(pd.DataFrame(growth).to_markdown(index=False, floatfmt=".3g"))


def compute(sizes: list[int], repeats: int, reductions: list[str]) -> None:
    """In-process: the model's work without the interpreter's start (time linear in N)."""
    import warnings

    import pandas as pd

    from ident.fe.beam import MeshRoundoffWarning, build_fe, model_modes
    from ident.fe.description import load_description

    text = PAPER.read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRoundoffWarning)
        for n in sizes:
            path = Path(tmp) / f"beam{n}.toml"
            path.write_text(text.replace(
                "[boundary.left]", f"[mesh]\nmax_element_length = {LENGTH / n!r}\n\n"
                "[boundary.left]", 1))
            row: dict[str, float] = {"elements": n}
            row["baseline [s]"] = best(lambda n=n: baseline(n), repeats)
            for red in reductions:
                row[f"{red} [s]"] = best(lambda red=red, p=path: model_modes(
                    build_fe(load_description(p)), reduction=red, n_modes=N_MODES), repeats)
                row[f"{red}/baseline"] = row[f"{red} [s]"] / row["baseline [s]"]
            rows.append(row)
    table = pd.DataFrame(rows)
    for col in ["baseline [s]", *(f"{red} [s]" for red in reductions)]:
        table[col.replace("[s]", "[us / el]")] = 1e6 * table[col] / table["elements"]
    print(f"\n## In-process: read, mesh, assemble, first {N_MODES} modes (best of {repeats}); "
          "time per element constant = linear\n")
    print(table.to_markdown(index=False, floatfmt=".3g"))


def best(fn, repeats: int) -> float:
    """Best wall time of ``fn()`` over repeats, s."""
    out = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t)
    return out


def _paper_fe(n: int, *, patches: bool):
    """``build_fe`` of the paper's beam with ``max_element_length = L / n`` (as ``piezo beam``
    reads it), or of the same beam without its patches (a uniform mesh of n elements)."""
    import warnings

    from ident.fe.beam import MeshRoundoffWarning, build_fe
    from ident.fe.description import load_description, parse_description

    raw = load_description(PAPER).to_dict()
    if not patches:
        raw.pop("patches")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRoundoffWarning)
        return build_fe(parse_description({**raw, "mesh": {"max_element_length": LENGTH / n}},
                                          source=str(PAPER)))


def _modes(fe, reduction: str, *, refine: bool) -> np.ndarray:
    import warnings

    from ident.fe.beam import MeshRoundoffWarning, model_modes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRoundoffWarning)
        return model_modes(fe, reduction=reduction, n_modes=N_MODES, refine=refine).omega


def crossover(sizes: list[int]) -> None:
    """Error against the closed form, refined and not: where round-off overtakes."""
    import pandas as pd

    exact = cantilever_omega(N_MODES)
    rows = []
    for n in sizes:
        fe = _paper_fe(n, patches=False)
        for label, refine in (("unrefined", False), ("refined", True)):
            err = np.abs(_modes(fe, "none", refine=refine) / exact - 1)
            rows.append({"elements": n, "frequencies": label,
                         **{f"mode {k + 1}": err[k] for k in range(N_MODES)}})
    table = pd.DataFrame(rows)
    print("\n## Uniform cantilever (the paper's beam without patches), full model: relative "
          "error of the first five frequencies against the Euler-Bernoulli closed form "
          "(model_modes, refine=False / True)\n")
    print(table.to_markdown(index=False, floatfmt=".2g"))
    for label in ("unrefined", "refined"):
        t = table[table["frequencies"] == label]
        best = {f"mode {k + 1}": int(t.loc[t[f"mode {k + 1}"].idxmin(), "elements"])
                for k in range(N_MODES)}
        print(f"\nmost accurate mesh, {label} (round-off overtakes discretization there): {best}")


def acceptance(sizes: list[int]) -> None:
    """Issue 15, line A: piezo beam's frequencies, the baseline's, and an accurate reference.

    The reference is the Euler-Bernoulli closed form: the discretization error of the Hermite
    element falls as h^4 (estimated below from a 100-element mesh, where round-off is far
    smaller) and is under 3e-11 on all five modes from 1,000 elements on, so at these sizes the
    closed form is the exact FE frequency to that. ``piezo beam``'s frequencies are those of
    ``model_modes`` on its description (the function it prints, checked once below against
    its printed table): the paper's beam with max_element_length = L/N, whose patch edges add
    two nodes (patches neither stiffen nor load the beam: include_patch_* = false), so the same
    cantilever on N + 2 elements; ``none`` is the same model as the baseline (full, clamped-free),
    ``guyan`` (the CLI's default) condenses the translations and differs by its own error.
    """
    import pandas as pd

    exact = cantilever_omega(N_MODES)
    coarse = _modes(_paper_fe(100, patches=False), "none", refine=True)
    disc_100 = np.abs(coarse / exact - 1)
    rows = []
    for n in sizes:
        fe = _paper_fe(n, patches=True)
        base, base_ref = baseline(n), baseline_refined(n)
        cli = _modes(fe, "none", refine=True)
        values = {
            "baseline": base, "baseline refined (this file's Ritz)": base_ref,
            "piezo beam --reduction none": cli,
            "piezo beam --reduction none, unrefined": _modes(fe, "none", refine=False),
            "piezo beam --reduction serep": _modes(fe, "serep", refine=True),
            "piezo beam (guyan)": _modes(fe, "guyan", refine=True),
        }
        rows.append({"elements": n, "quantity": "h^4 discretization estimate",
                     **{f"mode {k + 1}": disc_100[k] * (100 / n) ** 4 for k in range(N_MODES)}})
        for label, v in values.items():
            rows.append({"elements": n, "quantity": f"|{label} / reference - 1|",
                         **{f"mode {k + 1}": abs(v[k] / exact[k] - 1) for k in range(N_MODES)}})
        for label, ref in (("baseline", base), ("baseline refined", base_ref)):
            rows.append({"elements": n, "quantity": f"|piezo beam none / {label} - 1|",
                         **{f"mode {k + 1}": abs(cli[k] / ref[k] - 1) for k in range(N_MODES)}})
    table = pd.DataFrame(rows)
    print("\n## Acceptance A: first five frequencies against the closed form (reference), "
          "piezo beam against the baseline\n")
    print(table.to_markdown(index=False, floatfmt=".2g"))
    if 1000 in sizes:
        _cli_prints_model_modes(1000)


def _cli_prints_model_modes(n: int) -> None:
    """piezo beam --reduction none prints model_modes' frequencies (to its 6 digits)."""
    text = PAPER.read_text()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"beam{n}.toml"
        path.write_text(text.replace(
            "[boundary.left]", f"[mesh]\nmax_element_length = {LENGTH / n!r}\n\n"
            "[boundary.left]", 1))
        env = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1"}
        out = subprocess.run([sys.executable, "-m", "design", "beam", str(path), "--reduction",
                              "none"], env=env, capture_output=True, text=True, check=True).stdout
    table = out.split("frequencies:")[1].splitlines()[2:2 + N_MODES]
    printed = np.array([float(line.split()[1]) for line in table])
    mine = _modes(_paper_fe(n, patches=True), "none", refine=True)
    gap = float(np.max(np.abs(printed / mine - 1)))
    print(f"\npiezo beam --reduction none at {n} elements prints model_modes' frequencies: "
          f"max |printed / model_modes - 1| = {gap:.1e} (6 significant digits: <= 5e-6)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 2000, 5000, 10000])
    parser.add_argument("--accuracy-sizes", type=int, nargs="+",
                        default=[10, 20, 50, 100, 200, 500, 1000, 1500, 2000, 3000, 4000, 5000,
                                 7000, 10000])
    parser.add_argument("--acceptance-sizes", type=int, nargs="+",
                        default=[500, 1000, 2000, 5000, 10000])
    parser.add_argument("--only", choices=("scale", "accuracy"),
                        help="run one part only (default: both)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--reductions", nargs="+", default=["guyan", "none"],
                        choices=("guyan", "serep", "none"))
    parser.add_argument("--baseline", type=int, metavar="N", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.baseline is not None:
        print(baseline(args.baseline))
        return
    if args.only != "accuracy":
        scale(args.sizes, args.repeats, args.reductions)
        compute(args.sizes, args.repeats, args.reductions)
    if args.only != "scale":
        acceptance(args.acceptance_sizes)
        crossover(args.accuracy_sizes)


if __name__ == "__main__":
    main()
