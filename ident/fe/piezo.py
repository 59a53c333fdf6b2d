"""Piezoceramic sensors and actuators on a beam: constants, location matrices, electronic damping.

The paper's constitutive law (Eq. 1) is the IEEE "h-form" of a thin piezoceramic layer polarized
through its thickness (direction 3) and strained along the beam (direction 1):

.. math::

    \\sigma_{11} = C_{11} \\epsilon_{11} - H D_3, \\qquad E_3 = -H \\epsilon_{11} + \\beta D_3,

so ``C11 = c_11^D``, ``H = h_31`` and ``beta = beta_33^S = 1/epsilon_33^S``. Table 1 gives the
"d-form" constants: ``Y = 1/s_11^E`` (modulus), ``d31``, ``epsilon_33^T`` (permittivity), ``g31``
and the density. For a layer in uniaxial stress the conversions are

.. math::

    e_{31} = d_{31}/s_{11}^E = d_{31} Y, \\qquad
    \\epsilon_{33}^S = \\epsilon_{33}^T - d_{31} e_{31}, \\qquad
    h_{31} = e_{31}/\\epsilon_{33}^S, \\qquad c_{11}^D = Y + e_{31}^2/\\epsilon_{33}^S,

hence ``beta^-1 H = epsilon_33^S h_31 = e_31 = d31 Y``: the sensor and actuator constants depend on
``d31`` and ``Y`` only, not on the permittivity.

Sign convention of the model (see :mod:`ident.fe.model`): ``M q'' + C q' + K q = -K_D u``,
``y = K_s q'``. For a transducer between rotations ``theta_a`` (left edge) and ``theta_b`` (right
edge) on surface ``s`` (+1 top, z = +h; -1 bottom, z = -h) with wiring polarity ``p`` (+1 or -1):

- sensor row of K_s: ``s p k_s (e_b - e_a)`` (Eqs. 6, 22, 43: the top fibre strain is ``-h w''``);
- actuator column of K_D: ``s p k_d (e_b - e_a)``: the actuator's bending moment is
  ``m^b = EI w'' + s p k_d v`` (the stress of Eq. 11 integrated over the layer at z = s h), whose
  virtual work gives ``K q = -s p k_d v (e_b - e_a)``.

The paper's collocated pair (sensor on top, actuator at the bottom, Eq. 15's
``m^b = EI w'' - k_d v_d``) thus gets ``K_s = k_s (e_b - e_a)`` and ``K_D = k_d (e_a - e_b)``:
Eqs. (43) and (46) with the minus sign of Eq. (51). The element load vector of Eq. (17), which puts
``+k_d v`` on ``theta_{i-1}``, has the opposite sign (it is the top-surface case, or reversed
wiring); we follow Eqs. (43, 46, 51), whose Table 2 matrices the design reproduces, and a
``polarity = -1`` in the description flips a channel.

References
----------
S. Hanagud, M. W. Obal, A. J. Calise, "Optimal Vibration Control by the Use of Piezoceramic
Sensors and Actuators", J. Guidance, Control, and Dynamics 15(5), 1992, Eqs. 1-28, 42-46.
IEEE Standard on Piezoelectricity, ANSI/IEEE Std 176-1987, Table 2 (relations between the forms).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ident.fe.description import PiezoMaterial
from ident.foundation.errors import InputError
from ident.foundation.validation import as_float_array

__all__ = [
    "EquivalentConstants",
    "actuator_constant",
    "actuator_location_matrix",
    "electronic_damping",
    "electronic_damping_element",
    "equivalent_constants",
    "sensor_constant",
    "sensor_location_matrix",
]


@dataclass(frozen=True)
class EquivalentConstants:
    """The paper's constants of Eq. (1) derived from the IEEE constants of Table 1.

    Attributes
    ----------
    e31 : float
        Piezoelectric stress constant ``d31 Y = beta^-1 H``, C/m^2.
    epsilon_S : float
        Permittivity at constant strain ``epsilon_33^S = epsilon_33^T - d31 e31``, F/m.
    beta : float
        Impermittivity at constant strain ``1/epsilon_33^S``, m/F (the paper's beta).
    H : float
        ``h31 = e31 / epsilon_33^S``, V/m (the paper's H).
    C11 : float
        Modulus at constant electric displacement ``c_11^D = Y + e31^2/epsilon_33^S``, Pa.
    k31 : float
        Coupling factor ``d31 / sqrt(epsilon_33^T / Y)``, dimensionless.
    g31_mismatch : float
        ``g31 epsilon_33^T / d31 - 1``: how far the redundant g31 is from ``d31/epsilon_33^T``
        (about 0.05 for Table 1; g31 enters no constant of the model).
    """

    e31: float
    epsilon_S: float
    beta: float
    H: float
    C11: float
    k31: float
    g31_mismatch: float


def equivalent_constants(material: PiezoMaterial) -> EquivalentConstants:
    """Convert IEEE d-form constants to the paper's (C11, H, beta) and e31.

    Parameters
    ----------
    material : PiezoMaterial
        Table 1 constants: modulus ``Y = 1/s_11^E`` (Pa), d31 (m/V), permittivity
        ``epsilon_33^T`` (F/m), g31 (V m/N).

    Returns
    -------
    EquivalentConstants

    Raises
    ------
    ValueError
        The constants give a non-positive ``epsilon_33^S`` (a coupling factor of 1 or more).

    Notes
    -----
    One-dimensional (uniaxial stress) conversions of IEEE Std 176: ``e31 = d31/s11^E``,
    ``epsilon^S = epsilon^T - d31 e31``, ``h31 = e31/epsilon^S``, ``c^D = c^E + e31 h31``. For
    Table 1: e31 = 11.28 C/m^2, epsilon^S = 1.448e-8 F/m.
    """
    Y = material.modulus
    e31 = material.d31 * Y
    eps_S = material.permittivity - material.d31 * e31
    if eps_S <= 0:
        raise InputError(
            f"material {material.name!r}: d31^2 Y >= epsilon_33^T (coupling factor >= 1), "
            "the constants are inconsistent"
        )
    return EquivalentConstants(
        e31=e31,
        epsilon_S=eps_S,
        beta=1.0 / eps_S,
        H=e31 / eps_S,
        C11=Y + e31**2 / eps_S,
        k31=material.d31 / math.sqrt(material.permittivity / Y),
        g31_mismatch=material.g31 * material.permittivity / material.d31 - 1.0,
    )


def sensor_constant(
    material: PiezoMaterial, *, width: float, lever_arm: float, feedback_resistance: float
) -> float:
    """Sensor constant k_s of Eq. (7), V s/rad.

    Parameters
    ----------
    material : PiezoMaterial
    width : float, keyword-only
        Sensor width b^s, m.
    lever_arm : float, keyword-only
        Distance h from the beam's neutral axis to the bonded surface, m (half the thickness of
        a homogeneous beam).
    feedback_resistance : float, keyword-only
        R_f of the current amplifier (Fig. 2), ohm.

    Returns
    -------
    float
        ``k_s = b^s beta^-1 h H R_f = b^s h e31 R_f``.

    Notes
    -----
    Derivation (Eqs. 4-7): with the zero-input-impedance amplifier the sensor is short-circuited,
    ``E_3 = 0``, so Eq. (1) gives ``D_3 = beta^-1 H epsilon_11`` with the surface strain
    ``epsilon_11 = -h w''`` (Eq. 4, z = +h). The current is ``i_s = b^s int D_3' dx`` (Eq. 5) and
    the amplifier output ``v_0 = -R_f i_s = b^s beta^-1 h H R_f int w''' dx`` (Eq. 6)
    ``= k_s (theta_b' - theta_a')`` (Eqs. 21-22). With ``beta^-1 H = e31 = d31 Y`` (module notes),
    Table 1 and the paper's beam (b^s = 1.65 cm, h = 0.44/2 cm, R_f = 1 MOhm):
    k_s = 0.0165 * 0.0022 * 11.277 * 1e6 = 409.4 V s/rad, 0.5 % from Table 2's 407.4.
    Units: C/m^2 * m * m * ohm = C ohm = V s, per radian of rotation difference.
    """
    return width * lever_arm * equivalent_constants(material).e31 * feedback_resistance


def actuator_constant(material: PiezoMaterial, *, width: float, lever_arm: float) -> float:
    """Actuator constant k_d of Eq. (14), N m/V.

    Parameters
    ----------
    material : PiezoMaterial
    width : float, keyword-only
        Actuator width b^a, m.
    lever_arm : float, keyword-only
        Distance h from the neutral axis to the bonded surface, m.

    Returns
    -------
    float
        ``k_d = beta^-1 H b^a h = b^a h e31``: the bending moment per volt of one actuator,
        ``m^b = EI w'' - k_d v_d`` (Eq. 15, actuator at z = -h).

    Notes
    -----
    Derivation (Eqs. 8-15): for a thin layer (delta << h) the stress of Eq. (11) due to the
    voltage is ``-H (beta delta)^-1 v_d``; its moment about the neutral axis over the layer
    ``h < |z| < h + delta`` of width b^a is ``b^a h beta^-1 H v_d``. Units: C/m^2 * m * m = C =
    N m/V. For the paper's beam k_d = 4.094e-4 N m/V; k_s = k_d R_f for a collocated pair of equal
    width.
    """
    return width * lever_arm * equivalent_constants(material).e31


def _location_rows(spans: Sequence[Sequence[tuple[int, int, float]]], n_dof: int) -> np.ndarray:
    rows = np.zeros((len(spans), n_dof))
    for j, channel in enumerate(spans):
        for dof_a, dof_b, k in channel:
            for dof in (dof_a, dof_b):
                if not 0 <= dof < n_dof:
                    raise InputError(f"spans[{j}]: DOF {dof} is not in 0..{n_dof - 1}")
            # Eq. (43): -k at the left-edge rotation, +k at the right-edge rotation
            rows[j, dof_a] -= k
            rows[j, dof_b] += k
    return rows


def sensor_location_matrix(
    spans: Sequence[Sequence[tuple[int, int, float]]], n_dof: int
) -> np.ndarray:
    """Sensor location matrix K_s of Eqs. (42-43), ``y = K_s q'``.

    Parameters
    ----------
    spans : sequence (one per sensor) of sequences of (dof_a, dof_b, k)
        For each sensor, the rotation DOF indices at the left and right edge of each element it
        covers and the signed constant ``s p k_s`` on that element (one span per sensor when the
        patch is one element, as in the paper; several when the mesh is refined under it; the
        sum telescopes to the patch edges when k is the same).
    n_dof : int
        Number of DOFs of the model.

    Returns
    -------
    (r, n_dof) ndarray
        Row j is ``sum k (e_b - e_a)``, V s per unit of q'.
    """
    return _location_rows(spans, n_dof)


def actuator_location_matrix(
    spans: Sequence[Sequence[tuple[int, int, float]]], n_dof: int
) -> np.ndarray:
    """Actuator location matrix K_D of Eq. (46), generalized force ``-K_D u``.

    Parameters
    ----------
    spans : sequence (one per actuator) of sequences of (dof_a, dof_b, k)
        As for :func:`sensor_location_matrix`, with the signed constant ``s p k_d``.
    n_dof : int

    Returns
    -------
    (n_dof, m) ndarray
        Column j is ``sum k (e_b - e_a)``, N m/V; for the paper's bottom actuators
        (``k = -k_d``) this is Eq. (46)'s ``k_D (e_a - e_b)``.
    """
    return _location_rows(spans, n_dof).T


def electronic_damping_element(k_s: float, k_d: float, gain: float) -> np.ndarray:
    """Element electronic damping matrix C_ED^e of Eq. (25) for one active beam element.

    Parameters
    ----------
    k_s : float
        Sensor constant, V s/rad.
    k_d : float
        Actuator constant, N m/V.
    gain : float
        G* of Eq. (23): the gain of ``u = -G y`` (the paper's ``v_d = G v_s`` with G* = -G).

    Returns
    -------
    (4, 4) ndarray
        On the element DOFs ``(w_{i-1}, theta_{i-1}, w_i, theta_i)`` (Eq. 18),
        ``G* k_d k_s [[0,0,0,0],[0,1,0,-1],[0,0,0,0],[0,-1,0,1]]``, N m s/rad.

    Notes
    -----
    For the paper's pair (sensor top, actuator bottom) this equals ``-K_D G K_s`` of
    :func:`electronic_damping` restricted to the element: positive gains damp.
    """
    c = np.zeros((4, 4))
    c[np.ix_([1, 3], [1, 3])] = gain * k_d * k_s * np.array([[1.0, -1.0], [-1.0, 1.0]])
    return c


def electronic_damping(K_s: np.ndarray, K_D: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Rate-feedback ("electronic") damping matrix, Eqs. (27-28) and (44).

    Parameters
    ----------
    K_s : (r, n) array_like
        Sensor location matrix, ``y = K_s q'``.
    K_D : (n, m) array_like
        Actuator location matrix, force ``-K_D u``.
    G : (m, r) array_like
        Gains of ``u = -G y``.

    Returns
    -------
    (n, n) ndarray
        ``C_ED = -K_D G K_s``, so that the closed loop is ``M q'' + (C + C_ED) q' + K q = 0``
        (Eq. 47). Symmetric when the pairs are collocated and G is diagonal.
    """
    K_s = as_float_array(K_s, "K_s", ndim=2)
    K_D = as_float_array(K_D, "K_D", shape=(K_s.shape[1], None))
    G = as_float_array(G, "G", shape=(K_D.shape[1], K_s.shape[0]))
    return -K_D @ G @ K_s
