"""Rayleigh-Ritz refinement of beam modes from element strain energies (round-off of fine meshes).

The assembled stiffness of Hermite beam elements is a sum of entries of order ``EI / h^3`` whose
quadratic form on a smooth mode cancels to ``omega^2`` times the mass: the rounding of the
assembled entries alone moves the first eigenvalue by about ``eps N^4`` (relative; the
condition number of a fourth-order operator), whatever eigensolver is used. The same quadratic
form written as a sum of squares of element curvatures has no such cancellation: on an element
of length L with DOFs ``(w_a, theta_a, w_b, theta_b)`` the curvature ``w''`` is linear and

.. math::

    \\phi_e^T K^e \\phi_e = EI \\int_0^L (w'')^2 dx
    = \\frac{EI}{L} (\\theta_b - \\theta_a)^2
    + \\frac{12 EI}{L^3} \\Big(w_b - w_a - \\frac{L}{2} (\\theta_a + \\theta_b)\\Big)^2

(the mean curvature and its slope), each computed from differences of neighbouring DOFs with a
relative error of order ``eps N``. :func:`rayleigh_ritz` projects the stiffness (as these sums
of squares, ``K_hat = S^T S``) and the mass onto the eigenvectors an eigensolver returned and
solves the small eigenproblem: the Ritz values are second order in the eigenvectors' error, so
an eigenvector a few 1e-6 off (the eigensolver's, on a stiffness rounded at 1e-5) gives
frequencies to about 1e-12 (benchmarks/bench_beam.py, docs/beam-description.md). The cost is
``O(n k^2)`` for k vectors of n DOFs.

References
----------
B. N. Parlett, *The Symmetric Eigenvalue Problem*, SIAM 1998, sections 11.4 (Rayleigh-Ritz) and
4.6 (the Rayleigh quotient's error is quadratic in the vector's).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import scipy.linalg
import scipy.sparse

from ident.fe.reduction import NormalModes
from ident.foundation.validation import as_float_array

__all__ = ["BeamElements", "element_strains", "rayleigh_ritz"]


class BeamElements(Protocol):
    """What the refinement reads of a :class:`~ident.fe.beam.BeamFE` (which it is, in practice;
    a protocol, so that this module does not import the one that uses it)."""

    @property
    def n_dof(self) -> int: ...

    @property
    def n_nodes(self) -> int: ...

    @property
    def free_dofs(self) -> np.ndarray: ...

    @property
    def element_dofs(self) -> np.ndarray: ...

    @property
    def element_length(self) -> np.ndarray: ...

    @property
    def EI(self) -> np.ndarray: ...

    @property
    def K_support(self) -> scipy.sparse.csr_array: ...

    def assemble(self, *, sparse: Any) -> Any: ...


def element_strains(fe: BeamElements, q: np.ndarray) -> np.ndarray:
    """Square roots of the element strain energies: ``q^T K_elements q = ||S||^2`` per column.

    Parameters
    ----------
    fe : BeamFE
        (or any :class:`BeamElements`)
    q : (n_dof,) or (n_dof, k) array_like
        Vectors on the free DOFs (m for ``w_i``, rad for ``theta_i``).

    Returns
    -------
    S : (2 n_el, k) ndarray
        ``sqrt(EI_e / L_e) (theta_b - theta_a)`` of every element, then
        ``sqrt(12 EI_e / L_e^3) (w_b - w_a - L_e (theta_a + theta_b) / 2)``, sqrt(N m): the
        element stiffness sum ``sum_e q_e^T K^e q_e`` (supports excluded) of columns i and j is
        ``S[:, i] @ S[:, j]``.
    """
    q2 = as_float_array(q, "q", shape=(fe.n_dof,) if np.ndim(q) == 1 else (fe.n_dof, None))
    Q = q2.reshape(fe.n_dof, -1)
    full = np.zeros((2 * fe.n_nodes, Q.shape[1]))
    full[fe.free_dofs] = Q  # constrained DOFs are zero
    d = fe.element_dofs
    w_a, t_a, w_b, t_b = (full[d[:, i]] for i in range(4))
    L = fe.element_length[:, None]
    EI = fe.EI[:, None]
    mean = np.sqrt(EI / L) * (t_b - t_a)  # EI L (mean curvature)^2
    slope = np.sqrt(12 * EI / L**3) * ((w_b - w_a) - 0.5 * L * (t_a + t_b))
    return np.concatenate([mean, slope])


def rayleigh_ritz(fe: BeamElements, q: np.ndarray, phi: np.ndarray | None = None) -> NormalModes:
    """Refine computed modes by Rayleigh-Ritz with the stiffness as element strain energies.

    Parameters
    ----------
    fe : BeamFE
    q : (n_dof, k) array_like
        Approximate modes on the free DOFs (e.g. from ``eigsh``; for a reduced model, its modes
        expanded, ``T phi``), linearly independent.
    phi : (n_q, k) array_like, optional
        The same modes in the model's coordinates (``q = T phi``); default ``q``.

    Returns
    -------
    NormalModes
        ``lam`` the Ritz values of ``(K, M)`` on ``span(q)`` (K as :func:`element_strains` plus
        the supports, M as assembled: neither has a cancellation), ``omega = sqrt(lam)``;
        ``phi`` the Ritz vectors in the model's coordinates, mass-normalized, each signed like
        the input vector it refines. On ``span(T phi)`` these are the Ritz values of the
        reduced model ``(T^T K T, T^T M T)``.
    """
    Q = as_float_array(q, "q", shape=(fe.n_dof, None))
    P = Q if phi is None else as_float_array(phi, "phi", shape=(None, Q.shape[1]))
    S = element_strains(fe, Q)
    M, _ = fe.assemble(sparse=True)
    K_hat = S.T @ S + Q.T @ (fe.K_support @ Q)
    M_hat = Q.T @ (M @ Q)
    lam, Y = scipy.linalg.eigh(0.5 * (K_hat + K_hat.T), 0.5 * (M_hat + M_hat.T))
    # the Ritz vector nearest each input keeps its sign (eigh's signs are arbitrary)
    Y = Y * np.where(np.diag(Y) < 0, -1.0, 1.0)
    return NormalModes(omega=np.sqrt(np.clip(lam, 0.0, None)), phi=P @ Y, lam=lam)
