"""Modal calibration: give a model prescribed natural frequencies and damping ratios.

Used to make an "as-built" truth model (for virtual tests and identification benchmarks) from a
beam model: the mass matrix and the undamped mode shapes are kept, the stiffness and damping are
rebuilt from them,

.. math::

    K' = M \\Phi \\operatorname{diag}(\\omega_i^2) \\Phi^T M, \\qquad
    C' = M \\Phi \\operatorname{diag}(2 \\zeta_i \\omega_i) \\Phi^T M,

with ``Phi`` mass-normalized (``Phi^T M Phi = I``). Then ``Phi^T K' Phi = diag(omega^2)`` and
``Phi^T C' Phi = diag(2 zeta omega)``: classical (proportional) damping whose complex eigenvalues
``lam = -zeta omega +- i omega sqrt(1 - zeta^2)`` have ``|lam| = omega`` exactly -- the
frequencies of the paper's Tables 6 and 7 are such ``|lam|``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.validation import as_float_array

__all__ = ["calibrate_modes"]


def calibrate_modes(
    model: StructuralModel,
    omega: np.ndarray,
    zeta: np.ndarray,
    *,
    zeta_rest: float = 0.0,
    note: str = "",
) -> StructuralModel:
    """A copy of ``model`` whose lowest modes have the frequencies ``omega`` and damping ``zeta``.

    Parameters
    ----------
    model : StructuralModel
        Its ``M`` and the undamped mode shapes of ``(M, K)`` are kept.
    omega : (k,) array_like
        Target natural frequencies of the ``k`` lowest modes, rad/s, increasing, positive.
    zeta : (k,) array_like
        Target damping ratios, in [0, 1).
    zeta_rest : float, keyword-only
        Damping ratio of the modes above the ``k`` calibrated ones (their frequencies are kept).
    note : str, keyword-only
        Recorded in the provenance under ``calibration``.

    Returns
    -------
    StructuralModel
        Same ``M``, ``K_s``, ``K_D``, recovery and labels; new ``K`` and ``C``.

    Raises
    ------
    ValueError
        ``omega``/``zeta`` of the wrong size or out of range, or calibrated frequencies that would
        not stay below the kept ones of the higher modes.
    """
    omega = as_float_array(omega, "omega", ndim=1)
    zeta = as_float_array(zeta, "zeta", shape=(omega.size,))
    n = model.n_dof
    k = omega.size
    if not 1 <= k <= n:
        raise InputError(f"omega must have between 1 and {n} entries, got {k}")
    if np.any(omega <= 0) or np.any(np.diff(omega) <= 0):
        raise InputError("omega must be positive and increasing")
    if np.any(zeta < 0) or np.any(zeta >= 1):
        raise InputError("zeta must be in [0, 1)")
    if not 0 <= zeta_rest < 1:
        raise InputError(f"zeta_rest must be in [0, 1), got {zeta_rest!r}")
    w2, Phi = scipy.linalg.eigh(model.K, model.M)  # Phi^T M Phi = I
    if np.any(w2 <= 0):
        raise InputError("the model must have a positive definite stiffness (no rigid-body modes)")
    w_all = np.sqrt(w2)
    if k < n and omega[-1] >= w_all[k]:
        raise InputError(
            f"omega[-1] = {omega[-1]:.6g} rad/s must stay below the first kept mode, "
            f"{w_all[k]:.6g} rad/s"
        )
    w_new = np.concatenate([omega, w_all[k:]])
    z_new = np.concatenate([zeta, np.full(n - k, zeta_rest)])
    MP = model.M @ Phi
    K = (MP * w_new**2) @ MP.T
    C = (MP * (2.0 * z_new * w_new)) @ MP.T
    provenance = model.provenance_dict()
    provenance["calibration"] = {
        "method": "modal: K = M Phi diag(omega^2) Phi^T M, C = M Phi diag(2 zeta omega) Phi^T M",
        "omega [rad/s]": omega.tolist(),
        "zeta [-]": zeta.tolist(),
        "zeta_rest": zeta_rest,
        "note": note,
    }
    return model.replace(K=0.5 * (K + K.T), C=0.5 * (C + C.T), provenance=provenance)
