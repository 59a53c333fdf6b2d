"""The modes above an identified model's band, put back as pseudo-modes (issue 11).

A model identified in a band holds the modes of the band; the beam has more above it. Well
below them they add to a rate output (a piezo sensor, ``y = K_s q'``) the upper residual
``H(w) ~ j w D1`` per actuator, and a collocated loop feels it: its zeros, and with them how far
a strong gain can move each mode, depend on it. On the lab example (``data/lab_example``) the
default design file's voltage-limited gains (about 20 V/V) give modes 3-5 a closed-loop zeta of
0.019/0.16/0.28 on the five identified modes alone, 0.013/0.050/0.035 on the truth, and
0.013/0.052/0.035 on the five modes with the measured residual.

``piezo identify`` measures ``D1`` (``"out-of-band residual"`` in the model's provenance:
:func:`ident.update.identification.identify`); :func:`with_residual` adds it to a state space
as ``k = rank D1`` pseudo-modes at a frequency ``omega`` above every mode of the model, damped
as the model's modes are on average (``zeta``: an undamped one would make the quadratic index
infinite),

.. math::

    \\ddot\\eta + 2 \\zeta \\omega \\dot\\eta + \\omega^2 \\eta = \\omega \\sqrt{S} V^T u, \\qquad
    y \\mathrel{+}= \\omega U \\sqrt{S}\\, \\dot\\eta, \\qquad D_1 = U S V^T,

whose transfer ``s omega^2 D1 / (s^2 + 2 zeta omega s + omega^2)`` is ``s D1`` well below
``omega``. The
design then works on the augmented plant (``Q`` and ``X0`` zero on the pseudo-states) and
reports the model's own modes.

References
----------
R. R. Craig and A. J. Kurdila, *Fundamentals of Structural Dynamics*, 2nd ed., Wiley, 2006,
sec. 14.6 (residual flexibility, mode acceleration); A. Preumont, *Vibration Control of Active
Structures*, 4th ed., Springer, 2018, sec. 4.8 (the feedthrough of the collocated loop).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ident.foundation.errors import InputError

__all__ = ["RESIDUAL_ABOVE", "Residual", "model_residual", "with_residual"]

#: The pseudo-modes sit at this multiple of the band's top (or twice the model's highest mode,
#: if higher): far enough above the band that they add ``s D1`` there, close enough that the
#: time histories' step (20 per period of the fastest closed-loop mode) stays practical.
RESIDUAL_ABOVE = 4.0


@dataclass(frozen=True)
class Residual:
    """The out-of-band residual of a model's outputs per input.

    Attributes
    ----------
    D1 : (r, m) ndarray
        ``H(w) ~ j w D1`` below the modes above the band [s] (V s/V: sensor volts per actuator
        volt per rad/s).
    omega : float
        Frequency of the pseudo-modes [rad/s].
    band : tuple of float
        The band it was measured above [Hz].
    zeta : float
        Damping ratio of the pseudo-modes.
    """

    D1: np.ndarray
    omega: float
    band: tuple[float, float]
    zeta: float

    @property
    def n_pseudo(self) -> int:
        """Number of pseudo-modes (the numerical rank of ``D1``)."""
        sv = np.linalg.svd(self.D1, compute_uv=False)
        return int((sv > sv.max() * 1e-12).sum()) if sv.size and sv.max() > 0 else 0


def model_residual(model: Any) -> Residual | None:
    """The residual ``piezo identify`` measured for ``model``, or None.

    None where the model's provenance has no ``"out-of-band residual"``, ``piezo identify``
    found it unphysical (``"used": false``, with its reason), or it was measured for other
    sensors or actuators than the model's (a model edited since).
    """
    record = (model.provenance or {}).get("out-of-band residual")
    if not record or not record.get("used", True):
        return None
    if list(record["sensors"]) != list(model.sensor_labels or ()) \
            or list(record["actuators"]) != list(model.actuator_labels or ()):
        return None
    D1 = np.asarray(record["D1 [V s/V]"], dtype=float)
    r, m = len(model.sensor_labels or ()), len(model.actuator_labels or ())
    if D1.shape != (r, m) or not np.all(np.isfinite(D1)):
        raise InputError(f"the model's out-of-band residual is {D1.shape}, expected ({r}, {m}) "
                         "finite values")
    band = (float(record["band [Hz]"][0]), float(record["band [Hz]"][1]))
    lam = np.linalg.eigvals(model.state_space().A)
    lam = lam[lam.imag > 0]
    top = float(np.max(np.abs(lam))) if lam.size else 0.0
    zeta = float(np.mean(-lam.real / np.abs(lam))) if lam.size else 0.01
    return Residual(D1=D1, omega=max(RESIDUAL_ABOVE * 2 * np.pi * band[1], 2 * top), band=band,
                    zeta=zeta)


def with_residual(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                  residual: Residual) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` with the residual's pseudo-modes appended to the state.

    Parameters
    ----------
    A, B, C : (n, n), (n, m), (r, n) ndarray
        The model (Eqs. 50-52), ``y`` a rate output.
    residual : Residual

    Returns
    -------
    A, B, C : (n + 2k, n + 2k), (n + 2k, m), (r, n + 2k) ndarray
        States ``(x, eta, eta')``: the model's first, then the ``k`` pseudo-modes'
        displacements and rates; ``A`` block diagonal.
    """
    U, sv, Vh = np.linalg.svd(residual.D1, full_matrices=False)
    k = residual.n_pseudo
    root, w = np.sqrt(sv[:k]), residual.omega
    n = A.shape[0]
    Aa = np.zeros((n + 2 * k, n + 2 * k))
    Aa[:n, :n] = A
    Aa[n:n + k, n + k:] = np.eye(k)
    Aa[n + k:, n:n + k] = -w**2 * np.eye(k)
    Aa[n + k:, n + k:] = -2 * residual.zeta * w * np.eye(k)
    Ba = np.vstack([B, np.zeros((k, B.shape[1])), w * root[:, None] * Vh[:k]])
    Ca = np.hstack([C, np.zeros((C.shape[0], k)), w * U[:, :k] * root[None, :]])
    return Aa, Ba, Ca
