"""Closed-loop analysis: modes of ``A`` and ``A - BGC``, and damping tables (Tables 6 and 7).

Every eigenvalue ``lam`` gives ``omega = |lam|`` (rad/s), ``f = omega / 2 pi`` (Hz) and the damping
ratio ``zeta = -Re(lam) / |lam|``. A complex-conjugate pair is one mode (the member with
``Im(lam) > 0`` is reported); a real eigenvalue (an overdamped or rigid-body motion) is a mode of
its own with ``zeta = +-1`` (``zeta = 0`` for ``lam = 0``).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from ident.foundation.errors import InputError
from ident.foundation.statespace import state_space
from ident.foundation.validation import as_float_array

__all__ = [
    "closed_loop_matrix",
    "damping_table",
    "is_stable",
    "modal_properties",
    "modes_from_eigenvalues",
]

_COLUMNS = ("omega [rad/s]", "f [Hz]", "zeta [-]", "Re(lam) [1/s]", "Im(lam) [rad/s]")


def closed_loop_matrix(A: np.ndarray, B: np.ndarray, C: np.ndarray, G: np.ndarray) -> np.ndarray:
    """``A - B G C`` for ``u = -G y`` (Eqs. 39, 47), with shapes checked.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    G : (m, r) array_like
    """
    ss = state_space(A, B, C)
    G = as_float_array(G, "G", shape=(ss.n_inputs, ss.n_outputs))
    return ss.A - ss.B @ G @ ss.C


def is_stable(A: np.ndarray) -> bool:
    """Whether every eigenvalue of ``A`` has a negative real part."""
    A = as_float_array(A, "A", ndim=2)
    return bool(np.max(np.linalg.eigvals(A).real) < 0)


def modes_from_eigenvalues(lam: np.ndarray) -> pd.DataFrame:
    """One row per mode from eigenvalues (see the module notes), sorted by frequency.

    Parameters
    ----------
    lam : (k,) array_like of complex
        Eigenvalues, 1/s. Conjugate pairs are merged.

    Returns
    -------
    pandas.DataFrame
        Columns ``omega [rad/s]``, ``f [Hz]``, ``zeta [-]``, ``Re(lam) [1/s]``,
        ``Im(lam) [rad/s]``; index ``mode`` from 1.
    """
    lam = np.asarray(lam, dtype=complex).ravel()
    scale = max(float(np.max(np.abs(lam), initial=0.0)), 1.0)
    real = np.abs(lam.imag) <= 1e-12 * scale
    keep = np.concatenate([lam[real].real.astype(complex), lam[~real & (lam.imag > 0)]])
    omega = np.abs(keep)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(omega > 0, -keep.real / np.where(omega > 0, omega, 1.0), 0.0)
    order = np.lexsort((zeta, omega))
    df = pd.DataFrame(
        {
            _COLUMNS[0]: omega[order],
            _COLUMNS[1]: omega[order] / (2 * np.pi),
            _COLUMNS[2]: zeta[order],
            _COLUMNS[3]: keep.real[order],
            _COLUMNS[4]: keep.imag[order],
        }
    )
    df.index = pd.RangeIndex(1, len(df) + 1, name="mode")
    return df


def modal_properties(A: np.ndarray) -> pd.DataFrame:
    """Natural frequencies and damping ratios of every mode of ``A``, sorted by frequency.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix (open loop ``A`` or closed loop ``A - BGC``).

    Returns
    -------
    pandas.DataFrame
        Columns ``omega [rad/s]``, ``f [Hz]``, ``zeta [-]``, ``Re(lam) [1/s]``,
        ``Im(lam) [rad/s]``; one row per mode, index ``mode`` from 1.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-100.0, -2.0]])
    >>> modal_properties(A)["zeta [-]"].round(3).tolist()
    [0.1]
    """
    A = as_float_array(A, "A", ndim=2)
    as_float_array(A, "A", shape=(A.shape[0], A.shape[0]))
    return modes_from_eigenvalues(np.linalg.eigvals(A))


def damping_table(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    gains: Mapping[str, np.ndarray],
    *,
    open_loop: str | None = "no control",
) -> pd.DataFrame:
    """Frequency and damping of each mode without and with control (layout of Tables 6, 7).

    Modes are matched by rank in frequency (mode 1 is the lowest of each case), as in the paper.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
    gains : mapping of str to (m, r) array_like
        Case name (e.g. ``"G(a)"``) to gain ``G`` of ``u = -G y``.
    open_loop : str or None, keyword-only
        Name of the no-control case, put first; ``None`` leaves it out.

    Returns
    -------
    pandas.DataFrame
        Index ``mode``; columns a MultiIndex ``(case, quantity)`` with quantities
        ``omega [rad/s]`` and ``zeta [-]``. Cases with fewer modes (overdamped pairs split in two)
        are padded with NaN.
    """
    A = as_float_array(A, "A", ndim=2)
    cases: dict[str, pd.DataFrame] = {}
    if open_loop is not None:
        cases[open_loop] = modal_properties(A)
    for name, G in gains.items():
        if str(name) == open_loop or str(name) in cases:
            raise InputError(f"gains: case name {name!r} is used twice (or is the open loop's)")
        cases[str(name)] = modal_properties(closed_loop_matrix(A, B, C, G))
    parts = {
        name: df[["omega [rad/s]", "zeta [-]"]] for name, df in cases.items()
    }
    table = pd.concat(parts, axis=1)
    table.index.name = "mode"
    return table
