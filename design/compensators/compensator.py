"""Linear output-feedback controllers and the loops they close.

A :class:`Compensator` is a :class:`ident.foundation.statespace.StateSpace` from the sensor
voltages ``y`` (its inputs) to the actuator voltages ``u`` (its outputs)::

    x_k' = A x_k + B y,    u = C x_k + D y                 (continuous, dt is None)
    x_k[j+1] = A x_k[j] + B y[j],    u[j] = C x_k[j] + D y[j]   (discrete, u held over dt)

The paper's static output feedback ``u = -G y`` (Eq. 39c) is the compensator without states and
``D = -G`` (:meth:`Compensator.static`); an LQG design holds its observer-based compensator
(:mod:`design.compensators.lqg`).

:func:`closed_loop` closes ``x' = A x + B u``, ``y = C x`` with any of them::

    [[A + B D C, B C_k], [B_k C, A_k]]   in (x, x_k)

(for a discrete compensator with the zero-order-hold plant ``(Ad, Bd)`` at its ``dt``,
:func:`design.solvers.discretization.zoh`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from design.analysis.mode_matching import ModeMatch, match_modes
from design.solvers.discretization import zoh
from ident.foundation.statespace import StateSpace, accepts_system
from ident.foundation.validation import ShapeError, as_float_array

__all__ = ["ClosedLoop", "Compensator", "as_compensator", "closed_loop"]


@dataclass(frozen=True, eq=False, init=False)
class Compensator(StateSpace):
    """A linear output-feedback controller ``u = C x_k + D y`` (a :class:`StateSpace`).

    Continuous (``dt is None``): ``x_k' = A x_k + B y``. Discrete: ``x_k[j+1] = A x_k[j] + B y[j]``
    at the sample interval ``dt``, ``u`` held between samples (zero-order hold).

    Parameters and attributes are those of :class:`StateSpace`; the inputs are the plant's
    sensor outputs, the outputs the plant's actuator inputs:

    A : (nk, nk) ndarray
    B : (nk, r) ndarray
    C : (m, nk) ndarray
    D : (m, r) ndarray
        For a static gain ``u = -G y``: ``nk = 0`` and ``D = -G``.
    dt : float or None
        Sample interval, s.

    Notes
    -----
    Why a subclass and not a holder of a :class:`StateSpace`: a compensator *is* a linear
    system from sensor to actuator voltages, so it is validated, labelled and converted to
    python-control (``to_control``) like every other system, and passes wherever a system is
    accepted; the class adds only what is specific to feedback (:meth:`static`,
    :meth:`scaled`, :meth:`select`).
    """

    @classmethod
    def static(cls, G: Any) -> Compensator:
        """The static output feedback ``u = -G y`` (Eq. 39c) as a compensator.

        Parameters
        ----------
        G : (m, r) array_like
            Gain, V/V.
        """
        G = as_float_array(G, "G", ndim=2)
        m, r = G.shape
        return cls(np.zeros((0, 0)), np.zeros((0, r)), np.zeros((m, 0)), -G)

    def scaled(self, k: float) -> Compensator:
        """The loop gain multiplied by ``k`` (``k C``, ``k D``): for gain margins."""
        return self.replace(C=k * self.C, D=k * self.D)

    def select(self, outputs: Sequence[int], inputs: Sequence[int], m: int, r: int
               ) -> Compensator:
        """Embed into a plant with ``m`` actuators and ``r`` sensors (others unconnected).

        ``outputs[i]`` is the plant actuator driven by compensator output ``i``; ``inputs[j]``
        the plant sensor read by compensator input ``j``.
        """
        C = np.zeros((m, self.n_states))
        D = np.zeros((m, r))
        B = np.zeros((self.n_states, r))
        C[list(outputs)] = self.C
        B[:, list(inputs)] = self.B
        D[np.ix_(list(outputs), list(inputs))] = self.D
        return Compensator(self.A, B, C, D, self.dt, state_labels=self.state_labels,
                           state_units=self.state_units)


def as_compensator(controller: Any, m: int, r: int) -> Compensator:
    """The compensator of a controller given as a gain, a compensator or a design.

    Parameters
    ----------
    controller : (m, r) array_like, Compensator, or an object with ``.compensator``
        A static gain ``G`` of ``u = -G y``, a compensator, or a design holding one
        (:class:`design.compensators.lqg.LQGDesign`, ``DiscreteLQGDesign``).
    m, r : int
        Actuators and sensors of the plant it closes.

    Returns
    -------
    Compensator

    Raises
    ------
    ShapeError
        The controller does not map ``r`` sensors to ``m`` actuators.
    """
    held = getattr(controller, "compensator", None)
    if isinstance(held, Compensator):
        controller = held
    if not isinstance(controller, Compensator):
        controller = Compensator.static(as_float_array(controller, "G", shape=(m, r)))
    if controller.D.shape != (m, r):
        raise ShapeError(
            f"the controller must map {r} sensors to {m} actuators, it maps "
            f"{controller.n_inputs} to {controller.n_outputs}"
        )
    return controller


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A plant closed by a compensator.

    Attributes
    ----------
    A : (n + nk, n + nk) ndarray
        Closed-loop matrix in ``(x, x_k)``: continuous, or for a discrete compensator the
        transition matrix over one sample (plant discretized with a zero-order hold).
    reference : (n + nk, n + nk) ndarray
        The loop opened: ``blockdiag(A_plant, A_k)`` (discrete: ``blockdiag(Ad, A_k)``).
    dt : float or None
        Sample interval of a discrete loop, s.
    n_plant : int
        Plant states ``n``.
    output : (m, n + nk) ndarray
        ``u`` from the closed-loop state: ``[D C, C_k]``.
    """

    A: np.ndarray
    reference: np.ndarray
    dt: float | None
    n_plant: int
    output: np.ndarray

    def eigenvalues(self) -> np.ndarray:
        """Closed-loop eigenvalues, continuous equivalents (``log(z) / dt`` when discrete)."""
        lam = np.linalg.eigvals(self.A)
        return lam if self.dt is None else np.log(lam.astype(complex)) / self.dt

    def spectral_abscissa(self) -> float:
        """Largest real part of the (continuous-equivalent) eigenvalues, 1/s."""
        return float(np.max(self.eigenvalues().real))

    def is_stable(self) -> bool:
        """Whether every eigenvalue decays (``|z| < 1`` when discrete)."""
        lam = np.linalg.eigvals(self.A)
        return bool(np.max(lam.real) < 0) if self.dt is None else bool(np.max(np.abs(lam)) < 1)

    def match(self) -> ModeMatch:
        """Closed-loop eigenvalues matched to the modes of the opened loop."""
        return match_modes(self.reference, self.A, dt=self.dt)


@accepts_system()
def closed_loop(sys: StateSpace, controller: Any) -> ClosedLoop:
    """Close ``x' = A x + B u``, ``y = C x`` with a controller.

    Call as ``closed_loop(A, B, C, controller)`` or ``closed_loop(sys, controller)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``
        (:class:`StateSpace`, ``control.StateSpace``).
    controller : (m, r) array_like, Compensator, LQGDesign or DiscreteLQGDesign
        A static gain ``G`` (``u = -G y``) or a compensator (:func:`as_compensator`).

    Returns
    -------
    ClosedLoop
        Continuous: ``[[A + B D C, B C_k], [B_k C, A_k]]``. Discrete compensator: the same with
        ``(Ad, Bd)`` of the zero-order hold at its ``dt``.
    """
    A, B, C = sys.A, sys.B, sys.C
    comp = as_compensator(controller, sys.n_inputs, sys.n_outputs)
    if comp.dt is not None:
        A, B = zoh(A, B, comp.dt)
    n = A.shape[0]
    Acl = np.block([[A + B @ comp.D @ C, B @ comp.C], [comp.B @ C, comp.A]])
    ref = scipy.linalg.block_diag(A, comp.A)
    out = np.hstack([comp.D @ C, comp.C])
    return ClosedLoop(A=Acl, reference=ref, dt=comp.dt, n_plant=n, output=out)
