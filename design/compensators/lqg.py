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

with ``K`` the regulator gain and ``L`` the estimator gain (``regulator_gain``,
``estimator_gain``), so the compensator is ``x_k' = (A - BK - LC) x_k + L y``, ``u = -K x_k``
and the closed loop in ``(x, x_hat)`` is ``[[A, -BK], [LC, A - BK - LC]]``, whose eigenvalues are
those of ``A - BK`` (regulator) and ``A - LC`` (estimator): the separation principle.

Discrete time at a sample interval ``dt`` (the controller's clock; the amplifier holds ``u``): the
plant is discretized exactly with a zero-order hold, ``x_{k+1} = Ad x_k + Bd u_k``, the cost
becomes ``[x_k; u_k]^T [[Qd, Nd], [Nd^T, Rd]] [x_k; u_k]`` per sample and the process noise
``Wd`` per sample (:mod:`design.solvers.discretization`); the sensor noise intensity ``V``
becomes the per-sample covariance ``Vd = V / dt`` (integrate-and-dump sampling). The filter is the
"current estimator" that filterpy's ``KalmanFilter`` runs, predict then update
(:mod:`design.compensators.kalman`)::

    x_bar_{k+1} = Ad x_hat_k + Bd u_k,    x_hat_k = x_bar_k + M (y_k - C x_bar_k),
    M = S C^T (C S C^T + Vd)^-1,          S = Ad S Ad^T - Ad S C^T (C S C^T + Vd)^-1 C S Ad^T + Wd

with ``S`` the steady prior covariance and ``u_k = -K x_hat_k`` from the discrete Riccati
equation with the cross term ``Nd`` (:func:`design.solvers.riccati.discrete_riccati`); here too
``K`` is ``regulator_gain`` and ``M`` ``estimator_gain``. The error ``x - x_bar`` obeys
``e_{k+1} = Ad (I - M C) e_k``, so the closed loop has the eigenvalues of ``Ad - Bd K`` and
``Ad (I - M C)``; they are reported as continuous equivalents ``log(z) / dt``.

The Riccati equations are solved in balanced coordinates, optionally with a damping floor per
mode (:mod:`design.solvers.riccati`); closed-loop modes are matched to the open-loop modes by their
eigenvectors (:func:`design.analysis.mode_matching.match_modes`), not by rank in frequency: an
LQG can make a pair overdamped, and rank matching then shifts every mode above it.

References
----------
B. D. O. Anderson and J. B. Moore, *Optimal Control: Linear Quadratic Methods*, Prentice Hall,
1990 (LQR, Kalman filter, separation).
G. F. Franklin, J. D. Powell and M. Workman, *Digital Control of Dynamic Systems*, 3rd ed.,
Addison-Wesley, 1998, ch. 8-9 (current estimator, sampled-data cost).
R. Labbe, filterpy, ``filterpy.kalman.KalmanFilter``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from design.compensators.compensator import ClosedLoop, Compensator, closed_loop
from design.solvers.discretization import discrete_noise, sampled_cost, zoh
from design.solvers.riccati import RiccatiSolution, continuous_riccati, discrete_riccati
from ident.foundation.errors import InputError
from ident.foundation.statespace import StateSpace, accepts_system, check_sample_time
from ident.foundation.validation import (
    ShapeError,
    as_float_array,
    check_positive_definite,
    check_positive_semidefinite,
)

__all__ = ["DiscreteLQGDesign", "LQGDesign", "lqg", "lqg_discrete"]


def _noise(W: Any, V: Any, n: int, r: int) -> tuple[np.ndarray, np.ndarray]:
    W = check_positive_semidefinite(as_float_array(W, "W", shape=(n, n)), "W")
    V = check_positive_definite(as_float_array(V, "V", shape=(r, r)), "V")
    return W, V


# ------------------------------------------------------------------------------------------------
# Continuous LQG
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class LQGDesign:
    """A continuous-time LQG compensator (see the module notes).

    Attributes
    ----------
    regulator_gain : (m, n) ndarray
        ``K`` of ``u = -K x_hat`` (V per unit state).
    estimator_gain : (n, r) ndarray
        Kalman-Bucy gain ``L`` of ``x_hat' = A x_hat + B u + L (y - C x_hat)``.
    P : (n, n) ndarray
        Control Riccati solution.
    S : (n, n) ndarray
        Steady estimation-error covariance (filter Riccati solution).
    Q, R, W, V : ndarray
        Weights and noise intensities used (``Q`` and ``W`` including damping-floor terms).
    regulator, estimator : RiccatiSolution
        The two Riccati solutions (the estimator's in the dual form ``(A^T, C^T, W, V)``, its
        ``gain`` the transpose of ``estimator_gain``).
    compensator : Compensator
        ``x_k' = (A - BK - LC) x_k + L y``, ``u = -K x_k``.
    closed_loop : ClosedLoop
        The plant closed by the compensator, states ``(x, x_hat)``.
    J_state_feedback : float
        ``tr(P X0)``: the cost of Eq. (54) of the state feedback ``u = -K x`` (a lower bound of
        the cost of every static output feedback with the same ``Q, R, X0``).
    """

    regulator_gain: np.ndarray
    estimator_gain: np.ndarray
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


@accepts_system()
def lqg(
    sys: StateSpace,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    W: np.ndarray,
    V: np.ndarray,
    X0: np.ndarray | None = None,
    zeta_min: Sequence[float] | np.ndarray | None = None,
    zeta_min_estimator: Sequence[float] | np.ndarray | None = None,
    estimator: RiccatiSolution | None = None,
) -> LQGDesign:
    """Continuous-time LQG compensator on the weights ``Q, R`` of Eq. (53).

    Call as ``lqg(A, B, C, Q, R, *, W, V, ...)`` or ``lqg(sys, Q, R, *, W, V, ...)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Sensor outputs the filter reads (the piezo sensor voltages, or ``I`` for full state).
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``
        (:class:`ident.foundation.statespace.StateSpace`, ``control.StateSpace``).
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
        Damping floors of the regulator and estimator modes
        (:func:`design.solvers.riccati.continuous_riccati`).
    estimator : RiccatiSolution, optional, keyword-only
        The filter's Riccati solution, for a caller that has it: the ``estimator`` of an
        earlier design on the same ``A, C`` with the same ``W, V`` and no estimator damping
        floor (the filter does not depend on ``Q, R``: a sweep over ``R`` solves it once, as
        :func:`design.analysis.tradeoff.tradeoff` does). It is checked against ``W`` and
        ``V`` (its weight is ``W``, its gain ``V^-1 C S``), not solved again; it excludes
        ``zeta_min_estimator``.

    Returns
    -------
    LQGDesign

    Raises
    ------
    ValueError
        Bad shapes or weights, or no stabilizing Riccati solution ((A, B) not stabilizable,
        (A, C) not detectable).
    """
    A, B, C = sys.A, sys.B, sys.C
    n, r = A.shape[0], C.shape[0]
    W, V = _noise(W, V, n, r)
    X0 = np.eye(n) if X0 is None else check_positive_definite(
        as_float_array(X0, "X0", shape=(n, n)), "X0")
    if estimator is not None:
        _check_estimator(estimator, C, W, V, zeta_min_estimator)
    reg = continuous_riccati(A, B, Q, R, zeta_min=zeta_min)
    est = (continuous_riccati(A.T, C.T, W, V, zeta_min=zeta_min_estimator)
           if estimator is None else estimator)
    K, L = reg.gain, est.gain.T
    comp = Compensator(A - B @ K - L @ C, L, -K, np.zeros((B.shape[1], r)))
    return LQGDesign(
        regulator_gain=K, estimator_gain=L, P=reg.P, S=est.P, Q=reg.Q, R=as_float_array(R, "R"),
        W=est.Q, V=V, regulator=reg, estimator=est, compensator=comp,
        closed_loop=closed_loop(sys, comp), J_state_feedback=float(np.sum(reg.P * X0)),
    )


def _check_estimator(est: Any, C: np.ndarray, W: np.ndarray, V: np.ndarray,
                     zeta_min_estimator: Any) -> None:
    """``est`` is the filter Riccati solution of ``(A^T, C^T, W, V)`` (see :func:`lqg`)."""
    n, r = W.shape[0], C.shape[0]
    if not isinstance(est, RiccatiSolution):
        raise InputError(f"estimator must be a RiccatiSolution (an LQGDesign's .estimator), "
                         f"got {type(est).__name__}")
    if zeta_min_estimator is not None:
        raise InputError("give zeta_min_estimator or estimator, not both (the estimator given "
                         "is used as it is)")
    if est.P.shape != (n, n) or est.gain.shape != (r, n):
        raise ShapeError(f"estimator must be the Riccati solution of a filter of {n} states and "
                         f"{r} sensors (P {n} x {n}, gain {r} x {n}), got P "
                         f"{est.P.shape[0]} x {est.P.shape[1]}, gain "
                         f"{est.gain.shape[0]} x {est.gain.shape[1]}")
    if np.any(est.floor_weights) or not np.array_equal(est.Q, W):
        raise InputError("estimator was solved for another process noise W (or with a damping "
                         "floor): solve it for this W")
    # its gain is V^-1 C S (the dual of K = R^-1 B^T P); the same to round-off for this V
    gain = np.linalg.solve(V, C @ est.P)
    if np.max(np.abs(gain - est.gain)) > 1e-6 * max(float(np.max(np.abs(est.gain))), 1e-300):
        raise InputError("estimator was solved for another sensor noise V: solve it for this V")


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
    regulator_gain : (m, n) ndarray
        ``K`` of ``u_k = -K x_hat_k``.
    estimator_gain : (n, r) ndarray
        Filter gain ``M`` (filterpy's ``K``) of ``x_hat_k = x_bar_k + M (y_k - C x_bar_k)``.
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
    regulator_gain: np.ndarray
    estimator_gain: np.ndarray
    P: np.ndarray
    S: np.ndarray
    C: np.ndarray
    compensator: Compensator
    closed_loop: ClosedLoop
    residuals: tuple[float, float]

    def regulator_matrix(self) -> np.ndarray:
        """``Ad - Bd K`` (regulator poles)."""
        return self.Ad - self.Bd @ self.regulator_gain

    def estimator_matrix(self) -> np.ndarray:
        """``Ad (I - M C)`` (estimator poles)."""
        return self.Ad @ (np.eye(self.Ad.shape[0]) - self.estimator_gain @ self.C)


@accepts_system()
def lqg_discrete(
    sys: StateSpace,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    W: np.ndarray,
    V: np.ndarray,
    dt: float,
) -> DiscreteLQGDesign:
    """LQG compensator at the sample interval ``dt`` on the continuous weights ``Q, R``.

    Call as ``lqg_discrete(A, B, C, Q, R, *, W, V, dt)`` or ``lqg_discrete(sys, Q, R, *, W, V,
    dt)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``.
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
    A, B, C = sys.A, sys.B, sys.C
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    Q = check_positive_semidefinite(as_float_array(Q, "Q", shape=(n, n)), "Q")
    R = check_positive_definite(as_float_array(R, "R", shape=(m, m)), "R")
    W, V = _noise(W, V, n, r)
    dt = check_sample_time(dt)
    Ad, Bd = zoh(A, B, dt)
    Qd, Rd, Nd = sampled_cost(A, B, Q, R, dt)
    Wd = discrete_noise(A, W, dt)
    Vd = V / dt
    control = discrete_riccati(Ad, Bd, Qd, Rd, N=Nd)
    filt = discrete_riccati(Ad.T, C.T, Wd, Vd)
    K, S = control.gain, filt.P
    M = S @ C.T @ np.linalg.inv(C @ S @ C.T + Vd)
    I_MC = np.eye(n) - M @ C
    Areg = Ad - Bd @ K
    comp = Compensator(Areg @ I_MC, Areg @ M, -K @ I_MC, -K @ M, dt)
    return DiscreteLQGDesign(
        dt=dt, Ad=Ad, Bd=Bd, Qd=Qd, Rd=Rd, Nd=Nd, Wd=Wd, Vd=Vd, regulator_gain=K,
        estimator_gain=M, P=control.P, S=S, C=np.array(C), compensator=comp,
        closed_loop=closed_loop(sys, comp), residuals=(control.residual, filt.residual),
    )
