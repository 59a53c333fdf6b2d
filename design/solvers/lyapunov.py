"""Lyapunov equations of one closed-loop matrix, sharing one real Schur form.

Each step of the output-feedback design (Eqs. 55-56) solves two Lyapunov equations with the same
closed-loop matrix ``Ac = A - B G C`` (and, when the Newton method falls back to Hessian-vector
products, two more per product). :class:`SchurLyapunov` factors ``Ac = U T U^T`` once (``T``
quasi-upper-triangular) and then solves each equation with one triangular Sylvester solve
(LAPACK ``trsyl``), so the Schur form -- the expensive part -- is computed once per closed-loop
matrix.

References
----------
R. H. Bartels and G. W. Stewart, "Solution of the matrix equation AX + XB = C", Comm. ACM 15(9),
1972.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

__all__ = ["SchurLyapunov"]


@dataclass(frozen=True)
class SchurLyapunov:
    """Real Schur form of a square matrix, for repeated Lyapunov solves.

    Use :meth:`factor` to build one. The two solve methods count their calls in ``solves``
    (a one-element list, so that a frozen instance can still count).

    Attributes
    ----------
    T : (n, n) ndarray
        Quasi-upper-triangular real Schur factor (standardized: 2x2 blocks have equal diagonals).
    U : (n, n) ndarray
        Orthogonal Schur vectors, ``Ac = U T U^T``.
    solves : list of int
        ``solves[0]`` is the number of Lyapunov solves done with this factorization.
    """

    T: np.ndarray
    U: np.ndarray
    solves: list[int] = field(default_factory=lambda: [0], compare=False, repr=False)

    @classmethod
    def factor(cls, Ac: np.ndarray) -> SchurLyapunov:
        """Schur-factor ``Ac`` (no validation: internal, called on checked matrices)."""
        T, U = scipy.linalg.schur(Ac, output="real")
        return cls(T=T, U=U)

    @property
    def spectral_abscissa(self) -> float:
        """Largest real part of the eigenvalues of ``Ac`` (read off the diagonal of ``T``)."""
        return float(np.max(np.diag(self.T)))

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``Ac`` from the Schur factor."""
        return scipy.linalg.eigvals(self.T)

    def _solve(self, Qm: np.ndarray, trana: str, tranb: str) -> np.ndarray:
        self.solves[0] += 1
        Qt = self.U.T @ Qm @ self.U
        X, scale, info = lapack.dtrsyl(self.T, self.T, -Qt, trana=trana, tranb=tranb)
        if info < 0:  # pragma: no cover - argument error inside LAPACK
            raise RuntimeError(f"LAPACK dtrsyl argument {-info} is invalid")
        # info == 1: eigenvalues of Ac and -Ac nearly coincide (Ac on the edge of stability);
        # the perturbed solution LAPACK returns is still the best available.
        X = self.U @ (X / scale) @ self.U.T
        return 0.5 * (X + X.T)

    def solve_observability(self, Q: np.ndarray) -> np.ndarray:
        """Solve ``Ac^T X + X Ac + Q = 0`` (the cost equation, Eq. 55)."""
        return self._solve(Q, "T", "N")

    def solve_controllability(self, Q: np.ndarray) -> np.ndarray:
        """Solve ``Ac X + X Ac^T + Q = 0`` (the multiplier equation, Eq. 56a)."""
        return self._solve(Q, "N", "T")
