"""A discrete Kalman filter run over a record of sensor samples (filterpy's ``KalmanFilter``).

The "current estimator" of a sampled plant ``x_{k+1} = Ad x_k + Bd u_k + w_k``,
``y_k = C x_k + v_k`` (``E{w w^T} = Wd``, ``E{v v^T} = Vd``), run as filterpy runs it, update
with ``y_k`` then predict::

    x_hat_k = x_bar_k + M_k (y_k - C x_bar_k),   M_k = P_k C^T (C P_k C^T + Vd)^-1
    x_bar_{k+1} = Ad x_hat_k + Bd u_k

The innovations ``nu_k = y_k - C x_bar_k`` and their covariances ``S_k = C P_k C^T + Vd`` are
kept for the model validation of :mod:`design.analysis.innovations`. The filter works in
balanced coordinates (:func:`design.solvers.balancing.balancing_scale`; exact).

References
----------
R. Labbe, filterpy, ``filterpy.kalman.KalmanFilter``.
G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley, 1998, ch. 8 (current estimator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from design.solvers.balancing import balancing_scale
from design.solvers.riccati import discrete_riccati
from ident.foundation.errors import InputError
from ident.foundation.validation import (
    as_float_array,
    as_square_matrix,
    check_positive_definite,
    check_positive_semidefinite,
)

__all__ = ["KalmanRun", "run_kalman_filter"]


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
    Ad = as_square_matrix(Ad, "Ad")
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
    d = balancing_scale(Ad)
    Ab = Ad * np.outer(1 / d, d)
    Cb = C * d[None, :]
    Wb = Wd * np.outer(1 / d, 1 / d)
    if P0 is None:
        Pb = discrete_riccati(Ab.T, Cb.T, Wb, Vd).P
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
