"""Reduction of a second-order model to retained coordinates: Guyan (Eq. 40) and SEREP.

Both reductions are a transformation ``q_full = T q_r`` applied by congruence,

.. math::

    M_r = T^T M T, \\quad C_r = T^T C T, \\quad K_r = T^T K T, \\quad
    K_{s,r} = K_s T, \\quad K_{D,r} = T^T K_D,

and the recovery matrix of every physical DOF is ``T`` itself (rows of further outputs, such as
translations at measurement points, are ``R T`` for their full-model rows R). The paper condenses
the five translations of its test beam, whose shear forces vanish in the control force vector
(Eq. 28), and keeps the rotations (Eq. 40).

- **Guyan** (static condensation): ``T = [I; -K_oo^-1 K_or]`` on (retained, omitted) DOFs. The
  reduced static stiffness is exact; it needs a nonsingular ``K_oo``.
- **SEREP** (System Equivalent Reduction Expansion Process, O'Callahan, Avitabile and Riemer,
  IMAC 1989): ``T = Phi Phi_r^+`` for the first modes Phi of (K, M) and their rows Phi_r at the
  retained DOFs. The reduced model has exactly those modes' frequencies, and its mode shapes are
  the full ones at the retained DOFs.

Both take dense arrays or scipy.sparse matrices. Sparse input is factorized sparse (SuperLU,
``scipy.sparse.linalg.splu``, for ``K_oo``; ``eigsh`` in shift-invert mode for SEREP's modes);
the reduced model itself is dense (``n_r x n_r``; T is ``n x n_r``). :func:`guyan_modes` finds the
lowest modes of the Guyan-reduced model without forming T or the reduced matrices: memory linear
in ``n`` for a banded model.

References
----------
R. J. Guyan, "Reduction of stiffness and mass matrices", AIAA Journal 3(2), 1965, p. 380.
J. O'Callahan, P. Avitabile, R. Riemer, "System equivalent reduction expansion process (SEREP)",
Proc. 7th IMAC, 1989, pp. 29-37.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

from ident.foundation.errors import InputError, NumericalError
from ident.foundation.validation import ShapeError, as_float_array, check_symmetric

__all__ = [
    "NormalModes",
    "ReducedModel",
    "ReductionError",
    "SingularStiffnessError",
    "guyan",
    "guyan_expansion",
    "guyan_modes",
    "normal_modes",
    "serep",
]

# Cholesky pivot of K_oo, squared, below this fraction of its largest diagonal entry: singular.
# A rigid-body motion inside the omitted DOFs gives a pivot at the rounding level (~1e-16); the
# translational block of a supported beam keeps pivots of the order of its diagonal.
SINGULAR_PIVOT_RTOL = 1e-10


class ReductionError(InputError):
    """The model cannot be reduced onto the retained DOFs."""


class SingularStiffnessError(ReductionError):
    """The stiffness block to be condensed is singular (rigid-body motion of the omitted DOFs)."""


@dataclass(frozen=True, eq=False)
class NormalModes:
    """Undamped normal modes of (K, M), sorted by frequency.

    Attributes
    ----------
    omega : (k,) ndarray
        Natural frequencies, rad/s (rigid-body modes: 0; round-off below 0 is clipped).
    phi : (n, k) ndarray
        Mode shapes, mass-normalized (``phi^T M phi = I``).
    lam : (k,) ndarray
        Eigenvalues omega^2 as computed (rad/s)^2, not clipped.
    """

    omega: np.ndarray
    phi: np.ndarray
    lam: np.ndarray

    @property
    def f(self) -> np.ndarray:
        """Natural frequencies, Hz."""
        return self.omega / (2 * np.pi)


_SPARSE = scipy.sparse.sparray | scipy.sparse.spmatrix
_SparseMatrix = scipy.sparse.sparray | scipy.sparse.spmatrix


def _mode_count(n_modes: int | None, n: int, *, required: bool) -> int:
    """``n_modes`` checked against the model size ``n`` (all modes if None and not required)."""
    if n_modes is None:
        if required:
            raise InputError("n_modes is required for sparse matrices")
        n_modes = n
    if not 1 <= n_modes <= n:
        raise InputError(f"n_modes must be in 1..{n}, got {n_modes}")
    return n_modes


def _mass_scale(M: np.ndarray) -> str:
    """What the eigenvalues of a dense symmetric M say about its definiteness."""
    w = np.linalg.eigvalsh(0.5 * (M + M.T)) if np.all(np.isfinite(M)) else None
    if w is None:
        return "M has entries that are not finite"
    if w[-1] <= 0:
        return "M has no positive eigenvalue"
    return (f"its eigenvalues span {w[0]:.3g} .. {w[-1]:.3g}: double precision holds about "
            "15 digits, so a mass, inertia or density 1e15 times the rest of the model's "
            "leaves the smallest ones as round-off")


def normal_modes(
    M: np.ndarray | scipy.sparse.sparray | scipy.sparse.spmatrix,
    K: np.ndarray | scipy.sparse.sparray | scipy.sparse.spmatrix,
    *,
    n_modes: int | None = None,
    sigma: float = 0.0,
) -> NormalModes:
    """The lowest undamped modes of ``K phi = omega^2 M phi``.

    Parameters
    ----------
    M, K : (n, n) ndarray or scipy.sparse matrix
        Mass (positive definite) and stiffness (positive semidefinite). Dense input is solved by
        ``scipy.linalg.eigh``; sparse input by ``scipy.sparse.linalg.eigsh`` in shift-invert mode
        about ``sigma``.
    n_modes : int, optional, keyword-only
        How many modes (all for dense input by default; required for sparse input).
    sigma : float, keyword-only
        Shift for the sparse solver, (rad/s)^2. ``K - sigma M`` must be nonsingular: with
        rigid-body modes use a negative shift of the order of the first flexible eigenvalue.

    Returns
    -------
    NormalModes
    """
    # every scipy.sparse array or matrix is one of _SPARSE; unlike issparse() (typed as
    # narrowing to an attribute-less ABC), isinstance tells the type checker what each branch has
    if isinstance(M, _SPARSE) or isinstance(K, _SPARSE):
        Ms = scipy.sparse.csc_array(M)
        Ks = scipy.sparse.csc_array(K)
        n = Ms.shape[0]
        n_modes = _mode_count(n_modes, n, required=isinstance(M, _SPARSE))
        if n_modes >= n - 1:
            raise InputError(f"the sparse solver finds at most n - 2 = {n - 2} modes")
        try:
            lam, phi = scipy.sparse.linalg.eigsh(Ks, k=n_modes, M=Ms, sigma=sigma, which="LM")
        except scipy.sparse.linalg.ArpackError as exc:
            raise NumericalError(
                f"the sparse eigensolver found no {n_modes} modes about sigma = {sigma:g} "
                f"(rad/s)^2 ({exc})") from exc
        except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
            if "singular" not in str(exc):
                raise
            raise NumericalError(
                f"K - sigma M is singular at sigma = {sigma:g} (rad/s)^2 ({exc}): shift sigma "
                "off the eigenvalues (below zero for rigid-body modes)") from exc
        order = np.argsort(lam)
        lam, phi = lam[order], phi[:, order]
        # eigsh returns M-orthonormal vectors already; normalize again against round-off
        phi = phi / np.sqrt(np.einsum("ik,ik->k", phi, Ms @ phi))
    else:
        n_modes = _mode_count(n_modes, M.shape[0], required=False)
        try:
            lam, phi = scipy.linalg.eigh(K, M, subset_by_index=[0, n_modes - 1])
        except np.linalg.LinAlgError as exc:
            raise NumericalError(
                f"the mass matrix M is not positive definite to working precision ({exc}); "
                f"{_mass_scale(np.asarray(M, dtype=float))}") from exc
    return NormalModes(omega=np.sqrt(np.clip(lam, 0.0, None)), phi=phi, lam=lam)


@dataclass(frozen=True, eq=False)
class ReducedModel:
    """A model reduced to retained coordinates ``q_r`` with ``q_full = T q_r``.

    Attributes
    ----------
    method : {"guyan", "serep"}
    retained : (n_r,) ndarray of int
        Indices of the retained DOFs in the full model.
    T : (n, n_r) ndarray
        Transformation, also the recovery matrix of every full-model DOF (identity rows at the
        retained DOFs for Guyan and for square SEREP).
    M, C, K : (n_r, n_r) ndarray
        Reduced mass, damping and stiffness (symmetric).
    K_s : (r, n_r) ndarray
        Reduced sensor location matrix ``K_s T``.
    K_D : (n_r, m) ndarray
        Reduced actuator location matrix ``T^T K_D``.
    recovery : (p, n_r) ndarray
        ``R T`` for the full-model output rows R given to the reduction (empty if none).
    """

    method: str
    retained: np.ndarray
    T: np.ndarray
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_s: np.ndarray
    K_D: np.ndarray
    recovery: np.ndarray


def _inputs(
    M: np.ndarray | _SparseMatrix,
    C: np.ndarray | _SparseMatrix,
    K: np.ndarray | _SparseMatrix,
    K_s: np.ndarray,
    K_D: np.ndarray,
    retained: Sequence[int] | np.ndarray,
    recovery: np.ndarray | None,
) -> tuple[Any, Any, Any, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Checked inputs; M, C, K all dense, or all sparse (CSC) if any of them is sparse."""
    if any(isinstance(A, _SPARSE) for A in (M, C, K)):
        M, C, K = _sparse_symmetric(M, "M"), _sparse_symmetric(C, "C"), _sparse_symmetric(K, "K")
        n = M.shape[0]
        for A, name in ((C, "C"), (K, "K")):
            if A.shape != (n, n):
                raise ShapeError(f"{name} must have shape ({n}, {n}), got {A.shape}")
    else:
        M = check_symmetric(as_float_array(M, "M", ndim=2), "M")
        n = M.shape[0]
        C = check_symmetric(as_float_array(C, "C", shape=(n, n)), "C")
        K = check_symmetric(as_float_array(K, "K", shape=(n, n)), "K")
    K_s = as_float_array(K_s, "K_s", shape=(None, n))
    K_D = as_float_array(K_D, "K_D", shape=(n, None))
    R = np.zeros((0, n)) if recovery is None else as_float_array(
        recovery, "recovery", shape=(None, n)
    )
    return M, C, K, K_s, K_D, _retained(retained, n), R


def _retained(retained: Sequence[int] | np.ndarray, n: int) -> np.ndarray:
    idx = np.asarray(retained)
    if idx.ndim != 1 or idx.size == 0 or not np.issubdtype(idx.dtype, np.integer):
        raise ShapeError(f"retained must be a non-empty 1-d sequence of DOF indices, got {idx!r}")
    if np.any(idx < 0) or np.any(idx >= n) or np.unique(idx).size != idx.size:
        raise InputError(f"retained must be distinct DOF indices in 0..{n - 1}")
    return idx.astype(np.intp)


def _sparse_symmetric(A: Any, name: str, *, rtol: float = 1e-10) -> scipy.sparse.csc_array:
    """A scipy.sparse (or dense) square matrix as a finite, symmetric float64 CSC array.

    The symmetry check is :func:`~ident.foundation.validation.check_symmetric`'s (max norm,
    relative), done on the stored entries.
    """
    S = scipy.sparse.csc_array(A, dtype=np.float64)
    if S.ndim != 2 or S.shape[0] != S.shape[1]:
        raise ShapeError(f"{name} must be a square matrix, got shape {S.shape}")
    if not np.all(np.isfinite(S.data)):
        raise InputError(f"{name} must be finite, found NaN or inf")
    scale = float(np.max(np.abs(S.data))) if S.nnz else 0.0
    D = S - S.T
    if D.nnz and float(np.max(np.abs(D.data))) > rtol * scale:
        raise InputError(f"{name} must be symmetric (to {rtol:g} relative), it is not")
    return scipy.sparse.csc_array(0.5 * (S + S.T))


def _congruence(
    method: str,
    idx: np.ndarray,
    T: np.ndarray,
    M: Any,
    C: Any,
    K: Any,
    K_s: np.ndarray,
    K_D: np.ndarray,
    R: np.ndarray,
) -> ReducedModel:
    """``T^T A T`` of M, C, K and the transformed piezo and recovery rows."""
    def sym(A: Any) -> np.ndarray:
        B = T.T @ np.asarray(A @ T)  # A @ T: dense (n, n_r), also for a sparse A
        return 0.5 * (B + B.T)

    return ReducedModel(
        method=method, retained=idx, T=T, M=sym(M), C=sym(C), K=sym(K),
        K_s=K_s @ T, K_D=T.T @ K_D, recovery=R @ T,
    )


def _sparse_guyan_congruence(
    idx: np.ndarray,
    omitted: np.ndarray,
    T: np.ndarray,
    M: scipy.sparse.csc_array,
    C: scipy.sparse.csc_array,
    K: scipy.sparse.csc_array,
    K_s: np.ndarray,
    K_D: np.ndarray,
    R: np.ndarray,
) -> ReducedModel:
    """:func:`_congruence` for sparse M, C, K and the Guyan ``T = [I; T_o]``.

    ``T^T A T = A_rr + A_ro T_o + (A_ro T_o)^T + T_o^T A_oo T_o``: sparse products and one dense
    product of ``n_r x n_o x n_r`` (none for a C without entries); and the stiffness as the Schur
    complement ``K_r = K_rr + K_ro T_o`` (``K_oo T_o = -K_or``), which also avoids the
    cancellation of the congruence.
    """
    T_o = T[omitted]

    def blocks(A: scipy.sparse.csc_array) -> tuple:
        A_r = scipy.sparse.csr_array(A[idx])
        return A_r[:, idx].toarray(), A_r[:, omitted], A[omitted][:, omitted]

    def sym(A: scipy.sparse.csc_array) -> np.ndarray:
        if A.nnz == 0:
            return np.zeros((idx.size, idx.size))
        A_rr, A_ro, A_oo = blocks(A)
        X = np.asarray(A_ro @ T_o)
        B = A_rr + X + X.T + T_o.T @ np.asarray(A_oo @ T_o)
        return 0.5 * (B + B.T)

    K_rr, K_ro, _ = blocks(K)
    K_r = K_rr + np.asarray(K_ro @ T_o)
    return ReducedModel(
        method="guyan", retained=idx, T=T, M=sym(M), C=sym(C), K=0.5 * (K_r + K_r.T),
        K_s=K_s @ T, K_D=T.T @ K_D, recovery=R @ T,
    )


def guyan(
    M: np.ndarray | _SparseMatrix,
    C: np.ndarray | _SparseMatrix,
    K: np.ndarray | _SparseMatrix,
    K_s: np.ndarray,
    K_D: np.ndarray,
    *,
    retained: Sequence[int] | np.ndarray,
    recovery: np.ndarray | None = None,
) -> ReducedModel:
    """Guyan (static) condensation onto the retained DOFs, Eq. (40).

    Parameters
    ----------
    M, C, K : (n, n) array_like or scipy.sparse matrix
        Full-model mass, damping and stiffness. Sparse input is factorized sparse (``K_oo`` by
        SuperLU); the result is dense either way.
    K_s : (r, n) array_like
    K_D : (n, m) array_like
    retained : sequence of int, keyword-only
        DOFs kept (the paper: the rotations); all others are condensed.
    recovery : (p, n) array_like, optional, keyword-only
        Further full-model output rows (translations at measurement points) to carry along.

    Returns
    -------
    ReducedModel
        With ``T = [I; -K_oo^-1 K_or]``; ``K_r = K_rr - K_ro K_oo^-1 K_or`` is the exact static
        stiffness at the retained DOFs.

    Raises
    ------
    SingularStiffnessError
        ``K_oo`` is singular: the omitted DOFs can move as a rigid body with the retained ones
        held (a free-free beam's translation when the rotations are retained).
    """
    # Mf, Cf, Kf: the checked full-model matrices, all dense or all sparse (CSC)
    Mf, Cf, Kf, K_s, K_D, idx, R = _inputs(M, C, K, K_s, K_D, retained, recovery)
    n = Mf.shape[0]
    omitted = np.setdiff1d(np.arange(n), idx)
    T = np.zeros((n, idx.size))
    T[idx, np.arange(idx.size)] = 1.0
    if omitted.size:
        solve = _omitted_solver(Kf, omitted)
        K_or = Kf[omitted][:, idx]
        # Eq. (40): omitted DOFs follow the retained ones statically, q_o = -K_oo^-1 K_or q_r
        T[omitted] = -solve(K_or if isinstance(K_or, np.ndarray) else K_or.toarray())
        if not isinstance(Kf, np.ndarray):
            return _sparse_guyan_congruence(idx, omitted, T, Mf, Cf, Kf, K_s, K_D, R)
    return _congruence("guyan", idx, T, Mf, Cf, Kf, K_s, K_D, R)


_SINGULAR_TEXT = ("the condensed stiffness block K_oo is {what} (rigid-body motion of the "
                  "omitted DOFs); Guyan condensation needs it nonsingular")


def _omitted_solver(K: Any, omitted: np.ndarray) -> Any:
    """``b -> K_oo^-1 b`` by Cholesky (dense K) or SuperLU (sparse K), after a pivot check.

    Raises SingularStiffnessError where a pivot (Cholesky's squared, or LU's diagonal with the
    diagonal pivoting an SPD matrix allows) is below ``SINGULAR_PIVOT_RTOL`` of the largest
    diagonal entry.
    """
    if isinstance(K, np.ndarray):
        K_oo = K[np.ix_(omitted, omitted)]
        try:
            factor = scipy.linalg.cho_factor(K_oo)
        except np.linalg.LinAlgError as exc:
            raise SingularStiffnessError(_SINGULAR_TEXT.format(what="not positive definite")
                                         ) from exc
        pivots = np.diag(factor[0]) ** 2
        scale = np.max(np.diag(K_oo))
        solve = lambda b: scipy.linalg.cho_solve(factor, b)  # noqa: E731
    else:
        K_oo = scipy.sparse.csc_array(K[omitted][:, omitted])
        try:
            # an SPD matrix needs no row pivoting: the diagonal pivots are those of LDL^T
            lu = scipy.sparse.linalg.splu(K_oo, permc_spec="MMD_AT_PLUS_A",
                                          diag_pivot_thresh=0.0,
                                          options={"SymmetricMode": True})
        except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
            raise SingularStiffnessError(_SINGULAR_TEXT.format(what="singular")) from exc
        pivots = lu.U.diagonal()
        scale = float(K_oo.diagonal().max())
        solve = lu.solve
    if pivots.min() <= SINGULAR_PIVOT_RTOL * scale:
        raise SingularStiffnessError(_SINGULAR_TEXT.format(what="singular"))
    return solve


def _guyan_maps(Ks: scipy.sparse.csc_array, idx: np.ndarray) -> tuple[Any, Any]:
    """``(x -> T x, y -> T^T y)`` of the Guyan ``T`` on sparse factors, T never formed."""
    n = Ks.shape[0]
    omitted = np.setdiff1d(np.arange(n), idx)
    K_or = scipy.sparse.csr_array(Ks[omitted][:, idx])
    solve_oo = _omitted_solver(Ks, omitted) if omitted.size else None

    def expand(x: np.ndarray) -> np.ndarray:  # q = T x
        q = np.zeros((n, *x.shape[1:]))
        q[idx] = x
        if solve_oo is not None:
            q[omitted] = -solve_oo(K_or @ x)
        return q

    def project(y: np.ndarray) -> np.ndarray:  # T^T y (K_oo symmetric)
        out = y[idx]
        if solve_oo is not None:
            out = out - K_or.T @ solve_oo(y[omitted])
        return out

    return expand, project


def guyan_expansion(
    K: np.ndarray | _SparseMatrix, *, retained: Sequence[int] | np.ndarray, x: np.ndarray
) -> np.ndarray:
    """``T x`` for the Guyan ``T = [I; -K_oo^-1 K_or]``, on a sparse factor of ``K_oo``.

    Parameters
    ----------
    K : (n, n) array_like or scipy.sparse matrix
        Full-model stiffness.
    retained : sequence of int, keyword-only
        The DOFs kept, as for :func:`guyan`.
    x : (n_r,) or (n_r, k) array_like, keyword-only
        Vectors in the retained coordinates (e.g. :func:`guyan_modes`' ``phi``).

    Returns
    -------
    (n,) or (n, k) ndarray
        The full-model vectors: ``x`` at the retained DOFs, the static condensation
        ``-K_oo^-1 K_or x`` at the omitted ones.

    Raises
    ------
    SingularStiffnessError
        As for :func:`guyan`.
    """
    Ks = _sparse_symmetric(K, "K")
    idx = _retained(retained, Ks.shape[0])
    x = as_float_array(x, "x", shape=(idx.size,) if np.ndim(x) == 1 else (idx.size, None))
    return _guyan_maps(Ks, idx)[0](x)


def guyan_modes(
    M: np.ndarray | _SparseMatrix,
    K: np.ndarray | _SparseMatrix,
    *,
    retained: Sequence[int] | np.ndarray,
    n_modes: int,
    sigma: float = 0.0,
) -> NormalModes:
    """The lowest modes of the Guyan-reduced model, on sparse factorizations, T never formed.

    Parameters
    ----------
    M, K : (n, n) array_like or scipy.sparse matrix
        Full-model mass and stiffness (converted to sparse).
    retained : sequence of int, keyword-only
        The DOFs kept, as for :func:`guyan`.
    n_modes : int, keyword-only
        How many modes, at most ``n_r - 2``.
    sigma : float, keyword-only
        Shift, (rad/s)^2, as for :func:`normal_modes`: below zero when the reduced model has
        rigid-body modes.

    Returns
    -------
    NormalModes
        Of ``(K_r, M_r) = (T^T K T, T^T M T)``; ``phi`` is ``(n_r, n_modes)`` in the retained
        coordinates, ``phi^T M_r phi = I``: what ``normal_modes`` of :func:`guyan`'s M and K
        gives, to round-off.

    Raises
    ------
    SingularStiffnessError
        As for :func:`guyan`.

    Notes
    -----
    ``eigsh`` in shift-invert mode needs ``x = (K_r - sigma M_r)^-1 b``. With
    ``A = K - sigma M`` and ``E = K[omitted, :]`` (so that ``E q = 0`` exactly when
    ``q = T q_r``), x is the retained part of the solution of the sparse bordered system

    .. math::

        \\begin{bmatrix} A & E^T \\\\ E & 0 \\end{bmatrix}
        \\begin{bmatrix} q \\\\ \\mu \\end{bmatrix}
        = \\begin{bmatrix} P_r^T b \\\\ 0 \\end{bmatrix}

    (multiply the first row by ``T^T``: ``T^T E^T = 0`` and ``T^T P_r^T = I``), factorized once
    by SuperLU. ``M_r v = T^T M T v`` costs two solves with the sparse factor of ``K_oo``.
    Memory is that of the two sparse factors and ARPACK's ``2 n_modes + 1`` Lanczos vectors.
    """
    Ms, Ks = _sparse_symmetric(M, "M"), _sparse_symmetric(K, "K")
    n = Ms.shape[0]
    if Ks.shape != (n, n):
        raise ShapeError(f"K must have shape ({n}, {n}), got {Ks.shape}")
    idx = _retained(retained, n)
    n_r = idx.size
    n_modes = _mode_count(n_modes, n_r, required=True)
    if n_modes >= n_r - 1:
        raise InputError(f"the sparse solver finds at most n_r - 2 = {n_r - 2} modes")
    omitted = np.setdiff1d(np.arange(n), idx)
    E = scipy.sparse.csr_array(Ks[omitted])  # (n_o, n): the omitted rows of K
    expand, project = _guyan_maps(Ks, idx)

    M_r = scipy.sparse.linalg.LinearOperator(
        (n_r, n_r), matvec=lambda v: project(Ms @ expand(v)), dtype=float)
    K_r = scipy.sparse.linalg.LinearOperator(
        (n_r, n_r), matvec=lambda v: project(Ks @ expand(v)), dtype=float)
    A = scipy.sparse.csc_array(Ks - sigma * Ms)
    bordered = scipy.sparse.csc_array(scipy.sparse.block_array(
        [[A, E.T], [E, None]], format="csc"))
    try:
        lu = scipy.sparse.linalg.splu(bordered)
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise NumericalError(
            f"K_r - sigma M_r is singular at sigma = {sigma:g} (rad/s)^2 ({exc}): shift sigma "
            "off the eigenvalues (below zero for rigid-body modes)") from exc

    def shifted_solve(b: np.ndarray) -> np.ndarray:
        rhs = np.zeros(n + omitted.size)
        rhs[idx] = np.ravel(b)
        return lu.solve(rhs)[idx]

    OPinv = scipy.sparse.linalg.LinearOperator((n_r, n_r), matvec=shifted_solve, dtype=float)
    try:
        lam, phi = scipy.sparse.linalg.eigsh(K_r, k=n_modes, M=M_r, sigma=sigma, which="LM",
                                             OPinv=OPinv)
    except scipy.sparse.linalg.ArpackError as exc:
        raise NumericalError(
            f"the sparse eigensolver found no {n_modes} modes of the Guyan-reduced model about "
            f"sigma = {sigma:g} (rad/s)^2 ({exc})") from exc
    order = np.argsort(lam)
    lam, phi = lam[order], phi[:, order]
    # normalize again against round-off: phi^T M_r phi = I
    Mphi = np.column_stack([M_r @ phi[:, k] for k in range(n_modes)])
    phi = phi / np.sqrt(np.einsum("ik,ik->k", phi, Mphi))
    return NormalModes(omega=np.sqrt(np.clip(lam, 0.0, None)), phi=phi, lam=lam)


def serep(
    M: np.ndarray | _SparseMatrix,
    C: np.ndarray | _SparseMatrix,
    K: np.ndarray | _SparseMatrix,
    K_s: np.ndarray,
    K_D: np.ndarray,
    *,
    retained: Sequence[int] | np.ndarray,
    n_modes: int | None = None,
    recovery: np.ndarray | None = None,
    sigma: float = 0.0,
) -> ReducedModel:
    """SEREP reduction onto the retained DOFs with the lowest ``n_modes`` modes.

    Parameters
    ----------
    M, C, K, K_s, K_D : as for :func:`guyan`
    retained : sequence of int, keyword-only
    n_modes : int, optional, keyword-only
        Modes used (default: as many as retained DOFs, which gives a nonsingular reduced mass).
        With fewer modes the reduced matrices have rank ``n_modes``.
    recovery : (p, n) array_like, optional, keyword-only
    sigma : float, keyword-only
        Shift of the sparse eigensolver (sparse input only; see :func:`normal_modes`). Sparse
        input uses ``eigsh`` when ``3 n_modes < n``, otherwise the dense solver: SEREP with as
        many modes as retained DOFs needs a large part of the spectrum.

    Returns
    -------
    ReducedModel
        With ``T = Phi (Phi_r)^+``; the reduced model's eigenpairs are the full model's first
        ``n_modes`` frequencies with shapes ``Phi_r``. Rigid-body modes are allowed.

    Raises
    ------
    ReductionError
        The modes are not independent at the retained DOFs (e.g. a rigid translation when only
        rotations are retained).
    ValueError
        More modes than retained DOFs.
    """
    Mf, Cf, Kf, K_s, K_D, idx, R = _inputs(M, C, K, K_s, K_D, retained, recovery)
    n_modes = idx.size if n_modes is None else int(n_modes)
    if not 1 <= n_modes <= idx.size:
        raise InputError(f"n_modes must be in 1..{idx.size} (the retained DOFs), got {n_modes}")
    sparse = not isinstance(Mf, np.ndarray)  # _inputs gives CSC arrays for sparse input
    if sparse and 3 * n_modes < Mf.shape[0]:
        phi = normal_modes(Mf, Kf, n_modes=n_modes, sigma=sigma).phi
    elif sparse:
        phi = normal_modes(Mf.toarray(), Kf.toarray(), n_modes=n_modes).phi
    else:
        phi = normal_modes(Mf, Kf, n_modes=n_modes).phi
    phi_r = phi[idx]
    s = np.linalg.svd(phi_r, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        raise ReductionError(
            "the modes are not independent at the retained DOFs (Phi_r is rank deficient, "
            "e.g. a rigid translation seen by no retained rotation); retain other DOFs or use "
            "fewer modes"
        )
    T = phi @ np.linalg.pinv(phi_r)
    return _congruence("serep", idx, T, Mf, Cf, Kf, K_s, K_D, R)
