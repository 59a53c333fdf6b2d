"""Actuator limits: peak and rms voltage over a time history against the amplifier's limit.

"When used as an actuator, a relatively high voltage on the order of 100-120 V rms is applied to
the piezoceramic transducer plates" (the paper, Actuator Analysis). A design is only usable if its
actuator voltages stay within what the amplifier delivers. :func:`actuator_limits` measures, per
actuator, over a :class:`~design.analysis.simulation.TimeResponse`:

- the peak ``max_t |u(t)|`` (V), against an optional peak limit (the amplifier's output swing);
- the rms ``sqrt(mean u^2)`` (V rms), against the rms limit (default
  :data:`AMPLIFIER_RMS_LIMIT`, the low end of the paper's range). The rms of a decaying transient
  depends on the record length; with ``rms_window`` the largest *moving* rms over windows of that
  length is used instead (what an amplifier's thermal or supply limit sees), which does not.

:func:`scale_R_for_limits` makes a design meet the limits by weighting the control harder: the
output-feedback design (Eq. 54) is repeated with ``s R`` for ``s`` doubled from 1 until the
response to ``x0`` is within the limits, then ``s`` is bisected (geometrically) down to the
smallest factor that still meets them, to the relative accuracy ``rtol``. Each design starts from
the previous gain, which stabilizes ``A - BGC`` whatever the weights. The bisection assumes that
the voltage falls as ``R`` grows (so it does for a quadratic cost: a larger ``R`` buys less
control); every trial is kept in ``history``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from design.analysis.simulation import TimeResponse, initial_response
from design.solvers.output_feedback import OutputFeedbackResult, optimal_output_feedback
from ident.foundation.errors import InputError
from ident.foundation.validation import as_float_array

__all__ = [
    "AMPLIFIER_RMS_LIMIT",
    "ActuatorLimitCheck",
    "LimitedDesign",
    "actuator_limits",
    "limit_table",
    "scale_R_for_limits",
]

AMPLIFIER_RMS_LIMIT = 100.0
"""V rms: the low end of the paper's "100-120 V rms" actuator voltage."""


@dataclass(frozen=True, eq=False)
class ActuatorLimitCheck:
    """Actuator voltages of a time history against the amplifier limits.

    Attributes
    ----------
    labels : tuple of str
        Actuator names.
    u_peak : (m,) ndarray
        Peak ``|u|`` of each actuator, V.
    u_rms : (m,) ndarray
        RMS of each actuator, V rms: over the record, or the largest moving rms over
        ``rms_window``.
    limit_rms : float
        RMS limit, V rms.
    limit_peak : float or None
        Peak limit, V (``None``: not checked).
    rms_window : float or None
        Moving-rms window, s (``None``: the whole record).
    rms_ratio : (m,) ndarray
        ``u_rms / limit_rms``.
    peak_ratio : (m,) ndarray
        ``u_peak / limit_peak`` (NaN without a peak limit).
    within : bool
        Every ratio at most 1.
    worst : float
        The largest ratio.
    """

    labels: tuple[str, ...]
    u_peak: np.ndarray
    u_rms: np.ndarray
    limit_rms: float
    limit_peak: float | None
    rms_window: float | None
    rms_ratio: np.ndarray
    peak_ratio: np.ndarray
    within: bool
    worst: float


def _positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise InputError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _moving_rms(u: np.ndarray, n: int) -> np.ndarray:
    """Largest rms over windows of ``n`` consecutive samples, per column."""
    c = np.vstack([np.zeros((1, u.shape[1])), np.cumsum(u * u, axis=0)])
    mean_sq = (c[n:] - c[:-n]) / n
    return np.sqrt(np.max(np.maximum(mean_sq, 0.0), axis=0))


def actuator_limits(
    response: TimeResponse,
    *,
    limit_rms: float = AMPLIFIER_RMS_LIMIT,
    limit_peak: float | None = None,
    rms_window: float | None = None,
    labels: Sequence[str] | None = None,
) -> ActuatorLimitCheck:
    """Peak and rms actuator voltage of a time history against the amplifier limits.

    Parameters
    ----------
    response : TimeResponse
        With ``u`` the actuator voltages (V) at uniform times ``t``.
    limit_rms : float, keyword-only
        RMS limit, V rms (default 100, the paper's 100-120 V rms).
    limit_peak : float, optional, keyword-only
        Peak limit, V.
    rms_window : float, optional, keyword-only
        Moving-rms window, s (default: rms over the whole record).
    labels : sequence of str, optional, keyword-only
        Actuator names (default ``a1, a2, ...``).

    Returns
    -------
    ActuatorLimitCheck
    """
    if not isinstance(response, TimeResponse):
        raise TypeError(f"response must be a TimeResponse, got {type(response).__name__}")
    u = np.asarray(response.u, dtype=float)
    m = u.shape[1]
    limit_rms = _positive(limit_rms, "limit_rms")
    if limit_peak is not None:
        limit_peak = _positive(limit_peak, "limit_peak")
    names = tuple(labels) if labels is not None else tuple(f"a{i + 1}" for i in range(m))
    if len(names) != m:
        raise InputError(f"labels must have {m} entries, got {len(names)}")
    peak = np.max(np.abs(u), axis=0)
    if rms_window is None:
        rms = np.sqrt(np.mean(u * u, axis=0))
    else:
        rms_window = _positive(rms_window, "rms_window")
        dt = float(response.t[1] - response.t[0]) if response.t.size > 1 else math.inf
        n = max(1, round(rms_window / dt))
        if n > u.shape[0]:
            raise InputError(
                f"rms_window {rms_window} s is longer than the record "
                f"({response.t[-1] - response.t[0]} s)"
            )
        rms = _moving_rms(u, n)
    rms_ratio = rms / limit_rms
    peak_ratio = peak / limit_peak if limit_peak is not None else np.full(m, np.nan)
    worst = float(np.nanmax(np.concatenate([rms_ratio, peak_ratio])))
    return ActuatorLimitCheck(
        labels=names, u_peak=peak, u_rms=rms, limit_rms=limit_rms, limit_peak=limit_peak,
        rms_window=rms_window, rms_ratio=rms_ratio, peak_ratio=peak_ratio,
        within=bool(worst <= 1.0), worst=worst,
    )


def limit_table(check: ActuatorLimitCheck) -> pd.DataFrame:
    """One row per actuator: peak and rms voltage, limits, ratios and the verdict.

    Returns
    -------
    pandas.DataFrame
        Columns ``actuator``, ``u peak [V]``, ``u rms [V]``, ``limit rms [V]``,
        ``limit peak [V]``, ``rms / limit [-]``, ``peak / limit [-]``, ``within limit``.
    """
    within = (check.rms_ratio <= 1) & ~(check.peak_ratio > 1)
    return pd.DataFrame({
        "actuator": list(check.labels),
        "u peak [V]": check.u_peak,
        "u rms [V]": check.u_rms,
        "limit rms [V]": check.limit_rms,
        "limit peak [V]": np.nan if check.limit_peak is None else check.limit_peak,
        "rms / limit [-]": check.rms_ratio,
        "peak / limit [-]": check.peak_ratio,
        "within limit": within,
    })


@dataclass(frozen=True, eq=False)
class LimitedDesign:
    """An output-feedback design whose actuator voltages meet the limits.

    Attributes
    ----------
    design : OutputFeedbackResult
        The design with ``R_scale * R``.
    R_scale : float
        The factor on ``R`` (1 when the unscaled design already meets the limits).
    R : (m, m) ndarray
        The input weight used.
    response : TimeResponse
        Its response to ``x0``.
    check : ActuatorLimitCheck
        The limit check of that response.
    history : tuple of (float, float)
        ``(R_scale, worst ratio)`` of every design tried, in order.
    """

    design: OutputFeedbackResult
    R_scale: float
    R: np.ndarray
    response: TimeResponse
    check: ActuatorLimitCheck
    history: tuple[tuple[float, float], ...]


def scale_R_for_limits(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    X0: np.ndarray,
    x0: np.ndarray,
    *,
    duration: float,
    limit_rms: float = AMPLIFIER_RMS_LIMIT,
    limit_peak: float | None = None,
    rms_window: float | None = None,
    dt: float | None = None,
    method: Literal["newton", "moerder-calise"] = "newton",
    penalty: np.ndarray | None = None,
    structure: np.ndarray | None = None,
    rtol: float = 0.01,
    max_scale: float = 1e12,
) -> LimitedDesign:
    """The smallest factor ``s >= 1`` on ``R`` whose design keeps the response within the limits.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    Q : (n, n) array_like
    R : (m, m) array_like
    X0 : (n, n) array_like
        As for :func:`~design.solvers.output_feedback.optimal_output_feedback`.
    x0 : (n,) array_like
        The initial state whose response is checked (e.g. a pluck).
    duration : float, keyword-only
        Record length, s.
    limit_rms, limit_peak, rms_window : keyword-only
        As for :func:`actuator_limits`.
    dt : float, optional, keyword-only
        Sample interval of the response (default from the closed loop of the unscaled design;
        kept for every trial so that they compare).
    method, penalty, structure : keyword-only
        Passed to the output-feedback design.
    rtol : float, keyword-only
        Relative accuracy of ``s``.
    max_scale : float, keyword-only
        Give up above this factor.

    Returns
    -------
    LimitedDesign

    Raises
    ------
    ValueError
        No factor up to ``max_scale`` meets the limits.
    """
    rtol = _positive(rtol, "rtol")
    max_scale = _positive(max_scale, "max_scale")
    R = as_float_array(R, "R", ndim=2)
    history: list[tuple[float, float]] = []
    step = dt
    G_prev = None

    def trial(s: float):
        nonlocal step, G_prev
        res = optimal_output_feedback(A, B, C, Q, s * R, X0, method=method, penalty=penalty,
                                      structure=structure, G0=G_prev)
        G_prev = res.G
        resp = initial_response(A, B, C, res.G, x0, duration=duration, dt=step)
        step = float(resp.t[1] - resp.t[0])
        chk = actuator_limits(resp, limit_rms=limit_rms, limit_peak=limit_peak,
                              rms_window=rms_window)
        history.append((s, chk.worst))
        return res, resp, chk

    s = 1.0
    best = trial(s)
    if best[2].within:
        return LimitedDesign(design=best[0], R_scale=1.0, R=R, response=best[1],
                             check=best[2], history=tuple(history))
    low = s
    while not best[2].within:
        low = s
        s *= 2.0
        if s > max_scale:
            raise InputError(
                f"no R scaling up to {max_scale:g} keeps the actuator voltages within the limits "
                f"(worst ratio {best[2].worst:.3g} at {low:g})"
            )
        best = trial(s)
    high = s
    while high / low > 1 + rtol:
        mid = math.sqrt(low * high)
        got = trial(mid)
        if got[2].within:
            high, best = mid, got
        else:
            low = mid
    res, resp, chk = best
    return LimitedDesign(design=res, R_scale=high, R=high * R, response=resp, check=chk,
                         history=tuple(history))
