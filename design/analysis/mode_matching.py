"""Closed-loop modes matched to open-loop modes by their eigenvectors.

A controller that damps a pair of modes heavily can make it overdamped, or move it past its
neighbour in frequency; matching the closed-loop eigenvalues to the open-loop modes by rank in
frequency (as the paper's Tables 6 and 7 do, :func:`design.analysis.damping.damping_table`) then
shifts every mode above it. :func:`match_modes` matches by eigenvector participation instead:
each closed-loop eigenvector is expressed in the open-loop eigenvectors, and a conjugate pair goes
to the open-loop mode it participates in most.

A conjugate pair is one mode, a real eigenvalue a mode of its own (:func:`mode_numbers`); the
damping ratio of an eigenvalue is ``zeta = -Re(lam) / |lam|``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ident.foundation.statespace import check_sample_time
from ident.foundation.validation import as_float_array, as_square_matrix

__all__ = ["ModeMatch", "match_modes", "mode_numbers"]



@dataclass(frozen=True, eq=False)
class ModeMatch:
    """Closed-loop eigenvalues matched to the modes of a reference (open-loop) matrix.

    Attributes
    ----------
    lam_ref : (N,) ndarray of complex
        Reference eigenvalues (continuous equivalents, 1/s).
    lam : (N,) ndarray of complex
        Closed-loop eigenvalues (continuous equivalents, 1/s).
    mode : (N,) ndarray of int
        For each closed-loop eigenvalue, the reference mode (from 1) it is matched to.
    mode_of_ref : (N,) ndarray of int
        Mode number (from 1, by reference frequency) of each reference eigenvalue; a conjugate
        pair is one mode, a real eigenvalue a mode of its own.
    omega_ref, zeta_ref : (k,) ndarray
        Frequency (rad/s) and damping ratio of the ``k`` reference modes.
    omega, zeta : (k,) ndarray
        Closed-loop frequency and damping ratio of each mode: of its least damped matched
        eigenvalue (a pair made overdamped has ``zeta = 1``).
    lam_mode : (k,) ndarray of complex
        That least damped closed-loop eigenvalue of each mode.
    """

    lam_ref: np.ndarray
    lam: np.ndarray
    mode: np.ndarray
    mode_of_ref: np.ndarray
    omega_ref: np.ndarray
    zeta_ref: np.ndarray
    omega: np.ndarray
    zeta: np.ndarray
    lam_mode: np.ndarray

    @property
    def n_modes(self) -> int:
        """Number of reference modes."""
        return self.omega_ref.size


def _zeta(lam: np.ndarray) -> np.ndarray:
    mag = np.abs(lam)
    return np.where(mag > 0, -lam.real / np.where(mag > 0, mag, 1.0), 0.0)


def mode_numbers(lam: np.ndarray) -> np.ndarray:
    """Mode number of each eigenvalue: a conjugate pair shares one, numbered by ``|lam|``.

    Parameters
    ----------
    lam : (N,) ndarray of complex
        Eigenvalues, 1/s.

    Returns
    -------
    (N,) ndarray of int
        Mode number from 1 of each eigenvalue; a real eigenvalue is a mode of its own, and
        modes are numbered by ``|lam|`` (ties: the more damped first).
    """
    scale = max(float(np.max(np.abs(lam), initial=0.0)), 1.0)
    real = np.abs(lam.imag) <= 1e-12 * scale
    reps = [i for i in range(lam.size) if real[i] or lam[i].imag > 0]
    reps.sort(key=lambda i: (abs(lam[i]), -lam[i].real))
    number = np.full(lam.size, -1)
    for k, rep in enumerate(reps):
        number[rep] = k + 1
    for i in np.flatnonzero(number < 0):  # Im < 0: the conjugate of a representative
        cand = [j for j in reps if not real[j]]
        j = min(cand, key=lambda j: abs(lam[j] - np.conj(lam[i])))
        number[i] = number[j]
    return number


def _participation(eta: np.ndarray, modes: list[np.ndarray],
                   units: list[np.ndarray]) -> np.ndarray:
    """``(units, modes)``: ``eta[np.ix_(mode, unit)].sum() / unit.size`` for every pair.

    A mode and a unit have one or two members (a real eigenvalue or a conjugate pair): the
    up to four entries of each block are gathered at once and added in the order of that sum
    (row by row), so that the scores, and the greedy order at a tie, are the same to the last
    bit (a zero row or column stands for a missing member). For 10 states the loop of
    fancy-indexed sums took 0.12 ms, this 0.026 ms (issue 15). A mode or unit of more members
    (a repeated eigenvalue) takes that loop."""
    if any(g.size > 2 for g in (*modes, *units)):
        return np.array([[eta[np.ix_(mr, u)].sum() / u.size for mr in modes] for u in units])
    n_r, n_c = eta.shape
    padded = np.zeros((n_r + 1, n_c + 1))
    padded[:n_r, :n_c] = eta

    def members(groups: list[np.ndarray], pad: int) -> np.ndarray:
        out = np.full((len(groups), 2), pad)
        for i, g in enumerate(groups):
            out[i, :g.size] = g
        return out

    r = members(modes, n_r)  # (k, 2): a mode's rows, the zero row for a missing one
    c = members(units, n_c)  # (k_c, 2)
    total = padded[np.ix_(r[:, 0], c[:, 0])] + padded[np.ix_(r[:, 0], c[:, 1])]
    total = total + padded[np.ix_(r[:, 1], c[:, 0])]
    total = total + padded[np.ix_(r[:, 1], c[:, 1])]
    sizes = np.array([u.size for u in units], dtype=float)
    return total.T / sizes[:, None]


def match_modes(
    A_ref: np.ndarray, A_cl: np.ndarray, *, dt: float | None = None
) -> ModeMatch:
    """Match the eigenvalues of ``A_cl`` to the modes of ``A_ref`` by eigenvector participation.

    Each closed-loop eigenvector ``v_j`` is expressed in the reference eigenvectors,
    ``eta_j = V_ref^-1 v_j``. A conjugate pair (or a real eigenvalue) of the closed loop goes to
    the reference mode with the largest participation ``sum_i |eta_ij| / |eta_j|`` (``i`` over
    the mode's eigenvalues) that still has room (a mode takes as many eigenvalues as it has),
    greedily in order of participation; a pair that fits nowhere whole is split. A reference
    mode's closed-loop damping is that of its least damped matched eigenvalue.

    Parameters
    ----------
    A_ref : (N, N) array_like
        Reference (e.g. open-loop) matrix.
    A_cl : (N, N) array_like
        Closed-loop matrix, same state coordinates.
    dt : float, optional, keyword-only
        Sample interval when both are discrete-time transition matrices; eigenvalues ``z`` are
        then reported as ``log(z) / dt``.

    Returns
    -------
    ModeMatch
    """
    A_ref = as_square_matrix(A_ref, "A_ref")
    A_cl = as_float_array(A_cl, "A_cl", shape=A_ref.shape)
    lam_r, V_r = np.linalg.eig(A_ref)
    lam_c, V_c = np.linalg.eig(A_cl)
    if dt is not None:
        dt = check_sample_time(dt)
    ct = (lambda z: z) if dt is None else (lambda z: np.log(z.astype(complex)) / dt)
    lam_r, lam_c = ct(lam_r), ct(lam_c)
    number = mode_numbers(lam_r)
    number_c = mode_numbers(lam_c)
    with np.errstate(all="ignore"):  # a defective A_ref (Jordan block) has parallel vectors
        try:
            eta = np.abs(np.linalg.solve(V_r, V_c))
        except np.linalg.LinAlgError:
            eta = np.abs(np.linalg.lstsq(V_r, V_c, rcond=None)[0])
        eta = np.where(np.isfinite(eta), eta, 0.0)
        eta /= np.maximum(np.linalg.norm(eta, axis=0, keepdims=True), np.finfo(float).tiny)
    k = int(number.max(initial=0))
    k_c = int(number_c.max(initial=0))
    modes_r = [np.flatnonzero(number == i) for i in range(1, k + 1)]
    units = [np.flatnonzero(number_c == u) for u in range(1, k_c + 1)]
    # participation of each closed-loop unit (a pair or a real eigenvalue) in each reference
    # mode (both members of a pair); greedy by participation, a unit kept whole when it fits
    score = _participation(eta, modes_r, units)  # (units, modes)
    free = np.array([mr.size for mr in modes_r], dtype=int)
    mode_c = np.zeros(lam_c.size, dtype=int)
    placed = 0
    for flat in np.argsort(-score, axis=None, kind="stable").tolist():
        ui, mi = divmod(flat, k)
        u = units[ui]
        if mode_c[u[0]] == 0 and free[mi] >= u.size:
            mode_c[u] = mi + 1
            free[mi] -= u.size
            placed += 1
            if placed == k_c:
                break
    for j in np.flatnonzero(mode_c == 0):  # leftovers: one eigenvalue at a time
        mi = max(np.flatnonzero(free > 0), key=lambda i: eta[modes_r[i], j].sum())
        mode_c[j] = mi + 1
        free[mi] -= 1
    omega_ref, zeta_ref = np.empty(k), np.empty(k)
    omega, zeta = np.empty(k), np.empty(k)
    lam_mode = np.empty(k, dtype=complex)
    z_c = _zeta(lam_c)
    z_r = _zeta(lam_r)
    for mode in range(1, k + 1):
        members = np.flatnonzero(number == mode)
        rep = members[np.argmax(lam_r[members].imag)]
        omega_ref[mode - 1] = abs(lam_r[rep])
        zeta_ref[mode - 1] = z_r[rep]
        matched = np.flatnonzero(mode_c == mode)
        worst = matched[np.argmin(z_c[matched])]
        lam_w = lam_c[worst]
        lam_mode[mode - 1] = complex(lam_w.real, abs(lam_w.imag))
        omega[mode - 1] = abs(lam_w)
        zeta[mode - 1] = z_c[worst]
    return ModeMatch(
        lam_ref=lam_r, lam=lam_c, mode=mode_c, mode_of_ref=number, omega_ref=omega_ref,
        zeta_ref=zeta_ref, omega=omega, zeta=zeta, lam_mode=lam_mode,
    )
