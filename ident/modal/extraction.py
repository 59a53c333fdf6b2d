"""Modal parameter extraction: poly-reference LSCF (PolyMAX) with LSFD, ERA, stabilization.

Two estimators of the poles ``lam`` (complex eigenvalues, 1/s):

* :func:`lscf` fits, for every model order ``n`` of a stabilization sweep, the right matrix-fraction
  model ``H(w) = N(z) D(z)^{-1}`` with ``z = exp(j w dt)`` and a real matrix polynomial
  ``D(z) = sum_j alpha_j z^j`` (``alpha_n = I``) by linear least squares on the reduced normal
  equations; the poles are ``lam = ln(z_r) / dt`` from the block companion matrix of ``D^T``,
  whose eigenvectors give the participation factors (Peeters et al. 2004; Guillaume et al. 2003).
* :func:`era` realizes ``(A, C)`` from a block Hankel matrix of impulse responses or free decays
  by a truncated SVD (Juang and Pappa 1985); ``lam = fs ln(eig(A))``.

For both, poles are classified from order to order (frequency, damping and vector stable) and
the stable physical poles are selected automatically by :func:`select_poles` with the criteria of
:class:`SelectionCriteria`; the mode shapes then come from a least-squares fit of the residues
with the selected poles fixed (LSFD in the frequency domain, its time-domain counterpart for
ERA) and a rank-one split of each residue matrix ``R_r = phi_r L_r^T``.

References
----------
B. Peeters, H. Van der Auweraer, P. Guillaume, J. Leuridan, "The PolyMAX frequency-domain method:
a new standard for modal parameter estimation?", *Shock and Vibration* 11 (2004) 395-409.

P. Guillaume, P. Verboven, S. Vanlanduit, H. Van der Auweraer, B. Peeters, "A poly-reference
implementation of the least-squares complex frequency-domain estimator", IMAC XXI, 2003.

J.-N. Juang, R. S. Pappa, "An eigensystem realization algorithm for modal parameter
identification and model reduction", *J. Guidance, Control, and Dynamics* 8(5) (1985) 620-627.

R. S. Pappa, K. B. Elliott, A. Schenk, "Consistent-mode indicator for the eigensystem realization
algorithm", *J. Guidance, Control, and Dynamics* 16(5) (1993) 852-858 (modal phase collinearity).

R. J. Allemang, "The modal assurance criterion - twenty years of use and abuse", *Sound and
Vibration* 37(8) (2003) 14-21.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from ident.foundation.errors import InputError, NumericalError
from ident.foundation.limits import check_size
from ident.foundation.validation import ShapeError, as_float_array, check_choice
from ident.recording.datasets import FRFData, ModalResult

__all__ = [
    "METHODS",
    "STATUS_LABELS",
    "PoleCluster",
    "SelectionCriteria",
    "StabilizationDiagram",
    "era",
    "extract_modes",
    "impulse_response",
    "local_lsfd",
    "lscf",
    "lscf_diagram",
    "lsfd",
    "lsfd_pseudo_mode",
    "mac",
    "modes_from_state_space",
    "mpc",
    "pole_clusters",
    "real_normal_shapes",
    "refine_poles",
    "select_poles",
    "varpro_poles",
]

METHODS = ("lscf", "era")

#: Stability classes of a pole against the previous model order: new (not stable), stable in
#: frequency, in frequency and damping, in frequency and vector, in all three.
STATUS_LABELS = ("o", "f", "fd", "fv", "s")


# ---------------------------------------------------------------------------------------------
# Indicators
# ---------------------------------------------------------------------------------------------
def mac(phi_a: np.ndarray, phi_b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between the columns of two sets of (complex) vectors.

    Parameters
    ----------
    phi_a : (p, na) or (p,) array_like
    phi_b : (p, nb) or (p,) array_like

    Returns
    -------
    (na, nb) ndarray
        ``|a^H b|^2 / ((a^H a)(b^H b))`` in [0, 1] (Allemang 2003).
    """
    a = np.atleast_2d(np.asarray(phi_a, dtype=complex).T).T
    b = np.atleast_2d(np.asarray(phi_b, dtype=complex).T).T
    if a.shape[0] != b.shape[0]:
        raise ShapeError(f"mac needs vectors of equal length, got {a.shape[0]} and {b.shape[0]}")
    num = np.abs(a.conj().T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, 0.0)


def real_normal_shapes(phi: np.ndarray) -> np.ndarray:
    """Real normal-mode approximation of complex shapes: each column rotated to its best real
    phase, then its real part, scaled to a largest component of +1.

    The rotation ``exp(-i theta)`` with ``theta = arg(sum phi_j^2) / 2`` maximizes
    ``|Re(phi e^-i theta)|^2`` (the shape's principal real direction). For lightly, nearly
    classically damped structures (MPC close to 1, :func:`mpc`) it is the normal mode the complex
    one would be without the damping's coupling.
    """
    P = np.atleast_2d(np.asarray(phi, dtype=complex).T).T
    out = np.empty(P.shape)
    for r in range(P.shape[1]):
        v = P[:, r] * np.exp(-0.5j * np.angle(np.sum(P[:, r] ** 2)))
        v = v.real
        out[:, r] = v / v[np.argmax(np.abs(v))]
    return out


def mpc(phi: np.ndarray) -> np.ndarray:
    """Modal phase collinearity of each column: 1 for a real (monophase) shape, 0 for circular.

    ``MPC = ((s1 - s2) / (s1 + s2))^2`` with ``s1 >= s2`` the eigenvalues of the covariance of the
    real and imaginary parts (an equivalent form of Pappa et al. 1993).
    """
    P = np.atleast_2d(np.asarray(phi, dtype=complex).T).T
    out = np.empty(P.shape[1])
    for r in range(P.shape[1]):
        re, im = P[:, r].real, P[:, r].imag
        S = np.array([[re @ re, re @ im], [re @ im, im @ im]])
        s = np.linalg.eigvalsh(S)
        tot = s.sum()
        out[r] = ((s[1] - s[0]) / tot) ** 2 if tot > 0 else 0.0
    return out


def _normalize(phi: np.ndarray, L: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """Scale each shape so that its largest component is 1; ``L`` takes the inverse scale."""
    phi = phi.copy()
    L = None if L is None else L.copy()
    for r in range(phi.shape[1]):
        k = np.argmax(np.abs(phi[:, r]))
        c = phi[k, r]
        if c != 0:
            phi[:, r] /= c
            phi[k, r] = 1.0  # exactly (c / c may carry a negative zero imaginary part)
            if L is not None:
                L[r] *= c
    return phi, L


# ---------------------------------------------------------------------------------------------
# Result types
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SelectionCriteria:
    """Documented criteria for the automatic selection of stable physical poles.

    A pole at model order ``n`` is compared with the nearest pole (in frequency) at the previous
    order of the sweep. It is

    * *frequency stable* when ``|f - f_prev| <= tol_f f_prev``,
    * *damping stable* when ``|zeta - zeta_prev| <= tol_zeta zeta_prev``,
    * *vector stable* when ``MAC(v, v_prev) >= mac_min`` (participation vectors for LSCF, mode
      shapes for ERA).

    Only physical poles enter the diagram: ``Im(lam) > 0``, ``0 < zeta <= zeta_max`` and
    ``fmin <= f <= fmax``. Poles stable in all three are grouped into clusters (same frequency
    within ``tol_f`` and vectors within ``mac_min``); a cluster with at least ``min_stable``
    members is a mode. Its pole is the median frequency and damping of its members at the upper
    half of its orders (the most refined fits). Modes whose fitted shape has a modal phase
    collinearity below ``mpc_min`` are rejected as computational.

    Attributes
    ----------
    tol_f : float
        Relative frequency tolerance (default 1 %).
    tol_zeta : float
        Relative damping tolerance (default 5 %).
    mac_min : float
        Minimum MAC of the vectors (default 0.98).
    min_stable : int or None
        Minimum cluster size; ``None``: a quarter of the orders, at least 3.
    zeta_max : float
        Largest physical damping ratio (default 0.2).
    mpc_min : float
        Smallest modal phase collinearity of a physical mode (default 0.5).
    """

    tol_f: float = 0.01
    tol_zeta: float = 0.05
    mac_min: float = 0.98
    min_stable: int | None = None
    zeta_max: float = 0.2
    mpc_min: float = 0.5

    def __post_init__(self) -> None:
        for name in ("tol_f", "tol_zeta", "zeta_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive, got {v}")
        for name in ("mac_min", "mpc_min"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"{name} must be in [0, 1], got {v}")
        if self.min_stable is not None and int(self.min_stable) < 1:
            raise InputError(f"min_stable must be >= 1, got {self.min_stable}")

    def stable_count(self, n_orders: int) -> int:
        """The minimum cluster size for a sweep over ``n_orders`` orders."""
        if self.min_stable is not None:
            return int(self.min_stable)
        return max(3, n_orders // 4)


@dataclass(frozen=True, eq=False)
class StabilizationDiagram:
    """Physical poles over a sweep of model orders and their stability classes.

    Attributes
    ----------
    orders : tuple of int
        Model orders of the sweep (LSCF: polynomial order; ERA: state dimension).
    lam : tuple of ndarray
        For each order, the physical poles (complex, 1/s), ``Im(lam) > 0``.
    vectors : tuple of ndarray
        For each order, ``(len(lam), q)`` vectors compared between orders: participation factors
        (LSCF, ``q = m``) or mode shapes (ERA, ``q = l``).
    status : tuple of ndarray of int
        For each order, the index into :data:`STATUS_LABELS` of every pole.
    fmin, fmax : float
        Band [Hz].
    method : str
        ``"lscf"`` or ``"era"``.
    criteria : SelectionCriteria
    """

    orders: tuple[int, ...]
    lam: tuple[np.ndarray, ...]
    vectors: tuple[np.ndarray, ...]
    status: tuple[np.ndarray, ...]
    fmin: float
    fmax: float
    method: str
    criteria: SelectionCriteria

    def to_dataframe(self) -> pd.DataFrame:
        """One row per pole: ``order``, ``f [Hz]``, ``zeta [-]``, ``status``."""
        rows = []
        for n, lam, st in zip(self.orders, self.lam, self.status, strict=True):
            for p, s in zip(lam, st, strict=True):
                w = abs(p)
                rows.append((n, w / (2 * np.pi), -p.real / w, STATUS_LABELS[s]))
        return pd.DataFrame(rows, columns=["order", "f [Hz]", "zeta [-]", "status"])


def modes_from_state_space(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    *,
    dof_labels: Sequence[str] | None = None,
    input_labels: Sequence[str] | None = None,
    source: str = "model",
) -> ModalResult:
    """The exact modes of ``x' = A x + B u``, ``y = C x`` at the outputs (the truth of a test).

    ``H(s) = sum_r (C psi_r)(l_r^T B) / (s - lam_r)`` with right eigenvectors ``psi_r`` and the rows
    ``l_r^T`` of ``Psi^{-1}``; ``phi_r = C psi_r`` and ``L_r = B^T l_r`` (then normalized together).

    Parameters
    ----------
    A : (N, N) array_like
    B : (N, m) array_like
    C : (l, N) array_like
    dof_labels : sequence of str, length l, optional
    input_labels : sequence of str, length m, optional
    """
    A = as_float_array(A, "A", ndim=2)
    N = A.shape[0]
    A = as_float_array(A, "A", shape=(N, N))
    B = as_float_array(B, "B", shape=(N, None))
    C = as_float_array(C, "C", shape=(None, N))
    lam, Psi = np.linalg.eig(A)
    Linv = np.linalg.inv(Psi)
    keep = lam.imag > 0
    phi = C @ Psi[:, keep]
    L = (Linv[keep] @ B).astype(complex)
    phi, L_norm = _normalize(phi, L)
    return ModalResult(
        lam=lam[keep], phi=phi, dof_labels=None if dof_labels is None else tuple(dof_labels),
        L=L_norm, input_labels=None if input_labels is None else tuple(input_labels),
        quality={"mpc": mpc(phi)}, method="model", source=source,
    )


# ---------------------------------------------------------------------------------------------
# Stabilization and selection (shared by LSCF and ERA)
# ---------------------------------------------------------------------------------------------
def _physical(lam: np.ndarray, vec: np.ndarray, fmin: float, fmax: float, zeta_max: float):
    w = np.abs(lam)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = -lam.real / w
    f = w / (2 * np.pi)
    keep = (lam.imag > 0) & (zeta > 0) & (zeta <= zeta_max) & (f >= fmin) & (f <= fmax)
    order = np.argsort(f[keep])
    return lam[keep][order], vec[keep][order]


def _mac_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MAC of the rows ``a[i]`` and ``b[i]`` pairwise (see :func:`mac`)."""
    num = np.abs(np.sum(a.conj() * b, axis=-1)) ** 2
    den = np.sum(np.abs(a) ** 2, axis=-1) * np.sum(np.abs(b) ** 2, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, 0.0)


def _classify(lam, vec, lam_prev, vec_prev, c: SelectionCriteria) -> np.ndarray:
    status = np.zeros(lam.size, dtype=int)
    if lam_prev.size == 0 or lam.size == 0:
        return status
    f, fp = np.abs(lam), np.abs(lam_prev)
    z, zp = -lam.real / f, -lam_prev.real / fp
    j = np.argmin(np.abs(fp[None, :] - f[:, None]), axis=1)  # nearest previous pole
    f_ok = np.abs(f - fp[j]) <= c.tol_f * fp[j]
    d_ok = np.abs(z - zp[j]) <= c.tol_zeta * zp[j]
    v_ok = _mac_rows(vec, vec_prev[j]) >= c.mac_min
    status[f_ok] = 1
    status[f_ok & v_ok] = 3
    status[f_ok & d_ok] = 2
    status[f_ok & d_ok & v_ok] = 4
    return status


def _diagram(
    sweep: list[tuple[int, np.ndarray, np.ndarray]],
    fmin: float,
    fmax: float,
    method: str,
    criteria: SelectionCriteria,
) -> StabilizationDiagram:
    orders, lams, vecs, stats = [], [], [], []
    prev_l, prev_v = np.zeros(0, complex), np.zeros((0, 1), complex)
    for n, lam, vec in sweep:
        lam, vec = _physical(lam, vec, fmin, fmax, criteria.zeta_max)
        st = _classify(lam, vec, prev_l, prev_v, criteria)
        orders.append(n)
        lams.append(lam)
        vecs.append(vec)
        stats.append(st)
        prev_l, prev_v = lam, vec
    return StabilizationDiagram(
        orders=tuple(orders), lam=tuple(lams), vectors=tuple(vecs), status=tuple(stats),
        fmin=fmin, fmax=fmax, method=method, criteria=criteria,
    )


@dataclass(frozen=True)
class PoleCluster:
    """A mode found by :func:`select_poles`: a cluster of stable poles over model orders.

    Attributes
    ----------
    lam : complex
        Selected pole [1/s] (median frequency and damping of the upper half of the orders).
    vector : ndarray
        Participation vector (LSCF) or mode shape (ERA) of the member nearest the selection.
    n_stable : int
        Members of the cluster.
    f_scatter, zeta_scatter : float
        Relative standard deviation of the members' frequency and damping ratio.
    mac_consistency : float
        Smallest MAC of a member's vector with the selected one.
    u_f, u_zeta : float
        Standard deviation of the frequency [Hz] and damping ratio [-] over the upper half of
        the orders (the spread the selection is taken from).
    """

    lam: complex
    vector: np.ndarray
    n_stable: int
    f_scatter: float
    zeta_scatter: float
    mac_consistency: float
    u_f: float = 0.0
    u_zeta: float = 0.0


def pole_clusters(diagram: StabilizationDiagram) -> list[PoleCluster]:
    """Every cluster of fully stable poles of a diagram, whatever its size.

    Members are chained in frequency order: a pole joins a cluster when it lies within
    ``tol_f`` of its last member, comes from an order not yet in it and has vectors within
    ``mac_min`` (see :class:`SelectionCriteria`). :func:`select_poles` keeps the clusters with at
    least ``stable_count`` members.

    Returns
    -------
    list of PoleCluster
        Sorted by frequency.
    """
    c = diagram.criteria
    members: list[tuple[float, int, complex, np.ndarray]] = []
    for n, lam, vec, st in zip(
        diagram.orders, diagram.lam, diagram.vectors, diagram.status, strict=True
    ):
        for p, v, s in zip(lam, vec, st, strict=True):
            if s == 4:
                members.append((abs(p) / (2 * np.pi), n, p, v))
    members.sort(key=lambda t: t[0])
    clusters: list[list[tuple[float, int, complex, np.ndarray]]] = []
    for m in members:
        for cl in clusters:
            last = cl[-1]
            if (
                abs(m[0] - last[0]) <= c.tol_f * last[0]
                and all(o != m[1] for _, o, _, _ in cl)
                and _mac_rows(m[3], last[3]) >= c.mac_min
            ):
                cl.append(m)
                break
        else:
            clusters.append([m])
    out: list[PoleCluster] = []
    for cl in clusters:
        orders = np.array([o for _, o, _, _ in cl])
        upper = [m for m in cl if m[1] >= np.median(orders)]
        f_all = np.array([m[0] for m in cl])
        z_all = np.array([-m[2].real / abs(m[2]) for m in cl])
        f_up = np.array([m[0] for m in upper])
        z_up = np.array([-m[2].real / abs(m[2]) for m in upper])
        f_sel = float(np.median(f_up))
        z_sel = float(np.median(z_up))
        w = 2 * np.pi * f_sel
        lam_sel = complex(-z_sel * w, w * math.sqrt(1.0 - z_sel**2))
        ref = min(upper, key=lambda m: abs(m[0] - f_sel))[3]
        macs = _mac_rows(np.array([m[3] for m in cl]), ref)
        out.append(
            PoleCluster(
                lam=lam_sel, vector=ref, n_stable=len(cl),
                f_scatter=float(np.std(f_all) / np.mean(f_all)),
                zeta_scatter=float(np.std(z_all) / np.mean(z_all)),
                mac_consistency=float(min(macs)),
                u_f=float(np.std(f_up)), u_zeta=float(np.std(z_up)),
            )
        )
    out.sort(key=lambda cl: abs(cl.lam))
    return out


def select_poles(diagram: StabilizationDiagram) -> list[PoleCluster]:
    """Group the fully stable poles of a diagram into modes (see :class:`SelectionCriteria`).

    Returns
    -------
    list of PoleCluster
        One entry per mode (a cluster of :func:`pole_clusters` with at least
        ``criteria.stable_count(len(orders))`` members), sorted by frequency.
    """
    need = diagram.criteria.stable_count(len(diagram.orders))
    return [cl for cl in pole_clusters(diagram) if cl.n_stable >= need]


# ---------------------------------------------------------------------------------------------
# LSCF (PolyMAX)
# ---------------------------------------------------------------------------------------------
def _band(frf: FRFData, fmin: float | None, fmax: float | None) -> tuple[FRFData, float, float]:
    lo = float(frf.f[frf.f > 0][0]) if fmin is None else float(fmin)
    hi = float(frf.f[-1]) if fmax is None else float(fmax)
    if not 0 < lo < hi:
        raise InputError(f"the band must satisfy 0 < fmin < fmax, got fmin={lo}, fmax={hi} Hz")
    top = float(frf.f[-1])
    if hi > top * (1 + 1e-9):
        raise InputError(f"fmax = {hi:g} Hz is above the FRFs' last line, {top:g} Hz (the "
                         "Nyquist frequency fs/2 of a test): lower fmax")
    return frf.band(lo, hi), lo, hi


def _lscf_lag_sums(omega: np.ndarray, H: np.ndarray, dt: float, n_max: int):
    """Sums over the lines of exp(j w dt d) (times H, or H^H H) for lags d = -n_max..n_max.

    Only the lags d >= 0 are evaluated: exp(-j w dt d) is the conjugate of exp(j w dt d), so
    sum_k exp(-j w_k dt d) X_k = conj(sum_k exp(j w_k dt d) conj(X_k)). That halves the
    exponentials (most of this function's time) and the size of the largest array.
    """
    n_f, l, m = H.shape
    E = np.exp(1j * np.outer(np.arange(n_max + 1), omega * dt))  # (n+1, n_f): lags 0..n
    Hm = H.reshape(n_f, l * m)
    HH = (H.conj()[:, :, :, None] * H[:, :, None, :]).reshape(n_f, l * m * m)
    X = np.concatenate([Hm, HH], axis=1)
    pos = E @ X  # lags 0..n
    neg = (E[:0:-1] @ X.conj()).conj()  # lags -n..-1 (in that order)
    both = np.concatenate([neg, pos])  # (2n+1, l m + l m m)
    r_pos = E.sum(axis=1)
    r = np.concatenate([r_pos[:0:-1].conj(), r_pos])  # (2n+1,)
    s = both[:, : l * m].reshape(-1, l, m)  # (2n+1, l, m)
    t = both[:, l * m:].reshape(-1, l, m, m)  # (2n+1, l, m, m)
    return r, s, t


def _lscf_poles(r, s, t, n: int, n_max: int, dt: float, lo: float, hi: float,
                zeta_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Physical poles in ``lo..hi`` Hz and participation factors of the order-n LSCF model."""
    l, m = s.shape[1], s.shape[2]
    idx = np.arange(n + 1)
    lag = idx[None, :] - idx[:, None] + n_max  # (i, j) -> index of lag j - i
    R = r[lag].real  # (n+1, n+1)
    # S_o[i, (j, b)] = -Re sum_k conj(Om_i) Om_j H_ob
    # T_o[(i, a), (j, b)] = Re sum_k conj(Om_i H_oa) Om_j H_ob
    # M = sum_o (T_o - S_o^T R^-1 S_o): T is linear in the lag sums, so sum_o T_o is the T of
    # the summed sums, and sum_o S_o^T R^-1 S_o is one product of the stacked S_o and R^-1 S_o
    T = t[lag].real.sum(axis=2).transpose(0, 2, 1, 3).reshape((n + 1) * m, (n + 1) * m)
    S = -s[lag].real.transpose(0, 2, 1, 3).reshape(n + 1, l * (n + 1) * m)  # [(j, o, b)]
    Z = np.linalg.solve(R, S)  # R^-1 S_o for all outputs at once
    S3 = S.reshape(n + 1, l, (n + 1) * m).transpose(1, 0, 2).reshape(l * (n + 1), -1)
    Z3 = Z.reshape(n + 1, l, (n + 1) * m).transpose(1, 0, 2).reshape(l * (n + 1), -1)
    M = T - S3.T @ Z3
    nm = n * m
    alpha = -np.linalg.solve(M[:nm, :nm], M[:nm, nm:])  # alpha_0 .. alpha_{n-1}, alpha_n = I
    # block companion matrix of D(z)^T: its eigenvectors [v; z v; ..; z^(n-1) v] hold the
    # participation factors v, the null vectors of D(z)^T = z^n I + sum_j alpha_j^T z^j
    Ac = np.zeros((nm, nm))
    if n > 1:
        Ac[: nm - m, m:] = np.eye(nm - m)
    for j in range(n):
        Ac[nm - m:, j * m:(j + 1) * m] = -alpha[j * m:(j + 1) * m].T
    z = np.linalg.eigvals(Ac)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.log(z.astype(complex)) / dt
        w = np.abs(lam)
        zeta = -lam.real / w
    # only the poles that can enter the diagram need their vectors (see _physical)
    f = w / (2 * np.pi)
    # (loosely: the window decay is added to the poles afterwards)
    keep = (lam.imag > 0) & (zeta > 0) & (zeta <= 2 * zeta_max) & (f >= 0.9 * lo) & (f <= 1.1 * hi)
    lam = lam[keep]
    V = np.ones((lam.size, m), complex)
    if m > 1 and lam.size:
        zk = z[keep]
        powers = zk[:, None] ** np.arange(n + 1)[None, :]  # (N, n + 1)
        blocks = np.concatenate([alpha.reshape(n, m, m).transpose(0, 2, 1),
                                 np.eye(m)[None]], axis=0)  # alpha_j^T, j = 0..n
        D = np.einsum("rj,jab->rab", powers, blocks)
        V = np.linalg.svd(D)[2][:, -1].conj()  # right null vector of each D(z_r)^T
    return lam, V


def _lscf_lines_needed(f: np.ndarray, hi: float, n: int, l: int, m: int) -> int:
    """Fewest lines on which the order-``n`` LSCF equations of ``l x m`` FRFs can be regular.

    Each output's FRFs give two real equations per line (one at ``f = fmax``, where
    ``z = -1`` is real); its numerator takes ``n + 1`` of them, and the ``n m`` free
    denominator coefficients of each column need what the ``l`` outputs leave:
    ``l (2 n_f - e - n - 1) >= n m`` with ``e`` = 1 when a line lies at ``fmax``.
    """
    e = int(f.size > 0 and f[-1] == hi)
    return math.ceil((n + 1 + e + n * m / l) / 2)


def _check_lsfd_lines(band: FRFData, n_poles: int, residuals: bool, lo: float, hi: float) -> None:
    """LSFD fits 2 real residue coefficients per pole (and 5 residual terms) on 2 per line."""
    unknowns = 2 * n_poles + (5 if residuals else 0)
    if 2 * band.f.size < unknowns:
        raise InputError(
            f"the band {lo:g}-{hi:g} Hz holds {band.f.size} frequency lines; fitting "
            f"{n_poles} modes{' and the residual terms' if residuals else ''} needs at least "
            f"{math.ceil(unknowns / 2)}: widen the band (fmin, fmax)"
        )


def _check_orders(orders: Sequence[int] | None, max_order: int, step: int, low: int) -> list[int]:
    if orders is None:
        if max_order < low:
            raise InputError(f"max_order must be at least {low}, got {max_order}")
        orders = range(low, max_order + 1, step)
    out = sorted({int(o) for o in orders})
    if not out or out[0] < low:
        raise InputError(f"orders must be integers >= {low}, got {list(orders)[:5]}")
    if len(out) < 2:
        raise InputError("a stabilization sweep needs at least 2 model orders")
    return out


def lscf(
    frf: FRFData,
    *,
    fmin: float | None = None,
    fmax: float | None = None,
    max_order: int = 60,
    orders: Sequence[int] | None = None,
    criteria: SelectionCriteria | None = None,
    residuals: bool = True,
    refine: bool = True,
) -> ModalResult:
    """Poly-reference LSCF (PolyMAX) poles with a stabilization sweep, then LSFD mode shapes.

    Parameters
    ----------
    frf : FRFData
        ``(n_f, l, m)`` FRFs. The exponential-window decay ``frf.window_decay`` is removed from
        the poles.
    fmin, fmax : float, optional, keyword-only
        Band [Hz]; defaults to the FRF's lines above 0 Hz.
    max_order : int, keyword-only
        Highest polynomial order of the sweep ``1..max_order`` (``m`` poles per order).
    orders : sequence of int, optional, keyword-only
        Explicit orders instead of ``1..max_order``.
    criteria : SelectionCriteria, optional, keyword-only
    residuals : bool, keyword-only
        Fit lower and upper residual terms in LSFD (see :func:`lsfd`).
    refine : bool, keyword-only
        Refine the selected poles by the output-error fit of :func:`refine_poles` (removes the
        noise bias of the linearized LSCF equations on weak modes).

    Returns
    -------
    ModalResult
        With ``method="lscf"``, the quality indicators of :class:`SelectionCriteria`, and the
        :class:`StabilizationDiagram` in ``stabilization``.

    Notes
    -----
    With ``z_k = exp(j w_k dt)``, ``dt = 1 / (2 fmax)``, and unknown real coefficients
    ``beta_o`` (numerators) and ``alpha`` (common denominator), the linearized equations
    ``N_o(z_k) - H_o(w_k) D(z_k) = 0`` give the normal matrices ``R``, ``S_o``, ``T_o``; with
    ``beta_o`` eliminated, ``M = sum_o (T_o - S_o^T R^-1 S_o)`` and ``alpha_n = I`` (Peeters et al.
    2004, Eqs. 1-9). The sums over frequency lines depend only on the lag ``j - i`` of the basis
    functions and are computed once for the whole sweep.
    """
    criteria = criteria or SelectionCriteria()
    band, lo, hi = _band(frf, fmin, fmax)
    order_list = _check_orders(orders, max_order, 1, 1)
    diagram, dt = lscf_diagram(band, lo, hi, order_list, criteria, frf.window_decay)
    return _finish(frf, diagram, lo, hi, residuals, refine, {"max_order": order_list[-1],
                                                             "dt": dt})


def lscf_diagram(
    band: FRFData,
    lo: float,
    hi: float,
    order_list: list[int],
    criteria: SelectionCriteria,
    decay: float = 0.0,
) -> tuple[StabilizationDiagram, float]:
    """The LSCF stabilization sweep of the FRFs ``band`` (already cut to ``lo..hi`` Hz).

    Returns the diagram (poles with the window ``decay`` [1/s] added back) and the sample
    time ``dt = 1 / (2 hi)`` [s] of the z-domain basis (see :func:`lscf`).
    """
    n_max = order_list[-1]
    n_f, l, m = band.H.shape
    where = f"the band {lo:g}-{hi:g} Hz holds {n_f} frequency lines"
    need = _lscf_lines_needed(band.f, hi, n_max, l, m)
    if n_f < need:
        raise InputError(
            f"{where}; the order-{n_max} LSCF fit of {l} responses x {m} references needs at "
            f"least {need}: widen the band (fmin, fmax) or lower the highest order (max_order)"
        )
    if not np.any(band.H):
        raise InputError(f"{where}, and every FRF is zero on them: nothing to fit")
    # the lag sums (2 n_max + 1 lags of the lines, of H and of H^H H, complex) and the
    # reduced normal matrix of the highest order with its workspace
    lags = 2 * n_max + 1
    check_size("max_order", 16.0 * lags * (n_f + l * m * m + l * m) + 16.0 * n_f * l * m * m
               + 3 * 8.0 * ((n_max + 1) * m) ** 2,
               detail=f"order {n_max} on {n_f} lines of {l} x {m} FRFs")
    dt = 1.0 / (2.0 * hi)
    r, s, t = _lscf_lag_sums(band.omega, band.H, dt, n_max)
    t = t.sum(axis=1, keepdims=True)  # only sum_o T_o enters M (see _lscf_poles)
    sweep = []
    for n in order_list:
        try:
            lam, L = _lscf_poles(r, s, t, n, n_max, dt, lo, hi, criteria.zeta_max)
        except np.linalg.LinAlgError as exc:
            # the polynomial basis z^0..z^n is nearly collinear on a narrow band (z = e^(j w dt)
            # spans an arc of pi (fmax - fmin) / fmax): its normal equations are singular
            raise NumericalError(
                f"{where}; its order-{n} LSCF normal equations are singular ({exc}): the band "
                f"is too narrow for orders up to {n_max}; widen the band (fmin, fmax) or lower "
                "the highest order (max_order)"
            ) from exc
        sweep.append((n, lam + decay, L))
    return _diagram(sweep, lo, hi, "lscf", criteria), dt


def _finish(frf, diagram, lo, hi, residuals, refine, extra) -> ModalResult:
    clusters = select_poles(diagram)
    c = diagram.criteria
    options = {"fmin": lo, "fmax": hi, "orders": list(diagram.orders), "residuals": residuals}
    options.update(extra)
    options["criteria"] = {
        k: getattr(c, k) for k in ("tol_f", "tol_zeta", "mac_min", "min_stable", "zeta_max",
                                   "mpc_min")
    }
    while True:
        lam = np.array([cl.lam for cl in clusters], dtype=complex)
        fit = lsfd(frf, lam, fmin=lo, fmax=hi, residuals=residuals)
        keep = fit["mpc"] >= c.mpc_min
        if keep.all():
            break
        clusters = [cl for cl, k in zip(clusters, keep, strict=True) if k]
    if refine:
        lam, info = refine_poles(frf, lam, fmin=lo, fmax=hi, residuals=residuals)
        options["refine"] = info
        fit = lsfd(frf, lam, fmin=lo, fmax=hi, residuals=residuals)
    options["fit_error"] = fit["fit_error"]
    quality = {
        "mpc": fit["mpc"],
        "n_stable": np.array([cl.n_stable for cl in clusters], dtype=float),
        "f_scatter": np.array([cl.f_scatter for cl in clusters]),
        "zeta_scatter": np.array([cl.zeta_scatter for cl in clusters]),
        "mac_consistency": np.array([cl.mac_consistency for cl in clusters]),
        "rank1_error": fit["rank1_error"],
    }
    return ModalResult(
        lam=lam, phi=fit["phi"], dof_labels=frf.output_dofs, L=fit["L"],
        input_labels=frf.input_dofs, quality=quality, method=diagram.method, options=options,
        source=frf.source, stabilization=diagram,
    )


# ---------------------------------------------------------------------------------------------
# LSFD
# ---------------------------------------------------------------------------------------------
def _rank_one(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split residue matrices (N, l, m) into phi (l, N), L (N, m) and the rank-1 error (N,)."""
    N, l, m = R.shape
    phi = np.zeros((l, N), complex)
    L = np.zeros((N, m), complex)
    err = np.zeros(N)
    for r in range(N):
        U, sv, Vh = np.linalg.svd(R[r], full_matrices=False)
        phi[:, r] = U[:, 0] * sv[0]
        L[r] = Vh[0]
        err[r] = sv[1] / sv[0] if sv.size > 1 and sv[0] > 0 else 0.0
    return phi, L, err


def lsfd(
    frf: FRFData,
    lam: np.ndarray,
    *,
    fmin: float | None = None,
    fmax: float | None = None,
    residuals: bool = True,
) -> dict[str, Any]:
    """Least-squares frequency-domain fit of the residues for fixed poles.

    ``H(w) = sum_r [R_r / (j w - lam_r) + conj(R_r) / (j w - conj(lam_r))]
    + sum_p c_p (j w / w_c)^p``, linear in the complex residues ``R_r`` (l x m) and, with
    ``residuals``, in real residual coefficients ``c_p`` for ``p = -2..2`` (the lower and upper
    residuals of receptance, mobility and accelerance FRFs; ``w_c`` is the band centre). One
    design matrix serves every FRF of the set.

    Parameters
    ----------
    frf : FRFData
    lam : (N,) array_like of complex
        Poles [1/s] of the physical modes (with the window decay already removed).
    fmin, fmax : float, optional, keyword-only
        Band [Hz].
    residuals : bool, keyword-only

    Returns
    -------
    dict
        ``R`` (N, l, m) residues, ``phi`` (l, N) normalized shapes, ``L`` (N, m) participation
        factors (``R_r = phi_r L_r^T``), ``mpc`` (N,), ``rank1_error`` (N,), ``fit_error`` (the
        relative 2-norm misfit of all FRFs in the band), ``residuals`` ((5, l, m) real
        ``c_p`` for ``p = -2..2``, None without) and ``omega_c`` [rad/s].
    """
    band, lo, hi = _band(frf, fmin, fmax)
    lam = as_float_array(lam, "lam", ndim=1, allow_complex=True).astype(complex)
    _check_lsfd_lines(band, lam.size, residuals, lo, hi)
    # the measured FRF has every pole shifted by -window_decay (exponential window)
    Acplx = _lsfd_design(band.omega, lam - frf.window_decay, residuals)
    n_f, l, m = band.H.shape
    coef = _lsfd_solve(Acplx, band.H.reshape(n_f, l * m))
    N = lam.size
    R = (coef[:N] + 1j * coef[N:2 * N]).reshape(N, l, m)
    fitted = (Acplx @ coef).reshape(n_f, l, m)
    fit_error = float(np.linalg.norm(fitted - band.H) / np.linalg.norm(band.H))
    return {**_residue_result(R, fit_error),
            "residuals": coef[2 * N:].reshape(-1, l, m) if residuals else None,
            "omega_c": 0.5 * (band.omega[0] + band.omega[-1])}


def _residue_result(R: np.ndarray, fit_error: float) -> dict[str, Any]:
    """Residues (N, l, m) split into normalized shapes and participation factors."""
    phi, L, err = _rank_one(R)
    phi, L_norm = _normalize(phi, L)
    return {"R": R, "phi": phi, "L": L_norm, "mpc": mpc(phi), "rank1_error": err,
            "fit_error": fit_error}


#: half-width (a ratio) of the band around each mode in which :func:`local_lsfd` fits it
LOCAL_BAND = 1.5


def local_lsfd(
    frf: FRFData,
    lam: np.ndarray,
    *,
    fmin: float | None = None,
    fmax: float | None = None,
    ratio: float = LOCAL_BAND,
) -> dict[str, Any]:
    """:func:`lsfd` mode by mode, each over the lines from ``f / ratio`` to ``ratio f``.

    Over a wide band (5-1500 Hz: a factor 300) the five residual terms of one fit cannot follow
    the FRFs at both ends, and a mode near the lower edge takes up what they leave: on the lab
    example (``data/lab_example``) one fit over 5-1500 Hz gave the first mode (21.85 Hz) a
    shape with a MAC of 0.90 against the same mode's fitted in 5-300 Hz. Here each mode's
    residues come from its own band (with every pole found in it and its own residual terms),
    widened by ``ratio`` again where it holds too few lines. :func:`ident.update.identify`
    fits the responses the extraction did not use this way.

    Parameters
    ----------
    frf : FRFData
    lam : (N,) array_like of complex
        Poles [1/s] (window decay removed, as for :func:`lsfd`).
    fmin, fmax : float, optional, keyword-only
        The band no local band leaves [Hz].
    ratio : float, keyword-only
        Half-width of each mode's band, > 1.

    Returns
    -------
    dict
        As :func:`lsfd`, ``fit_error`` the largest of the local fits'.
    """
    lam = as_float_array(lam, "lam", ndim=1, allow_complex=True).astype(complex)
    if not ratio > 1:
        raise InputError(f"ratio must be > 1, got {ratio}")
    lo = float(frf.f[1] if frf.f[0] <= 0 else frf.f[0]) if fmin is None else fmin
    hi = float(frf.f[-1]) if fmax is None else fmax
    f_all = np.abs(lam) / (2 * np.pi)
    _, l, m = frf.H.shape
    R = np.zeros((lam.size, l, m), complex)
    errors = []
    for k, f in enumerate(f_all):
        w = ratio
        while True:
            a, b = max(f / w, lo), min(f * w, hi)
            near = np.flatnonzero((f_all >= a) & (f_all <= b))
            lines = np.count_nonzero((frf.f >= a) & (frf.f <= b))
            if 2 * lines >= 2 * 2 * near.size + 5 or (a <= lo and b >= hi):
                break
            w *= ratio
        d = lsfd(frf, lam[near], fmin=a, fmax=b)
        R[k] = d["R"][int(np.flatnonzero(near == k)[0])]
        errors.append(d["fit_error"])
    return _residue_result(R, float(max(errors)) if errors else float("nan"))


def lsfd_pseudo_mode(
    frf: FRFData,
    lam: np.ndarray,
    omegas: np.ndarray,
    *,
    fmin: float | None = None,
    fmax: float | None = None,
    zeta: float = 1e-3,
) -> tuple[float, dict[str, Any]]:
    """:func:`lsfd` with one more pole, a pseudo-mode above the band, at the best of ``omegas``.

    The modes above a band bend its FRFs near the top more than the upper residual term
    follows; one pseudo-mode there takes it up. Each candidate frequency is judged by the misfit
    of the whole fit, computed by projection (one QR of the fixed part, then two columns per
    candidate), and the best one is fitted in full.

    Parameters
    ----------
    frf : FRFData
    lam : (N,) array_like of complex
        The band's poles [1/s] (window decay removed).
    omegas : (k,) array_like
        Candidate frequencies of the pseudo-mode [rad/s].
    fmin, fmax : float, optional, keyword-only
        Band [Hz].
    zeta : float, keyword-only
        Damping ratio of the pseudo-mode.

    Returns
    -------
    omega : float
        The chosen frequency [rad/s].
    fit : dict
        :func:`lsfd`'s result with ``lam`` and the pseudo-mode (its residue is ``R[-1]``).
    """
    band, lo, hi = _band(frf, fmin, fmax)
    lam = as_float_array(lam, "lam", ndim=1, allow_complex=True).astype(complex)
    omegas = as_float_array(omegas, "omegas", ndim=1)
    if omegas.size == 0:
        raise InputError("omegas: no candidate frequency for the pseudo-mode")
    _check_lsfd_lines(band, lam.size + 1, True, lo, hi)
    n_f, l, m = band.H.shape
    H = band.H.reshape(n_f, l * m)
    Y = np.vstack([H.real, H.imag])
    A0 = _lsfd_design(band.omega, lam - frf.window_decay, True)
    Q0, _ = np.linalg.qr(np.vstack([A0.real, A0.imag]))
    r0 = Y - Q0 @ (Q0.T @ Y)
    misfit = []
    for w in omegas:
        p = np.array([w * (-zeta + 1j)]) - frf.window_decay
        a = _lsfd_design(band.omega, p, False)
        a = np.vstack([a.real, a.imag])
        a -= Q0 @ (Q0.T @ a)
        Qa, _ = np.linalg.qr(a)
        misfit.append(np.linalg.norm(r0) ** 2 - np.linalg.norm(Qa.T @ r0) ** 2)
    w_best = float(omegas[int(np.argmin(misfit))])
    fit = lsfd(frf, np.append(lam, w_best * (-zeta + 1j)), fmin=lo, fmax=hi)
    return w_best, fit


def _lsfd_design(omega: np.ndarray, lam_w: np.ndarray, residuals: bool) -> np.ndarray:
    """Complex design matrix of the pole-residue model for real unknowns (see :func:`lsfd`)."""
    jw = 1j * omega
    P = 1.0 / (jw[:, None] - lam_w[None, :])
    Pc = 1.0 / (jw[:, None] - lam_w.conj()[None, :])
    # real unknowns a_r, b_r of R_r = a_r + j b_r
    cols = [P + Pc, 1j * (P - Pc)]
    if residuals:
        wc = 0.5 * (omega[0] + omega[-1])
        cols.append(np.stack([(jw / wc) ** p for p in (-2, -1, 0, 1, 2)], axis=1))
    return np.hstack(cols)


def _lsfd_solve(Acplx: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Real least-squares coefficients of ``Acplx c = rhs`` (columns scaled to unit norm)."""
    Areal = np.vstack([Acplx.real, Acplx.imag])
    Y = np.vstack([rhs.real, rhs.imag])
    scale = np.linalg.norm(Areal, axis=0)
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(Areal / scale, Y, rcond=None)
    return coef / scale[:, None]


def refine_poles(
    frf: FRFData,
    lam: np.ndarray,
    *,
    fmin: float | None = None,
    fmax: float | None = None,
    residuals: bool = True,
    max_nfev: int = 200,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Refine poles by nonlinear least squares on the pole-residue model (variable projection).

    Minimizes ``||H - A(lam) c(lam)||^2`` over the poles, where ``c(lam)`` are the LSFD residues
    and residual terms for those poles (Golub and Pereyra's variable projection). The linearized
    LSCF equations weight the noise by the denominator polynomial and bias the damping of weak
    modes; this output-error fit does not (it is the maximum-likelihood estimate for white
    noise on H), so the LSCF poles serve as its starting point.

    Returns
    -------
    lam : (N,) ndarray of complex
        Refined poles, or the starting ones when the fit did not converge or moved a pole out of
        its stability tolerance (see the ``info`` dict: ``converged``, ``reason``, ``nfev``,
        ``cost_ratio``).
    info : dict
    """
    band, lo, hi = _band(frf, fmin, fmax)
    lam = as_float_array(lam, "lam", ndim=1, allow_complex=True).astype(complex)
    if lam.size == 0:
        return lam, {"converged": False, "reason": "no poles", "nfev": 0, "cost_ratio": 1.0}
    _check_lsfd_lines(band, lam.size, residuals, lo, hi)
    new, info = varpro_poles(band, lam, decay=frf.window_decay, residuals=residuals,
                             max_nfev=max_nfev)
    info["u_f"] = [float(v) for v in info["u_f"]]  # JSON-serializable in ModalResult.options
    info["u_zeta"] = [float(v) for v in info["u_zeta"]]
    if not info["converged"]:
        return lam, info
    return new, info


def varpro_poles(
    band: FRFData,
    lam: np.ndarray,
    *,
    decay: float = 0.0,
    residuals: bool = True,
    max_nfev: int = 200,
    max_shift: float = 0.01,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Output-error fit of the poles on all lines of ``band``, with their covariance.

    The core of :func:`refine_poles`: Levenberg-Marquardt on the variable-projection
    residual ``(I - A A^+) H`` (Golub and Pereyra; Kaufman's Jacobian ``J``).

    Returns
    -------
    lam : (N,) ndarray of complex
        Fitted poles [1/s] (window ``decay`` removed).
    info : dict
        ``converged`` (False also when a pole moved by more than ``max_shift`` relative in
        frequency, became unstable or the cost rose), ``reason``, ``nfev``, ``cost_ratio``, and
        ``u_f`` [Hz] and ``u_zeta`` [-] (N,): standard uncertainties from the covariance
        ``s^2 (J^T J)^-1`` with ``s^2`` the residual variance per real equation (the noise of
        ``H`` taken white and equal on every FRF: whiten ``band`` first when it is not).
    """
    N = lam.size
    n_f, l, m = band.H.shape
    rhs = band.H.reshape(n_f, l * m)
    Y = np.vstack([rhs.real, rhs.imag])
    w_ref = float(np.abs(lam).max())
    jw = 1j * band.omega
    cache: dict[str, Any] = {}

    def state(x: np.ndarray) -> dict[str, Any]:
        if cache.get("x") is not None and np.array_equal(cache["x"], x):
            return cache
        poles = w_ref * (-x[:N] + 1j * x[N:]) - decay
        A = _lsfd_design(band.omega, poles, residuals)
        Ar = np.vstack([A.real, A.imag])
        scale = np.linalg.norm(Ar, axis=0)
        scale[scale == 0] = 1.0
        Q, Rq = np.linalg.qr(Ar / scale)
        coef = np.linalg.solve(Rq, Q.T @ Y) / scale[:, None]
        cache.update(x=x.copy(), poles=poles, Q=Q, coef=coef, r=Ar @ coef - Y)
        return cache

    def residual(x: np.ndarray) -> np.ndarray:
        return state(x)["r"].ravel()

    def jacobian(x: np.ndarray) -> np.ndarray:
        # Kaufman's variable-projection Jacobian: dr/dx_k = (I - Q Q^T) (dA/dx_k) c
        st = state(x)
        Q, coef = st["Q"], st["coef"]
        P = 1.0 / (jw - st["poles"][:, None]).T  # (n_f, N)
        Pc = 1.0 / (jw - st["poles"].conj()[:, None]).T
        J = np.empty((Y.size, 2 * N))
        for r in range(N):
            for k, dlam in enumerate((-w_ref, 1j * w_ref)):  # d lam / d x_sigma, d lam / d x_w
                dP = P[:, r] ** 2 * dlam
                dPc = Pc[:, r] ** 2 * np.conj(dlam)
                dAc = np.outer(dP + dPc, coef[r]) + np.outer(1j * (dP - dPc), coef[N + r])
                v = np.vstack([dAc.real, dAc.imag])
                J[:, k * N + r] = (v - Q @ (Q.T @ v)).ravel()
        return J

    x0 = np.concatenate([-lam.real, lam.imag]) / w_ref
    r0 = residual(x0)
    # Levenberg-Marquardt (MINPACK): a QR of the tall Jacobian per step, no SVD
    sol = least_squares(residual, x0, jac=jacobian, method="lm", x_scale="jac",
                        max_nfev=max_nfev, xtol=1e-12, ftol=1e-12, gtol=1e-12)
    new = w_ref * (-sol.x[:N] + 1j * sol.x[N:])
    cost = float(np.sum(sol.fun**2))
    info: dict[str, Any] = {"converged": bool(sol.success), "nfev": int(sol.nfev),
            "cost_ratio": cost / max(float(np.sum(r0**2)), 1e-300),
            "reason": sol.message}
    # covariance of x: s^2 (J^T J)^-1, s^2 = cost / (equations - unknowns)
    n_lin = cache["coef"].shape[0] * l * m
    dof = max(sol.fun.size - 2 * N - n_lin, 1)
    J = jacobian(sol.x)
    cov = cost / dof * np.linalg.pinv(J.T @ J)
    a, b = new.real, new.imag
    w = np.abs(new)
    # f = |lam| / 2 pi, zeta = -a / |lam|; a = -w_ref x_sigma, b = w_ref x_w
    gf = np.zeros((N, 2 * N))
    gz = np.zeros((N, 2 * N))
    idx = np.arange(N)
    gf[idx, idx] = -w_ref * a / (2 * np.pi * w)
    gf[idx, N + idx] = w_ref * b / (2 * np.pi * w)
    gz[idx, idx] = -w_ref * (-(b**2) / w**3)
    gz[idx, N + idx] = w_ref * (a * b / w**3)
    info["u_f"] = np.sqrt(np.maximum(np.einsum("ri,ij,rj->r", gf, cov, gf), 0.0))
    info["u_zeta"] = np.sqrt(np.maximum(np.einsum("ri,ij,rj->r", gz, cov, gz), 0.0))
    moved = np.abs(np.abs(new) - np.abs(lam)) > max_shift * np.abs(lam)
    if not sol.success or np.any(moved) or np.any(new.real >= 0) or info["cost_ratio"] > 1.0:
        info["converged"] = False
        if np.any(moved):
            info["reason"] = f"a pole moved by more than {100 * max_shift:g} % in frequency"
        elif np.any(new.real >= 0):
            info["reason"] = "a pole became unstable"
    return new, info


# ---------------------------------------------------------------------------------------------
# ERA
# ---------------------------------------------------------------------------------------------
def impulse_response(frf: FRFData) -> tuple[np.ndarray, float]:
    """Impulse responses (Markov parameters) from FRFs on a full uniform grid ``0..fs/2``.

    Returns
    -------
    Y : (n_t, l, m) ndarray
        ``irfft`` of ``H`` along frequency (``n_t = 2 (n_f - 1)``).
    fs : float
        Their sample rate ``2 f[-1]`` [Hz].
    """
    f = frf.f
    df = f[1] - f[0]
    if f[0] != 0 or np.max(np.abs(np.diff(f) - df)) > 1e-9 * df:
        raise InputError("ERA from FRFs needs a uniform frequency axis starting at 0 Hz")
    return np.fft.irfft(frf.H, axis=0), 2.0 * float(f[-1])


def _hankel(Y: np.ndarray, rows: int, cols: int, shift: int) -> np.ndarray:
    _, l, q = Y.shape
    # block row i holds Y[i + shift], ..., Y[i + shift + cols - 1] side by side
    return np.vstack(
        [Y[i + shift:i + shift + cols].transpose(1, 0, 2).reshape(l, cols * q) for i in range(rows)]
    )


def era(
    data: FRFData | np.ndarray,
    fs: float | None = None,
    *,
    dof_labels: Sequence[str] | None = None,
    fmin: float | None = None,
    fmax: float | None = None,
    max_order: int = 40,
    orders: Sequence[int] | None = None,
    rows: int | None = None,
    cols: int | None = None,
    start: int = 0,
    n_samples: int | None = None,
    criteria: SelectionCriteria | None = None,
) -> ModalResult:
    """Eigensystem realization from impulse responses or free decays, with a stabilization sweep.

    Parameters
    ----------
    data : FRFData or (n_t, l) or (n_t, l, q) array_like
        FRFs (turned into impulse responses by :func:`impulse_response`), or free decays of ``l``
        responses from ``q`` initial conditions (e.g. the decay after each burst of a test).
    fs : float
        Sample rate [Hz] of time data (ignored for FRFs).
    dof_labels : sequence of str, optional, keyword-only
        Labels of the ``l`` responses (FRFs: their ``output_dofs``).
    fmin, fmax : float, optional, keyword-only
        Band [Hz] of the physical poles kept (defaults 0 to ``fs/2``).
    max_order : int, keyword-only
        Largest state dimension; the sweep uses the even orders ``2..max_order``.
    orders : sequence of int, optional, keyword-only
    rows : int, optional, keyword-only
        Block rows of the Hankel matrix (default: enough for ``max_order`` plus margin).
    cols : int, optional, keyword-only
        Block columns (default: the remaining samples, at most about 4000 matrix columns).
    start : int, keyword-only
        First sample used (skip the band-limited start of an impulse response).
    n_samples : int, optional, keyword-only
        Number of samples used from ``start`` (default: all).
    criteria : SelectionCriteria, optional, keyword-only

    Returns
    -------
    ModalResult
        ``method="era"``; shapes fitted by least squares on the used samples with the selected
        poles fixed.

    Notes
    -----
    ``H0 = [Y_{i+j}]``, ``H1 = [Y_{i+j+1}]``, ``H0 = U S V^T``; at order ``n``,
    ``A = S_n^{-1/2} U_n^T H1 V_n S_n^{-1/2}``, ``C = (U_n S_n^{1/2})[:l]`` (Juang and Pappa 1985,
    Eqs. 18-23), ``lam = fs ln(eig(A))``, ``phi = C psi``.
    """
    criteria = criteria or SelectionCriteria()
    decay = 0.0
    source = ""
    if isinstance(data, FRFData):
        Y, fs = impulse_response(data)
        dof_labels = data.output_dofs if dof_labels is None else dof_labels
        decay = data.window_decay
        source = data.source
    else:
        if fs is None:
            raise InputError("fs is required for time data")
        Y = as_float_array(data, "data")
        if Y.ndim == 2:
            Y = Y[:, :, None]
        if Y.ndim != 3:
            raise ShapeError(f"data must be (n_t, l) or (n_t, l, q), got shape {Y.shape}")
    fs = float(fs)
    lo = 0.0 if fmin is None else float(fmin)
    hi = fs / 2 if fmax is None else float(fmax)
    if not 0 <= lo < hi:
        raise InputError(f"the band must satisfy 0 <= fmin < fmax, got fmin={lo:g}, "
                         f"fmax={hi:g} Hz")
    if lo >= fs / 2:
        raise InputError(f"the band {lo:g}-{hi:g} Hz lies beyond the data, which end at "
                         f"fs/2 = {fs / 2:g} Hz: lower fmin")
    if hi > fs / 2 * (1 + 1e-9):
        raise InputError(f"fmax = {hi:g} Hz is above the Nyquist frequency fs/2 = {fs / 2:g} Hz "
                         "of the data: lower fmax")
    stop = Y.shape[0] if n_samples is None else start + int(n_samples)
    if not 0 <= start < stop <= Y.shape[0]:
        raise InputError(f"start={start}, n_samples={n_samples} do not fit {Y.shape[0]} samples")
    Y = Y[start:stop]
    n_t, l, q = Y.shape
    order_list = _check_orders(orders, max_order, 2, 2)
    n_max = order_list[-1]
    rows = int(rows) if rows is not None else max(2, math.ceil(1.5 * n_max / l) + 1)
    avail = n_t - rows - 1
    if avail < 1:
        raise InputError(
            f"{n_t} samples are too few for order {n_max} with {rows} block rows of {l} "
            "responses: lower max_order (or rows)"
        )
    cols = min(avail, max(n_max, 4000 // q)) if cols is None else int(cols)
    if not 1 <= cols <= avail:
        raise InputError(f"cols must be in [1, {avail}] for {n_t} samples, got {cols}")
    if cols * q < n_max or rows * l < n_max:
        raise InputError(
            f"{n_t} samples of {l} responses x {q} references are too few for order {n_max} "
            f"with {rows} block rows"
        )
    # H0, H1 and the SVD's U and Vt (float64)
    check_size("max_order", 4 * 8.0 * rows * l * cols * q,
               detail=f"order {n_max} ({rows * l} x {cols * q} Hankel matrices)")
    H0 = _hankel(Y, rows, cols, 0)
    H1 = _hankel(Y, rows, cols, 1)
    try:
        U, sv, Vt = np.linalg.svd(H0, full_matrices=False)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"ERA: the SVD of the {H0.shape[0]} x {H0.shape[1]} Hankel matrix "
                             f"of the data did not converge ({exc})") from exc
    zero = int(np.sum(sv[:n_max] == 0))  # exactly: only for exactly rank-deficient data
    if zero:
        rank = n_max - zero
        raise InputError(
            "ERA: the data are zero" if rank == 0 else
            f"ERA: the Hankel matrix of the data has rank {rank}, below the highest order "
            f"{n_max}: lower max_order to at most {rank}"
        )
    sweep = []
    for n in order_list:
        s_half = np.sqrt(sv[:n])
        Ad = (U[:, :n].T @ H1 @ Vt[:n].T) / np.outer(s_half, s_half)
        Cd = U[:l, :n] * s_half
        z, Psi = np.linalg.eig(Ad)
        with np.errstate(divide="ignore"):
            lam = np.log(z.astype(complex)) * fs
        sweep.append((n, lam + decay, (Cd @ Psi).T))
    diagram = _diagram(sweep, lo, hi, "era", criteria)
    clusters = select_poles(diagram)
    labels = tuple(f"y{i + 1}" for i in range(l)) if dof_labels is None else tuple(dof_labels)
    while True:
        lam = np.array([cl.lam for cl in clusters], dtype=complex)
        phi, L, err, fit_error = _time_domain_residues(Y, lam - decay, fs)
        quality_mpc = mpc(phi)
        keep = quality_mpc >= criteria.mpc_min
        if keep.all():
            break
        clusters = [cl for cl, k in zip(clusters, keep, strict=True) if k]
    quality = {
        "mpc": quality_mpc,
        "n_stable": np.array([cl.n_stable for cl in clusters], dtype=float),
        "f_scatter": np.array([cl.f_scatter for cl in clusters]),
        "zeta_scatter": np.array([cl.zeta_scatter for cl in clusters]),
        "mac_consistency": np.array([cl.mac_consistency for cl in clusters]),
        "rank1_error": err,
    }
    options = {"fmin": lo, "fmax": hi, "orders": order_list, "rows": rows, "cols": cols,
               "start": start,
               "fs": fs, "fit_error": fit_error}
    return ModalResult(
        lam=lam, phi=phi, dof_labels=labels, L=L, input_labels=None, quality=quality,
        method="era", options=options, source=source, stabilization=diagram,
    )


def _time_domain_residues(Y: np.ndarray, lam: np.ndarray, fs: float):
    """Fit ``Y_k = sum_r R_r z_r^k + conj`` for fixed poles; rank-one split of ``R_r``."""
    n_t, l, q = Y.shape
    N = lam.size
    k = np.arange(n_t)
    Z = np.exp(np.outer(k, lam) / fs)  # (n_t, N)
    # R z^k + conj(R z^k) = 2 Re(R) Re(z^k) - 2 Im(R) Im(z^k)
    A = np.hstack([2 * Z.real, -2 * Z.imag])
    coef, *_ = np.linalg.lstsq(A, Y.reshape(n_t, l * q), rcond=None)
    R = (coef[:N] + 1j * coef[N:]).reshape(N, l, q)
    fit_error = float(
        np.linalg.norm(A @ coef - Y.reshape(n_t, l * q)) / max(float(np.linalg.norm(Y)), 1e-300)
    )
    phi, L, err = _rank_one(R)
    phi, L_norm = _normalize(phi, L)
    return phi, L_norm, err, fit_error


# ---------------------------------------------------------------------------------------------
# Dispatch
# ---------------------------------------------------------------------------------------------
def extract_modes(
    frf: FRFData,
    *,
    method: Literal["lscf", "era"] = "lscf",
    fmin: float | None = None,
    fmax: float | None = None,
    max_order: int = 60,
    criteria: SelectionCriteria | None = None,
) -> ModalResult:
    """Modes of a set of FRFs by LSCF (default) or ERA, with automatic pole selection."""
    check_choice(method, "method", METHODS)
    if method == "lscf":
        return lscf(frf, fmin=fmin, fmax=fmax, max_order=max_order, criteria=criteria)
    return era(frf, fmin=fmin, fmax=fmax, max_order=max_order, criteria=criteria, start=1)
