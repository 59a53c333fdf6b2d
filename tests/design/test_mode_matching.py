"""Mode matching by eigenvector participation: the participation scores against their
definition, and a closed loop whose modes cross in frequency matched by their vectors."""

from __future__ import annotations

import numpy as np

from design.analysis.mode_matching import _participation, match_modes


def _oscillator(w: float, z: float) -> np.ndarray:
    return np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])


def test_participation_is_the_sum_over_each_block_to_the_last_bit():
    """Each score is eta[np.ix_(mode, unit)].sum() / unit.size, bit for bit (the greedy order
    at a tie depends on it): pairs and single members in every combination, and a mode of
    three members (a repeated eigenvalue), which takes the plain loop."""
    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(1, 9))
        eta = rng.random((n, n)) * 10.0 ** rng.uniform(-3, 3, (n, n))
        cuts = []
        for _ in range(2):
            order = rng.permutation(n)
            groups, i = [], 0
            while i < n:
                size = 1 if i == n - 1 else int(rng.integers(1, 4 if trial % 5 == 0 else 3))
                groups.append(np.sort(order[i:i + size]))
                i += size
            cuts.append(groups)
        modes, units = cuts
        want = np.array([[eta[np.ix_(m, u)].sum() / u.size for m in modes] for u in units])
        got = _participation(eta, modes, units)
        assert got.shape == want.shape and np.array_equal(got, want), trial


def test_modes_that_cross_in_frequency_keep_their_numbers():
    """A closed loop that moves mode 1 above mode 2 in frequency (each vector unchanged): each
    reference mode gets its own pair back, not the pair next in frequency."""
    A = np.zeros((4, 4))
    A[:2, :2], A[2:, 2:] = _oscillator(10.0, 0.01), _oscillator(20.0, 0.02)
    lam, V = np.linalg.eig(A)
    moved = np.where(np.abs(lam) < 15.0, lam * 3.0, lam)  # mode 1: 10 -> 30 rad/s
    A_cl = (V @ np.diag(moved) @ np.linalg.inv(V)).real
    match = match_modes(A, A_cl)
    assert np.allclose(match.omega_ref, [10.0, 20.0])
    assert np.allclose(match.omega, [30.0, 20.0])  # by rank in frequency it would be [20, 30]
    assert np.allclose(match.zeta, [0.01, 0.02])
