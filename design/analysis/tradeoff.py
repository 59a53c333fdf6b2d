"""What the actuators can buy: closed-loop damping against actuator voltage along a weight sweep.

The control weight of Eq. (53) is swept, ``R = rho R0`` over decades of ``rho`` with ``Q`` fixed,
and for each ``rho`` three controllers are designed on the same model: static output feedback
``u = -G y`` with a full and with a diagonal (decentralized) ``G``
(:func:`design.solvers.output_feedback.optimal_output_feedback`), and the LQG compensator on the
same ``Q, R`` (:func:`design.compensators.lqg.lqg`). For each one the damping ratio of every
open-loop mode (matched by eigenvector, :func:`design.analysis.mode_matching.match_modes`; for the
LQG the less damped of its regulator and estimator eigenvalues) is listed against the actuator
voltage it needs.

The excitation is an initial state with the paper's initial-condition statistics,
``E{x0} = 0``, ``E{x0 x0^T} = X0`` (Eq. 54); the study uses the rank-one ``X0 = x_p x_p^T`` of the
pluck its time histories start from (:func:`design.analysis.simulation.pluck_state`), so the
voltages are those of its ``actuator_inputs`` figure. With the closed loop ``x' = A_cl x``,
``u = U x`` (``A_cl = A - BGC``, ``U = -GC``; for a compensator its loop in ``(x, x_k)`` with
``x_k(0) = 0``), the rms voltage over a record of ``T`` seconds comes from one Lyapunov solve::

    A_cl P + P A_cl^T + X0 = 0
    P_T = P - e^{A_cl T} P e^{A_cl^T T}  = int_0^T e^{A_cl t} X0 e^{A_cl^T t} dt
    u_rms,i = sqrt( (U P_T U^T)_ii / T )     (E of the mean square over the record)

and the peak voltage is ``max_t sqrt((U e^{A_cl t} X0 e^{A_cl^T t} U^T)_ii)`` (for a rank-one
``X0`` the peak of ``|u_i(t)|`` itself), taken on samples 20 per period of the fastest
closed-loop oscillation (at most 50,000 over the record; a sampled sinusoid's peak is then at
most ``1 - cos(pi/20) = 1.2 %`` low).

What limits a mode is read off computed quantities (:func:`limits_table`): the damping reached at
the voltage limit, the largest damping anywhere along the sweep and the voltage it needs, and the
transmission zero of the collocated loop ``C (sI - A)^-1 B`` nearest to the mode. As the gain of
the loop grows its poles move to these zeros, so a zero close to a pole caps the damping any gain
can add (for one collocated rate loop the cap is about ``(omega_p - omega_z) / (2 omega_z)``,
Preumont 2011, sec. 13.3); a mode whose damping still grows past the voltage limit is limited by
authority (voltage); a mode whose damping falls again at high gain is limited by the loop's
coupling to the other modes (spillover among the modelled modes; spillover into unmodelled modes
is ``piezo spillover``'s subject).

References
----------
A. Preumont, *Vibration Control of Active Structures*, 3rd ed., Springer, 2011 (collocated
control, pole-zero spacing).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
import scipy.linalg
import scipy.optimize

from design.analysis.mode_matching import match_modes
from design.compensators.lqg import lqg
from design.solvers.output_feedback import OutputFeedbackResult, optimal_output_feedback
from ident.foundation.errors import InputError, NumericalError
from ident.foundation.statespace import StateSpace, accepts_system
from ident.foundation.validation import as_float_array, check_choice

__all__ = [
    "DESIGNS",
    "ActuatorVoltage",
    "TradeOff",
    "VoltageLimitedDesign",
    "actuator_voltage",
    "limits_table",
    "tradeoff",
    "tradeoff_table",
    "transmission_zeros",
    "weight_for_voltage",
]

DESIGNS = ("full G", "diagonal G", "LQG")
_MAX_STEPS = 50_000
_STRUCTURES = {"full G": "full", "diagonal G": "diagonal"}


@dataclass(frozen=True)
class ActuatorVoltage:
    """Actuator voltages of a closed loop after an initial state of covariance ``X0``.

    Attributes
    ----------
    rms : (m,) ndarray
        RMS voltage of each actuator over the record, V (see the module notes).
    peak : (m,) ndarray
        Peak voltage of each actuator, V.
    duration : float
        Record length ``T``, s.
    """

    rms: np.ndarray
    peak: np.ndarray
    duration: float


def actuator_voltage(
    A_cl: np.ndarray, U: np.ndarray, X0: np.ndarray, *, duration: float
) -> ActuatorVoltage:
    """RMS and peak actuator voltage of ``x' = A_cl x``, ``u = U x``, ``E{x0 x0^T} = X0``.

    Parameters
    ----------
    A_cl : (N, N) array_like
        Stable closed-loop matrix, 1/s.
    U : (m, N) array_like
        Actuator voltages from the state, V per state unit.
    X0 : (N, N) array_like
        Initial-state covariance (symmetric positive semidefinite), state units squared.
    duration : float, keyword-only
        Record length ``T``, s.

    Returns
    -------
    ActuatorVoltage

    Raises
    ------
    InputError
        Bad shapes, a non-positive duration, or an unstable ``A_cl``.
    """
    A_cl = as_float_array(A_cl, "A_cl", ndim=2)
    N = A_cl.shape[0]
    A_cl = as_float_array(A_cl, "A_cl", shape=(N, N))
    U = as_float_array(U, "U", shape=(None, N))
    X0 = as_float_array(X0, "X0", shape=(N, N))
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")
    lam = np.linalg.eigvals(A_cl)
    if np.max(lam.real) >= 0:
        raise InputError("A_cl is not stable: the voltages of its response grow without bound")
    # in balanced coordinates x = D x_b (rotations and rates differ by the frequencies squared)
    _, (d, _) = scipy.linalg.matrix_balance(A_cl, permute=False, separate=True)
    Ab, Ub, Xb = A_cl * (1 / d)[:, None] * d[None, :], U * d[None, :], X0 / np.outer(d, d)
    P = scipy.linalg.solve_continuous_lyapunov(Ab, -Xb)  # A P + P A^T + X0 = 0
    Phi_T = scipy.linalg.expm(Ab * duration)
    P_T = P - Phi_T @ P @ Phi_T.T  # int_0^T e^{A t} X0 e^{A^T t} dt
    rms = np.sqrt(np.maximum(np.diag(Ub @ P_T @ Ub.T), 0.0) / duration)
    return ActuatorVoltage(rms=rms, peak=_peak(A_cl, U, X0, duration, lam), duration=duration)


def _peak(A_cl: np.ndarray, U: np.ndarray, X0: np.ndarray, duration: float,
          lam: np.ndarray) -> np.ndarray:
    """``max_t sqrt(diag(U e^{At} X0 e^{A^T t} U^T))`` on 20 samples per fastest period."""
    w, V = np.linalg.eigh(0.5 * (X0 + X0.T))
    keep = w > 1e-12 * max(float(w.max(initial=0.0)), np.finfo(float).tiny)
    L = V[:, keep] * np.sqrt(w[keep])  # X0 = L L^T
    if L.shape[1] == 0:
        return np.zeros(U.shape[0])
    # 20 samples per period of the fastest oscillation; a fast real pole only decays, so it
    # does not set the step (and at most _MAX_STEPS samples over the record)
    dt = 2 * math.pi / (20 * max(float(np.max(np.abs(lam.imag))), np.finfo(float).tiny))
    steps = min(max(1, math.ceil(duration / dt)), _MAX_STEPS)
    dt = duration / steps
    # the samples 0..steps as (block b, sample i in it), t = (b B + i) dt: the state's square
    # root is propagated from block to block, the B samples within a block are the stacked
    # U Phi^i applied to all blocks' states at once (one product); B ~ sqrt(samples). Both
    # sequences are built by doubling (about 2 log2 B products each, not B: 0.07 s of the 0.3 s
    # trade-off sweep of piezo run went to the Python loop of 450 small products per call)
    n_samples = steps + 1
    B = max(1, math.isqrt(n_samples))
    nb = math.ceil(n_samples / B)
    Phi = scipy.linalg.expm(A_cl * dt)
    UP = _doubled(U, Phi, B, rows=True)  # (B m, N): U Phi^i, a block of m rows per i
    states = _doubled(L, np.linalg.matrix_power(Phi, B), nb, rows=False)  # (N, nb k)
    k = L.shape[1]
    u = UP @ states  # (B m, nb k): u of sample (b, i) at [i m:, b k:]
    u2 = (u * u).reshape(B, U.shape[0], nb, k)
    u2 = u2[..., 0] if k == 1 else u2.sum(axis=3)  # (B, m, nb): (no reduction over one term)
    # the last block's samples past the record's end left out: i < n_samples - (nb - 1) B
    last = u2[: n_samples - (nb - 1) * B, :, -1].max(axis=0)
    return np.sqrt(np.maximum(u2[:, :, :-1].max(axis=(0, 2), initial=0.0), last))


def _doubled(X: np.ndarray, P: np.ndarray, count: int, *, rows: bool) -> np.ndarray:
    """``[X; X P; ..; X P^(count-1)]`` stacked by rows (``rows``), or
    ``[X, P X, .., P^(count-1) X]`` by columns, each doubling the ones so far with one
    product by the next power ``P^(2^j)``."""
    out, power, have = X, P, 1
    while have < count:
        if rows:
            out = np.concatenate([out, out @ power])
        else:
            out = np.concatenate([out, power @ out], axis=1)
        have *= 2
        if have < count:  # (the last power is not needed)
            power = power @ power
    return out[: count * X.shape[0]] if rows else out[:, : count * X.shape[1]]


@accepts_system()
def transmission_zeros(ss: StateSpace) -> np.ndarray:
    """Finite transmission zeros of a square system ``C (sI - A)^-1 B``, 1/s.

    The finite generalized eigenvalues of the Rosenbrock pencil
    ``[[A, B], [C, 0]] - s [[I, 0], [0, 0]]``: where the gain of the loop closed by ``u = -g y``
    sends the closed-loop poles as ``g`` grows.

    Call as ``transmission_zeros(A, B, C)`` or ``transmission_zeros(sys)``.
    """
    A, B, C = ss.A, ss.B, ss.C
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    if m != r:
        raise InputError(f"transmission zeros need as many inputs as outputs, got {m} and {r}")
    M = np.block([[A, B], [C, np.zeros((r, m))]])
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eigvals(M, N, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-10 * np.abs(alpha)
    return alpha[finite] / beta[finite]


@dataclass(frozen=True, eq=False)
class TradeOff:
    """Damping against actuator voltage along a sweep of the control weight (:func:`tradeoff`).

    Attributes
    ----------
    designs : tuple of str
        Design names, of :data:`DESIGNS`.
    rho : (k,) ndarray
        Control-weight factors, ``R = rho R0``, decreasing (gain growing).
    omega_open, zeta_open : (p,) ndarray
        Open-loop modes, rad/s and -.
    zeta : (d, k, p) ndarray
        Closed-loop damping ratio of each open-loop mode (NaN where a design did not converge).
    omega : (d, k, p) ndarray
        Its closed-loop frequency, rad/s.
    u_rms, u_peak : (d, k, m) ndarray
        RMS and peak voltage of each actuator, V (:func:`actuator_voltage`).
    J : (d, k) ndarray
        Cost of Eq. (54) of the design with its own ``X0`` (LQG: of the state feedback).
    G : (d, k, m, r) ndarray
        Static gains (NaN for the LQG and where a design did not converge), V/V.
    duration : float
        Record length of the voltages, s.
    zeros : (p,) ndarray
        For each open-loop mode, the frequency of the nearest transmission zero of the
        collocated loop (:func:`transmission_zeros`), rad/s.
    """

    designs: tuple[str, ...]
    rho: np.ndarray
    omega_open: np.ndarray
    zeta_open: np.ndarray
    zeta: np.ndarray
    omega: np.ndarray
    u_rms: np.ndarray
    u_peak: np.ndarray
    J: np.ndarray
    G: np.ndarray
    duration: float
    zeros: np.ndarray

    @property
    def u_rms_max(self) -> np.ndarray:
        """``(d, k)``: the largest actuator rms voltage of each design and ``rho``, V."""
        return np.max(self.u_rms, axis=2)


def _static(ss: StateSpace, Q: np.ndarray, R: np.ndarray, X0: np.ndarray, structure: str,
            G0: np.ndarray | None = None) -> OutputFeedbackResult:
    return optimal_output_feedback(ss.A, ss.B, ss.C, Q, R, X0, structure=_mask(ss, structure),
                                   G0=G0)


def _mask(ss: StateSpace, structure: str) -> np.ndarray:
    m, r = ss.n_inputs, ss.n_outputs
    return np.ones((m, r), dtype=bool) if structure == "full" else np.eye(m, r, dtype=bool)


@accepts_system()
def tradeoff(
    ss: StateSpace,
    Q: np.ndarray,
    R: np.ndarray,
    X0: np.ndarray,
    *,
    excitation: np.ndarray,
    duration: float,
    rho: Sequence[float] | np.ndarray | None = None,
    designs: Sequence[str] = DESIGNS,
    W: np.ndarray | None = None,
    V: np.ndarray | None = None,
    evaluation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> TradeOff:
    """Closed-loop damping against actuator voltage along ``R = rho R``.

    Call as ``tradeoff(A, B, C, Q, R, X0, *, excitation, duration, ...)`` or
    ``tradeoff(sys, Q, R, X0, *, ...)``.

    Parameters
    ----------
    A, B, C : array_like
        The model (Eqs. 50-52), or ``sys`` with ``.A .B .C``.
    Q : (n, n) array_like
        State weight, held fixed.
    R : (m, m) array_like
        Control weight ``R0`` that ``rho`` scales.
    X0 : (n, n) array_like
        Initial-state covariance of the designs' cost (Eq. 54; the paper's is ``I``).
    excitation : (n, n) array_like, keyword-only
        Initial-state covariance the voltages are computed for (e.g. ``x_p x_p^T`` of a pluck).
    duration : float, keyword-only
        Record length of the rms voltage, s.
    rho : (k,) array_like, optional, keyword-only
        Weight factors (default 10^2 down to 10^-8, 2 per decade); sorted decreasing.
    designs : sequence of str, keyword-only
        Of :data:`DESIGNS`.
    W, V : array_like, optional, keyword-only
        Process- and sensor-noise intensities of the LQG's Kalman filter (default ``W = X0``,
        the same statistics; ``V = 1e-6 I`` V^2 s, a filter much faster than the regulator).
    evaluation : (Ae, Be, Ce), optional, keyword-only
        The plant the static gains' closed-loop damping is evaluated on, its first states the
        model's and the modes of the extra ones above the model's
        (:func:`design.analysis.residual.with_residual`); default the model. The gains, the
        voltages and the LQG stay on the model.

    Returns
    -------
    TradeOff
    """
    A, B, C = ss.A, ss.B, ss.C
    n, m, r = A.shape[0], B.shape[1], C.shape[0]
    Q = as_float_array(Q, "Q", shape=(n, n))
    R = as_float_array(R, "R", shape=(m, m))
    X0 = as_float_array(X0, "X0", shape=(n, n))
    excitation = as_float_array(excitation, "excitation", shape=(n, n))
    for design in designs:
        check_choice(design, "designs", DESIGNS)
    rho_arr = (10.0 ** np.arange(2.0, -8.01, -0.5) if rho is None
               else np.sort(as_float_array(rho, "rho", ndim=1))[::-1])
    if rho_arr.size == 0 or np.any(rho_arr <= 0):
        raise InputError("rho must be positive weight factors")
    W = X0 if W is None else W
    V = 1e-6 * np.eye(r) if V is None else V
    open_ = match_modes(A, A)
    p = open_.n_modes
    shape = (len(designs), rho_arr.size)
    zeta, omega = np.full((*shape, p), np.nan), np.full((*shape, p), np.nan)
    u_rms, u_peak = np.full((*shape, m), np.nan), np.full((*shape, m), np.nan)
    J = np.full(shape, np.nan)
    gains = np.full((*shape, m, r), np.nan)
    # the filter does not depend on rho: solved (and its modes matched) once, at the first LQG
    filt: tuple | None = None
    for d, name in enumerate(designs):
        G0 = None
        for k, rh in enumerate(rho_arr):
            if name == "LQG":
                try:
                    des = lqg(A, B, C, Q, rh * R, W=W, V=V, X0=X0,
                              estimator=None if filt is None else filt[0])
                except InputError:  # no stabilizing Riccati solution this cheap: a gap
                    continue
                if filt is None:
                    filt = des.estimator, match_modes(A, A - des.estimator_gain @ C)
                reg = match_modes(A, A - B @ des.regulator_gain)
                est = filt[1]
                z = np.minimum(reg.zeta, est.zeta)
                w_ = np.where(reg.zeta <= est.zeta, reg.omega, est.omega)
                volt = _lqg_voltage(A, B, C, des.regulator_gain, des.estimator_gain, excitation,
                                    duration=duration)
                J[d, k] = des.J_state_feedback
            else:
                res = _static(ss, Q, rh * R, X0, _STRUCTURES[name], G0)
                if not res.converged:
                    G0 = None
                    continue
                G0 = gains[d, k] = res.G
                Ae, Be, Ce = (A, B, C) if evaluation is None else evaluation
                match = match_modes(Ae, Ae - Be @ res.G @ Ce)
                z, w_ = match.zeta[:p], match.omega[:p]
                volt = actuator_voltage(A - B @ res.G @ C, -res.G @ C, excitation,
                                        duration=duration)
                J[d, k] = res.J
            zeta[d, k], omega[d, k] = z, w_
            u_rms[d, k], u_peak[d, k] = volt.rms, volt.peak
    return TradeOff(designs=tuple(designs), rho=rho_arr, omega_open=open_.omega_ref,
                    zeta_open=open_.zeta_ref, zeta=zeta, omega=omega, u_rms=u_rms,
                    u_peak=u_peak, J=J, G=gains, duration=float(duration),
                    zeros=_nearest_zeros(ss, open_.omega_ref))


def _lqg_voltage(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray,
                 excitation: np.ndarray, *, duration: float) -> ActuatorVoltage:
    """:func:`actuator_voltage` of the LQG loop ``u = -K x_hat``, the filter started at
    ``x_hat = 0``, in the coordinates ``(x, e = x - x_hat)``.

    There the loop is block triangular, ``[[A - B K, B K], [0, A - L C]]`` with
    ``u = -K x + K e`` and ``e(0) = x(0)``: the filter's fast modes drive the plant, not the
    other way round. In the coordinates ``(x, x_hat)`` of
    :attr:`design.compensators.lqg.LQGDesign.closed_loop` the same rms is a small quadratic
    form of a Lyapunov solution whose coupling blocks are of the size of ``L C`` (``|L|`` about
    1e7 with the sweep's ``V = 1e-6 I``): on the shipped run a change of ``A`` by 1e-12
    relative moved it by 1e-1 at ``rho = 100`` (by 1e-9 here).
    """
    n = A.shape[0]
    loop = np.block([[A - B @ K, B @ K], [np.zeros((n, n)), A - L @ C]])
    X = np.asarray(excitation, dtype=float)
    return actuator_voltage(loop, np.hstack([-K, K]), np.block([[X, X], [X, X]]),
                            duration=duration)


def _nearest_zeros(ss: StateSpace, omega: np.ndarray) -> np.ndarray:
    z = transmission_zeros(ss)
    z = z[z.imag >= 0]
    if z.size == 0:
        return np.full(omega.size, np.nan)
    mag = np.abs(z)
    return np.array([mag[np.argmin(np.abs(mag - w))] for w in omega])


@dataclass(frozen=True, eq=False)
class VoltageLimitedDesign:
    """A static design whose largest actuator needs a given rms voltage.

    From :func:`weight_for_voltage`.

    Attributes
    ----------
    rho : float
        Weight factor, ``R = rho R0``.
    result : OutputFeedbackResult
        The design on ``(Q, rho R0, X0)``.
    voltage : ActuatorVoltage
        Its actuator voltages under the excitation.
    limit : float
        The rms voltage asked for, V.
    reached : bool
        False when even the smallest ``rho`` of the bracket needs less than ``limit``: the
        design is then the one at that ``rho`` (more gain buys no more voltage, see the notes).
    """

    rho: float
    result: OutputFeedbackResult
    voltage: ActuatorVoltage
    limit: float
    reached: bool


@accepts_system()
def weight_for_voltage(
    ss: StateSpace,
    Q: np.ndarray,
    R: np.ndarray,
    X0: np.ndarray,
    *,
    excitation: np.ndarray,
    duration: float,
    limit: float,
    structure: Literal["full", "diagonal"] = "full",
    bracket: tuple[float, float] = (1e-8, 1e4),
    rtol: float = 1e-4,
) -> VoltageLimitedDesign:
    """The weight factor ``rho`` whose static design needs ``limit`` volts rms (largest actuator).

    Call as ``weight_for_voltage(A, B, C, Q, R, X0, *, excitation, duration, limit, ...)``.
    The rms voltage of the design on ``(Q, rho R, X0)`` falls as ``rho`` grows; ``rho`` is found
    by Brent's method on ``log rho`` within ``bracket`` (to ``rtol`` in ``rho``).

    Returns
    -------
    VoltageLimitedDesign
        ``reached=False`` (and the design at the smallest ``rho``) when the limit needs more
        gain than the bracket allows.

    Raises
    ------
    NumericalError
        Even the largest ``rho`` needs more than ``limit``, or no design in the bracket
        converges (a design that does not converge at the smallest ``rho`` moves the bracket's
        end up a decade at a time).
    """
    check_choice(structure, "structure", ("full", "diagonal"))
    if not (math.isfinite(limit) and limit > 0):
        raise InputError(f"limit must be a positive voltage, got {limit!r}")
    R = np.asarray(R, dtype=float)
    cache: dict[float, tuple[OutputFeedbackResult, ActuatorVoltage]] = {}

    def excess(log_rho: float, *, warm: bool = True) -> float:
        # Brent's steps start from the gain of the nearest weight designed so far (they close
        # in on the root: a few Newton steps from it); the design returned is made afresh
        # (warm=False), so that it and its iteration count are those of the design alone
        near = min(cache, key=lambda key: abs(key - log_rho), default=None) if warm else None
        G0 = None if near is None else cache[near][0].G
        res = _static(ss, Q, 10.0**log_rho * R, X0, structure, G0)
        if not res.converged and G0 is not None:
            res = _static(ss, Q, 10.0**log_rho * R, X0, structure)
        if not res.converged:
            raise NumericalError(f"the design at rho = {10**log_rho:.3g} did not converge: "
                                 f"{res.message}")
        volt = actuator_voltage(ss.A - ss.B @ res.G @ ss.C, -res.G @ ss.C, excitation,
                                duration=duration)
        cache[log_rho] = (res, volt)
        return math.log(float(np.max(volt.rms)) / limit)

    lo, hi = math.log10(bracket[0]), math.log10(bracket[1])
    f_hi = excess(hi)
    if f_hi > 0:
        raise NumericalError(f"{limit:g} V rms is exceeded even at rho = {bracket[1]:g} "
                             f"({limit * math.exp(f_hi):.3g} V)")
    while True:  # the cheapest control that still converges, a decade at a time
        try:
            f_lo = excess(lo)
            break
        except NumericalError:
            lo += 1.0
            if lo >= hi:
                raise
    if f_lo < 0:
        excess(lo, warm=False)
        res, volt = cache[lo]
        return VoltageLimitedDesign(rho=10.0**lo, result=res, voltage=volt, limit=limit,
                                    reached=False)
    log_rho = scipy.optimize.brentq(excess, lo, hi, xtol=rtol / math.log(10))
    excess(log_rho, warm=False)
    res, volt = cache[log_rho]
    return VoltageLimitedDesign(rho=10.0**log_rho, result=res, voltage=volt, limit=limit,
                                reached=True)


def tradeoff_table(result: TradeOff) -> pd.DataFrame:
    """One row per design and weight: ``rho``, voltages, ``J`` and each mode's damping."""
    rows = []
    for d, name in enumerate(result.designs):
        for k, rh in enumerate(result.rho):
            row = {"design": name, "rho [-]": rh, "J [-]": result.J[d, k]}
            for i in range(result.u_rms.shape[2]):
                row[f"u{i + 1} rms [V]"] = result.u_rms[d, k, i]
            for i in range(result.u_peak.shape[2]):
                row[f"u{i + 1} peak [V]"] = result.u_peak[d, k, i]
            for j in range(result.zeta.shape[2]):
                row[f"zeta {j + 1} [-]"] = result.zeta[d, k, j]
            rows.append(row)
    return pd.DataFrame(rows)


def limits_table(result: TradeOff, *, limit: float) -> pd.DataFrame:
    """What limits each mode: damping at ``limit`` V rms, along the sweep, and the nearest zero.

    Columns per mode: open-loop ``f`` and ``zeta``; the nearest transmission zero's ``f``, the
    pole-zero spacing ``(omega_z - omega_p) / omega_p`` and the cap ``|omega_p - omega_z| /
    (2 omega_z)`` it puts on the damping one collocated rate loop can add (module notes); for
    each design the damping at the voltage limit (interpolated in ``log u_rms`` along the sweep;
    NaN when the sweep never needs that much), the largest damping anywhere along the sweep and
    the rms voltage it needs. ``limited by`` reads the static designs (the LQG is no collocated
    loop): ``"nothing (overdamped)"`` when some gain makes the mode overdamped (``zeta >= 0.99``);
    ``"voltage"`` when the largest damping needs more than ``limit`` and adds at least twice what
    the limit allows; ``"pole-zero spacing"`` when the largest damping added is within 1.5 times
    the spacing cap; otherwise ``"coupling to other modes"``.
    """
    rows = []
    wz = result.zeros
    for j in range(result.omega_open.size):
        wp, z0 = result.omega_open[j], result.zeta_open[j]
        cap = abs(wp - wz[j]) / (2 * wz[j])
        row: dict[str, object] = {
            "mode": j + 1, "f [Hz]": wp / (2 * np.pi), "zeta open [-]": z0,
            "f zero [Hz]": wz[j] / (2 * np.pi), "pole-zero spacing [-]": (wz[j] - wp) / wp,
            "spacing cap [-]": cap,
        }
        best = (-np.inf, 0.0, 0.0)  # static designs: (added at max, added at limit, u at max)
        for d, name in enumerate(result.designs):
            z, u = result.zeta[d, :, j], result.u_rms_max[d]
            ok = np.isfinite(z) & np.isfinite(u) & (u > 0)
            at = _at_voltage(u[ok], z[ok], limit)
            row[f"zeta at {limit:g} V {name} [-]"] = at
            if not ok.any():
                row[f"zeta max {name} [-]"] = row[f"u rms at max {name} [V]"] = np.nan
                continue
            kmax = int(np.argmax(np.where(ok, z, -np.inf)))
            row[f"zeta max {name} [-]"] = z[kmax]
            row[f"u rms at max {name} [V]"] = u[kmax]
            if name != "LQG" and z[kmax] - z0 > best[0]:
                at_limit = z[kmax] if np.isnan(at) else at  # NaN: the sweep stays below it
                best = (z[kmax] - z0, at_limit - z0, u[kmax])
        added_max, added_limit, u_max = best
        if np.isfinite(added_max) and added_max + z0 >= 0.99:
            why = "nothing (overdamped)"
        elif u_max > limit and added_max >= 2 * max(added_limit, 0.0):
            why = "voltage"
        elif added_max <= 1.5 * cap:
            why = "pole-zero spacing"
        else:
            why = "coupling to other modes"
        row["limited by"] = why
        rows.append(row)
    return pd.DataFrame(rows).set_index("mode")


def _at_voltage(u: np.ndarray, z: np.ndarray, limit: float) -> float:
    """Damping at ``limit`` volts, interpolated in ``log u`` (NaN outside the swept range)."""
    if u.size < 2:
        return float("nan")
    order = np.argsort(u)
    lu, zz = np.log(u[order]), z[order]
    if not lu[0] <= math.log(limit) <= lu[-1]:
        return float("nan")
    return float(np.interp(math.log(limit), lu, zz))
