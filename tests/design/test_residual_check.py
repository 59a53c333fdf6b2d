"""The modes above an identified model's band, put back as pseudo-modes (issue 11).

The truth is the lab example's modal state space (data/lab_example/truth.npz, written by its own
generator): 22 modes below 30 kHz, of which an identified model of the 5-1500 Hz band holds 5.
"""

from __future__ import annotations

import numpy as np
import pytest

from design.analysis.residual import Residual, with_residual

# the voltage-limited full gain the default design file gives on the lab example, V/V
G = np.array([[19.098, 1.634], [-6.459, 10.98]])


@pytest.fixture(scope="module")
def modal(data_dir):
    d = np.load(data_dir / "lab_example" / "truth.npz")
    A, B, C = d["A"], d["B"][:, :2], d["C"][:2]  # actuators in, piezo sensors out
    n = A.shape[0] // 2
    # modal and first order in [q, q'] (generate.py writes it so)
    assert np.array_equal(A[:n, n:], np.eye(n)) and np.array_equal(C[:, :n], np.zeros((2, n)))
    return A, B, C, n


def _truncated(A, B, C, n, k):
    idx = [*range(k), *range(n, n + k)]
    return A[np.ix_(idx, idx)], B[idx], C[:, idx]


def residual_closed_loop(A, B, C, G, D1, *, omega, zeta=0.0):
    Aa, Ba, Ca = with_residual(A, B, C, Residual(D1=D1, omega=omega, band=(5.0, 1500.0),
                                                 zeta=zeta))
    return np.linalg.eigvals(Aa - Ba @ G @ Ca)


def _zeta_of_first(lam, k):
    lam = lam[lam.imag > 0]
    lam = lam[np.argsort(np.abs(lam))]
    return -lam.real / np.abs(lam)


def test_no_residual_is_the_plain_closed_loop(modal):
    A, B, C, n = modal
    A5, B5, C5 = _truncated(A, B, C, n, 5)
    lam = residual_closed_loop(A5, B5, C5, G, np.zeros((2, 2)), omega=1e5)
    assert np.allclose(np.sort_complex(lam), np.sort_complex(np.linalg.eigvals(A5 - B5 @ G @ C5)))


def test_the_exact_residual_puts_the_modes_above_the_band_back(modal):
    """Five modes alone put the strong gain's modes 4-5 at 3 and 8 times the truth's damping;
    with the exact residual of modes 6-22 (sum of c_k b_k / omega_k^2) as pseudo-modes at 4
    times the band's top, within 5 % (what is left: the modes just above the band, 1762 Hz, are
    not quasi-static at 1.2 kHz)."""
    A, B, C, n = modal
    omega = np.sqrt(-np.diag(A[n:, :n]))
    b, c = B[n:], C[:, n:]
    D1 = sum(np.outer(c[:, k], b[k]) / omega[k] ** 2 for k in range(5, n))
    A5, B5, C5 = _truncated(A, B, C, n, 5)
    full = _zeta_of_first(np.linalg.eigvals(A - B @ G @ C), 5)[:5]
    plain = _zeta_of_first(np.linalg.eigvals(A5 - B5 @ G @ C5), 5)[:5]
    assert np.max(np.abs(plain / full - 1)) > 2.0
    lam = residual_closed_loop(A5, B5, C5, G, D1, omega=4 * 2 * np.pi * 1500, zeta=0.005)
    # the pseudo-modes' own closed-loop poles (overdamped) are not the beam's: match by nearest
    truth = np.linalg.eigvals(A - B @ G @ C)
    truth = truth[(truth.imag > 0) & (np.abs(truth) < 2 * np.pi * 1500)]
    beam = [lam[np.argmin(np.abs(lam - p))] for p in truth[np.argsort(np.abs(truth))]]
    zeta = np.array([-p.real / abs(p) for p in beam])
    assert np.allclose(zeta, full, rtol=0.05)


def test_pseudo_modes_add_the_residual_below_them():
    """Their transfer is s omega^2 D1 / (s^2 + 2 zeta omega s + omega^2): s D1 well below."""
    D1 = np.array([[2.0e-5, 3.0e-6], [3.0e-6, 2.1e-5]])
    A, B, C = -np.eye(1), np.zeros((1, 2)), np.zeros((2, 1))
    Aa, Ba, Ca = with_residual(A, B, C, Residual(D1=D1, omega=2 * np.pi * 6000.0,
                                                 band=(5.0, 1500.0), zeta=0.005))
    assert Aa.shape == (5, 5) and np.array_equal(Aa[:1, :1], A)
    # the relative departure from s D1: (f / 6000)^2 + 2 zeta f / 6000, 4.5e-4 at 100 Hz
    for f in (10.0, 100.0):
        s = 2j * np.pi * f
        H = Ca @ np.linalg.solve(s * np.eye(5) - Aa, Ba)
        assert np.allclose(H, s * D1, rtol=5e-4)
