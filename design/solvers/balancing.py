"""Diagonal state scaling by powers of 2 that balances a state matrix.

The paper's ``A`` (Eq. 50) mixes rotations and their rates: its rows differ by ``omega^2``, up to
1e8 for the paper's beam. In the coordinates ``x = D x~`` with ``D = diag(d)`` chosen by
``scipy.linalg.matrix_balance`` (powers of 2, so the change of coordinates is exact in floating
point), ``A~ = D^-1 A D`` has rows and columns of comparable norm, and Lyapunov and Riccati
solutions, matrix exponentials and Kalman filters computed there keep far more digits.

References
----------
B. N. Parlett and C. Reinsch, "Balancing a matrix for calculation of eigenvalues and
eigenvectors", Numerische Mathematik 13, 1969.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["balancing_scale"]


def balancing_scale(A: np.ndarray) -> np.ndarray:
    """Powers of 2 ``d`` with ``D^-1 A D`` balanced, ``D = diag(d)`` (``x = D x~``).

    Parameters
    ----------
    A : (n, n) ndarray
        Square state (or transition) matrix, already validated.

    Returns
    -------
    d : (n,) ndarray
        The scaling; ``A~ = A * np.outer(1 / d, d)``, ``B~ = B / d[:, None]``,
        ``C~ = C * d[None, :]``, ``Q~ = Q * np.outer(d, d)``.

    Examples
    --------
    >>> import numpy as np
    >>> balancing_scale(np.array([[0.0, 1.0], [-1e8, -1.0]])).tolist()
    [0.0001220703125, 1.0]
    """
    _, (d, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return d
