"""Algebraic Riccati equations, solved in balanced coordinates; LQR with a damping floor.

Continuous (LQR form; the Kalman-Bucy filter is its dual ``(A^T, C^T, W, V)``)::

    A^T P + P A - P B R^-1 B^T P + Q = 0,          K = R^-1 B^T P

Discrete, with a cross weight ``N`` (the sampled-data cost; the discrete Kalman filter is the dual
``(Ad^T, C^T, Wd, Vd)`` without it)::

    A^T P A - P - (A^T P B + N)(R + B^T P B)^-1 (B^T P A + N^T) + Q = 0,
    K = (R + B^T P B)^-1 (B^T P A + N^T)

Every equation is solved in coordinates ``x = D x~`` balanced by powers of 2
(:func:`design.solvers.balancing.balancing_scale`; the paper's ``A`` mixes rotations and their
rates, rows 1e8 apart), which is exact and keeps the solutions accurate; the relative residual is
reported in those coordinates.

Damping floor (an addition, not in the paper): with ``zeta_min`` the state weight becomes
``Q + sum_k beta_k Q_k`` with ``Q_k`` the squared modal amplitude of open-loop mode ``k``
(``x^T Q_k x = |psi_k^T x|^2``, ``psi_k`` its left eigenvector, scaled to the largest eigenvalue of
``Q``) and ``beta_k`` doubled from ``1e-6`` until mode ``k`` reaches ``zeta_min[k]`` (modes matched
by eigenvector, :func:`design.analysis.mode_matching.match_modes`). The LQR of ``Q(a), R = I``
alone leaves the paper's fifth mode at less damping than the static ``G(a)`` does (see the
tests); the floor is how an LQG is made to damp every mode at least as much.

References
----------
B. D. O. Anderson and J. B. Moore, *Optimal Control: Linear Quadratic Methods*, Prentice Hall,
1990.
G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley, 1998, ch. 9 (discrete LQR with the sampled-data cross term).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from design.analysis.mode_matching import match_modes, mode_numbers
from design.solvers.balancing import balancing_scale
from ident.foundation.errors import InputError
from ident.foundation.validation import (
    as_float_array,
    as_square_matrix,
    check_positive_definite,
    check_positive_semidefinite,
    check_symmetric,
)

__all__ = [
    "DiscreteRiccatiSolution",
    "RiccatiSolution",
    "continuous_riccati",
    "discrete_riccati",
]



@dataclass(frozen=True, eq=False)
class RiccatiSolution:
    """The stabilizing solution of a continuous algebraic Riccati equation (LQR form).

    ``A^T P + P A - P B R^-1 B^T P + Q = 0``, ``gain = R^-1 B^T P``.

    Attributes
    ----------
    P : (n, n) ndarray
        Symmetric positive semidefinite solution.
    gain : (m, n) ndarray
        Gain ``K`` of ``u = -K x`` (for the dual form ``(A^T, C^T, W, V)`` of a Kalman-Bucy
        filter, the transpose of the filter gain).
    Q : (n, n) ndarray
        The state weight used (``Q`` plus the damping-floor terms).
    residual : float
        ``|A^T P + P A - P B R^-1 B^T P + Q| / (|A^T P| + |P A| + |P B R^-1 B^T P| + |Q|)`` (max
        norms, in the balanced coordinates the equation was solved in).
    floor_weights : (k,) ndarray
        ``beta_k`` of the damping floor per open-loop mode (zeros without a floor).
    zeta : (k,) ndarray
        Damping ratio of each open-loop mode in the closed loop ``A - B gain`` (eigenvector
        match, :func:`match_modes`).
    """

    P: np.ndarray
    gain: np.ndarray
    Q: np.ndarray
    residual: float
    floor_weights: np.ndarray
    zeta: np.ndarray


def _care(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    d = balancing_scale(A)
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
    number = mode_numbers(lam)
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
    >>> round(float(sol.gain[0, 0]), 12)   # A = 0, B = Q = R = 1: P = K = 1
    1.0
    """
    A = as_square_matrix(A, "A")
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    Q = check_positive_semidefinite(as_float_array(Q, "Q", shape=(n, n)), "Q")
    m = B.shape[1]
    R = check_positive_definite(as_float_array(R, "R", shape=(m, m)), "R")
    n_modes = int(mode_numbers(np.linalg.eigvals(A)).max(initial=0))
    if zeta_min is None:
        P, K, residual = _care(A, B, Q, R)
        zeta = match_modes(A, A - B @ K).zeta
        return RiccatiSolution(P=P, gain=K, Q=Q, residual=residual,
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
            return RiccatiSolution(P=P, gain=K, Q=Qf, residual=residual, floor_weights=beta,
                                   zeta=zeta)
        beta[short] = np.where(beta[short] > 0, 2 * beta[short], 1e-6)
    modes = ", ".join(str(i + 1) for i in np.flatnonzero(short))
    raise InputError(
        f"zeta_min not reached for mode(s) {modes} after {max_doublings} doublings of the "
        "floor weights"
    )


@dataclass(frozen=True, eq=False)
class DiscreteRiccatiSolution:
    """The stabilizing solution of a discrete algebraic Riccati equation (module notes).

    Attributes
    ----------
    P : (n, n) ndarray
        Symmetric positive semidefinite solution.
    gain : (m, n) ndarray
        ``K = (R + B^T P B)^-1 (B^T P A + N^T)`` of ``u_k = -K x_k``.
    residual : float
        ``|A^T P A - P - (A^T P B + N) K + Q|`` over the sum of the four terms' max norms, in
        the balanced coordinates the equation was solved in.
    """

    P: np.ndarray
    gain: np.ndarray
    residual: float


def discrete_riccati(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *, N: np.ndarray | None = None
) -> DiscreteRiccatiSolution:
    """Discrete Riccati equation (module notes) in balanced coordinates.

    Parameters
    ----------
    A : (n, n) array_like
        Transition matrix over one sample.
    B : (n, m) array_like
        Input matrix over one sample.
    Q : (n, n) array_like
        State weight (symmetric positive semidefinite).
    R : (m, m) array_like
        Input weight (symmetric positive definite).
    N : (n, m) array_like, optional, keyword-only
        Cross weight of ``2 x_k^T N u_k`` (default none).

    Returns
    -------
    DiscreteRiccatiSolution

    Raises
    ------
    InputError
        Bad shapes or non-symmetric weights, or no stabilizing solution.

    Examples
    --------
    >>> import numpy as np
    >>> sol = discrete_riccati(np.eye(1), np.eye(1), np.eye(1), np.eye(1))
    >>> round(float(sol.P[0, 0]), 6)   # P^2 - P - 1 = 0: the golden ratio
    1.618034
    """
    A = as_square_matrix(A, "A")
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    m = B.shape[1]
    Q = check_symmetric(as_float_array(Q, "Q", shape=(n, n)), "Q")
    R = check_symmetric(as_float_array(R, "R", shape=(m, m)), "R")
    if N is not None:
        N = as_float_array(N, "N", shape=(n, m))
    P, K, residual = _dare(A, B, Q, R, N)
    return DiscreteRiccatiSolution(P=P, gain=K, residual=residual)


def _dare(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, N: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Discrete Riccati in balanced coordinates; returns P, gain and relative residual."""
    d = balancing_scale(A)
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
