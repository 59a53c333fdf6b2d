"""The project's one state-space type (Eqs. 39, 47-52).

``x' = A x + B u``, ``y = C x + D u`` (continuous), or ``x[k+1] = A x[k] + B u[k]``,
``y[k] = C x[k] + D u[k]`` at a sample time ``dt`` (discrete). For the active structure
``x = (q, q')``, ``u`` are the actuator voltages, ``y`` the sensor voltages and ``D = 0``; the
static output feedback of the paper is ``u = -G y`` (Eq. 39c).

Build a :class:`StateSpace` from its matrices (validated on construction), from a second-order
model ``(M, C, K)`` with the actuator and sensor location matrices ``K_D`` and ``K_s``
(:func:`from_second_order`), from a :class:`ident.StructuralModel`
(``model.state_space()``), or from a python-control system (:meth:`StateSpace.from_control`).

Public functions of :mod:`design` that take a plant accept both ``f(A, B, C, ...)`` and
``f(sys, ...)`` with any object carrying ``.A .B .C`` (ours, python-control's), through the
decorator :func:`accepts_system`; :func:`as_state_space` converts one such object.

References
----------
S. Hanagud, M. W. Obal and A. J. Calise, "Optimal vibration control by the use of piezoceramic
sensors and actuators", J. Guidance, Control, and Dynamics 15(5), 1992, Eqs. (39), (47)-(52).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Concatenate, ParamSpec, Self, TypeVar

import numpy as np
import scipy.linalg

from ident.foundation.errors import InputError
from ident.foundation.validation import (
    as_float_array,
    as_square_matrix,
    check_labels,
    check_symmetric,
)

__all__ = [
    "StateSpace",
    "accepts_system",
    "as_state_space",
    "check_sample_time",
    "from_model",
    "from_second_order",
    "is_system",
    "state_space",
]

_P = ParamSpec("_P")
_T = TypeVar("_T")


def check_sample_time(dt: Any, name: str = "dt") -> float:
    """A sample time as a positive finite float, s.

    Raises
    ------
    InputError
        ``dt`` is not a positive finite number (the message names ``name``).
    """
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)) or not (
            math.isfinite(dt) and dt > 0):
        raise InputError(f"{name} must be a positive number of seconds, got {dt!r}")
    return float(dt)


def _units(value: Any, name: str, n: int) -> tuple[str, ...]:
    if value is None:
        return ("",) * n
    if isinstance(value, str):
        return (value,) * n
    units = tuple(str(v) for v in value)
    if len(units) != n:
        raise InputError(f"{name} must have {n} entries (or be one string), got {len(units)}")
    return units


@dataclass(frozen=True, eq=False, init=False)
class StateSpace:
    """A validated linear time-invariant system ``(A, B, C, D)``, continuous or discrete.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix, 1/s (continuous) or the transition matrix over one sample (discrete).
    B : (n, m) array_like
        Input matrix.
    C : (r, n) array_like
        Output matrix.
    D : (r, m) array_like, optional
        Feedthrough matrix (default zeros).
    dt : float or None, optional
        ``None`` for continuous time, else the sample time, s.
    state_labels, input_labels, output_labels : sequence of str, optional
        Unique names of the states, inputs and outputs (default ``x1..``, ``u1..``, ``y1..``).
    state_units, input_units, output_units : str or sequence of str, optional
        Unit of each state, input and output (one string for all; default ``""``, unknown).

    Attributes
    ----------
    A, B, C, D : ndarray
        Read-only float64 copies, shapes ``(n, n)``, ``(n, m)``, ``(r, n)``, ``(r, m)``.
    dt : float or None
        Sample time, s (``None``: continuous).
    state_labels, input_labels, output_labels : tuple of str
    state_units, input_units, output_units : tuple of str

    Raises
    ------
    InputError
        (a ``ValueError``) a matrix with the wrong shape or NaN/inf entries, a bad ``dt``, or
        labels/units of the wrong length; the message names the field.

    Notes
    -----
    ``n = 0`` is allowed: a static gain ``y = D u``.

    Examples
    --------
    >>> sys = StateSpace([[0.0, 1.0], [-1.0, -0.1]], [[0.0], [1.0]], [[0.0, 1.0]])
    >>> sys.n_states, sys.n_inputs, sys.n_outputs, sys.D.tolist(), sys.dt
    (2, 1, 1, [[0.0]], None)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float | None
    state_labels: tuple[str, ...]
    input_labels: tuple[str, ...]
    output_labels: tuple[str, ...]
    state_units: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]

    def __init__(
        self,
        A: Any,
        B: Any,
        C: Any,
        D: Any = None,
        dt: float | None = None,
        *,
        state_labels: Sequence[str] | None = None,
        input_labels: Sequence[str] | None = None,
        output_labels: Sequence[str] | None = None,
        state_units: str | Sequence[str] | None = None,
        input_units: str | Sequence[str] | None = None,
        output_units: str | Sequence[str] | None = None,
    ) -> None:
        A = as_square_matrix(A, "A")
        n = A.shape[0]
        B = as_float_array(B, "B", shape=(n, None))
        C = as_float_array(C, "C", shape=(None, n))
        m, r = B.shape[1], C.shape[0]
        D = np.zeros((r, m)) if D is None else as_float_array(D, "D", shape=(r, m))
        values: dict[str, Any] = {"A": A, "B": B, "C": C, "D": D}
        for arr in values.values():
            arr.setflags(write=False)
        values["dt"] = None if dt is None else check_sample_time(dt)
        values["state_labels"] = check_labels(state_labels, "state_labels", n, "x")
        values["input_labels"] = check_labels(input_labels, "input_labels", m, "u")
        values["output_labels"] = check_labels(output_labels, "output_labels", r, "y")
        values["state_units"] = _units(state_units, "state_units", n)
        values["input_units"] = _units(input_units, "input_units", m)
        values["output_units"] = _units(output_units, "output_units", r)
        for key, value in values.items():
            object.__setattr__(self, key, value)

    # ------------------------------------------------------------------ sizes and kind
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

    @property
    def is_discrete(self) -> bool:
        """Whether the system is discrete-time (``dt`` is a sample time)."""
        return self.dt is not None

    @property
    def is_strictly_proper(self) -> bool:
        """Whether ``D = 0`` (no feedthrough)."""
        return not np.any(self.D)

    def replace(self, **changes: Any) -> Self:
        """A copy with the given fields replaced (validated again; same class).

        Labels and units are kept unless replaced; change a dimension together with its labels.
        """
        fields: dict[str, Any] = {
            "A": self.A, "B": self.B, "C": self.C, "D": self.D, "dt": self.dt,
            "state_labels": self.state_labels, "input_labels": self.input_labels,
            "output_labels": self.output_labels, "state_units": self.state_units,
            "input_units": self.input_units, "output_units": self.output_units,
        }
        unknown = sorted(set(changes) - set(fields))
        if unknown:
            raise TypeError(f"unknown field(s) {unknown}; fields are {sorted(fields)}")
        fields.update(changes)
        return type(self)(**fields)

    # ------------------------------------------------------------------ python-control
    def to_control(self) -> Any:
        """This system as a ``control.StateSpace`` (python-control >= 0.10).

        Labels become python-control's signal names; ``dt = None`` becomes ``dt = 0``
        (continuous). Units are not carried (python-control has none).

        Raises
        ------
        ImportError
            python-control is not installed (``pip install control``).
        """
        control = _import_control()
        return control.ss(
            np.array(self.A), np.array(self.B), np.array(self.C), np.array(self.D),
            0 if self.dt is None else self.dt, inputs=list(self.input_labels),
            outputs=list(self.output_labels), states=list(self.state_labels),
        )

    @classmethod
    def from_control(cls, sys: Any) -> StateSpace:
        """A :class:`StateSpace` from a ``control.StateSpace`` (or any ``.A .B .C`` object).

        Parameters
        ----------
        sys : control.StateSpace or object with ``.A .B .C`` (``.D``, ``.dt`` optional)
            python-control's ``dt = 0`` (and ``None``, timebase unspecified, as for static
            gains) is continuous time; ``dt = True`` (discrete, sample time unspecified) is
            refused. Signal names become labels.

        Raises
        ------
        InputError
            ``dt = True``, or matrices that do not fit.
        TypeError
            ``sys`` has no ``.A .B .C``.
        """
        if isinstance(sys, cls):
            return sys
        if not is_system(sys):
            raise TypeError(
                f"sys must be a state-space system (with .A .B .C), got {type(sys).__name__}")
        dt = getattr(sys, "dt", None)
        if dt is True:
            raise InputError("sys: a discrete system needs its sample time, got dt=True")
        if dt is not None and not isinstance(dt, bool) and dt == 0:
            dt = None
        if isinstance(sys, StateSpace):  # a subclass (e.g. a Compensator): keep everything
            return cls(sys.A, sys.B, sys.C, sys.D, sys.dt, state_labels=sys.state_labels,
                       input_labels=sys.input_labels, output_labels=sys.output_labels,
                       state_units=sys.state_units, input_units=sys.input_units,
                       output_units=sys.output_units)
        return cls(
            sys.A, sys.B, sys.C, getattr(sys, "D", None), dt,
            state_labels=_names(sys, "state_labels"), input_labels=_names(sys, "input_labels"),
            output_labels=_names(sys, "output_labels"),
        )


def _names(sys: Any, attr: str) -> tuple[str, ...] | None:
    names = getattr(sys, attr, None)
    if names is None:
        return None
    names = tuple(str(s) for s in names)
    return names if len(set(names)) == len(names) else None  # duplicates: our defaults


def _import_control() -> Any:
    try:
        import control
    except ImportError as exc:
        raise ImportError(
            "python-control is needed to convert to and from control.StateSpace: "
            "pip install 'control>=0.10'") from exc
    return control


def is_system(obj: Any) -> bool:
    """Whether ``obj`` is a state-space system: it has ``.A``, ``.B`` and ``.C`` (not an array)."""
    return not isinstance(obj, np.ndarray) and all(hasattr(obj, k) for k in ("A", "B", "C"))


def as_state_space(sys_or_A: Any, B: Any = None, C: Any = None) -> StateSpace:
    """A :class:`StateSpace` from one system object or from the matrices ``(A, B, C)``.

    Parameters
    ----------
    sys_or_A : StateSpace, control.StateSpace, object with ``.A .B .C``, or (n, n) array_like
        A system (``B`` and ``C`` then left out; returned as is when it is a
        :class:`StateSpace`), or the state matrix ``A``.
    B : (n, m) array_like, optional
    C : (r, n) array_like, optional
        With an ``A`` matrix, both required.

    Returns
    -------
    StateSpace

    Raises
    ------
    TypeError
        A system together with ``B`` or ``C``, or a matrix ``A`` without them.
    InputError
        Matrices that do not fit (the message names the matrix and the shapes).
    """
    if is_system(sys_or_A):
        if B is not None or C is not None:
            raise TypeError("give a system or the matrices (A, B, C), not both")
        if isinstance(sys_or_A, StateSpace):
            return sys_or_A
        return StateSpace.from_control(sys_or_A)
    if B is None or C is None:
        raise TypeError(
            "give a system (an object with .A .B .C) or the three matrices A, B, C")
    return StateSpace(sys_or_A, B, C)


_MATRICES = ("A", "B", "C")


def accepts_system(
    *, continuous: bool = True, strictly_proper: bool = True
) -> Callable[[Callable[Concatenate[StateSpace, _P], _T]], Callable[..., _T]]:
    """Let a function of a plant ``f(sys, *rest)`` also be called as ``f(A, B, C, *rest)``.

    The one place where a public function's plant is read. The decorated function is written
    for a :class:`StateSpace` as its first argument; callers may give instead

    * ``f(A, B, C, ...)`` or ``f(A=..., B=..., C=..., ...)``: the three matrices, or
    * ``f(sys, ...)`` or ``f(sys=..., ...)``: any object with ``.A .B .C`` (ours,
      python-control's ``StateSpace``, converted by :func:`as_state_space`),

    as python-control's ``lqr(sys, Q, R)`` also takes ``lqr(A, B, Q, R)``. The other arguments
    are bound by Python as usual (unknown or repeated ones are errors).

    Parameters
    ----------
    continuous : bool, keyword-only
        Refuse a discrete-time system.
    strictly_proper : bool, keyword-only
        Refuse a nonzero ``D`` (the sensors read no feedthrough, ``y = C x``).

    Returns
    -------
    decorator

    Raises
    ------
    TypeError
        (from the decorated function) no plant, or both a system and matrices.
    InputError
        (from the decorated function) bad matrices, or a discrete or non-strictly-proper
        system where that is refused.
    """

    def decorate(func: Callable[Concatenate[StateSpace, _P], _T]) -> Callable[..., _T]:
        name = func.__name__

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> _T:
            given = [k for k in _MATRICES if k in kwargs]
            if "sys" in kwargs or (args and is_system(args[0])):
                if given:
                    raise TypeError(f"{name}() takes a system or the matrices A, B, C, not "
                                    f"both (got {', '.join(given)} as well)")
                if "sys" in kwargs:
                    plant, rest = kwargs.pop("sys"), args
                else:
                    plant, rest = args[0], args[1:]
                sys = as_state_space(plant)
            else:
                positional = list(args[: len(_MATRICES)])
                rest = args[len(positional):]
                for k in _MATRICES[: len(positional)]:
                    if k in kwargs:
                        raise TypeError(f"{name}() got multiple values for argument {k!r}")
                missing = [k for k in _MATRICES[len(positional):] if k not in kwargs]
                if missing:
                    raise TypeError(f"{name}() needs the plant: a system (an object with "
                                    f".A .B .C) or the matrices A, B, C (missing "
                                    f"{', '.join(missing)})")
                mats = positional + [kwargs.pop(k) for k in _MATRICES[len(positional):]]
                sys = StateSpace(*mats)
            if continuous and sys.dt is not None:
                raise InputError(f"{name}: the plant must be continuous-time, got a discrete "
                                 f"system (dt = {sys.dt} s)")
            if strictly_proper and not sys.is_strictly_proper:
                raise InputError(f"{name}: the plant must have D = 0 (y = C x), its D is "
                                 "nonzero")
            return func(sys, *rest, **kwargs)

        return wrapper

    return decorate


def state_space(
    A: Any,
    B: Any,
    C: Any,
    *,
    state_labels: Sequence[str] | None = None,
    input_labels: Sequence[str] | None = None,
    output_labels: Sequence[str] | None = None,
) -> StateSpace:
    """Validate ``(A, B, C)`` and return a continuous :class:`StateSpace` with ``D = 0``.

    The same as ``StateSpace(A, B, C, state_labels=..., ...)``.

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
    return StateSpace(A, B, C, state_labels=state_labels, input_labels=input_labels,
                      output_labels=output_labels)


def from_model(model: Any) -> StateSpace:
    """State space of a :class:`ident.StructuralModel` (Eqs. 50-52): ``model.state_space()``."""
    if not callable(getattr(model, "state_space", None)) or not hasattr(model, "K_D"):
        raise TypeError(f"model must be a StructuralModel, got {type(model).__name__}")
    sys = model.state_space()
    if not isinstance(sys, StateSpace):
        raise TypeError(f"model.state_space() must return a StateSpace, got "
                        f"{type(sys).__name__}")
    return sys


def from_second_order(
    M: Any,
    C: Any,
    K: Any,
    K_D: Any,
    K_s: Any,
    *,
    dof_labels: Sequence[str] | None = None,
    input_labels: Sequence[str] | None = None,
    output_labels: Sequence[str] | None = None,
    dof_unit: str = "",
    input_unit: str = "",
    output_unit: str = "",
) -> StateSpace:
    """State space from a second-order model with rate sensors (Eqs. 47-52).

    ``M q'' + C q' + K q = -K_D u``, ``y = K_s q'``; the state is ``x = (q, q')``.

    Parameters
    ----------
    M, C, K : (n, n) array_like
        Mass, damping and stiffness matrices (symmetric, ``M`` positive definite).
    K_D : (n, m) array_like
        Actuator location matrix (Eq. 46).
    K_s : (r, n) array_like
        Sensor location matrix (Eq. 43).
    dof_labels : sequence of str, optional, keyword-only
        Names of ``q`` (default ``q1..``); the rates are named with a prime (``q1'``).
    input_labels, output_labels : sequence of str, optional, keyword-only
    dof_unit, input_unit, output_unit : str, keyword-only
        Unit of ``q`` (the rates get ``/s``), of the inputs and of the outputs.

    Returns
    -------
    StateSpace
        ``A = [[0, I], [-M^-1 K, -M^-1 C]]`` (Eq. 50), ``B = [[0], [-M^-1 K_D]]`` (Eq. 51;
        data/paper/ERRATA.md: "K_D r" is K_D), ``C = [0, K_s]`` (Eq. 52), ``D = 0``, continuous.

    Raises
    ------
    InputError
        Bad shapes, a non-symmetric ``M``, ``C`` or ``K``, or ``M`` not positive definite.
    """
    M = as_float_array(M, "M", ndim=2)
    n = M.shape[0]
    M = check_symmetric(as_float_array(M, "M", shape=(n, n)), "M")
    Cd = check_symmetric(as_float_array(C, "C", shape=(n, n)), "C")
    K = check_symmetric(as_float_array(K, "K", shape=(n, n)), "K")
    K_D = as_float_array(K_D, "K_D", shape=(n, None))
    K_s = as_float_array(K_s, "K_s", shape=(None, n))
    try:
        factor = scipy.linalg.cho_factor(M)
    except np.linalg.LinAlgError as exc:
        raise InputError("M must be positive definite to form the state-space model") from exc
    Minv_K = scipy.linalg.cho_solve(factor, K)
    Minv_C = scipy.linalg.cho_solve(factor, Cd)
    Minv_KD = scipy.linalg.cho_solve(factor, K_D)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv_K, -Minv_C]])
    B = np.vstack([np.zeros((n, K_D.shape[1])), -Minv_KD])
    Cy = np.hstack([np.zeros((K_s.shape[0], n)), K_s])
    q = check_labels(dof_labels, "dof_labels", n, "q")
    rate_unit = "" if not dof_unit else (
        f"{dof_unit}/s" if " " not in dof_unit else f"({dof_unit})/s")
    return StateSpace(
        A, B, Cy, state_labels=[*q, *(f"{s}'" for s in q)], input_labels=input_labels,
        output_labels=output_labels, state_units=[dof_unit] * n + [rate_unit] * n,
        input_units=input_unit, output_units=output_unit,
    )
