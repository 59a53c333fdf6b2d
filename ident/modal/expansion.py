"""Mode shapes between measured DOFs and model DOFs: mode pairing (MAC) and expansion.

A test measures mode shapes at a few DOFs (translations at the measurement points); the
equation-error identification (:mod:`ident.update`) needs them at every model coordinate. Either
the model is reduced to the measured coordinates (:mod:`ident.fe.reduction`) or the measured shapes
are expanded to all DOFs here:

- **SEREP expansion** (O'Callahan, Avitabile and Riemer 1989): the measured shape is fitted, in
  the least-squares sense, by a combination of a-priori modes ``Phi`` at the measured DOFs,
  ``phi = Phi Phi_m^+ phi_m`` (Friswell and Mottershead 1995, sec. 4.4). It needs no more
  a-priori modes than measured DOFs and smooths the measured part (unless it is kept).
- **Through the recovery matrix** (:func:`coordinates_from_outputs`): when the model's
  coordinates are not measured at all (the rotations of a Guyan-reduced beam) but the measured
  quantities are linear in them (translations ``z = T q``, piezo sensors ``y = K_s q'``), the
  coordinates of each shape are the least-squares solution of those relations.
- **Dynamic expansion** (Kidder 1973): the unmeasured part solves the unmeasured rows of the
  eigen-equation at the measured eigenvalue, ``D_ss phi_s = -D_sm phi_m`` with
  ``D(lam) = lam^2 M + lam C + K``; at ``lam = 0`` this is Guyan's static expansion.

:func:`pair_modes` pairs shapes by the Modal Assurance Criterion (Allemang and Brown 1982),
:func:`ident.modal.mac`, ``|a^H b|^2 / ((a^H a)(b^H b))``, between 0 and 1 and independent of the
complex scaling of either shape.

References
----------
R. J. Allemang, D. L. Brown, "A correlation coefficient for modal vector analysis", Proc. 1st
IMAC, 1982, pp. 110-116.
R. L. Kidder, "Reduction of structural frequency equations", AIAA J. 11(6), 1973, p. 892.
J. O'Callahan, P. Avitabile, R. Riemer, "System equivalent reduction expansion process (SEREP)",
Proc. 7th IMAC, 1989, pp. 29-37.
M. I. Friswell, J. E. Mottershead, "Finite Element Model Updating in Structural Dynamics",
Kluwer, 1995, ch. 4.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from ident.foundation.errors import InputError
from ident.foundation.validation import ShapeError, as_float_array, check_symmetric
from ident.modal.extraction import mac

__all__ = [
    "ModePairing",
    "coordinates_from_outputs",
    "expand_dynamic",
    "expand_serep",
    "pair_modes",
]

# Phi_m's smallest singular value below this fraction of its largest: the a-priori modes are
# not distinguishable at the measured DOFs (SEREP would amplify rounding by more than 1e10).
_SEREP_RANK_RTOL = 1e-10


def _shapes(value: Any, name: str, n: int | None = None) -> np.ndarray:
    """A (n, k) complex array of mode shapes (a 1-d array is one shape)."""
    arr = as_float_array(value, name, allow_complex=True)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ShapeError(f"{name} must be 1-d or 2-d (DOF x mode), got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ShapeError(f"{name} must have {n} rows (DOFs), got shape {arr.shape}")
    return arr.astype(complex)


@dataclass(frozen=True, eq=False)
class ModePairing:
    """Each shape paired with its best-matching reference shape by MAC (:func:`pair_modes`).

    Attributes
    ----------
    index : (k,) ndarray of int
        For each shape, the index of the reference shape with the largest MAC.
    mac : (k,) ndarray
        That largest MAC, [-].
    mac_matrix : (k, k_ref) ndarray
        All MAC values.
    """

    index: np.ndarray
    mac: np.ndarray
    mac_matrix: np.ndarray


def pair_modes(phi: Any, phi_ref: Any) -> ModePairing:
    """Pair every shape with the reference shape of largest MAC (not necessarily one-to-one).

    Parameters
    ----------
    phi : (n, k) array_like
        Shapes to pair (e.g. measured).
    phi_ref : (n, k_ref) array_like
        Reference shapes (e.g. a-priori modes) at the same DOFs.

    Returns
    -------
    ModePairing
    """
    a = _shapes(phi, "phi")
    m = mac(a, _shapes(phi_ref, "phi_ref", a.shape[0]))
    index = np.argmax(m, axis=1)
    return ModePairing(index=index, mac=m[np.arange(m.shape[0]), index], mac_matrix=m)


def _dof_indices(measured: Any, n: int) -> np.ndarray:
    idx = np.asarray(measured)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ShapeError(f"measured must be a non-empty 1-d sequence of DOF indices, got {idx!r}")
    if np.any(idx < 0) or np.any(idx >= n) or np.unique(idx).size != idx.size:
        raise InputError(f"measured must be distinct DOF indices in 0..{n - 1}, got {idx.tolist()}")
    return idx.astype(np.intp)


def expand_serep(
    phi_m: Any,
    Phi: Any,
    measured: Sequence[int] | np.ndarray,
    *,
    keep_measured: bool = False,
) -> np.ndarray:
    """SEREP expansion of measured shapes onto all DOFs with a-priori modes.

    Parameters
    ----------
    phi_m : (m, k) array_like, complex
        Measured shapes at the ``m`` measured DOFs, in the order of ``measured``.
    Phi : (n, p) array_like
        A-priori modes at all ``n`` DOFs (``p <= m``), e.g. ``normal_modes(M0, K0).phi[:, :p]``.
    measured : sequence of int
        Indices of the measured DOFs in the model.
    keep_measured : bool, keyword-only
        Put the measured values back at the measured DOFs (a mixed shape) instead of their SEREP
        fit. Default False: the expanded shape is an exact combination of a-priori modes.

    Returns
    -------
    (n, k) complex ndarray
        ``Phi Phi_m^+ phi_m`` (least-squares fit of the measured shape by the a-priori modes).

    Raises
    ------
    ValueError
        More a-priori modes than measured DOFs, or modes indistinguishable at the measured DOFs.
    """
    Phi = as_float_array(Phi, "Phi", ndim=2, allow_complex=True)
    n, p = Phi.shape
    idx = _dof_indices(measured, n)
    phi_m = _shapes(phi_m, "phi_m", idx.size)
    if p > idx.size:
        raise InputError(
            f"SEREP needs at most as many a-priori modes as measured DOFs: {p} modes, "
            f"{idx.size} measured DOFs"
        )
    Phi_m = Phi[idx]
    s = np.linalg.svd(Phi_m, compute_uv=False)
    if s[-1] <= _SEREP_RANK_RTOL * s[0]:
        raise InputError(
            "the a-priori modes are not independent at the measured DOFs (Phi_m is rank "
            "deficient); measure other DOFs or use fewer modes"
        )
    coef = np.linalg.lstsq(Phi_m, phi_m, rcond=None)[0]  # Phi_m^+ phi_m
    out = Phi @ coef
    if keep_measured:
        out[idx] = phi_m
    return out


def expand_dynamic(
    phi_m: Any,
    lam: Any,
    M: Any,
    C: Any,
    K: Any,
    measured: Sequence[int] | np.ndarray,
) -> np.ndarray:
    """Dynamic (Kidder) expansion of measured complex shapes at their eigenvalues.

    Parameters
    ----------
    phi_m : (m, k) array_like, complex
        Measured shapes at the measured DOFs, in the order of ``measured``.
    lam : (k,) array_like, complex
        Measured eigenvalues, rad/s.
    M, C, K : (n, n) array_like
        Model mass, damping and stiffness (symmetric).
    measured : sequence of int
        Indices of the measured DOFs in the model.

    Returns
    -------
    (n, k) complex ndarray
        The measured values at the measured DOFs and
        ``phi_s = -D_ss(lam)^-1 D_sm(lam) phi_m`` at the others,
        ``D(lam) = lam^2 M + lam C + K`` (Kidder 1973).

    Raises
    ------
    ValueError
        ``D_ss(lam)`` is singular (``lam`` is an eigenvalue of the unmeasured part held fixed).
    """
    M = check_symmetric(as_float_array(M, "M", ndim=2), "M")
    n = M.shape[0]
    C = check_symmetric(as_float_array(C, "C", shape=(n, n)), "C")
    K = check_symmetric(as_float_array(K, "K", shape=(n, n)), "K")
    idx = _dof_indices(measured, n)
    phi_m = _shapes(phi_m, "phi_m", idx.size)
    lam = as_float_array(lam, "lam", shape=(phi_m.shape[1],), allow_complex=True).astype(complex)
    other = np.setdiff1d(np.arange(n), idx)
    out = np.zeros((n, lam.size), dtype=complex)
    out[idx] = phi_m
    for i, s in enumerate(lam):
        D = s**2 * M + s * C + K
        D_ss = D[np.ix_(other, other)]
        D_sm = D[np.ix_(other, idx)]
        with warnings.catch_warnings():
            # an exactly zero pivot warns; it is tested (with the near-zero ones) just below
            warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
            lu = scipy.linalg.lu_factor(D_ss, check_finite=False)
        # a pivot at the rounding level of the block: the unmeasured part resonates at lam
        if np.min(np.abs(np.diag(lu[0]))) <= 1e-14 * np.max(np.abs(D_ss)):
            raise InputError(
                f"D_ss(lam[{i}]) is singular: lam[{i}] = {s:.6g} is an eigenvalue of the model "
                "with the measured DOFs held; dynamic expansion is undefined there"
            )
        out[other, i] = -scipy.linalg.lu_solve(lu, D_sm @ phi_m[:, i], check_finite=False)
    return out


def coordinates_from_outputs(
    model: Any,
    phi_m: Any,
    dof_labels: Sequence[str],
    *,
    rcond: float = 1e-10,
) -> np.ndarray:
    """Mode shapes in the model's coordinates from shapes measured at recovery DOFs or sensors.

    A measured shape component at the recovery DOF ``z_i`` is ``T_i q`` (displacement, velocity
    and acceleration shapes differ only by the factor ``lam`` or ``lam^2``, common to the whole
    shape); at the piezo sensor ``s_j`` it is ``(K_s)_j q`` (the sensor reads ``K_s q'``, the same
    common factor ``lam``). So, up to one complex factor per mode,
    ``phi_m = W q`` with ``W`` the stacked rows of ``T`` and ``K_s``, and ``q = W^+ phi_m``, each
    equation divided by the norm of its row of ``W`` (so that sensors in V and translations in m
    weigh alike).

    Parameters
    ----------
    model : StructuralModel
        Gives the recovery matrix ``T`` (rows ``recovery_labels``) and ``K_s`` (``sensor_labels``).
    phi_m : (l, k) array_like, complex
        Measured shapes, one row per entry of ``dof_labels``.
    dof_labels : sequence of str, length l
        Recovery or sensor label of each measured row. Mixing translations (m) and sensors (V)
        is allowed only when the shapes were scaled consistently (one FRF set); rows are used as
        given.
    rcond : float, keyword-only
        Relative singular-value cut-off of ``W``.

    Returns
    -------
    (n, k) complex ndarray
        The shapes in the model coordinates, each scaled to unit largest component.

    Raises
    ------
    ValueError
        A label that is neither a recovery DOF nor a sensor, or measured DOFs that do not
        determine the ``n`` coordinates (``W`` of rank below ``n``).
    """
    labels = [str(v) for v in dof_labels]
    phi_m = _shapes(phi_m, "phi_m", len(labels))
    rows = []
    for label in labels:
        if label in model.recovery_labels:
            rows.append(model.recovery[model.recovery_labels.index(label)])
        elif label in model.sensor_labels:
            rows.append(model.K_s[model.sensor_labels.index(label)])
        else:
            raise InputError(
                f"measured DOF {label!r} is neither a recovery DOF {model.recovery_labels} nor "
                f"a sensor {model.sensor_labels} of the model"
            )
    W = np.asarray(rows, dtype=float)
    scale = np.linalg.norm(W, axis=1)
    fixed = [labels[i] for i in np.flatnonzero(scale == 0)]
    if fixed:
        raise InputError(
            f"measured DOFs {fixed} do not move in the model (their recovery rows are zero: "
            "a support there?); the beam description does not match the test"
        )
    s = np.linalg.svd(W, compute_uv=False)
    rank = int(np.sum(s > rcond * s[0])) if s.size else 0
    if rank < model.n_dof:
        raise InputError(
            f"the measured DOFs ({', '.join(labels)}) determine only {rank} of the model's "
            f"{model.n_dof} coordinates; measure more DOFs"
        )
    # each equation scaled by its row norm: channels in V and in m/s weigh alike
    q = np.linalg.lstsq(W / scale[:, None], phi_m / scale[:, None], rcond=rcond)[0]
    return q / q[np.argmax(np.abs(q), axis=0), np.arange(q.shape[1])]
