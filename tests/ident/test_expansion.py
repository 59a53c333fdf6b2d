"""Mode pairing and the expansion of measured shapes (SEREP, dynamic) to all model DOFs."""

import numpy as np
import pytest
import scipy.linalg

from ident.fe.reduction import guyan
from ident.modal.expansion import expand_dynamic, expand_serep, pair_modes
from ident.modal.extraction import mac

# Expansions of exact data are exact up to rounding: a relative 1e-10 leaves room for the
# condition of the small solves (below 1e4 here) times the float64 rounding of ~1e-16.
EXACT = 1e-10


def _spring_chain(n: int, rng: np.random.Generator):
    """Fixed-free spring-mass chain with non-proportional damping: (M, C, K)."""
    M = np.diag(rng.uniform(1.0, 2.0, n))
    k = rng.uniform(50.0, 150.0, n)
    K = np.diag(k + np.append(k[1:], 0.0)) - np.diag(k[1:], 1) - np.diag(k[1:], -1)
    C = 0.002 * K
    C[0, 0] += 0.5
    return M, C, K


def test_pair_modes_recovers_a_permutation():
    rng = np.random.default_rng(1)
    ref = np.linalg.qr(rng.standard_normal((6, 4)))[0]
    perm = np.array([2, 0, 3, 1])
    pairing = pair_modes(ref[:, perm] * (1 + 0.5j), ref)
    assert pairing.index.tolist() == perm.tolist()
    assert np.allclose(pairing.mac, 1.0, rtol=0, atol=1e-12)
    assert pairing.mac_matrix.shape == (4, 4)


def test_serep_expansion_is_exact_for_combinations_of_the_modes():
    rng = np.random.default_rng(2)
    M, _, K = _spring_chain(8, rng)
    _, Phi = scipy.linalg.eigh(K, M)
    Phi = Phi[:, :3]
    measured = [1, 4, 6, 7]
    full = Phi @ (rng.standard_normal((3, 2)) + 1j * rng.standard_normal((3, 2)))
    out = expand_serep(full[measured], Phi, measured)
    assert np.allclose(out, full, rtol=0, atol=EXACT * np.abs(full).max())
    # a shape outside the span: the SEREP fit smooths it, keep_measured puts the data back
    noisy = full[measured] + 0.01 * rng.standard_normal((4, 2))
    assert not np.allclose(expand_serep(noisy, Phi, measured)[measured], noisy, atol=1e-6)
    kept = expand_serep(noisy, Phi, measured, keep_measured=True)
    assert np.array_equal(kept[measured], noisy.astype(complex))


def test_dynamic_expansion_recovers_an_exact_complex_mode():
    rng = np.random.default_rng(3)
    M, C, K = _spring_chain(7, rng)
    n = 7
    Z, I = np.zeros((n, n)), np.eye(n)
    w, V = scipy.linalg.eig(np.block([[Z, I], [-K, -C]]), np.block([[I, Z], [Z, M]]))
    pick = np.flatnonzero(w.imag > 0)[:3]
    lam, phi = w[pick], V[:n, pick]
    measured = [0, 3, 6]
    out = expand_dynamic(phi[measured], lam, M, C, K, measured)
    # D(lam) phi = 0 row by row, so the unmeasured part solves D_ss phi_s = -D_sm phi_m exactly
    assert np.allclose(out, phi, rtol=0, atol=EXACT * np.abs(phi).max())


def test_dynamic_expansion_at_zero_is_guyan():
    rng = np.random.default_rng(4)
    M, C, K = _spring_chain(6, rng)
    measured = [1, 3, 5]
    shapes = rng.standard_normal((3, 2))
    T = guyan(M, C, K, np.zeros((1, 6)), np.zeros((6, 1)), retained=measured).T
    out = expand_dynamic(shapes, [0.0, 0.0], M, C, K, measured)
    assert np.allclose(out, T @ shapes, rtol=0, atol=EXACT * np.abs(T @ shapes).max())


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda Phi: expand_serep(np.ones((2, 1)), Phi, [0, 1]), "at most as many a-priori modes"),
        (lambda Phi: expand_serep(np.ones((3, 1)), Phi, [0, 1, 1]), "distinct DOF indices"),
        (lambda Phi: expand_serep(np.ones((3, 1)), Phi, [0, 1, 9]), "distinct DOF indices"),
        (lambda Phi: expand_serep(np.ones((2, 1)), Phi, [0, 1, 2]), "phi_m must have 3 rows"),
        (
            lambda Phi: expand_serep(np.ones((3, 1)), np.ones((8, 3)), [0, 1, 2]),
            "not independent at the measured DOFs",
        ),
        (lambda Phi: pair_modes(np.ones(3), np.ones(4)), "phi_ref must have 3 rows"),
    ],
)
def test_bad_expansion_input_is_named(call, match):
    Phi = np.linalg.qr(np.random.default_rng(5).standard_normal((8, 3)))[0]
    with pytest.raises(ValueError, match=match):
        call(Phi)


def test_dynamic_expansion_at_a_resonance_of_the_held_model_is_an_error():
    M = np.eye(3)
    K = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    # DOFs 1, 2 with DOF 0 held: K_ss = [[2, -1], [-1, 2]], eigenvalues 1 and 3; lam = i
    with pytest.raises(ValueError, match="is singular"):
        expand_dynamic(np.ones((1, 1)), [1j], M, np.zeros((3, 3)), K, [0])


def test_coordinates_from_outputs_round_trip(data_dir):
    """Shapes measured at the translations of a Guyan-reduced beam give back its rotations."""
    from ident.fe.beam import build_model
    from ident.fe.description import load_description
    from ident.modal.expansion import coordinates_from_outputs

    model = build_model(load_description(data_dir / "beam" / "paper_beam.toml"))
    A = model.state_space().A
    lam, X = np.linalg.eig(A)
    keep = lam.imag > 0
    q = X[: model.n_dof, keep]  # complex shapes in the rotations
    labels = ["w_1", "w_2", "w_3", "w_4", "w_5", "pair1_sensor", "pair2_sensor"]
    rows = [model.recovery[model.recovery_labels.index(s)] for s in labels[:5]]
    W = np.vstack([np.asarray(rows), model.K_s])
    phi_m = W @ q * (1.7 - 0.3j)  # any common complex factor (velocity shapes carry lam)
    back = coordinates_from_outputs(model, phi_m, labels)
    # exact data through a full-rank W: MAC 1 to rounding (W's condition number ~1e3)
    assert np.allclose(np.diag(mac(back, q)).real, 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="determine only 2 of the model's 5 coordinates"):
        coordinates_from_outputs(model, phi_m[5:], labels[5:])
    with pytest.raises(ValueError, match="'w_9' is neither a recovery DOF"):
        coordinates_from_outputs(model, phi_m[:1], ["w_9"])
