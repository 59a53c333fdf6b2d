"""Exact discretization at a sample interval ``dt`` with a zero-order hold (``u`` held).

Plant: ``x_{k+1} = Ad x_k + Bd u_k`` with ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B``
(:func:`zoh`, :func:`discretize`). Cost: ``int (x^T Q x + u^T R u) dt`` over one sample with
``u`` held is ``[x_k; u_k]^T [[Qd, Nd], [Nd^T, Rd]] [x_k; u_k]`` (:func:`sampled_cost`). Process
noise: ``Wd = int_0^dt e^{A s} W e^{A^T s} ds`` (:func:`discrete_noise`). The integrals are
evaluated by Van Loan's block exponential, every one in the balanced coordinates of
:func:`design.solvers.balancing.balancing_scale` (exact; the paper's ``A`` has rows 1e8 apart).

References
----------
C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE TAC 23(3), 1978.
G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley, 1998, ch. 4 and 9 (zero-order hold, sampled-data cost).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from design.solvers.balancing import balancing_scale
from ident.foundation.errors import InputError
from ident.foundation.statespace import StateSpace, as_state_space, check_sample_time
from ident.foundation.validation import (
    as_float_array,
    as_square_matrix,
    check_positive_semidefinite,
)

__all__ = ["discrete_noise", "discretize", "sampled_cost", "zoh"]



def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization ``Ad = e^{A dt}``, ``Bd = int_0^dt e^{A s} ds B``.

    Parameters
    ----------
    A : (n, n) array_like
        Continuous state matrix, 1/s.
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
    A = as_square_matrix(A, "A")
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    dt = check_sample_time(dt)
    d = balancing_scale(A)
    m = B.shape[1]
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A * np.outer(1 / d, d) * dt
    F[:n, n:] = B / d[:, None] * dt
    E = scipy.linalg.expm(F)
    return E[:n, :n] * np.outer(d, 1 / d), E[:n, n:] * d[:, None]


def discretize(sys: Any, dt: float) -> StateSpace:
    """A continuous system sampled with a zero-order hold: ``(Ad, Bd, C, D)`` at ``dt``.

    Parameters
    ----------
    sys : StateSpace or object with ``.A .B .C`` (e.g. ``control.StateSpace``)
        Continuous-time system.
    dt : float
        Sample interval, s.

    Returns
    -------
    StateSpace
        Discrete, with the labels and units of ``sys``; ``C`` and ``D`` unchanged.

    Raises
    ------
    InputError
        ``sys`` is already discrete, or ``dt`` is not a positive number.
    """
    sys = as_state_space(sys)
    if sys.dt is not None:
        raise InputError(f"sys is already discrete (dt = {sys.dt} s)")
    Ad, Bd = zoh(sys.A, sys.B, dt)
    return sys.replace(A=Ad, B=Bd, dt=check_sample_time(dt))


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
        Continuous state matrix, 1/s.
    W : (n, n) array_like
        Continuous process-noise intensity (symmetric positive semidefinite).
    dt : float
        Sample interval, s.

    Returns
    -------
    (n, n) ndarray
    """
    A = as_square_matrix(A, "A")
    n = A.shape[0]
    W = check_positive_semidefinite(as_float_array(W, "W", shape=(n, n)), "W")
    dt = check_sample_time(dt)
    d = balancing_scale(A)  # x = D x~: Wd = D (int e^{A~ s} W~ e^{A~^T s} ds) D, W~ = D^-1 W D^-1
    Wb = _van_loan((A * np.outer(1 / d, d)).T, W / np.outer(d, d), dt)
    return Wb * np.outer(d, d)


def sampled_cost(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cost ``int (x^T Q x + u^T R u) dt`` over one sample with ``u`` held.

    ``int_0^dt E(s)^T blockdiag(Q, R) E(s) ds = [[Qd, Nd], [Nd^T, Rd]]`` with
    ``E(s) = expm([[A, B], [0, 0]] s)``.

    Parameters
    ----------
    A : (n, n) array_like
        Continuous state matrix, 1/s.
    B : (n, m) array_like
    Q : (n, n) array_like
        Continuous state weight (symmetric positive semidefinite).
    R : (m, m) array_like
        Continuous input weight (symmetric).
    dt : float
        Sample interval, s.

    Returns
    -------
    Qd : (n, n) ndarray
    Rd : (m, m) ndarray
    Nd : (n, m) ndarray
        Cross weight of ``x_k^T Nd u_k`` (counted twice in the quadratic form).
    """
    A = as_square_matrix(A, "A")
    n = A.shape[0]
    B = as_float_array(B, "B", shape=(n, None))
    m = B.shape[1]
    Q = as_float_array(Q, "Q", shape=(n, n))
    R = as_float_array(R, "R", shape=(m, m))
    dt = check_sample_time(dt)
    d = balancing_scale(A)
    F = np.zeros((n + m, n + m))
    F[:n, :n] = A * np.outer(1 / d, d)
    F[:n, n:] = B / d[:, None]
    Qc = scipy.linalg.block_diag(Q * np.outer(d, d), R)
    Z = _van_loan(F, Qc, dt)
    Qd = Z[:n, :n] / np.outer(d, d)
    Nd = Z[:n, n:] / d[:, None]
    Rd = Z[n:, n:]
    return Qd, Rd, Nd
