"""Guyan condensation (Eq. 40) and SEREP: exactness where each is exact, and their failures."""

from __future__ import annotations

import numpy as np
import pytest

from ident.fe.beam import build_fe, build_model
from ident.fe.description import DescriptionError, load_description, parse_description
from ident.fe.reduction import ReductionError, SingularStiffnessError, guyan, normal_modes, serep


@pytest.fixture(scope="module")
def paper_raw(data_dir):
    return load_description(data_dir / "beam" / "paper_beam.toml").to_dict()


@pytest.fixture(scope="module")
def full(paper_raw):
    """The paper's beam on a refined mesh (11 elements), with some damping, as full matrices."""
    fe = build_fe(parse_description({**paper_raw, "mesh": {"max_element_length": 0.025}}))
    M, K = fe.assemble()
    C = 3.0 * M + 2e-6 * K
    R = fe.output_rows
    return fe, M, C, K, R


def _reduce(method, fe, M, C, K, R, **kw):
    f = {"guyan": guyan, "serep": serep}[method]
    return f(M, C, K, fe.K_s, fe.K_D, retained=fe.rotation_dofs, recovery=R, **kw)


def test_guyan_static_stiffness_is_exact(full):
    fe, M, C, K, R = full
    red = _reduce("guyan", fe, M, C, K, R)
    a = fe.rotation_dofs
    # the reduced flexibility equals the full one at the retained DOFs: moments applied at the
    # rotations only give the same rotations (K_r^-1 = (K^-1)_aa), independent of the algebra
    flex_full = np.linalg.inv(K)[np.ix_(a, a)]
    np.testing.assert_allclose(np.linalg.inv(red.K), flex_full, rtol=1e-9,
                               atol=1e-12 * np.abs(flex_full).max())
    # and the recovery matrix T reproduces the whole static solution, translations included
    F = np.zeros((K.shape[0], a.size))
    F[a, np.arange(a.size)] = 1.0
    q_full = np.linalg.solve(K, F)
    q_r = np.linalg.solve(red.K, np.eye(a.size))
    np.testing.assert_allclose(red.T @ q_r, q_full, rtol=1e-9, atol=1e-12 * np.abs(q_full).max())
    np.testing.assert_allclose(red.recovery, R @ red.T, rtol=1e-14)
    # C and the piezo matrices are transformed by the same congruence; on the rotations T = I
    np.testing.assert_allclose(red.C, 3.0 * red.M + 2e-6 * red.K, rtol=1e-10,
                               atol=1e-12 * np.abs(red.C).max())
    np.testing.assert_array_equal(red.T[a], np.eye(a.size))
    np.testing.assert_allclose(red.K_s, fe.K_s[:, a], rtol=0, atol=0)
    np.testing.assert_allclose(red.K_D, fe.K_D[a], rtol=0, atol=0)


def test_guyan_frequencies_bound_the_full_model_from_above(full):
    fe, M, C, K, R = full
    red = _reduce("guyan", fe, M, C, K, R)
    w_full = normal_modes(M, K).omega[:5]
    w_red = normal_modes(red.M, red.K).omega[:5]
    # Guyan is a Rayleigh-Ritz projection: each reduced frequency is at or above the full one
    assert np.all(w_red >= w_full * (1 - 1e-12))


@pytest.mark.parametrize("left", ["clamped", "free"])
def test_serep_reproduces_the_retained_modes(paper_raw, full, left):
    fe, M, C, K, R = full
    retained = fe.rotation_dofs
    if left == "free":
        # free-free: two rigid-body modes, which SEREP handles when the retained DOFs see them
        # (the rigid translation has no rotation: retain w_0 as well)
        raw = {**paper_raw, "mesh": {"max_element_length": 0.025},
               "boundary": {"left": {"type": "free"}, "right": {"type": "free"}}}
        fe = build_fe(parse_description(raw))
        M, K = fe.assemble()
        C, R = np.zeros_like(M), fe.output_rows
        retained = np.append(fe.rotation_dofs, fe.dof_labels.index("w_0"))
    red = serep(M, C, K, fe.K_s, fe.K_D, retained=retained, recovery=R)
    n_a = retained.size
    full_modes = normal_modes(M, K, n_modes=n_a)
    red_modes = normal_modes(red.M, red.K)
    # exact up to the eigensolvers' round-off: eigenvalues to 1e-9 of the largest retained one
    np.testing.assert_allclose(red_modes.lam, full_modes.lam, rtol=1e-9,
                               atol=1e-9 * full_modes.lam.max())
    # flexible mode shapes: the reduced ones are the full ones at the retained DOFs, and T
    # expands them back to the full shapes (MAC = 1 to round-off)
    flexible = slice(2 if left == "free" else 0, n_a)
    phi_full = full_modes.phi[:, flexible]
    phi_exp = red.T @ red_modes.phi[:, flexible]
    mac = (np.einsum("ik,ik->k", phi_full, phi_exp) ** 2
           / (np.einsum("ik,ik->k", phi_full, phi_full) * np.einsum("ik,ik->k", phi_exp, phi_exp)))
    assert np.all(mac > 1 - 1e-9), mac


def test_guyan_refuses_rigid_body_motion(paper_raw):
    raw = {**paper_raw, "boundary": {"left": {"type": "free"}, "right": {"type": "free"}}}
    desc = parse_description(raw, source="free.toml")
    fe = build_fe(desc)
    M, K = fe.assemble()
    with pytest.raises(SingularStiffnessError, match="K_oo"):
        guyan(M, np.zeros_like(M), K, fe.K_s, fe.K_D, retained=fe.rotation_dofs)
    with pytest.raises(DescriptionError, match=r"^free\.toml: boundary: the structure has "
                       r"rigid-body modes \(left free, right free\)"):
        build_model(desc, reduction="guyan")
    # SEREP onto the rotations cannot see the rigid translation either; the full model is fine
    with pytest.raises(ReductionError, match="not independent at the retained DOFs"):
        serep(M, np.zeros_like(M), K, fe.K_s, fe.K_D, retained=fe.rotation_dofs)
    with pytest.raises(DescriptionError, match=r"^free\.toml: boundary: the structure has "
                       r"rigid-body modes"):
        build_model(desc, reduction="serep")
    assert build_model(desc, reduction="none").n_dof == fe.n_dof
    # a translational spring removes the rigid translation; the pinned-free beam's rigid rotation
    # leaves K_oo nonsingular: both condense
    springs = {**raw, "boundary": {"left": {"type": "spring", "translational_stiffness": 100.0},
                                   "right": {"type": "free"}}}
    pinned = {**raw, "boundary": {"left": {"type": "pinned"}, "right": {"type": "free"}}}
    for r in (springs, pinned):
        model = build_model(parse_description(r), reduction="guyan")
        assert model.n_dof == 6


def test_reduction_input_errors(full):
    fe, M, C, K, _ = full
    with pytest.raises(ValueError, match="retained must be distinct DOF indices"):
        guyan(M, C, K, fe.K_s, fe.K_D, retained=[1, 1])
    with pytest.raises(ValueError, match="retained must be a non-empty"):
        guyan(M, C, K, fe.K_s, fe.K_D, retained=[])
    with pytest.raises(ValueError, match=r"n_modes must be in 1\.\.11"):
        serep(M, C, K, fe.K_s, fe.K_D, retained=fe.rotation_dofs, n_modes=12)
    with pytest.raises(ValueError, match="K must have shape"):
        guyan(M, C, K[:-1], fe.K_s, fe.K_D, retained=[1])
    with pytest.raises(ValueError, match="n_modes applies to reduction='serep' only"):
        build_model(fe.description, n_modes=3)


def test_normal_modes_of_a_mass_matrix_not_definite_is_a_numerical_error():
    from ident.foundation.errors import NumericalError

    M = np.array([[1.0, 1.0], [1.0, 1.0]])  # eigenvalues 0 and 2
    with pytest.raises(NumericalError, match=r"the mass matrix M is not positive definite to "
                       r"working precision \(.*\); its eigenvalues span \S+ \.\. 2:"):
        normal_modes(M, np.eye(2))
