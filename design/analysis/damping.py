"""Closed-loop analysis: modes of ``A`` and ``A - BGC``, and damping tables (Tables 6 and 7).

Every eigenvalue ``lam`` gives ``omega = |lam|`` (rad/s), ``f = omega / 2 pi`` (Hz) and the damping
ratio ``zeta = -Re(lam) / |lam|``. A complex-conjugate pair is one mode (the member with
``Im(lam) > 0`` is reported); a real eigenvalue (an overdamped or rigid-body motion) is a mode of
its own with ``zeta = +-1`` (``zeta = 0`` for ``lam = 0``).

:func:`damping_table` matches modes by rank in frequency, as the paper's tables do;
:func:`lqg_damping_table` matches them by eigenvector
(:func:`design.analysis.mode_matching.match_modes`) and lists the regulator and estimator modes of
LQG compensators beside static gains.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from design.analysis.mode_matching import ModeMatch, match_modes
from design.compensators.lqg import DiscreteLQGDesign, LQGDesign
from ident.foundation.errors import InputError
from ident.foundation.statespace import StateSpace, accepts_system
from ident.foundation.validation import as_float_array

__all__ = [
    "closed_loop_matrix",
    "damping_table",
    "is_stable",
    "lqg_damping_table",
    "modal_properties",
    "modes_from_eigenvalues",
]

_COLUMNS = ("omega [rad/s]", "f [Hz]", "zeta [-]", "Re(lam) [1/s]", "Im(lam) [rad/s]")


@accepts_system()
def closed_loop_matrix(ss: StateSpace, G: np.ndarray) -> np.ndarray:
    """``A - B G C`` for ``u = -G y`` (Eqs. 39, 47), with shapes checked.

    Call as ``closed_loop_matrix(A, B, C, G)`` or ``closed_loop_matrix(sys, G)``.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``
        (:class:`ident.foundation.statespace.StateSpace`, ``control.StateSpace``).
    G : (m, r) array_like

    Returns
    -------
    (n, n) ndarray
    """
    return _closed(ss, G)


def _closed(ss: StateSpace, G: Any) -> np.ndarray:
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


@accepts_system()
def damping_table(
    ss: StateSpace,
    gains: Mapping[str, np.ndarray],
    *,
    open_loop: str | None = "no control",
) -> pd.DataFrame:
    """Frequency and damping of each mode without and with control (layout of Tables 6, 7).

    Call as ``damping_table(A, B, C, gains, *, open_loop)`` or ``damping_table(sys, gains, ...)``.
    Modes are matched by rank in frequency (mode 1 is the lowest of each case), as in the paper.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``.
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
    cases: dict[str, pd.DataFrame] = {}
    if open_loop is not None:
        cases[open_loop] = modal_properties(ss.A)
    for name, G in gains.items():
        if str(name) == open_loop or str(name) in cases:
            raise InputError(f"gains: case name {name!r} is used twice (or is the open loop's)")
        cases[str(name)] = modal_properties(_closed(ss, G))
    parts = {
        name: df[["omega [rad/s]", "zeta [-]"]] for name, df in cases.items()
    }
    table = pd.concat(parts, axis=1)
    table.index.name = "mode"
    return table


def _case_modes(ss: StateSpace, case: Any) -> dict[str, ModeMatch]:
    A, B, C = ss.A, ss.B, ss.C
    if isinstance(case, LQGDesign):
        return {"regulator": match_modes(A, A - B @ case.regulator_gain),
                "estimator": match_modes(A, A - case.estimator_gain @ C)}
    if isinstance(case, DiscreteLQGDesign):
        return {"regulator": match_modes(case.Ad, case.regulator_matrix(), dt=case.dt),
                "estimator": match_modes(case.Ad, case.estimator_matrix(), dt=case.dt)}
    G = as_float_array(case, "G", shape=(B.shape[1], C.shape[0]))
    return {"": match_modes(A, A - B @ G @ C)}


@accepts_system()
def lqg_damping_table(
    ss: StateSpace,
    cases: Mapping[str, Any],
    *,
    open_loop: str | None = "no control",
) -> pd.DataFrame:
    """Frequency and damping of each open-loop mode with static gains and LQG compensators.

    Call as ``lqg_damping_table(A, B, C, cases, *, open_loop)`` or
    ``lqg_damping_table(sys, cases, ...)``.

    Closed-loop modes are matched to the open-loop modes by eigenvector (:func:`match_modes`);
    for an LQG both its regulator modes (``A - BK``) and its estimator modes (``A - LC``, or the
    discrete ``Ad (I - MC)``) are listed -- together they are every mode of its closed loop. The
    estimator modes are matched with the eigenvectors of ``A``; the estimator's damping floor
    works on the dual problem ``(A^T, C^T)`` and its eigenvectors, which for a strongly
    non-normal loop can pair some modes differently (``LQGDesign.estimator.zeta``).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (r, n) array_like
        Or instead of the three, ``sys``: a continuous system with ``.A .B .C`` and ``D = 0``.
    cases : mapping of str to (m, r) array_like, LQGDesign or DiscreteLQGDesign
        Case name to a static gain ``G`` or an LQG design.
    open_loop : str or None, keyword-only
        Name of the no-control case, put first; ``None`` leaves it out.

    Returns
    -------
    pandas.DataFrame
        Index ``mode`` (open-loop modes by frequency); MultiIndex columns ``(case, quantity)``
        with quantities ``omega [rad/s]`` and ``zeta [-]``; an LQG case ``X`` gives the cases
        ``"X regulator"`` and ``"X estimator"``.
    """
    parts: dict[str, pd.DataFrame] = {}
    ref = None
    for name, case in cases.items():
        for part, match in _case_modes(ss, case).items():
            ref = match
            label = f"{name} {part}".strip()
            parts[label] = pd.DataFrame(
                {"omega [rad/s]": match.omega, "zeta [-]": match.zeta},
                index=pd.RangeIndex(1, match.n_modes + 1, name="mode"),
            )
    if open_loop is not None:
        if ref is None:
            ref = match_modes(ss.A, ss.A)
        parts = {open_loop: pd.DataFrame(
            {"omega [rad/s]": ref.omega_ref, "zeta [-]": ref.zeta_ref},
            index=pd.RangeIndex(1, ref.n_modes + 1, name="mode"),
        ), **parts}
    table = pd.concat(parts, axis=1)
    table.index.name = "mode"
    return table
