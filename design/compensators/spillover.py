"""Spillover: a controller designed on a reduced model, closed around a full model with more modes.

The paper's model keeps five rotations (Guyan condensation, Eq. 40) and so five modes; the real
beam has many more, and "the effects of spillover still need to be investigated" (Discussion). A
gain (or compensator) designed on the reduced model reads the sensors and drives the actuators of
the *full* structure, whose residual modes it never saw: their closed-loop damping can drop, and a
mode can go unstable.

:func:`ident.fe.full_model.full_beam_model` builds the full finite element model of the same beam
description (``build_model(..., reduction="none")``) on a finer mesh (40 elements by default),
with modal damping: the design model's ratios for the first modes and ``residual_zeta`` for the
rest. :func:`spillover` maps the design model's sensors and actuators to the full model's by their
labels (both come from the same description: ``pair1``, ``pair2``, ...), closes the loop and sorts
every closed-loop mode into

- ``designed``: the full model's lowest ``n_designed`` modes (those the design model has),
- ``spillover``: the residual modes above them,
- ``compensator``: modes of a dynamic compensator's own states.

Modes are matched to the open-loop modes by their eigenvectors
(:func:`design.analysis.mode_matching.match_modes`). The full model is first brought to its
undamped modal coordinates ``q = Phi eta`` (:func:`modal_state_space`)
(``Phi^T M Phi = I``): with states ``(Omega eta, eta')`` the state matrix has entries of the order
of the frequencies only, which keeps the eigenvalues of an 80-DOF beam, whose highest FE mode is
near 1e8 rad/s, accurate (in ``(q, q')`` the matrix ``M^-1 K`` reaches 1e16 and the closed-loop
eigenvalues of lightly damped modes are lost in round-off).

Stability margins: the spectral abscissa, the least damping ratio, and the gain margins: the
interval ``(k_low, k_high)`` of loop-gain factors ``k`` (controller output times ``k``) around
``k = 1`` for which the closed loop stays stable, found by bisection on a logarithmic scale
(``k_low = 0`` when every ``0 < k < 1`` is stable, ``inf`` when no instability is found up to
``k_max``).

References
----------
M. J. Balas, "Active control of flexible systems", J. Optimization Theory and Applications 25(3),
1978 (control and observation spillover).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg

from design.analysis.mode_matching import ModeMatch
from design.compensators.compensator import ClosedLoop, Compensator, as_compensator, closed_loop
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.statespace import StateSpace

__all__ = [
    "ROLES",
    "ModalStateSpace",
    "SpilloverResult",
    "modal_state_space",
    "spillover",
    "spillover_table",
]

ROLES = ("designed", "spillover", "compensator")


@dataclass(frozen=True, eq=False)
class ModalStateSpace:
    """A structural model in its undamped modal coordinates (:func:`modal_state_space`).

    Attributes
    ----------
    system : StateSpace
        States ``xi = (Omega eta, eta')`` (labels ``"Omega eta1"``.., ``"eta1'"``..), the
        model's actuators and sensors as inputs and outputs.
    omega : (n,) ndarray
        Undamped natural frequencies, rad/s, ascending.
    phi : (n, n) ndarray
        Mass-normalized mode shapes (columns), ``q = phi eta``, ``phi^T M phi = I``.
    """

    system: StateSpace
    omega: np.ndarray
    phi: np.ndarray


def modal_state_space(model: StructuralModel) -> ModalStateSpace:
    """The model's state space in the undamped modal coordinates ``(Omega eta, eta')``.

    ``q = Phi eta`` with ``K Phi = M Phi Omega^2``, ``Phi^T M Phi = I``; the state
    ``xi = (Omega eta, eta')`` gives ``A = [[0, Omega], [-Omega, -Phi^T C Phi]]``,
    ``B = [[0], [-Phi^T K_D]]``, ``C = [0, K_s Phi]``: a similarity transform of Eqs. (50-52)
    (same eigenvalues, inputs and outputs).

    Parameters
    ----------
    model : StructuralModel
        With ``K`` positive definite (no rigid-body modes).

    Returns
    -------
    ModalStateSpace
        ``system`` with ``A (2n, 2n)``, ``B (2n, m)``, ``C (r, 2n)``; ``omega (n,)`` in rad/s,
        ascending; ``phi (n, n)``.
    """
    if not isinstance(model, StructuralModel):
        raise TypeError(f"model must be a StructuralModel, got {type(model).__name__}")
    w2, Phi = scipy.linalg.eigh(model.K, model.M)
    if w2[0] <= 0:
        raise InputError("the model has rigid-body modes (K is singular); add a support")
    omega = np.sqrt(w2)
    n = omega.size
    Cm = Phi.T @ model.C @ Phi
    A = np.block([[np.zeros((n, n)), np.diag(omega)], [-np.diag(omega), -0.5 * (Cm + Cm.T)]])
    B = np.vstack([np.zeros((n, model.n_actuators)), -Phi.T @ model.K_D])
    C = np.hstack([np.zeros((model.n_sensors, n)), model.K_s @ Phi])
    units = dict(model.units)
    system = StateSpace(
        A, B, C,
        state_labels=[f"Omega eta{k + 1}" for k in range(n)] + [f"eta{k + 1}'" for k in range(n)],
        input_labels=model.actuator_labels, output_labels=model.sensor_labels,
        input_units=units.get("u", ""), output_units=units.get("y", ""),
    )
    return ModalStateSpace(system=system, omega=omega, phi=Phi)


@dataclass(frozen=True, eq=False)
class SpilloverResult:
    """A controller from the design model closed around the full model.

    Attributes
    ----------
    omega_open, zeta_open : (k,) ndarray
        Open-loop frequency (rad/s) and damping ratio of every mode of the closed loop's opened
        form: the full model's modes, then the compensator's.
    omega, zeta : (k,) ndarray
        Closed-loop frequency and damping ratio of each of those modes (least damped matched
        eigenvalue).
    role : tuple of str
        ``"designed"``, ``"spillover"`` or ``"compensator"`` per mode.
    n_designed : int
        Modes of the full model counted as designed for.
    stable : bool
        Whether the full closed loop is stable.
    spectral_abscissa : float
        Largest real part of the closed-loop eigenvalues, 1/s.
    min_zeta_designed, min_zeta_spillover : float
        Least closed-loop damping ratio among designed and spillover modes.
    unstable_modes : tuple of int
        Mode numbers (from 1, in the order of the attributes) with ``zeta < 0``.
    design_stable : bool
        Whether the loop closed around the design model itself is stable.
    gain_margin : (float, float)
        ``(k_low, k_high)``: loop-gain factors between which the full loop is stable (NaN when
        it is unstable at ``k = 1``).
    loop : ClosedLoop
        The full closed loop.
    sensor_map, actuator_map : tuple of int
        Full-model sensor (actuator) index of each design-model sensor (actuator).
    """

    omega_open: np.ndarray
    zeta_open: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    role: tuple[str, ...]
    n_designed: int
    stable: bool
    spectral_abscissa: float
    min_zeta_designed: float
    min_zeta_spillover: float
    unstable_modes: tuple[int, ...]
    design_stable: bool
    gain_margin: tuple[float, float]
    loop: ClosedLoop
    sensor_map: tuple[int, ...]
    actuator_map: tuple[int, ...]


def _label_map(design: Sequence[str], full: Sequence[str], kind: str) -> tuple[int, ...]:
    missing = [s for s in design if s not in full]
    if missing:
        raise InputError(
            f"the full model has no {kind} {missing} of the design model (it has {list(full)})"
        )
    return tuple(list(full).index(s) for s in design)


def _stable(plant: StateSpace, comp: Compensator, k: float) -> bool:
    return closed_loop(plant, comp.scaled(k)).is_stable()


def _boundary(plant: StateSpace, comp: Compensator, stable_k: float, unstable_k: float,
              rtol: float) -> float:
    """Bisection (geometric) between a stable and an unstable loop-gain factor."""
    a, b = stable_k, unstable_k
    while abs(math.log(b / a)) > rtol:
        mid = math.sqrt(a * b)
        if _stable(plant, comp, mid):
            a = mid
        else:
            b = mid
    return b


def _gain_margin(plant: StateSpace, comp: Compensator, *, k_max: float, rtol: float
                 ) -> tuple[float, float]:
    if not _stable(plant, comp, 1.0):
        return (math.nan, math.nan)
    high = math.inf
    k = 2.0
    while k <= k_max:
        if not _stable(plant, comp, k):
            high = _boundary(plant, comp, k / 2, k, rtol)
            break
        k *= 2
    low = 0.0
    k = 0.5
    while k >= 1 / k_max:
        if not _stable(plant, comp, k):
            low = _boundary(plant, comp, 2 * k, k, rtol)
            break
        k /= 2
    return (low, high)


def spillover(
    design_model: StructuralModel,
    full_model: StructuralModel,
    controller: Any,
    *,
    n_designed: int | None = None,
    margins: bool = True,
    k_max: float = 1e3,
    rtol: float = 1e-3,
) -> SpilloverResult:
    """Close a controller designed on ``design_model`` around ``full_model``.

    Parameters
    ----------
    design_model : StructuralModel
        The (reduced) model the controller was designed on.
    full_model : StructuralModel
        The full model (e.g. :func:`full_beam_model`); its sensor and actuator labels include
        the design model's.
    controller : (m, r) array_like, Compensator, LQGDesign or DiscreteLQGDesign
        Static gain ``G`` of ``u = -G y`` or a compensator, on the design model's sensors and
        actuators (in their order).
    n_designed : int, optional, keyword-only
        Full-model modes counted as designed for (default: the design model's number of modes,
        ``design_model.n_dof``).
    margins : bool, keyword-only
        Compute the gain margins (a few dozen eigenvalue problems).
    k_max : float, keyword-only
        Largest factor (and ``1 / k_max`` the smallest) the gain margin search tries.
    rtol : float, keyword-only
        Relative accuracy of the gain margins.

    Returns
    -------
    SpilloverResult

    Raises
    ------
    ValueError
        A design-model sensor or actuator is missing from the full model, or bad shapes.
    """
    for name, model in (("design_model", design_model), ("full_model", full_model)):
        if not isinstance(model, StructuralModel):
            raise TypeError(f"{name} must be a StructuralModel, got {type(model).__name__}")
    design_plant = design_model.state_space()
    full_plant = modal_state_space(full_model).system
    # the state spaces carry the models' sensor and actuator labels
    s_map = _label_map(design_plant.output_labels, full_plant.output_labels, "sensors")
    a_map = _label_map(design_plant.input_labels, full_plant.input_labels, "actuators")
    comp = as_compensator(controller, design_model.n_actuators, design_model.n_sensors)
    design_stable = closed_loop(design_plant, comp).is_stable()
    full_comp = comp.select(a_map, s_map, full_model.n_actuators, full_model.n_sensors)
    loop = closed_loop(full_plant, full_comp)
    match = loop.match()
    n_plant_modes = full_model.n_dof
    if n_designed is None:
        n_designed = design_model.n_dof
    if isinstance(n_designed, bool) or not isinstance(n_designed, int) or not (
            0 <= n_designed <= n_plant_modes):
        raise InputError(f"n_designed must be an integer in [0, {n_plant_modes}], got "
                         f"{n_designed!r}")
    role = _roles(match, full_plant.A, full_comp, n_designed)
    role_arr = np.array(role)
    zeta = match.zeta

    def least(kind: str) -> float:
        sel = role_arr == kind
        return float(np.min(zeta[sel])) if sel.any() else math.nan

    gm = _gain_margin(full_plant, full_comp, k_max=k_max, rtol=rtol) if margins else (
        math.nan, math.nan)
    return SpilloverResult(
        omega_open=match.omega_ref, zeta_open=match.zeta_ref, omega=match.omega,
        zeta=zeta, role=tuple(role), n_designed=n_designed, stable=loop.is_stable(),
        spectral_abscissa=loop.spectral_abscissa(), min_zeta_designed=least("designed"),
        min_zeta_spillover=least("spillover"),
        unstable_modes=tuple(int(i) + 1 for i in np.flatnonzero(zeta < 0)),
        design_stable=design_stable, gain_margin=gm, loop=loop, sensor_map=s_map,
        actuator_map=a_map,
    )


def _roles(match: ModeMatch, A: np.ndarray, comp: Compensator, n_designed: int) -> list[str]:
    """Tell plant modes (designed: the lowest ``n_designed``; spillover: the rest) from modes
    of the compensator's own states, for the reference modes of a closed loop.

    Each reference mode's eigenvalue is rebuilt from its frequency and damping ratio and
    matched to the nearest eigenvalue of the plant ``A`` or of the compensator ``A_k``,
    compared as transition factors ``exp(lam dt)`` for a discrete loop (whose reported
    frequencies alias above ``pi / dt``). Plant modes are ranked by their continuous frequency.
    """
    w, z = match.omega_ref, match.zeta_ref
    rep = np.where(np.abs(z) < 1, -z * w + 1j * w * np.sqrt(np.maximum(0.0, 1 - z * z)),
                   -z * w)
    # all eigenvalues, both members of a pair: an aliased pair swaps the sign of Im(log z)
    lam_p = np.linalg.eigvals(A)
    reps = np.sort(np.abs(lam_p[lam_p.imag >= 0]))
    rank = np.array([int(np.argmin(np.abs(reps - abs(v)))) for v in lam_p])
    lam_k = np.linalg.eigvals(comp.A) if comp.n_states else np.zeros(0, dtype=complex)
    if comp.dt is not None:
        def as_z(x):
            return np.exp(x * comp.dt)

        plant_z, comp_z, rep_z = as_z(lam_p), lam_k, as_z(rep)
    else:
        plant_z, comp_z, rep_z = lam_p, lam_k, rep
    role = []
    for r in rep_z:
        dp = np.min(np.abs(plant_z - r)) if plant_z.size else np.inf
        dk = np.min(np.abs(comp_z - r)) if comp_z.size else np.inf
        if dp <= dk:
            i = int(np.argmin(np.abs(plant_z - r)))
            role.append("designed" if rank[i] < n_designed else "spillover")
        else:
            role.append("compensator")
    return role


def spillover_table(result: SpilloverResult, *, n_modes: int | None = None) -> pd.DataFrame:
    """One row per mode: open and closed loop, and whether it was designed for or is spillover.

    Parameters
    ----------
    result : SpilloverResult
    n_modes : int, optional, keyword-only
        Only the lowest ``n_modes`` modes (every mode by default).

    Returns
    -------
    pandas.DataFrame
        Index ``mode``; columns ``role``, ``omega open [rad/s]``, ``zeta open [-]``,
        ``omega closed [rad/s]``, ``zeta closed [-]``, ``stable``.
    """
    k = result.omega_open.size if n_modes is None else min(int(n_modes), result.omega_open.size)
    table = pd.DataFrame({
        "role": list(result.role[:k]),
        "omega open [rad/s]": result.omega_open[:k],
        "zeta open [-]": result.zeta_open[:k],
        "omega closed [rad/s]": result.omega[:k],
        "zeta closed [-]": result.zeta[:k],
        "stable": result.zeta[:k] > 0,
    }, index=pd.RangeIndex(1, k + 1, name="mode"))
    return table

