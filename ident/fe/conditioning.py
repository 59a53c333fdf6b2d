"""Signal-conditioning ("modal") feedback, Eqs. (29-38), as one coupled first-order system.

Each filter k reads one sensor voltage ``v_s`` and drives one actuator with ``v_d``, a band-pass
of centre frequency ``omega_f``, bandwidth parameter ``Q`` and gain ``G`` (Eq. 29, corrected in
data/paper/ERRATA.md):

.. math::

    \\ddot v_d + \\frac{\\omega_f}{Q} \\dot v_d + \\omega_f^2 v_d
    = \\frac{G \\omega_f}{Q} \\dot v_s,

i.e. ``v_d/v_s = (G omega_f/Q) s / (s^2 + (omega_f/Q) s + omega_f^2)``. For all filters
(Eqs. 30-34, with ``v_s = K_s q'`` so ``v_s' = K_s q''``):
``v_d'' + A* v_d' + B* v_d = G^h S K_s q''`` with ``A* = diag(omega_f/Q)``,
``B* = diag(omega_f^2)``, ``G^h = diag(G omega_f/Q)`` and S selecting each filter's sensor. The
structure (Eq. 38) is driven by the filter outputs routed to the actuators (routing matrix P):
``M q'' + C q' + K q = -K_D (P v_d + u)`` in the model's sign convention (:mod:`ident.fe.model`),
with ``u`` an external actuator voltage. Eq. (38) prints the structural force as
``T^D K_D v_d'`` (with a dot); the force of an actuator is proportional to its voltage
(Eqs. 15, 35), so we read it as ``K_D v_d``.

Substituting ``q''`` into the filter equation gives the first-order system with state
``x = (q, q', v_d, v_d')``:

.. math::

    \\dot x = A x + B u, \\quad
    A = \\begin{bmatrix} 0 & I & 0 & 0 \\\\ -M^{-1}K & -M^{-1}C & -M^{-1}K_D P & 0 \\\\
    0 & 0 & 0 & I \\\\ -W M^{-1}K & -W M^{-1}C & -B^* - W M^{-1}K_D P & -A^*
    \\end{bmatrix}, \\quad W = G^h S K_s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.validation import ShapeError, as_float_array

__all__ = ["ConditionedSystem", "conditioned_system"]


@dataclass(frozen=True, eq=False)
class ConditionedSystem:
    """The structure coupled to its signal-conditioning filters (Eq. 38), first-order form.

    Attributes
    ----------
    A : (2n + 2k, 2n + 2k) ndarray
        State matrix for ``x = (q, q', v_d, v_d')``.
    B : (2n + 2k, m) ndarray
        Input matrix of external actuator voltages u (added to the filter outputs).
    C_y : (r, 2n + 2k) ndarray
        Sensor voltages ``y = K_s q'``.
    C_d : (m, 2n + 2k) ndarray
        Actuator voltages from the filters, ``P v_d``.
    state_labels : tuple of str
        ``q`` labels, their rates (``"d/dt q"``), ``v_d<k>`` and ``d/dt v_d<k>``.
    """

    A: np.ndarray
    B: np.ndarray
    C_y: np.ndarray
    C_d: np.ndarray
    state_labels: tuple[str, ...]


def conditioned_system(
    model: StructuralModel,
    *,
    omega_f: np.ndarray,
    Q: np.ndarray,
    gain: np.ndarray,
    sensors: np.ndarray | None = None,
    actuators: np.ndarray | None = None,
) -> ConditionedSystem:
    """Couple a structural model with k band-pass filters (Eqs. 29-38; data/paper/ERRATA.md).

    Parameters
    ----------
    model : StructuralModel
    omega_f : (k,) array_like, keyword-only
        Filter centre frequencies, rad/s (positive).
    Q : (k,) array_like, keyword-only
        Filter bandwidth parameters (positive, dimensionless).
    gain : (k,) array_like, keyword-only
        Filter gains G, V/V.
    sensors, actuators : (k,) array_like of int, optional, keyword-only
        Sensor read and actuator driven by each filter; default ``0..k-1`` for both (one filter
        per collocated pair, as in the paper).

    Returns
    -------
    ConditionedSystem
    """
    omega_f = as_float_array(omega_f, "omega_f", ndim=1)
    k = omega_f.size
    Q = as_float_array(Q, "Q", shape=(k,))
    gain = as_float_array(gain, "gain", shape=(k,))
    if np.any(omega_f <= 0) or np.any(Q <= 0):
        raise InputError("omega_f and Q must be positive")
    r, m, n = model.n_sensors, model.n_actuators, model.n_dof
    sensors = _routing(sensors, "sensors", k, r)
    actuators = _routing(actuators, "actuators", k, m)
    S = np.zeros((k, r))
    S[np.arange(k), sensors] = 1.0
    P = np.zeros((m, k))
    P[actuators, np.arange(k)] = 1.0
    A_star = np.diag(omega_f / Q)  # Eq. (32)
    B_star = np.diag(omega_f**2)
    G_h = np.diag(gain * omega_f / Q)  # Eq. (34)

    plant = model.state_space()  # Eqs. (50-51): lower rows [-M^-1 K, -M^-1 C], -M^-1 K_D
    A_s, B_s = plant.A, plant.B
    W = G_h @ S @ model.K_s  # filter input v_s' = K_s q''

    # q'' = -M^-1 K q - M^-1 C q' - M^-1 K_D (P v_d + u)
    acc = np.hstack([A_s[n:], B_s[n:] @ P, np.zeros((n, k))])
    A = np.vstack([
        np.hstack([np.zeros((n, n)), np.eye(n), np.zeros((n, 2 * k))]),
        acc,
        np.hstack([np.zeros((k, 2 * n + k)), np.eye(k)]),
        # Eq. (33): v_d'' = -B* v_d - A* v_d' + G^h S K_s q''
        W @ acc + np.hstack([np.zeros((k, 2 * n)), -B_star, -A_star]),
    ])
    B = np.vstack([np.zeros((n, m)), B_s[n:], np.zeros((k, m)), W @ B_s[n:]])
    C_y = np.hstack([np.zeros((r, n)), model.K_s, np.zeros((r, 2 * k))])
    C_d = np.hstack([np.zeros((m, 2 * n)), P, np.zeros((m, k))])
    dof_labels = model.dof_labels
    if dof_labels is None:  # StructuralModel fills in default labels on construction
        raise TypeError("model.dof_labels is None: not a StructuralModel as constructed")
    labels = (
        *dof_labels,
        *(f"d/dt {q}" for q in dof_labels),
        *(f"v_d{j + 1}" for j in range(k)),
        *(f"d/dt v_d{j + 1}" for j in range(k)),
    )
    return ConditionedSystem(A=A, B=B, C_y=C_y, C_d=C_d, state_labels=labels)


def _routing(value: Any, name: str, k: int, size: int) -> np.ndarray:
    if value is None:
        if k > size:
            raise InputError(
                f"{k} filters need {name} given explicitly: the model has only {size}"
            )
        return np.arange(k)
    idx = np.asarray(value)
    if idx.shape != (k,) or not np.issubdtype(idx.dtype, np.integer):
        raise ShapeError(f"{name} must be {k} integer indices, got {value!r}")
    if np.any(idx < 0) or np.any(idx >= size):
        raise InputError(f"{name} must be indices in 0..{size - 1}, got {idx.tolist()}")
    return idx
