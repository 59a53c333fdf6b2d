"""Validation at the public boundary: one helper per kind of check.

Every public function of :mod:`ident` and :mod:`design` converts its array arguments with
:func:`as_float_array` (and, where it matters, :func:`check_symmetric` and friends) once, on entry.
The errors name the argument, what was expected and what was found.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ident.foundation.errors import InputError

__all__ = [
    "ShapeError",
    "as_float_array",
    "as_square_matrix",
    "check_choice",
    "check_labels",
    "check_positive_definite",
    "check_positive_semidefinite",
    "check_symmetric",
]


class ShapeError(InputError):
    """An array argument has the wrong number of dimensions or the wrong shape."""


def as_float_array(
    value: Any,
    name: str,
    *,
    shape: Sequence[int | None] | None = None,
    ndim: int | None = None,
    allow_complex: bool = False,
) -> np.ndarray:
    """Convert ``value`` to a finite float64 (or complex128) array and check its shape.

    Parameters
    ----------
    value : array_like
        The argument as given.
    name : str
        The argument's name, used in the error message.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any length.
    ndim : int, optional
        Expected number of dimensions (implied by ``shape`` when that is given).
    allow_complex : bool, keyword-only
        Keep complex values (complex128) instead of rejecting them.

    Returns
    -------
    numpy.ndarray
        A new array (the input is never modified), float64 or complex128.

    Raises
    ------
    ShapeError
        Wrong number of dimensions or wrong shape.
    ValueError
        Not numeric, complex where real is required, or not finite (NaN or inf).
    """
    try:
        arr = np.array(value, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.bool_)
    ):
        raise InputError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        if not allow_complex:
            if np.any(arr.imag != 0):
                raise InputError(f"{name} must be real, got complex values")
            arr = arr.real
        else:
            arr = arr.astype(np.complex128)
    if not np.iscomplexobj(arr):
        arr = arr.astype(np.float64)
    if shape is not None:
        ndim = len(shape)
    if ndim is not None and arr.ndim != ndim:
        expected = _shape_text(shape) if shape is not None else f"{ndim}-d"
        raise ShapeError(f"{name} must be {expected}, got shape {arr.shape}")
    if shape is not None and any(
        want is not None and got != want for got, want in zip(arr.shape, shape, strict=True)
    ):
        raise ShapeError(f"{name} must have shape {_shape_text(shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, found NaN or inf")
    return arr


def as_square_matrix(value: Any, name: str) -> np.ndarray:
    """:func:`as_float_array` of a square ``(n, n)`` matrix, any ``n`` (the error names it)."""
    arr = as_float_array(value, name, ndim=2)
    return as_float_array(arr, name, shape=(arr.shape[0], arr.shape[0]))


def _shape_text(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + (
        ",)" if len(shape) == 1 else ")"
    )


def _square(M: np.ndarray, name: str) -> None:
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ShapeError(f"{name} must be a square matrix, got shape {M.shape}")


def check_symmetric(M: np.ndarray, name: str, *, rtol: float = 1e-10) -> np.ndarray:
    """Check that ``M`` is symmetric to ``rtol`` relative to its norm; return its symmetric part.

    The tolerance is relative (``|M - M.T| <= rtol * |M|`` in the max norm), so the check does not
    depend on the units of the matrix.
    """
    _square(M, name)
    scale = float(np.max(np.abs(M))) if M.size else 0.0
    if np.max(np.abs(M - M.T), initial=0.0) > rtol * scale:
        raise InputError(f"{name} must be symmetric (to {rtol:g} relative), it is not")
    return 0.5 * (M + M.T)


def check_positive_semidefinite(M: np.ndarray, name: str, *, rtol: float = 1e-10) -> np.ndarray:
    """Check that ``M`` is symmetric positive semidefinite (eigenvalues >= -rtol*|M|)."""
    S = check_symmetric(M, name, rtol=rtol)
    eig = np.linalg.eigvalsh(S)
    scale = max(float(np.max(np.abs(eig), initial=0.0)), np.finfo(float).tiny)
    if eig.size and eig[0] < -rtol * scale * max(1, S.shape[0]):
        raise InputError(
            f"{name} must be positive semidefinite, its smallest eigenvalue is {eig[0]:.3g}"
        )
    return S


def check_positive_definite(M: np.ndarray, name: str, *, rtol: float = 1e-12) -> np.ndarray:
    """Check that ``M`` is symmetric positive definite (Cholesky succeeds, well away from 0)."""
    S = check_symmetric(M, name)
    eig = np.linalg.eigvalsh(S)
    scale = float(np.max(np.abs(eig), initial=0.0))
    if eig.size == 0 or eig[0] <= rtol * scale:
        smallest = eig[0] if eig.size else float("nan")
        raise InputError(
            f"{name} must be positive definite, its smallest eigenvalue is {smallest:.3g}"
        )
    return S


def check_choice(value: str, name: str, allowed: Sequence[str]) -> str:
    """Check a string option against a tuple of allowed values (never a substring test)."""
    if not isinstance(value, str) or value not in tuple(allowed):
        options = ", ".join(repr(a) for a in allowed)
        raise InputError(f"{name} must be one of {options}, got {value!r}")
    return value


def check_labels(value: Any, name: str, n: int, default_prefix: str) -> tuple[str, ...]:
    """``n`` unique labels: the given ones (as str), or ``default_prefix1 .. default_prefixn``."""
    if value is None:
        return tuple(f"{default_prefix}{i + 1}" for i in range(n))
    labels = tuple(str(v) for v in value)
    if len(labels) != n:
        raise ShapeError(f"{name} must have {n} entries, got {len(labels)}")
    if len(set(labels)) != n:
        raise InputError(f"{name} must be unique, got {labels}")
    return labels
