"""Observer-based dynamic compensators (LQG), continuous and at a controller's sample rate.

The paper closes the loop with a static output feedback ``u = -G y`` of the piezo sensor voltages
and names "dynamic compensators" as the next step. This module builds the classical one on the same
weights ``Q, R`` of Eq. (53): a Kalman filter on the sensor outputs and the state feedback of the
LQR.

Continuous time (plant ``x' = A x + B u + w``, ``y = C x + v``, ``E{w w^T} = W delta``,
``E{v v^T} = V delta``)::

    A^T P + P A - P B R^-1 B^T P + Q = 0,          K = R^-1 B^T P         (LQR)
    A S + S A^T - S C^T V^-1 C S + W = 0,          L = S C^T V^-1         (Kalman-Bucy)
    x_hat' = A x_hat + B u + L (y - C x_hat),      u = -K x_hat

so the compensator is ``x_k' = (A - BK - LC) x_k + L y``, ``u = -K x_k`` and the closed loop in
``(x, x_hat)`` is ``[[A, -BK], [LC, A - BK - LC]]``, whose eigenvalues are those of ``A - BK``
(regulator) and ``A - LC`` (estimator): the separation principle.

Discrete time at a sample interval ``dt`` (the controller's clock; the amplifier holds ``u``): the
plant is discretized exactly with a zero-order hold, ``x_{k+1} = Ad x_k + Bd u_k``. The cost
``int (x^T Q x + u^T R u) dt`` over one sample with ``u`` held is
``[x_k; u_k]^T [[Qd, Nd], [Nd^T, Rd]] [x_k; u_k]`` and the process noise ``Wd`` is the integral of
``e^{A s} W e^{A^T s}`` over one sample (both by Van Loan's block exponential); the sensor noise
intensity ``V`` becomes the per-sample covariance ``Vd = V / dt`` (integrate-and-dump sampling).
The filter is the "current estimator" that filterpy's ``KalmanFilter`` runs, predict then update::

    x_bar_{k+1} = Ad x_hat_k + Bd u_k,    x_hat_k = x_bar_k + M (y_k - C x_bar_k),
    M = S C^T (C S C^T + Vd)^-1,          S = Ad S Ad^T - Ad S C^T (C S C^T + Vd)^-1 C S Ad^T + Wd

with ``S`` the steady prior covariance (``scipy.linalg.solve_discrete_are``) and
``u_k = -K x_hat_k`` from the discrete Riccati equation with the cross term ``Nd``. The error
``x - x_bar`` obeys ``e_{k+1} = Ad (I - M C) e_k``, so the closed loop has the eigenvalues of
``Ad - Bd K`` and ``Ad (I - M C)``; they are reported as continuous equivalents ``log(z) / dt``.

Every Riccati equation is solved in coordinates ``x = D x~`` balanced by powers of 2
(``scipy.linalg.matrix_balance``; the paper's ``A`` mixes rotations and their rates, rows 1e8
apart), which is exact and keeps the solutions accurate.

Closed-loop modes are matched to the open-loop modes by their eigenvectors (:func:`match_modes`),
not by rank in frequency: an LQG can make a pair overdamped, and rank matching then shifts every
mode above it.

Damping floor (an addition, not in the paper): with ``zeta_min`` the state weight becomes
``Q + sum_k beta_k Q_k`` with ``Q_k`` the squared modal amplitude of open-loop mode ``k``
(``x^T Q_k x = |psi_k^T x|^2``, ``psi_k`` its left eigenvector, scaled to the largest eigenvalue of
``Q``) and ``beta_k`` doubled from ``1e-6`` until mode ``k`` reaches ``zeta_min[k]``. The LQR of
``Q(a), R = I`` alone leaves the paper's fifth mode at less damping than the static ``G(a)`` does
(see the tests); the floor is how an LQG is made to damp every mode at least as much.

References
----------
B. D. O. Anderson and J. B. Moore, *Optimal Control: Linear Quadratic Methods*, Prentice Hall,
1990 (LQR, Kalman filter, separation).
G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley, 1998, ch. 8-9 (current estimator, sampled-data cost).
C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23(3), 1978.
R. Labbe, filterpy, ``filterpy.kalman.KalmanFilter``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg
from filterpy.kalman import KalmanFilter

from design.analysis.simulation import TimeResponse, default_time_step
from ident.foundation.errors import InputError
from ident.foundation.validation import (
    ShapeError,
    as_float_array,
    check_positive_definite,
    check_positive_semidefinite,
)

__all__ = [
    "ClosedLoop",
    "Compensator",
    "DiscreteLQGDesign",
    "KalmanRun",
    "LQGDesign",
    "ModeMatch",
    "RiccatiSolution",
    "closed_loop",
    "compensator_response",
    "continuous_riccati",
    "discrete_noise",
    "lqg",
    "lqg_damping_table",
    "lqg_discrete",
    "match_modes",
    "run_kalman_filter",
    "zoh",
]


# ------------------------------------------------------------------------------------------------
# Small helpers
# ------------------------------------------------------------------------------------------------
def _scale(A: np.ndarray) -> np.ndarray:
    """Powers of 2 ``d`` with ``D^-1 A D`` balanced (``x = D x~``); exact in floating point."""
    _, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return d


def _square(A, name="A") -> np.ndarray:
    A = as_float_array(A, name, ndim=2)
    return as_float_array(A, name, shape=(A.shape[0], A.shape[0]))


def _plant(A, B, C):
    A = _square(A)
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    C = as_float_array(C, "C", shape=(None, n))
    return A, B, C


def _positive_dt(dt: float, name: str = "dt") -> float:
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise InputError(f"{name} must be a positive number of seconds, got {dt!r}")
    return float(dt)


def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    dt : float
        Sample interval, s.

    Returns
    -------
    Ad : (n, n) ndarray
    Bd : (n, m) ndarray

    Notes
    -----
    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``, evaluated in balanced coordinates.
    """
    A = _square(A)
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    dt = _positive_dt(dt)
    d = _scale(A)
    m = B.shape[1]
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A * np.outer(1 / d, d) * dt
    F[:n, n:] = B / d[:, None] * dt
    E = scipy.linalg.expm(F)
    return E[:n, :n] * np.outer(d, 1 / d), E[:n, n:] * d[:, None]


def _van_loan(F: np.ndarray, Qc: np.ndarray, dt: float) -> np.ndarray:
    """``int_0^dt e^{F^T s} Qc e^{F s} ds`` (Van Loan 1978, Theorem 1)."""
    k = F.shape[0]
    H = np.zeros((2 * k, 2 * k))
    H[:k, :k] = -F.T
    H[:k, k:] = Qc
    H[k:, k:] = F
    E = scipy.linalg.expm(H * dt)
    out = E[k:, k:].T @ E[:k, k:]
    return 0.5 * (out + out.T)


def discrete_noise(A: np.ndarray, W: np.ndarray, dt: float) -> np.ndarray:
    """Process-noise covariance of one sample, ``Wd = int_0^dt e^{A s} W e^{A^T s} ds``.

    Parameters
    ----------
    A : (n, n) array_like
    W : (n, n) array_like
        Continuous process-noise intensity (symmetric positive semidefinite).
    dt : float
        Sample interval, s.

    Returns
    -------
    (n, n) ndarray
    """
    A = _square(A)
    n = A.shape[0]
    W = check_positive_semidefinite(as_float_array(W, "W", shape=(n, n)), "W")
    dt = _positive_dt(dt)
    d = _scale(A)  # x = D x~: Wd = D (int e^{A~ s} W~ e^{A~^T s} ds) D, W~ = D^-1 W D^-1
    Wb = _van_loan((A * np.outer(1 / d, d)).T, W / np.outer(d, d), dt)
    return Wb * np.outer(d, d)


# ------------------------------------------------------------------------------------------------
# Mode match
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ModeMatch:
    """Closed-loop eigenvalues matched to the modes of a reference (open-loop) matrix.

    Attributes
    ----------
    lam_ref : (N,) ndarray of complex
        Reference eigenvalues (continuous equivalents, 1/s).
    lam : (N,) ndarray of complex
        Closed-loop eigenvalues (continuous equivalents, 1/s).
    mode : (N,) ndarray of int
        For each closed-loop eigenvalue, the reference mode (from 1) it is matched to.
    mode_of_ref : (N,) ndarray of int
        Mode number (from 1, by reference frequency) of each reference eigenvalue; a conjugate
        pair is one mode, a real eigenvalue a mode of its own.
    omega_ref, zeta_ref : (k,) ndarray
        Frequency (rad/s) and damping ratio of the ``k`` reference modes.
    omega, zeta : (k,) ndarray
        Closed-loop frequency and damping ratio of each mode: of its least damped matched
        eigenvalue (a pair made overdamped has ``zeta = 1``).
    lam_mode : (k,) ndarray of complex
        That least damped closed-loop eigenvalue of each mode.
    """

    lam_ref: np.ndarray
    lam: np.ndarray
    mode: np.ndarray
    mode_of_ref: np.ndarray
    omega_ref: np.ndarray
    zeta_ref: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    lam_mode: np.ndarray

    @property
    def n_modes(self) -> int:
        """Number of reference modes."""
        return self.omega_ref.size


def _zeta(lam: np.ndarray) -> np.ndarray:
    mag = np.abs(lam)
    return np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)


def _mode_numbers(lam: np.ndarray) -> np.ndarray:
    """Mode number of each eigenvalue: conjugates share one; numbered by |lam|."""
    scale = max(float(np.max(np.abs(lam), initial=0.0)), 1.0)
    real = np.abs(lam.imag) <= 1e-12 * scale
    reps = [i for i in range(lam.size) if real[i] or lam[i].imag > 0]
    reps.sort(key=lambda i: (abs(lam[i]), -lam[i].real))
    number = np.full(lam.size, -1)
    for k, i in enumerate(reps):
        number[i] = k + 1
    for i in np.flatnonzero(number < 0):  # Im < 0: the conjugate of a representative
        cand = [j for j in reps if not real[j]]
        j = min(cand, key=lambda j: abs(lam[j] - np.conj(lam[i])))
        number[i] = number[j]
    return number


def match_modes(
    A_ref: np.ndarray, A_cl: np.ndarray, *, dt: float | None = None
) -> ModeMatch:
    """Match the eigenvalues of ``A_cl`` to the modes of ``A_ref`` by eigenvector participation.

    Each closed-loop eigenvector ``v_j`` is expressed in the reference eigenvectors,
    ``eta_j = V_ref^-1 v_j``. A conjugate pair (or a real eigenvalue) of the closed loop goes to
    the reference mode with the largest participation ``sum_i |eta_ij| / |eta_j|`` (``i`` over
    the mode's eigenvalues) that still has room (a mode takes as many eigenvalues as it has),
    greedily in order of participation; a pair that fits nowhere whole is split. A reference
    mode's closed-loop damping is that of its least damped matched eigenvalue.

    Parameters
    ----------
    A_ref : (N, N) array_like
        Reference (e.g. open-loop) matrix.
    A_cl : (N, N) array_like
        Closed-loop matrix, same state coordinates.
    dt : float, optional, keyword-only
        Sample interval when both are discrete-time transition matrices; eigenvalues ``z`` are
        then reported as ``log(z) / dt``.

    Returns
    -------
    ModeMatch
    """
    A_ref = _square(A_ref, "A_ref")
    A_cl = as_float_array(A_cl, "A_cl", shape=A_ref.shape)
    lam_r, V_r = np.linalg.eig(A_ref)
    lam_c, V_c = np.linalg.eig(A_cl)
    if dt is not None:
        dt = _positive_dt(dt)
    ct = (lambda z: z) if dt is None else (lambda z: np.log(z.astype(complex)) / dt)
    lam_r, lam_c = ct(lam_r), ct(lam_c)
    number = _mode_numbers(lam_r)
    number_c = _mode_numbers(lam_c)
    with np.errstate(all="ignore"):  # a defective A_ref (Jordan block) has parallel vectors
        try:
            eta = np.abs(np.linalg.solve(V_r, V_c))
        except np.linalg.LinAlgError:
            eta = np.abs(np.linalg.lstsq(V_r, V_c, rcond=None)[0])
        eta = np.where(np.isfinite(eta), eta, 0.0)
        eta /= np.maximum(np.linalg.norm(eta, axis=0, keepdims=True), np.finfo(float).tiny)
    modes_r = [np.flatnonzero(number == k) for k in range(1, int(number.max(initial=0)) + 1)]
    units = [np.flatnonzero(number_c == k) for k in range(1, int(number_c.max(initial=0)) + 1)]
    # participation of each closed-loop unit (a pair or a real eigenvalue) in each reference
    # mode (both members of a pair); greedy by participation, a unit kept whole when it fits
    score = np.array([[eta[np.ix_(mr, u)].sum() / u.size for mr in modes_r] for u in units])
    free = np.array([mr.size for mr in modes_r])
    mode_c = np.zeros(lam_c.size, dtype=int)
    for flat in np.argsort(-score, axis=None, kind="stable"):
        ui, mi = np.unravel_index(flat, score.shape)
        u = units[ui]
        if mode_c[u[0]] == 0 and free[mi] >= u.size:
            mode_c[u] = mi + 1
            free[mi] -= u.size
    for j in np.flatnonzero(mode_c == 0):  # leftovers: one eigenvalue at a time
        mi = max(np.flatnonzero(free > 0), key=lambda i: eta[modes_r[i], j].sum())
        mode_c[j] = mi + 1
        free[mi] -= 1
    k = int(number.max(initial=0))
    omega_ref, zeta_ref = np.empty(k), np.empty(k)
    omega, zeta = np.empty(k), np.empty(k)
    lam_mode = np.empty(k, dtype=complex)
    z_c = _zeta(lam_c)
    for mode in range(1, k + 1):
        members = np.flatnonzero(number == mode)
        rep = members[np.argmax(lam_r[members].imag)]
        omega_ref[mode - 1] = abs(lam_r[rep])
        zeta_ref[mode - 1] = _zeta(lam_r[rep : rep + 1])[0]
        matched = np.flatnonzero(mode_c == mode)
        worst = matched[np.argmin(z_c[matched])]
        lam_w = lam_c[worst]
        lam_mode[mode - 1] = complex(lam_w.real, abs(lam_w.imag))
        omega[mode - 1] = abs(lam_w)
        zeta[mode - 1] = z_c[worst]
    return ModeMatch(
        lam_ref=lam_r, lam=lam_c, mode=mode_c, mode_of_ref=number, omega_ref=omega_ref,
        zeta_ref=zeta_ref, omega=omega, zeta=zeta, lam_mode=lam_mode,
    )


# ------------------------------------------------------------------------------------------------
# Riccati equations
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RiccatiSolution:
    """The stabilizing solution of a continuous algebraic Riccati equation (LQR form).

    ``A^T P + P A - P B R^-1 B^T P + Q = 0``, ``K = R^-1 B^T P``.

    Attributes
    ----------
    P : (n, n) ndarray
        Symmetric positive semidefinite solution.
    K : (m, n) ndarray
        Gain of ``u = -K x``.
    Q : (n, n) ndarray
        The state weight used (``Q`` plus the damping-floor terms).
    residual : float
        ``|A^T P + P A - P B R^-1 B^T P + Q| / (|A^T P| + |P A| + |P B R^-1 B^T P| + |Q|)`` (max
        norms, in the balanced coordinates the equation was solved in).
    floor_weights : (k,) ndarray
        ``beta_k`` of the damping floor per open-loop mode (zeros without a floor).
    zeta : (k,) ndarray
        Damping ratio of each open-loop mode in the closed loop ``A - B K`` (eigenvector
        match, :func:`match_modes`).
    """

    P: np.ndarray
    K: np.ndarray
    Q: np.ndarray
    residual: float
    floor_weights: np.ndarray
    zeta: np.ndarray


def _care(A, B, Q, R) -> tuple[np.ndarray, np.ndarray, float]:
    d = _scale(A)
    Ab = A * np.outer(1 / d, d)
    Bb = B / d[:, None]
    Qb = Q * np.outer(d, d)
    try:
        Pb = scipy.linalg.solve_continuous_are(Ab, Bb, Qb, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the Riccati equation has no stabilizing solution: {exc}") from exc
    Pb = 0.5 * (Pb + Pb.T)
    Kb = np.linalg.solve(R, Bb.T @ Pb)
    terms = (Ab.T @ Pb, Pb @ Ab, Pb @ Bb @ Kb, Qb)
    res = terms[0] + terms[1] - terms[2] + terms[3]
    residual = float(np.max(np.abs(res)) / sum(np.max(np.abs(t)) for t in terms))
    return Pb / np.outer(d, d), Kb / d[None, :], residual


def _modal_weights(A: np.ndarray, Q: np.ndarray) -> list[np.ndarray]:
    """``Q_k = Re(psi_k) Re(psi_k)^T + Im(psi_k) Im(psi_k)^T`` per mode of A, scaled to |Q|."""
    lam, V = np.linalg.eig(A)
    Psi = np.linalg.inv(V)  # rows: left eigenvectors, psi_i^T V = e_i
    number = _mode_numbers(lam)
    scale = max(float(np.max(np.linalg.eigvalsh(Q))), np.finfo(float).tiny)
    out = []
    for mode in range(1, int(number.max(initial=0)) + 1):
        i = np.flatnonzero(number == mode)[0]
        psi = Psi[i]
        Qk = np.outer(psi.real, psi.real) + np.outer(psi.imag, psi.imag)
        out.append(Qk * scale / np.max(np.linalg.eigvalsh(Qk)))
    return out


def continuous_riccati(
    A: np.ndarray,
    B: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    zeta_min: Sequence[float] | np.ndarray | None = None,
    max_doublings: int = 80,
) -> RiccatiSolution:
    """LQR gain of ``(A, B, Q, R)``, optionally with a damping floor per mode.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    Q : (n, n) array_like
        State weight, symmetric positive semidefinite.
    R : (m, m) array_like
        Input weight, symmetric positive definite.
    zeta_min : (k,) array_like, optional, keyword-only
        Least damping ratio wanted for each open-loop mode of ``A`` (by frequency, ``k`` = number
        of modes; NaN = no requirement). See the module notes.
    max_doublings : int, keyword-only
        Limit on the doublings of the floor weights.

    Returns
    -------
    RiccatiSolution

    Raises
    ------
    ValueError
        Bad shapes or weights, no stabilizing solution, or a floor not reached within
        ``max_doublings`` (the message names the modes).

    Examples
    --------
    >>> import numpy as np
    >>> sol = continuous_riccati(np.zeros((1, 1)), np.ones((1, 1)), np.eye(1), np.eye(1))
    >>> round(float(sol.K[0, 0]), 12)   # A = 0, B = Q = R = 1: P = K = 1
    1.0
    """
    A = _square(A)
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    Q = check_positive_semidefinite(as_float_array(Q, "Q", shape=(n, n)), "Q")
    m = B.shape[1]
    R = check_positive_definite(as_float_array(R, "R", shape=(m, m)), "R")
    n_modes = int(_mode_numbers(np.linalg.eigvals(A)).max(initial=0))
    if zeta_min is None:
        P, K, residual = _care(A, B, Q, R)
        zeta = match_modes(A, A - B @ K).zeta
        return RiccatiSolution(P=P, K=K, Q=Q, residual=residual,
                               floor_weights=np.zeros(n_modes), zeta=zeta)
    target = as_float_array(zeta_min, "zeta_min", shape=(n_modes,))
    if np.any(target[~np.isnan(target)] >= 1):
        raise InputError("zeta_min must be below 1 (an overdamped mode has zeta = 1)")
    Qk = _modal_weights(A, Q)
    beta = np.zeros(n_modes)
    for _ in range(max_doublings + 1):
        Qf = Q + sum(b * W for b, W in zip(beta, Qk, strict=True) if b > 0)
        Qf = 0.5 * (Qf + Qf.T)
        P, K, residual = _care(A, B, Qf, R)
        zeta = match_modes(A, A - B @ K).zeta
        # 1e-9: the damping ratios come from eigenvalues accurate to about that relative level
        short = ~np.isnan(target) & (zeta < target - 1e-9)
        if not short.any():
            return RiccatiSolution(P=P, K=K, Q=Qf, residual=residual, floor_weights=beta,
                                   zeta=zeta)
        beta[short] = np.where(beta[short] > 0, 2 * beta[short], 1e-6)
    modes = ", ".join(str(i + 1) for i in np.flatnonzero(short))
    raise InputError(
        f"zeta_min not reached for mode(s) {modes} after {max_doublings} doublings of the "
        "floor weights"
    )


# ------------------------------------------------------------------------------------------------
# Compensators and closed loops
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Compensator:
    """A linear output-feedback controller ``u = C x_k + D y``.

    Continuous (``dt is None``): ``x_k' = A x_k + B y``. Discrete: ``x_k[j+1] = A x_k[j] + B y[j]``
    at the sample interval ``dt``, ``u`` held between samples (zero-order hold).

    Attributes
    ----------
    A : (nk, nk) ndarray
    B : (nk, r) ndarray
    C : (m, nk) ndarray
    D : (m, r) ndarray
        For a static gain ``u = -G y``: ``nk = 0`` and ``D = -G``.
    dt : float or None
        Sample interval, s.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None = None

    def __post_init__(self) -> None:
        D = as_float_array(self.D, "D", ndim=2)
        m, r = D.shape
        A = as_float_array(self.A, "A", ndim=2)
        nk = A.shape[0]
        A = as_float_array(A, "A", shape=(nk, nk))
        B = as_float_array(self.B, "B", shape=(nk, r))
        C = as_float_array(self.C, "C", shape=(m, nk))
        for name, arr in (("A", A), ("B", B), ("C", C), ("D", D)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.dt is not None:
            object.__setattr__(self, "dt", _positive_dt(self.dt))

    @classmethod
    def static(cls, G: np.ndarray) -> Compensator:
        """The static output feedback ``u = -G y`` (Eq. 39c) as a compensator."""
        G = as_float_array(G, "G", ndim=2)
        m, r = G.shape
        return cls(A=np.zeros((0, 0)), B=np.zeros((0, r)), C=np.zeros((m, 0)), D=-G)

    @property
    def n_states(self) -> int:
        """Compensator states ``nk``."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Sensor channels ``r`` it reads."""
        return self.D.shape[1]

    @property
    def n_outputs(self) -> int:
        """Actuator channels ``m`` it drives."""
        return self.D.shape[0]

    def scaled(self, k: float) -> Compensator:
        """The loop gain multiplied by ``k`` (``k C``, ``k D``): for gain margins."""
        return Compensator(A=self.A, B=self.B, C=k * self.C, D=k * self.D, dt=self.dt)

    def select(self, outputs: Sequence[int], inputs: Sequence[int], m: int, r: int
               ) -> Compensator:
        """Embed into a plant with ``m`` actuators and ``r`` sensors (others unconnected).

        ``outputs[i]`` is the plant actuator driven by compensator output ``i``; ``inputs[j]``
        the plant sensor read by compensator input ``j``.
        """
        C = np.zeros((m, self.n_states))
        D = np.zeros((m, r))
        B = np.zeros((self.n_states, r))
        C[list(outputs)] = self.C
        B[:, list(inputs)] = self.B
        D[np.ix_(list(outputs), list(inputs))] = self.D
        return Compensator(A=self.A, B=B, C=C, D=D, dt=self.dt)


def _as_compensator(controller, m: int, r: int) -> Compensator:
    if isinstance(controller, (LQGDesign, DiscreteLQGDesign)):
        controller = controller.compensator
    if not isinstance(controller, Compensator):
        controller = Compensator.static(as_float_array(controller, "G", shape=(m, r)))
    if controller.D.shape != (m, r):
        raise ShapeError(
            f"the controller must map {r} sensors to {m} actuators, it maps "
            f"{controller.n_inputs} to {controller.n_outputs}"
        )
    return controller


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A plant closed by a compensator.

    Attributes
    ----------
    A : (n + nk, n + nk) ndarray
        Closed-loop matrix in ``(x, x_k)``: continuous, or for a discrete compensator the
        transition matrix over one sample (plant discretized with a zero-order hold).
    reference : (n + nk, n + nk) ndarray
        The loop opened: ``blockdiag(A_plant, A_k)`` (discrete: ``blockdiag(Ad, A_k)``).
    dt : float or None
        Sample interval of a discrete loop.
    n_plant : int
        Plant states ``n``.
    output : (m, n + nk) ndarray
        ``u`` from the closed-loop state: ``[D C, C_k]``.
    """

    A: np.ndarray
    reference: np.ndarray
    dt: float | None
    n_plant: int
    output: np.ndarray

    def eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues, continuous equivalents (``log(z) / dt`` when discrete)."""
        lam = np.linalg.eigvals(self.A)
        return lam if self.dt is None else np.log(lam.astype(complex)) / self.dt

    def spectral_abscissa(self) -> float:
        """Largest real part of the (continuous-equivalent) eigenvalues, 1/s."""
        return float(np.max(self.eigenvalues().real))

    def is_stable(self) -> bool:
        """Whether every eigenvalue decays (``|z| < 1`` when discrete)."""
        lam = np.linalg.eigvals(self.A)
        return bool(np.max(lam.real) < 0) if self.dt is None else bool(np.max(np.abs(lam)) < 1)

    def match(self) -> ModeMatch:
        """Closed-loop eigenvalues matched to the modes of the opened loop."""
        return match_modes(self.reference, self.A, dt=self.dt)


def closed_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, controller) -> ClosedLoop:
    """Close ``x' = A x + B u``, ``y = C x`` with a controller.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    controller : (m, r) array_like, Compensator, LQGDesign or DiscreteLQGDesign
        A static gain ``G`` (``u = -G y``) or a compensator.

    Returns
    -------
    ClosedLoop
        Continuous: ``[[A + B D C, B C_k], [B_k C, A_k]]``. Discrete compensator: the same with
        ``(Ad, Bd)`` of the zero-order hold at its ``dt``.
    """
    A, B, C = _plant(A, B, C)
    comp = _as_compensator(controller, B.shape[1], C.shape[0])
    if comp.dt is not None:
        A, B = zoh(A, B, comp.dt)
    n = A.shape[0]
    Acl = np.block([[A + B @ comp.D @ C, B @ comp.C], [comp.B @ C, comp.A]])
    ref = scipy.linalg.block_diag(A, comp.A)
    out = np.hstack([comp.D @ C, comp.C])
    return ClosedLoop(A=Acl, reference=ref, dt=comp.dt, n_plant=n, output=out)


# ------------------------------------------------------------------------------------------------
# Continuous LQG
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LQGDesign:
    """A continuous-time LQG compensator (see the module notes).

    Attributes
    ----------
    K : (m, n) ndarray
        Regulator gain, ``u = -K x_hat`` (V per unit state).
    L : (n, r) ndarray
        Kalman-Bucy gain.
    P : (n, n) ndarray
        Control Riccati solution.
    S : (n, n) ndarray
        Steady estimation-error covariance (filter Riccati solution).
    Q, R, W, V : ndarray
        Weights and noise intensities used (``Q`` and ``W`` including damping-floor terms).
    regulator, estimator : RiccatiSolution
        The two Riccati solutions (the estimator's in the dual form ``(A^T, C^T, W, V)``).
    compensator : Compensator
        ``x_k' = (A - BK - LC) x_k + L y``, ``u = -K x_k``.
    closed_loop : ClosedLoop
        The plant closed by the compensator, states ``(x, x_hat)``.
    J_state_feedback : float
        ``tr(P X0)``: the cost of Eq. (54) of the state feedback ``u = -K x`` (a lower bound of
        the cost of every static output feedback with the same ``Q, R, X0``).
    """

    K: np.ndarray
    L: np.ndarray
    P: np.ndarray
    S: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    W: np.ndarray
    V: np.ndarray
    regulator: RiccatiSolution
    estimator: RiccatiSolution
    compensator: Compensator
    closed_loop: ClosedLoop
    J_state_feedback: float


def _noise(W, V, n, r):
    W = check_positive_semidefinite(as_float_array(W, "W", shape=(n, n)), "W")
    V = check_positive_definite(as_float_array(V, "V", shape=(r, r)), "V")
    return W, V


def lqg(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    W: np.ndarray,
    V: np.ndarray,
    X0: np.ndarray | None = None,
    zeta_min: Sequence[float] | np.ndarray | None = None,
    zeta_min_estimator: Sequence[float] | np.ndarray | None = None,
) -> LQGDesign:
    """Continuous-time LQG compensator on the weights ``Q, R`` of Eq. (53).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Sensor outputs the filter reads (the piezo sensor voltages, or ``I`` for full state).
    Q : (n, n) array_like
        State weight (symmetric positive semidefinite), as for the static design.
    R : (m, m) array_like
        Input weight (symmetric positive definite), V^-2.
    W : (n, n) array_like, keyword-only
        Process-noise intensity (symmetric positive semidefinite).
    V : (r, r) array_like, keyword-only
        Sensor-noise intensity (symmetric positive definite), V^2 s.
    X0 : (n, n) array_like, optional, keyword-only
        Initial-state covariance for ``J_state_feedback`` (default identity, as in the paper).
    zeta_min, zeta_min_estimator : (k,) array_like, optional, keyword-only
        Damping floors of the regulator and estimator modes (module notes).

    Returns
    -------
    LQGDesign

    Raises
    ------
    ValueError
        Bad shapes or weights, or no stabilizing Riccati solution ((A, B) not stabilizable,
        (A, C) not detectable).
    """
    A, B, C = _plant(A, B, C)
    n, r = A.shape[0], C.shape[0]
    W, V = _noise(W, V, n, r)
    X0 = np.eye(n) if X0 is None else check_positive_definite(
        as_float_array(X0, "X0", shape=(n, n)), "X0")
    reg = continuous_riccati(A, B, Q, R, zeta_min=zeta_min)
    est = continuous_riccati(A.T, C.T, W, V, zeta_min=zeta_min_estimator)
    K, L = reg.K, est.K.T
    comp = Compensator(A=A - B @ K - L @ C, B=L, C=-K, D=np.zeros((B.shape[1], r)))
    return LQGDesign(
        K=K, L=L, P=reg.P, S=est.P, Q=reg.Q, R=as_float_array(R, "R"), W=est.Q, V=V,
        regulator=reg, estimator=est, compensator=comp, closed_loop=closed_loop(A, B, C, comp),
        J_state_feedback=float(np.sum(reg.P * X0)),
    )


# ------------------------------------------------------------------------------------------------
# Discrete LQG
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DiscreteLQGDesign:
    """An LQG compensator running at a sample interval ``dt`` (see the module notes).

    Attributes
    ----------
    dt : float
        Sample interval, s.
    Ad, Bd : ndarray
        Zero-order-hold plant, ``(n, n)`` and ``(n, m)``.
    Qd, Rd, Nd : ndarray
        Sampled cost: ``(n, n)``, ``(m, m)``, ``(n, m)``.
    Wd, Vd : ndarray
        Per-sample process and sensor noise covariances, ``(n, n)`` and ``(r, r)``.
    K : (m, n) ndarray
        Regulator gain, ``u_k = -K x_hat_k``.
    M : (n, r) ndarray
        Filter gain (filterpy's ``K``), ``x_hat_k = x_bar_k + M (y_k - C x_bar_k)``.
    P : (n, n) ndarray
        Control Riccati solution (discrete, with cross term ``Nd``).
    S : (n, n) ndarray
        Steady prior covariance of the filter (``solve_discrete_are(Ad^T, C^T, Wd, Vd)``).
    C : (r, n) ndarray
        Sensor matrix.
    compensator : Compensator
        State ``x_bar`` (the prior): ``A_k = (Ad - Bd K)(I - M C)``, ``B_k = (Ad - Bd K) M``,
        ``C_k = -K (I - M C)``, ``D_k = -K M``.
    closed_loop : ClosedLoop
        Plant (zero-order hold) and compensator over one sample, states ``(x, x_bar)``.
    residuals : tuple of float
        Relative residuals of the control and filter Riccati equations.
    """

    dt: float
    Ad: np.ndarray
    Bd: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray
    Wd: np.ndarray
    Vd: np.ndarray
    K: np.ndarray
    M: np.ndarray
    P: np.ndarray
    S: np.ndarray
    C: np.ndarray
    compensator: Compensator
    closed_loop: ClosedLoop
    residuals: tuple[float, float]

    def regulator_matrix(self) -> np.ndarray:
        """``Ad - Bd K`` (regulator poles)."""
        return self.Ad - self.Bd @ self.K

    def estimator_matrix(self) -> np.ndarray:
        """``Ad (I - M C)`` (estimator poles)."""
        return self.Ad @ (np.eye(self.Ad.shape[0]) - self.M @ self.C)


def _dare(A, B, Q, R, N=None):
    """Discrete Riccati in balanced coordinates; returns P, gain and relative residual."""
    d = _scale(A)
    Ab = A * np.outer(1 / d, d)
    Bb = B / d[:, None]
    Qb = Q * np.outer(d, d)
    Nb = None if N is None else N * d[:, None]
    try:
        Pb = scipy.linalg.solve_discrete_are(Ab, Bb, Qb, R, s=Nb)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the discrete Riccati equation has no stabilizing solution: {exc}") \
            from exc
    Pb = 0.5 * (Pb + Pb.T)
    Nb0 = np.zeros_like(Bb) if Nb is None else Nb
    H = R + Bb.T @ Pb @ Bb
    G = np.linalg.solve(H, Bb.T @ Pb @ Ab + Nb0.T)
    terms = (Ab.T @ Pb @ Ab, Pb, (Ab.T @ Pb @ Bb + Nb0) @ G, Qb)
    res = terms[0] - terms[1] - terms[2] + terms[3]
    residual = float(np.max(np.abs(res)) / sum(np.max(np.abs(t)) for t in terms))
    return Pb / np.outer(d, d), G / d[None, :], residual


def lqg_discrete(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    W: np.ndarray,
    V: np.ndarray,
    dt: float,
) -> DiscreteLQGDesign:
    """LQG compensator at the sample interval ``dt`` on the continuous weights ``Q, R``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    Q : (n, n) array_like
        Continuous state weight (symmetric positive semidefinite).
    R : (m, m) array_like
        Continuous input weight (symmetric positive definite).
    W : (n, n) array_like, keyword-only
        Continuous process-noise intensity.
    V : (r, r) array_like, keyword-only
        Continuous sensor-noise intensity, V^2 s; per sample ``V / dt``.
    dt : float, keyword-only
        Controller sample interval, s.

    Returns
    -------
    DiscreteLQGDesign
    """
    A, B, C = _plant(A, B, C)
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    Q = check_positive_semidefinite(as_float_array(Q, "Q", shape=(n, n)), "Q")
    R = check_positive_definite(as_float_array(R, "R", shape=(m, m)), "R")
    W, V = _noise(W, V, n, r)
    dt = _positive_dt(dt)
    Ad, Bd = zoh(A, B, dt)
    # sampled cost: int_0^dt E(s)^T blockdiag(Q, R) E(s) ds, E(s) = expm([[A, B], [0, 0]] s)
    d = _scale(A)
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A * np.outer(1 / d, d)
    F[:n, n:] = B / d[:, None]
    Qc = scipy.linalg.block_diag(Q * np.outer(d, d), R)
    Z = _van_loan(F, Qc, dt)
    Qd = Z[:n, :n] / np.outer(d, d)
    Nd = Z[:n, n:] / d[:, None]
    Rd = Z[n:, n:]
    Wd = discrete_noise(A, W, dt)
    Vd = V / dt
    P, K, res_c = _dare(Ad, Bd, Qd, Rd, Nd)
    S, _, res_f = _dare(Ad.T, C.T, Wd, Vd)
    M = S @ C.T @ np.linalg.inv(C @ S @ C.T + Vd)
    I_MC = np.eye(n) - M @ C
    Areg = Ad - Bd @ K
    comp = Compensator(A=Areg @ I_MC, B=Areg @ M, C=-K @ I_MC, D=-K @ M, dt=dt)
    return DiscreteLQGDesign(
        dt=dt, Ad=Ad, Bd=Bd, Qd=Qd, Rd=Rd, Nd=Nd, Wd=Wd, Vd=Vd, K=K, M=M, P=P, S=S, C=C,
        compensator=comp, closed_loop=closed_loop(A, B, C, comp), residuals=(res_c, res_f),
    )


# ------------------------------------------------------------------------------------------------
# The discrete filter on recorded or simulated sensor voltages (filterpy)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class KalmanRun:
    """A discrete Kalman filter run over a record (filterpy's ``KalmanFilter``).

    Attributes
    ----------
    x_prior : (N, n) ndarray
        ``x_bar_k``: prediction before sample ``k``.
    x_post : (N, n) ndarray
        ``x_hat_k``: estimate after sample ``k``.
    innovations : (N, r) ndarray
        ``y_k - C x_bar_k`` (units of ``y``).
    S : (N, r, r) ndarray
        Innovation covariances ``C P_k C^T + Vd``.
    nis : (N,) ndarray
        Normalized innovation squared ``nu_k^T S_k^-1 nu_k``.
    gain : (n, r) ndarray
        Filter gain at the last sample.
    P_prior : (n, n) ndarray
        Prior covariance at the last sample.
    """

    x_prior: np.ndarray
    x_post: np.ndarray
    innovations: np.ndarray
    S: np.ndarray
    nis: np.ndarray
    gain: np.ndarray
    P_prior: np.ndarray


def run_kalman_filter(
    Ad: np.ndarray,
    C: np.ndarray,
    Wd: np.ndarray,
    Vd: np.ndarray,
    y: np.ndarray,
    *,
    Bd: np.ndarray | None = None,
    u: np.ndarray | None = None,
    x0: np.ndarray | None = None,
    P0: np.ndarray | None = None,
) -> KalmanRun:
    """Run filterpy's ``KalmanFilter`` over sensor samples (update with ``y_k``, then predict).

    The filter works in balanced coordinates (``x = D x~``, powers of 2; exact) and returns
    estimates in the original ones.

    Parameters
    ----------
    Ad : (n, n) array_like
        Transition matrix over one sample.
    C : (r, n) array_like
        Sensor matrix.
    Wd : (n, n) array_like
        Process-noise covariance per sample.
    Vd : (r, r) array_like
        Sensor-noise covariance per sample (V^2).
    y : (N, r) array_like
        Sensor samples.
    Bd : (n, m) array_like, optional, keyword-only
        Input matrix over one sample (with ``u``).
    u : (N, m) array_like, optional, keyword-only
        Inputs, ``x_{k+1} = Ad x_k + Bd u_k``.
    x0 : (n,) array_like, optional, keyword-only
        Prior mean of the first state (default 0).
    P0 : (n, n) array_like, optional, keyword-only
        Prior covariance of the first state (default: the steady prior covariance, from
        ``solve_discrete_are``).

    Returns
    -------
    KalmanRun
    """
    Ad = _square(Ad, "Ad")
    n = Ad.shape[0]
    C = as_float_array(C, "C", shape=(None, n))
    r = C.shape[0]
    Wd = check_positive_semidefinite(as_float_array(Wd, "Wd", shape=(n, n)), "Wd")
    Vd = check_positive_definite(as_float_array(Vd, "Vd", shape=(r, r)), "Vd")
    y = as_float_array(y, "y", shape=(None, r))
    N = y.shape[0]
    if (Bd is None) != (u is None):
        raise InputError("give both Bd and u, or neither")
    if u is not None:
        Bd = as_float_array(Bd, "Bd", shape=(n, None))
        u = as_float_array(u, "u", shape=(N, Bd.shape[1]))
    x0 = np.zeros(n) if x0 is None else as_float_array(x0, "x0", shape=(n,))
    d = _scale(Ad)
    Ab = Ad * np.outer(1 / d, d)
    Cb = C * d[None, :]
    Wb = Wd * np.outer(1 / d, 1 / d)
    if P0 is None:
        Pb = _dare(Ab.T, Cb.T, Wb, Vd)[0]
    else:
        P0 = check_positive_semidefinite(as_float_array(P0, "P0", shape=(n, n)), "P0")
        Pb = P0 * np.outer(1 / d, 1 / d)
    kf = KalmanFilter(dim_x=n, dim_z=r, dim_u=0 if u is None else u.shape[1])
    kf.F, kf.H, kf.Q, kf.R = Ab, Cb, Wb, Vd
    kf.x = (x0 / d)[:, None]
    kf.P = Pb.copy()
    if u is not None:
        kf.B = Bd / d[:, None]
    x_prior = np.empty((N, n))
    x_post = np.empty((N, n))
    nu = np.empty((N, r))
    S = np.empty((N, r, r))
    nis = np.empty(N)
    for k in range(N):
        x_prior[k] = kf.x[:, 0]
        P_last = kf.P
        kf.update(y[k][:, None])
        nu[k] = kf.y[:, 0]
        S[k] = kf.S
        nis[k] = float(nu[k] @ kf.SI @ nu[k])
        x_post[k] = kf.x[:, 0]
        kf.predict(u=None if u is None else u[k][:, None])
    return KalmanRun(
        x_prior=x_prior * d[None, :], x_post=x_post * d[None, :], innovations=nu, S=S, nis=nis,
        gain=kf.K * d[:, None], P_prior=P_last * np.outer(d, d),
    )


# ------------------------------------------------------------------------------------------------
# Time histories and tables
# ------------------------------------------------------------------------------------------------
def compensator_response(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    controller,
    x0: np.ndarray,
    *,
    duration: float,
    dt: float | None = None,
    Z: np.ndarray | None = None,
    z_labels: Sequence[str] | None = None,
) -> TimeResponse:
    """Free response from the plant state ``x0`` with the compensator state starting at 0.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    controller : (m, r) array_like, Compensator, LQGDesign or DiscreteLQGDesign
    x0 : (n,) array_like
        Initial plant state (e.g. :func:`design.simulation.pluck_state`).
    duration : float, keyword-only
        Record length, s.
    dt : float, optional, keyword-only
        Output interval for continuous loops (default :func:`default_time_step`); a discrete
        compensator is sampled at its own ``dt`` (giving another one is an error).
    Z : (p, n) array_like, optional, keyword-only
        Extra plant outputs (e.g. the tip velocity).
    z_labels : sequence of str, optional, keyword-only

    Returns
    -------
    TimeResponse
        ``x`` the plant states, ``y = C x``, ``u`` the controller output (held values for a
        discrete compensator), ``z = Z x``.
    """
    A, B, C = _plant(A, B, C)
    n = A.shape[0]
    loop = closed_loop(A, B, C, controller)
    x0 = as_float_array(x0, "x0", shape=(n,))
    Z = np.zeros((0, n)) if Z is None else as_float_array(Z, "Z", shape=(None, n))
    labels = tuple(z_labels) if z_labels is not None else tuple(
        f"z{i + 1}" for i in range(Z.shape[0]))
    if len(labels) != Z.shape[0]:
        raise InputError(f"z_labels must have {Z.shape[0]} entries, got {len(labels)}")
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    if loop.dt is not None:
        if dt is not None and not math.isclose(dt, loop.dt, rel_tol=1e-12):
            raise InputError(f"a discrete compensator is sampled at its dt = {loop.dt}, got {dt}")
        step, Phi = loop.dt, loop.A
    else:
        step = default_time_step(loop.A) if dt is None else _positive_dt(dt)
        Phi = scipy.linalg.expm(loop.A * step)
    if step > duration:
        raise InputError(f"dt must be in (0, duration], got {step!r}")
    steps = round(duration / step)
    X = np.empty((steps + 1, loop.A.shape[0]))
    X[0] = np.concatenate([x0, np.zeros(loop.A.shape[0] - n)])
    PhiT = Phi.T
    for k in range(steps):
        X[k + 1] = X[k] @ PhiT
    x = X[:, :n]
    return TimeResponse(
        t=np.arange(steps + 1) * step, x=x, y=x @ C.T, u=X @ loop.output.T, z=x @ Z.T,
        z_labels=labels, x0=x0,
    )


def _case_modes(A, B, C, case) -> dict[str, ModeMatch]:
    if isinstance(case, LQGDesign):
        return {"regulator": match_modes(A, A - B @ case.K), "estimator": match_modes(
            A, A - case.L @ C)}
    if isinstance(case, DiscreteLQGDesign):
        return {"regulator": match_modes(case.Ad, case.regulator_matrix(), dt=case.dt),
                "estimator": match_modes(case.Ad, case.estimator_matrix(), dt=case.dt)}
    G = as_float_array(case, "G", shape=(B.shape[1], C.shape[0]))
    return {"": match_modes(A, A - B @ G @ C)}


def lqg_damping_table(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    cases: Mapping[str, object],
    *,
    open_loop: str | None = "no control",
) -> pd.DataFrame:
    """Frequency and damping of each open-loop mode with static gains and LQG compensators.

    Closed-loop modes are matched to the open-loop modes by eigenvector (:func:`match_modes`);
    for an LQG both its regulator modes (``A - BK``) and its estimator modes (``A - LC``, or the
    discrete ``Ad (I - MC)``) are listed -- together they are every mode of its closed loop. The
    estimator modes are matched with the eigenvectors of ``A``; the estimator's damping floor
    works on the dual problem ``(A^T, C^T)`` and its eigenvectors, which for a strongly
    non-normal loop can pair some modes differently (``LQGDesign.estimator.zeta``).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    cases : mapping of str to (m, r) array_like, LQGDesign or DiscreteLQGDesign
        Case name to a static gain ``G`` or an LQG design.
    open_loop : str or None, keyword-only
        Name of the no-control case, put first; ``None`` leaves it out.

    Returns
    -------
    pandas.DataFrame
        Index ``mode`` (open-loop modes by frequency); MultiIndex columns ``(case, quantity)``
        with quantities ``omega [rad/s]`` and ``zeta [-]``; an LQG case ``X`` gives the cases
        ``"X regulator"`` and ``"X estimator"``.
    """
    A, B, C = _plant(A, B, C)
    parts: dict[str, pd.DataFrame] = {}
    ref = None
    for name, case in cases.items():
        for part, match in _case_modes(A, B, C, case).items():
            ref = match
            label = f"{name} {part}".strip()
            parts[label] = pd.DataFrame(
                {"omega [rad/s]": match.omega, "zeta [-]": match.zeta},
                index=pd.RangeIndex(1, match.n_modes + 1, name="mode"),
            )
    if open_loop is not None:
        if ref is None:
            ref = match_modes(A, A)
        parts = {open_loop: pd.DataFrame(
            {"omega [rad/s]": ref.omega_ref, "zeta [-]": ref.zeta_ref},
            index=pd.RangeIndex(1, ref.n_modes + 1, name="mode"),
        ), **parts}
    table = pd.concat(parts, axis=1)
    table.index.name = "mode"
    return table
