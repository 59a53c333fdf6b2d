"""Initial-condition time histories of the open and closed loop (Figs. 5-8).

``x' = (A - B G C) x``, ``x(0) = x0``, sampled exactly: ``x_{k+1} = expm((A - BGC) dt) x_k``
(no integration error, whatever the stiffness of the model). Outputs: the sensor voltages
``y = C x``, the actuator voltages ``u = -G y`` and, optionally, physical quantities ``z = Z x``
(e.g. the tip velocity from the beam model's recovery matrix,
:meth:`ident.StructuralModel.recovery_outputs`). :func:`compensator_response` does the same for a
loop closed by a dynamic compensator (continuous, or discrete with ``u`` held over each sample).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from design.compensators.compensator import closed_loop
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.limits import check_size
from ident.foundation.statespace import StateSpace, accepts_system, check_sample_time
from ident.foundation.validation import as_float_array

__all__ = [
    "TimeResponse",
    "compensator_response",
    "default_time_step",
    "initial_response",
    "pluck_state",
    "response_point",
    "settling_time",
]


@dataclass(frozen=True, eq=False)
class TimeResponse:
    """A sampled initial-condition response.

    Attributes
    ----------
    t : (N,) ndarray
        Time, s (``t = k dt``, not accumulated).
    x : (N, n) ndarray
        States.
    y : (N, r) ndarray
        Sensor outputs ``C x`` (V).
    u : (N, m) ndarray
        Actuator inputs ``-G y`` (V); zero for the open loop.
    z : (N, p) ndarray
        Extra outputs ``Z x`` (empty when none were asked for).
    z_labels : tuple of str
        Names of the extra outputs.
    x0 : (n,) ndarray
        The initial state.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    z: np.ndarray
    z_labels: tuple[str, ...]
    x0: np.ndarray

    @property
    def u_peak(self) -> np.ndarray:
        """Peak ``|u|`` of each actuator (V)."""
        return np.max(np.abs(self.u), axis=0)

    @property
    def u_rms(self) -> np.ndarray:
        """RMS of each actuator input over the record (V)."""
        return np.sqrt(np.mean(self.u**2, axis=0))


def _compliance(model: StructuralModel) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Recovery labels, the recovery rows ``T`` and each row's static compliance ``t K^-1 t^T``."""
    labels = model.recovery_labels or ()  # a tuple once the model is constructed
    T = np.asarray(model.recovery, dtype=float)
    Kinv_T = np.linalg.solve(model.K, T.T)  # static deflection under a unit force at each row
    return labels, T, np.einsum("ij,ji->i", T, Kinv_T)


def response_point(model: StructuralModel, point: str | None = None) -> str:
    """The recovery row the time histories pluck and plot.

    Parameters
    ----------
    model : StructuralModel
    point : str, optional
        A recovery label (e.g. ``"tip"``, ``"acc3"``, ``"w_4"``); checked to exist and to move
        under a static force (not a support). Default: the translation (a row whose label does
        not start with ``theta``) with the largest static compliance ``t K^-1 t^T``, the point a
        static force deflects most: the tip of a cantilever, near mid-span of a beam supported
        at both ends (of points with the same compliance, ``"tip"`` if it is one of them).

    Raises
    ------
    InputError
        ``point`` is not a recovery row, or it (or every translation) does not move.
    """
    labels, _, comp = _compliance(model)
    scale = float(np.max(np.abs(comp), initial=0.0))
    if point is not None:
        if point not in labels:
            raise InputError(f"point: the model has no recovery row {point!r} (it has "
                             f"{', '.join(labels)})")
        if not comp[labels.index(point)] > 1e-9 * scale:
            raise InputError(f"point: {point!r} does not move under a static force (a support): "
                             f"name another recovery row ({', '.join(labels)})")
        return point
    trans = [i for i, name in enumerate(labels) if not name.startswith("theta")]
    if not trans or not scale > 0 or not comp[trans].max() > 1e-9 * scale:
        raise InputError(f"no translation among the recovery rows ({', '.join(labels)}) moves "
                         "under a static force: name the time-history point")
    best = max(comp[i] for i in trans)
    ties = [i for i in trans if comp[i] >= (1 - 1e-9) * best]  # the same point, named twice
    named = [i for i in ties if labels[i] == "tip"]
    return labels[(named or ties)[0]]


def pluck_state(
    model: StructuralModel, *, tip_label: str = "tip", deflection: float = 1e-3
) -> np.ndarray:
    """Initial state ``(q, q') = (q_s, 0)``: released from rest from a static deflection.

    ``q_s = K^-1 t^T F`` with ``t`` the recovery row of ``tip_label`` (the generalized force of a
    force ``F`` there is ``t^T F``), scaled so that the point deflects by ``deflection`` (m).

    Raises
    ------
    ValueError
        The model has no recovery row ``tip_label``, or that point does not move (a support:
        choose one with :func:`response_point`).
    """
    tip_label = response_point(model, tip_label)
    labels = model.recovery_labels or ()
    t = np.asarray(model.recovery)[labels.index(tip_label)]
    q = np.linalg.solve(model.K, t)  # static deflection under a unit force at the point
    q *= deflection / float(t @ q)
    return np.concatenate([q, np.zeros(model.n_dof)])


def default_time_step(A: np.ndarray, *, samples_per_period: int = 20) -> float:
    """A step resolving the fastest mode of ``A`` with ``samples_per_period`` samples."""
    lam = np.linalg.eigvals(as_float_array(A, "A", ndim=2))
    fastest = float(np.max(np.abs(lam)))
    if fastest == 0:
        raise InputError("A has only zero eigenvalues: give dt explicitly")
    return 2 * math.pi / (samples_per_period * fastest)


def settling_time(A: np.ndarray, *, fraction: float = 0.01) -> float:
    """Time for the slowest decaying mode of a stable ``A`` to fall to ``fraction`` (s)."""
    lam = np.linalg.eigvals(as_float_array(A, "A", ndim=2))
    slowest = float(np.max(lam.real))
    if slowest >= 0:
        raise InputError("A is not stable: it has no settling time")
    return math.log(1 / fraction) / -slowest


@accepts_system()
def initial_response(
    ss: StateSpace,
    G: np.ndarray | None,
    x0: np.ndarray,
    *,
    duration: float,
    dt: float | None = None,
    Z: np.ndarray | None = None,
    z_labels: Sequence[str] | None = None,
) -> TimeResponse:
    """Free response from ``x0`` of the loop closed by ``u = -G y`` (open loop for ``G=None``).

    Call as ``initial_response(A, B, C, G, x0, *, duration, ...)`` or
    ``initial_response(sys, G, x0, *, duration, ...)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``
        (:class:`ident.foundation.statespace.StateSpace`, ``control.StateSpace``).
    G : (m, r) array_like or None
        Gain; ``None`` (or zeros) for no control.
    x0 : (n,) array_like
        Initial state.
    duration : float, keyword-only
        Length of the record, s.
    dt : float, optional, keyword-only
        Sample interval, s (default :func:`default_time_step` of the closed loop).
    Z : (p, n) array_like, optional, keyword-only
        Extra output matrix (e.g. tip velocity).
    z_labels : sequence of str, optional, keyword-only

    Returns
    -------
    TimeResponse

    Raises
    ------
    ResourceLimitError
        The history (``duration / dt`` steps of the states and outputs) would exceed the
        memory limit (:mod:`ident.foundation.limits`).
    """
    A, B, C = ss.A, ss.B, ss.C
    n, m, r = ss.n_states, ss.n_inputs, ss.n_outputs
    G = np.zeros((m, r)) if G is None else as_float_array(G, "G", shape=(m, r))
    x0 = as_float_array(x0, "x0", shape=(n,))
    Z, labels = _extra_outputs(Z, z_labels, n)
    _check_duration(duration)
    Ac = A - B @ G @ C
    if dt is None:
        dt = default_time_step(Ac)
    if not (math.isfinite(dt) and 0 < dt <= duration):
        raise InputError(f"dt must be in (0, duration], got {dt!r}")
    _check_steps(duration, dt, n + r + m + Z.shape[0])
    steps = round(duration / dt)
    x = _propagate(scipy.linalg.expm(Ac * dt), x0, steps)
    y = x @ C.T
    return TimeResponse(
        t=np.arange(steps + 1) * dt, x=x, y=y, u=-(y @ G.T), z=x @ Z.T, z_labels=labels,
        x0=x0,
    )


def _propagate(Phi: np.ndarray, x0: np.ndarray, steps: int, block: int = 256) -> np.ndarray:
    """``x[k] = Phi^k x0`` for ``k = 0..steps``, a block of ``block`` samples per step.

    The block starts ``s_j = x[jB] = (Phi^B)^j x0`` come from the recursion (``steps / block``
    matrix-vector products); the samples within every block are ``Phi^i s_j`` from the
    precomputed powers ``Phi^i`` (``i < block``, built by repeated multiplication, as the
    sample-by-sample recursion would), all blocks in one matrix product
    ``x[jB + i, a] = sum_l (Phi^i)_al s_jl``: ``(blocks, n) @ (n, block n)``. One product
    instead of a batched product per block took the pluck's time histories of ``piezo run``
    from 0.23 s to 0.03 s (issue 15).
    """
    n = x0.size
    block = max(1, min(block, steps + 1))
    powers = np.empty((block, n, n))
    powers[0] = np.eye(n)
    for i in range(1, block):
        powers[i] = Phi @ powers[i - 1]
    step = Phi @ powers[-1]                         # Phi^block
    blocks = -(-(steps + 1) // block)
    starts = np.empty((blocks, n))
    starts[0] = x0
    for j in range(1, blocks):
        starts[j] = step @ starts[j - 1]
    # row j, column i n + a: (Phi^i s_j)_a; rows of (blocks, block n) are blocks of samples
    x = starts @ powers.reshape(block * n, n).T
    return x.reshape(blocks * block, n)[: steps + 1]


def _extra_outputs(
    Z: np.ndarray | None, z_labels: Sequence[str] | None, n: int
) -> tuple[np.ndarray, tuple[str, ...]]:
    Z = np.zeros((0, n)) if Z is None else as_float_array(Z, "Z", shape=(None, n))
    labels = tuple(z_labels) if z_labels is not None else tuple(
        f"z{i + 1}" for i in range(Z.shape[0])
    )
    if len(labels) != Z.shape[0]:
        raise InputError(f"z_labels must have {Z.shape[0]} entries, got {len(labels)}")
    return Z, labels


def _check_steps(duration: float, dt: float, width: int) -> None:
    """Refuse a history whose arrays (t, x, y, u, z: ``width + 1`` float64 per step) exceed the
    memory limit."""
    steps = duration / dt + 1
    check_size("duration", 8.0 * steps * (width + 1),
               detail=f"{duration:g} s at dt {dt:g} s ({steps:.3g} steps of {width} values)")


def _check_duration(duration: float) -> None:
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration must be a positive number of seconds, got {duration!r}")


@accepts_system()
def compensator_response(
    sys: StateSpace,
    controller: Any,
    x0: np.ndarray,
    *,
    duration: float,
    dt: float | None = None,
    Z: np.ndarray | None = None,
    z_labels: Sequence[str] | None = None,
) -> TimeResponse:
    """Free response from the plant state ``x0`` with the compensator state starting at 0.

    Call as ``compensator_response(A, B, C, controller, x0, *, duration, ...)`` or
    ``compensator_response(sys, controller, x0, *, duration, ...)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``.
    controller : (m, r) array_like, Compensator, LQGDesign or DiscreteLQGDesign
        (:func:`design.compensators.compensator.as_compensator`).
    x0 : (n,) array_like
        Initial plant state (e.g. :func:`pluck_state`).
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

    Raises
    ------
    ResourceLimitError
        The history (``duration / dt`` steps of the states and outputs) would exceed the
        memory limit (:mod:`ident.foundation.limits`).
    """
    C = sys.C
    n = sys.n_states
    loop = closed_loop(sys, controller)
    x0 = as_float_array(x0, "x0", shape=(n,))
    Z, labels = _extra_outputs(Z, z_labels, n)
    _check_duration(duration)
    if loop.dt is not None:
        if dt is not None and not math.isclose(dt, loop.dt, rel_tol=1e-12):
            raise InputError(f"a discrete compensator is sampled at its dt = {loop.dt}, got {dt}")
        step, Phi = loop.dt, loop.A
    else:
        step = default_time_step(loop.A) if dt is None else check_sample_time(dt)
        Phi = scipy.linalg.expm(loop.A * step)
    if step > duration:
        raise InputError(f"dt must be in (0, duration], got {step!r}")
    _check_steps(duration, step, loop.A.shape[0] + n + C.shape[0] + loop.output.shape[0]
                 + Z.shape[0])
    steps = round(duration / step)
    X = _propagate(Phi, np.concatenate([x0, np.zeros(loop.A.shape[0] - n)]), steps)
    x = X[:, :n]
    return TimeResponse(
        t=np.arange(steps + 1) * step, x=x, y=x @ C.T, u=X @ loop.output.T, z=x @ Z.T,
        z_labels=labels, x0=x0,
    )
