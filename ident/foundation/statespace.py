"""State-space form of the active structure (Eqs. 39, 47-52).

``x' = A x + B u``, ``y = C x``, ``u = -G y`` with ``x = (q, q')``. Build it from a second-order
model ``(M, C, K)`` with the actuator and sensor location matrices ``K_D`` and ``K_s``, from an
:class:`ident.StructuralModel`, or take ``(A, B, C)`` directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.validation import as_float_array

__all__ = ["StateSpace", "from_model", "from_second_order", "state_space"]


@dataclass(frozen=True, eq=False)
class StateSpace:
    """A validated continuous-time state-space model ``(A, B, C)``.

    Attributes
    ----------
    A : (n, n) ndarray
        State matrix, 1/s.
    B : (n, m) ndarray
        Input matrix (inputs: actuator voltages, V).
    C : (r, n) ndarray
        Output matrix (outputs: sensor voltages, V).
    state_labels, input_labels, output_labels : tuple of str
        Names of the states, inputs and outputs.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    state_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    output_labels: tuple[str, ...]

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``m``."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``r``."""
        return self.C.shape[0]


def _labels(labels: Sequence[str] | None, n: int, prefix: str, name: str) -> tuple[str, ...]:
    if labels is None:
        return tuple(f"{prefix}{i + 1}" for i in range(n))
    out = tuple(str(s) for s in labels)
    if len(out) != n:
        raise InputError(f"{name} must have {n} entries, got {len(out)}")
    return out


def state_space(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    *,
    state_labels: Sequence[str] | None = None,
    input_labels: Sequence[str] | None = None,
    output_labels: Sequence[str] | None = None,
) -> StateSpace:
    """Validate ``(A, B, C)`` and return a :class:`StateSpace`.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    state_labels, input_labels, output_labels : sequence of str, optional, keyword-only

    Raises
    ------
    ShapeError
        Inconsistent shapes (the message names the matrix and both shapes).
    ValueError
        NaN or inf entries.
    """
    A = as_float_array(A, "A", ndim=2)
    n = A.shape[0]
    A = as_float_array(A, "A", shape=(n, n))
    B = as_float_array(B, "B", shape=(n, None))
    C = as_float_array(C, "C", shape=(None, n))
    for arr in (A, B, C):
        arr.setflags(write=False)
    return StateSpace(
        A=A,
        B=B,
        C=C,
        state_labels=_labels(state_labels, n, "x", "state_labels"),
        input_labels=_labels(input_labels, B.shape[1], "u", "input_labels"),
        output_labels=_labels(output_labels, C.shape[0], "y", "output_labels"),
    )


def from_model(model: StructuralModel) -> StateSpace:
    """State space of a :class:`ident.StructuralModel` (Eqs. 50-52); states ``(q, q')``."""
    if not isinstance(model, StructuralModel):
        raise TypeError(f"model must be a StructuralModel, got {type(model).__name__}")
    A, B, C = model.state_space()
    labels = list(model.dof_labels) + [f"{s}'" for s in model.dof_labels]
    return state_space(
        A, B, C, state_labels=labels, input_labels=model.actuator_labels,
        output_labels=model.sensor_labels,
    )


def from_second_order(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, K_D: np.ndarray, K_s: np.ndarray
) -> StateSpace:
    """State space from the reduced second-order model (Eqs. 47-52).

    Parameters
    ----------
    M, C, K : (n, n) array_like
        Reduced mass, damping and stiffness matrices (symmetric, ``M`` positive definite).
    K_D : (n, m) array_like
        Actuator location matrix (Eq. 46).
    K_s : (r, n) array_like
        Sensor location matrix (Eq. 43).

    Returns
    -------
    StateSpace
        ``A = [[0, I], [-M^-1 K, -M^-1 C]]``, ``B = [[0], [-M^-1 K_D]]``, ``C = [0, K_s]``.
    """
    return from_model(StructuralModel(M=M, C=C, K=K, K_s=K_s, K_D=K_D))
