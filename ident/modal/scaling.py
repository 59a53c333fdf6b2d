"""Modal scaling from measured residues: the input matrix of an identified model.

Eigenvalues and mode shapes do not fix the scale of a mode: every mode of ``(M, C, K)`` can be
multiplied by its own factor ``s_r`` without changing them, and with it the modal mass and the
response to the actuators (``B = -M^-1 K_D``). A design on the model needs that response, and
the FRFs from the actuators measure it: the residue of mode ``r`` at the measured outputs and
references is ``R_r = phi_r L_r^T`` (:class:`ident.recording.datasets.ModalResult`). This module
rescales each mode of an identified model so that its residues match the measured ones:

.. math::

    M' = \\Phi^{-T} S \\Phi^{-1}, \\quad K' = \\Phi^{-T} S \\Omega^2 \\Phi^{-1}, \\quad
    C' = \\Phi^{-T} S^{1/2} (\\Phi^T C \\Phi) S^{1/2} \\Phi^{-1},

with ``Phi`` the mass-normalized undamped modes of ``(K, M)`` and ``S = diag(s_r)``. For
classical damping (``Phi^T C Phi`` diagonal) the eigenvalues and shapes are kept exactly; for
light non-classical damping, to first order in the off-diagonal terms. The residues of the model
scale as ``1 / s_r``, so

.. math::

    s_r = \\frac{\\lVert R_r^{model} \\rVert^2}{\\operatorname{Re}\\langle R_r^{model},
          R_r^{measured} \\rangle}

(least squares over the outputs and references). ``M'`` and ``K'`` stay symmetric positive
definite for ``s_r > 0``; a mode whose measured residue has the opposite phase (``s_r <= 0``) is
an error.

The modal scale is not all the residues say: they measure each mode's shape at every output
(accelerometers and piezo sensors) and its participation at every actuator. An identified model
whose coordinates come from a coarse or wrong a-priori description (a clamp that is not rigid,
a tip mass it leaves out) keeps the description's recovery matrix, ``K_s`` and ``K_D``, which
then read the identified modes wrongly: on the shipped lab example the a-priori ``K_s`` and
``K_D`` put the collocated loop's residues of modes 1-5 at 0.3 to 8 times the measured ones.
:func:`fit_to_residues` replaces, mode by mode, the output and input components of the measured
modes by the measured ones, leaving every other mode's as it was (see its notes).

References
----------
D. J. Ewins, *Modal Testing: Theory, Practice and Application*, 2nd ed., Research Studies Press,
2000, sec. 4.3 (modal constants and modal mass).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.linalg

from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.recording.datasets import ModalResult

__all__ = ["ModalScaling", "ResidueFit", "collocated_ratio", "fit_to_residues",
           "scale_to_residues"]


@dataclass(frozen=True, eq=False)
class ModalScaling:
    """Result of :func:`scale_to_residues`.

    Attributes
    ----------
    model : StructuralModel
        The rescaled model.
    factors : (n,) ndarray
        ``s_r`` of every undamped mode of the model, in increasing frequency (1 where no measured
        mode was paired).
    table : pandas.DataFrame
        One row per measured mode: its frequency, the paired model mode, ``s_r`` and the
        relative misfit of the residues before and after.
    """

    model: StructuralModel
    factors: np.ndarray
    table: pd.DataFrame


def _output_rows(model: StructuralModel, labels: Sequence[str]) -> np.ndarray:
    """Output matrix (l, 2n) of velocity outputs at recovery DOFs and sensors, by label."""
    n = model.n_dof
    T, recovery_labels, sensor_labels = model.recovery, model.recovery_labels, model.sensor_labels
    if T is None or recovery_labels is None or sensor_labels is None:
        # StructuralModel fills in the identity recovery and default labels on construction
        raise TypeError("model has no recovery matrix or labels: not a StructuralModel as "
                        "constructed")
    rows = []
    for label in labels:
        if label in recovery_labels:
            t = T[recovery_labels.index(label)]
        elif label in sensor_labels:
            t = model.K_s[sensor_labels.index(label)]
        else:
            raise InputError(f"measured DOF {label!r} is not a recovery DOF or sensor of the model")
        rows.append(np.concatenate([np.zeros(n), t]))
    return np.asarray(rows)


def _input_columns(model: StructuralModel, labels: Sequence[str], B: np.ndarray) -> np.ndarray:
    """Input columns (2n, m) of the references: an actuator's column of ``B``, or a force at a
    recovery DOF ``t``: ``M q'' + C q' + K q = t^T f``, the column ``[0; M^-1 t^T]``."""
    actuators, recovery_labels = model.actuator_labels, model.recovery_labels
    if actuators is None or recovery_labels is None or model.recovery is None:
        # StructuralModel fills in default labels on construction
        raise TypeError("model.actuator_labels is None: not a StructuralModel as constructed")
    n = model.n_dof
    cols = []
    for label in labels:
        if label in actuators:
            cols.append(B[:, actuators.index(label)])
        elif label in recovery_labels:
            t = model.recovery[recovery_labels.index(label)]
            cols.append(np.concatenate([np.zeros(n), np.linalg.solve(model.M, t)]))
        else:
            raise InputError(
                f"reference {label!r} is neither an actuator of the model {actuators} nor a "
                "recovery DOF (a force's location): its residues cannot scale the model"
            )
    return np.asarray(cols).T


def scale_to_residues(model: StructuralModel, modes: ModalResult) -> ModalScaling:
    """Rescale each mode of ``model`` so its residues match the measured ones.

    Parameters
    ----------
    model : StructuralModel
        An identified model (its eigenvalues close to the measured ones).
    modes : ModalResult
        Measured modes with participation factors ``L`` (references: the model's actuators, in
        V, or forces in N at its recovery DOFs, labelled by the DOF; responses: velocities in
        m/s at its recovery DOFs, or its sensors in V -- SI rates, see
        :func:`ident.update.identification.identify`, which converts the recording's units).

    Raises
    ------
    ValueError
        No participation factors, DOFs or references the model does not know, or a residue of
        the opposite phase.
    """
    if modes.L is None:
        raise InputError("the measured modes carry no participation factors L (residues)")
    if modes.dof_labels is None or modes.input_labels is None:
        # ModalResult fills in default labels on construction
        raise TypeError("modes.dof_labels or input_labels is None: not a ModalResult as "
                        "constructed")
    plant = model.state_space()
    A, B = plant.A, plant.B
    C_out = _output_rows(model, modes.dof_labels)
    B_in = _input_columns(model, modes.input_labels, B)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)  # rows: left eigenvectors, W V = I
    w2, Phi = scipy.linalg.eigh(model.K, model.M)  # mass-normalized undamped modes
    omega = np.sqrt(np.abs(w2))
    s = np.ones(model.n_dof)
    rows: list[dict[str, float]] = []
    for r, lam_m in enumerate(modes.lam):
        k = int(np.argmin(np.abs(lam - lam_m)))
        R_model = np.outer(C_out @ V[:, k], W[k] @ B_in)  # residue of mode k at (outputs, refs)
        R_meas = np.outer(modes.phi[:, r], modes.L[r])
        proj = float(np.real(np.vdot(R_model, R_meas)))
        if not proj > 0:
            raise InputError(
                f"mode {r + 1} ({abs(lam_m) / (2 * np.pi):.4g} Hz): the measured residue has the "
                "opposite phase of the model's; check the channel polarity"
            )
        j = int(np.argmin(np.abs(omega - abs(lam[k]))))  # the undamped mode it belongs to
        if j + 1 in [row["model mode"] for row in rows]:
            raise InputError(
                f"measured modes {[row['f [Hz]'] for row in rows if row['model mode'] == j + 1]}"
                f" and {abs(lam_m) / (2 * np.pi):.4g} Hz pair with the same model mode {j + 1}"
            )
        s[j] = float(np.vdot(R_model, R_model).real) / proj
        before = float(np.linalg.norm(R_model - R_meas) / np.linalg.norm(R_meas))
        after = float(np.linalg.norm(R_model / s[j] - R_meas) / np.linalg.norm(R_meas))
        rows.append({"f [Hz]": abs(lam_m) / (2 * np.pi), "model mode": j + 1,
                     "s [-]": s[j], "residue misfit before [-]": before,
                     "residue misfit after [-]": after})
    Pinv = np.linalg.inv(Phi)  # Phi^-1 = Phi^T M
    root = np.sqrt(s)
    M = Pinv.T @ (s[:, None] * Pinv)
    K = Pinv.T @ ((s * omega**2)[:, None] * Pinv)
    Cm = Phi.T @ model.C @ Phi
    C = Pinv.T @ (root[:, None] * Cm * root[None, :]) @ Pinv
    provenance = model.provenance_dict()
    provenance["modal scaling"] = {"method": "residues of the actuator and force FRFs",
                                   "factors": s.tolist()}
    scaled = model.replace(M=0.5 * (M + M.T), C=0.5 * (C + C.T), K=0.5 * (K + K.T),
                           provenance=provenance)
    table = pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="mode"))
    return ModalScaling(model=scaled, factors=s, table=table)


@dataclass(frozen=True, eq=False)
class ResidueFit:
    """Result of :func:`fit_to_residues`.

    Attributes
    ----------
    model : StructuralModel
        The model with its output rows (``K_s``, recovery) and actuator columns (``K_D``) fitted.
    updated : tuple of str
        The sensors, recovery DOFs and actuators whose rows or columns were fitted.
    table : pandas.DataFrame
        One row per measured mode: its frequency, the paired model mode, the relative misfit of
        the model's residues to the measured ones before and after, the imaginary part the real
        (classical) modes leave out, and the anchor of the mode's scale.
    """

    model: StructuralModel
    updated: tuple[str, ...]
    table: pd.DataFrame


# largest imaginary part (relative, per response) of a residue divided by kappa that is still
# fitted as a real normal mode's: the shipped recordings' clean responses have at most 0.01, the
# piezo sensors at the paper beam's first mode (coherence 0.1-0.6) 0.7
_MAX_IMAGINARY = 0.1


def collocated_ratio(model: StructuralModel) -> float | None:
    """``c`` where the model's sensors and actuators are collocated pairs, ``K_s = -c K_D^T``.

    A piezo pair bonded at the same place reads the rate of the rotation difference its
    actuator drives: ``K_s = k_s e``, ``K_D = -k_d e^T`` with ``c = k_s / k_d`` (``R_f``, the
    sensor's resistor, in the paper's Eqs. 7 and 14). None where the model's ``K_s`` and
    ``K_D`` are not so related (to 1e-9), or there are no sensors.
    """
    K_s, K_D = np.asarray(model.K_s), np.asarray(model.K_D)
    if K_s.size == 0 or K_s.shape != K_D.T.shape:
        return None
    i, j = np.unravel_index(int(np.argmax(np.abs(K_D))), K_D.shape)
    if K_D[i, j] == 0:
        return None
    c = float(-K_s[j, i] / K_D[i, j])
    if not c > 0 or not np.allclose(K_s, -c * K_D.T, rtol=1e-9, atol=1e-12 * np.abs(K_s).max()):
        return None
    return c


def _residue_factor(lam: complex) -> complex:
    """``kappa`` of a classically damped mode: its residue at a velocity output and a force input
    is ``kappa (c phi)(phi^T b)`` for mass-normalized ``phi`` (``H = s / (s^2 + 2 zeta omega s +
    omega^2)`` has the residue ``lam / (lam - conj(lam))`` at ``lam``)."""
    return lam / (lam - np.conj(lam))


def fit_to_residues(model: StructuralModel, modes: ModalResult) -> ResidueFit:
    r"""Fit the output rows and actuator columns of ``model`` to the measured residues.

    For a classically damped model with mass-normalized modes ``phi_r`` (``Phi^T M Phi = I``)
    the residue of mode ``r`` between a velocity output row ``c`` (a recovery row, or a row of
    ``K_s``: ``y = K_s q'``) and an input (the generalized force ``-K_D u`` of an actuator, or
    ``t^T f`` of a force at the recovery DOF ``t``) is ``kappa_r (c phi_r)(b^T phi_r)`` with
    ``kappa_r = lam_r / (lam_r - conj(lam_r))``. The measured residues ``R_r = phi_r L_r^T``
    (outputs x references) give, after dividing by ``kappa_r`` and keeping the real part (the
    real normal mode; what is left out is reported), a rank-one matrix ``u_r v_r^T``: the mode's
    shape at every output and its participation at every reference. Each output row ``c`` and
    actuator column ``k`` is then changed in the direction of the measured modes only,

    .. math::

        c \leftarrow c + \sum_r (u_{r,c} - c \phi_r) \phi_r^T M, \qquad
        k \leftarrow k + \sum_r M \phi_r (-v_{r,k} - \phi_r^T k),

    which puts ``c phi_r = u_r`` and ``-phi_r^T k = v_r`` for each measured mode and keeps every
    other mode's components (``phi_s^T M phi_r = 0``): the model's residues then equal the
    measured ones, and its modes, ``M``, ``C`` and ``K`` are unchanged. A recovery row that the
    a-priori model had equal to a fitted one (another label of the same point) is fitted with it.

    Where no actuator was driven (an impact test) and the model's sensors and actuators are
    collocated pairs (:func:`collocated_ratio`: ``K_s = -c K_D^T``), the actuators' columns
    follow from the sensors' fitted rows, ``K_D = -K_s^T / c``: each sensor reads the rate of
    what its own actuator drives, and ``c = k_s / k_d`` is the sensor circuit's resistance.

    The split of ``u_r v_r^T`` into its factors is free by one scale per mode. A force measured
    at one of the outputs (a driving point) fixes it: the force enters through the same
    recovery row as the output reads, so ``u_r`` at that DOF equals ``v_r`` at the force. Without
    one, the scale is shared so that ``u_r`` and ``v_r`` differ from the model's own ones by the
    same factor (the modal scale of :func:`scale_to_residues`, which should be applied first).
    The scale changes no transfer function of the model, only what its coordinates mean.

    Parameters
    ----------
    model : StructuralModel
        An identified model, its modes paired with the measured ones (within 1 % in frequency),
        scaled by :func:`scale_to_residues`.
    modes : ModalResult
        Measured modes with participation factors ``L`` in SI rates (outputs as velocities in
        m/s or sensor volts, references actuator volts or forces in N labelled by their DOF;
        see :func:`scale_to_residues`).

    Returns
    -------
    ResidueFit

    Raises
    ------
    ValueError
        No participation factors, unknown DOFs or references, two measured modes on one model
        mode, or a measured mode more than 1 % from every model mode.

    References
    ----------
    D. J. Ewins, *Modal Testing: Theory, Practice and Application*, 2nd ed., Research Studies
    Press, 2000, secs. 4.3 and 6.3 (modal constants, the driving point and the modal model).
    """
    if modes.L is None:
        raise InputError("the measured modes carry no participation factors L (residues)")
    if modes.dof_labels is None or modes.input_labels is None:
        raise TypeError("modes.dof_labels or input_labels is None: not a ModalResult as "
                        "constructed")
    T, recovery_labels = model.recovery, model.recovery_labels
    sensor_labels, actuators = model.sensor_labels, model.actuator_labels
    if T is None or recovery_labels is None or sensor_labels is None or actuators is None:
        raise TypeError("model has no recovery matrix or labels: not a StructuralModel as "
                        "constructed")
    n = model.n_dof
    outputs, refs = list(modes.dof_labels), list(modes.input_labels)
    C_out = _output_rows(model, outputs)[:, n:]  # (l, n): velocity rows
    for label in refs:
        if label not in actuators and label not in recovery_labels:
            raise InputError(f"reference {label!r} is neither an actuator of the model "
                             f"{actuators} nor a recovery DOF (a force's location)")
    w2, Phi = scipy.linalg.eigh(model.K, model.M)
    omega = np.sqrt(np.abs(w2))
    K_s, K_D, R_new = model.K_s.copy(), model.K_D.copy(), T.copy()
    # every recovery row equal to a measured one in the a-priori model is the same point
    same = {o: [i for i in range(T.shape[0]) if np.array_equal(T[i], T[recovery_labels.index(o)])]
            for o in outputs if o in recovery_labels}
    driving = [(outputs.index(f), j) for j, f in enumerate(refs) if f in outputs
               and f not in actuators]
    rows: list[dict[str, float | int | str]] = []
    paired: list[int] = []
    fitted_rows: set[int] = set()
    for r, lam in enumerate(modes.lam):
        j = int(np.argmin(np.abs(omega - abs(lam))))
        f_hz = abs(lam) / (2 * np.pi)
        if abs(omega[j] / abs(lam) - 1) > 0.01:
            raise InputError(f"measured mode {r + 1} ({f_hz:.4g} Hz) is more than 1 % from every "
                             "mode of the model: fit the residues of an identified model")
        if j in paired:
            raise InputError(f"measured mode {r + 1} ({f_hz:.4g} Hz) pairs with model mode "
                             f"{j + 1}, as an earlier one does")
        paired.append(j)
        phi = Phi[:, j]
        kappa = _residue_factor(complex(lam))
        R_meas = np.outer(modes.phi[:, r], modes.L[r])
        P = R_meas / kappa
        # a response whose residue is not that of a real normal mode (a weak, noisy one: a
        # strain-rate sensor at the first mode) keeps the model's component of this mode
        row_norm = np.linalg.norm(P, axis=1)
        real = np.linalg.norm(P.imag, axis=1) <= _MAX_IMAGINARY * row_norm
        real &= row_norm > 0
        if not real.any():
            rows.append({"f [Hz]": f_hz, "model mode": j + 1, "responses fitted": 0,
                         "imaginary part [-]": float(np.linalg.norm(P.imag)
                                                     / np.linalg.norm(P)),
                         "scale": "not fitted"})
            continue
        complexity = float(np.linalg.norm(P[real].imag) / np.linalg.norm(P[real]))
        U, sv, Vh = np.linalg.svd(P[real].real)
        u_t = np.zeros(len(outputs))
        u_t[real] = U[:, 0] * np.sqrt(sv[0])
        v_t = Vh[0] * np.sqrt(sv[0])
        u_m = C_out @ phi
        v_m = np.array([-(phi @ K_D[:, actuators.index(f)]) if f in actuators
                        else T[recovery_labels.index(f)] @ phi for f in refs])
        before = float(np.linalg.norm(kappa * np.outer(u_m, v_m)[real] - R_meas[real])
                       / np.linalg.norm(R_meas[real]))
        alpha2 = np.nan
        drive = [(o, k) for o, k in driving if real[o]]
        if drive:
            alpha2 = float(sum(v_t[k] * u_t[o] for o, k in drive)
                           / sum(u_t[o] ** 2 for o, _ in drive))
        anchor = "driving point"
        if not alpha2 > 0:
            anchor = "model's scale"
            alpha2 = float(np.linalg.norm(v_t) * np.linalg.norm(u_m[real])
                           / (np.linalg.norm(u_t) * np.linalg.norm(v_m)))
        alpha = np.sqrt(alpha2)
        u, v = alpha * u_t, v_t / alpha
        if u[real] @ u_m[real] < 0:
            u, v = -u, -v
        Mphi = model.M @ phi
        for o, label in enumerate(outputs):
            if not real[o]:
                continue
            if label in sensor_labels:
                i = sensor_labels.index(label)
                K_s[i] += (u[o] - K_s[i] @ phi) * Mphi
            else:
                for i in same[label]:
                    R_new[i] += (u[o] - R_new[i] @ phi) * Mphi
        for k, label in enumerate(refs):
            if label in actuators:
                a = actuators.index(label)
                K_D[:, a] += Mphi * (-v[k] - phi @ K_D[:, a])
        fitted_rows.update(o for o in range(len(outputs)) if real[o])
        rows.append({"f [Hz]": f_hz, "model mode": j + 1, "responses fitted": int(real.sum()),
                     "residue misfit before [-]": before,
                     "residue misfit after [-]": float(
                         np.linalg.norm(kappa * np.outer(u, v)[real] - R_meas[real])
                         / np.linalg.norm(R_meas[real])),
                     "imaginary part [-]": complexity, "scale": anchor})
    kept = [outputs[o] for o in sorted(fitted_rows)]
    reciprocal = []
    ratio = collocated_ratio(model)
    if ratio is not None and not any(f in actuators for f in refs) \
            and any(o in sensor_labels for o in kept):
        # no actuator was driven, but each sensor reads the rate of what its own actuator
        # drives (a collocated pair): the sensors' fitted rows give the actuators' columns
        K_D = -K_s.T / ratio
        reciprocal = list(actuators)
    updated = tuple(dict.fromkeys(
        [o for o in kept if o in sensor_labels]
        + [recovery_labels[i] for o in kept if o in same for i in same[o]]
        + ([f for f in refs if f in actuators] if kept else []) + reciprocal))
    provenance = model.provenance_dict()
    provenance["residue fit"] = {"updated": list(updated),
                                 "scale": sorted({str(row["scale"]) for row in rows})}
    if reciprocal:
        provenance["residue fit"]["actuators"] = (
            f"K_D = -K_s^T / {ratio:.6g} (collocated pairs: the description's K_s = -c K_D^T), "
            "from the sensors' fitted rows")
    fitted = model.replace(K_s=K_s, K_D=K_D, recovery=R_new, provenance=provenance)
    table = pd.DataFrame(rows, index=pd.RangeIndex(1, len(rows) + 1, name="mode"))
    return ResidueFit(model=fitted, updated=updated, table=table)
