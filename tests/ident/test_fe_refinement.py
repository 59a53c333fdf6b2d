"""Rayleigh-Ritz refinement of beam frequencies from element strain energies (issue 15).

Truths: the Euler-Bernoulli cantilever's closed form (roots of cos x cosh x + 1 = 0, found here
with brentq and checked against the digits Blevins prints), with the Hermite element's h^4
discretization error estimated on a coarse mesh; the same beam described two ways (mirrored, and
with E and rho scaled together), whose assembled matrices round differently; and the element
stiffness matrices themselves for the energy identity.
"""

from __future__ import annotations

import math
import tomllib
import warnings

import numpy as np
import pytest
from scipy.optimize import brentq
from uniform_beam import EI, LENGTH, RHOA, cantilever_toml

from ident.fe.beam import MeshRoundoffWarning, build_fe, build_model, model_modes
from ident.fe.description import load_description, parse_description
from ident.fe.reduction import guyan, guyan_expansion
from ident.fe.refinement import element_strains, rayleigh_ritz


def _beam(n_elements: int, *, mirrored: bool = False, scale: float = 1.0):
    """The uniform aluminium cantilever (clamped at x = 0, or mirrored: clamped at x = L)."""
    text = cantilever_toml(LENGTH / n_elements, mirrored=mirrored, scale=scale)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRoundoffWarning)
        return build_fe(parse_description(tomllib.loads(text), source="uniform.toml"))


def _cantilever_omega(n: int = 5) -> np.ndarray:
    """Closed form: omega_i = (lambda_i L)^2 sqrt(EI / (rho A L^4)), rad/s."""
    f = lambda x: math.cos(x) * math.cosh(x) + 1  # noqa: E731
    roots = np.array([brentq(f, (k + 0.5) * math.pi - 0.6, (k + 0.5) * math.pi + 0.6,
                             xtol=1e-15, rtol=4 * np.finfo(float).eps) for k in range(n)])
    # R. D. Blevins, Formulas for Natural Frequency and Mode Shape (1979), Table 8-1, clamped-
    # free, printed to 9 digits
    blevins = [1.87510407, 4.69409113, 7.85475744, 10.9955407, 14.1371684]
    np.testing.assert_allclose(roots, blevins, rtol=6e-9)
    return roots**2 * math.sqrt(EI / (RHOA * LENGTH**4))


def _modes(fe, reduction: str = "none", *, refine: bool = True) -> np.ndarray:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshRoundoffWarning)
        return model_modes(fe, reduction=reduction, n_modes=5, refine=refine).omega


def test_element_strains_are_the_element_stiffness_quadratic_form():
    # the paper's beam with its patches stiffening the elements they cover (EI varies) and a
    # refined non-uniform mesh
    d = load_description("data/beam/paper_beam.toml").to_dict()
    d["model"] = {"include_patch_mass": True, "include_patch_stiffness": True}
    d["mesh"] = {"max_element_length": 0.02}
    fe = build_fe(parse_description(d))
    assert np.ptp(fe.EI) > 0.1 * fe.EI.min() and np.ptp(fe.element_length) > 0
    q = np.random.default_rng(3).standard_normal((fe.n_dof, 4))
    S = element_strains(fe, q)
    _, K = fe.assemble(sparse=True)  # no springs here: K is the element sum
    expected = q.T @ (K @ q)
    # random vectors: no cancellation either way, agreement to rounding
    np.testing.assert_allclose(S.T @ S, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(element_strains(fe, q[:, 0])[:, 0], S[:, 0], rtol=0, atol=0)


def test_refined_frequencies_of_a_fine_mesh_equal_the_closed_form():
    exact = _cantilever_omega()
    # the discretization error (FE above the closed form: Rayleigh-Ritz) falls as h^4; estimate
    # it on 40 elements, where round-off (~2e-17 40^4 = 5e-11 unrefined) is far below it
    # (3e-9 on mode 1, 1e-5 on mode 5)
    e40 = _modes(_beam(40)) / exact - 1
    assert np.all(e40 > 0)
    n = 1000
    predicted = e40 * (40 / n) ** 4  # 9e-15 (mode 1) to 3e-11 (mode 5)
    fe = _beam(n)
    refined = _modes(fe) / exact - 1
    # measured |refined - predicted| <= 3e-15 + 0.6 % (the h^6 term); unrefined is ~1e-5 off
    np.testing.assert_allclose(refined, predicted, rtol=0.05, atol=1e-12)
    unrefined = _modes(fe, refine=False) / exact - 1
    assert abs(unrefined[0]) > 1e-7, unrefined  # the round-off the refinement removes


@pytest.mark.parametrize("reduction", ["none", "guyan"])
def test_refined_frequencies_are_insensitive_to_the_assembly_roundoff(reduction):
    # the same beam three ways: the assembled stiffness rounds differently in each (mirrored:
    # the DOFs in the other order; E and rho times 3: the same frequencies, other roundings)
    n = 1000
    beams = [_beam(n), _beam(n, mirrored=True), _beam(n, scale=3.0)]
    refined = np.array([_modes(fe, reduction) for fe in beams])
    unrefined = np.array([_modes(fe, reduction, refine=False) for fe in beams])
    spread = lambda w: np.max(np.abs(w / w[0] - 1), axis=0)  # noqa: E731
    # measured: refined within 1e-14 (full) and 2e-12 (Guyan), unrefined 8e-5 apart on mode 1
    assert np.all(spread(refined) < 1e-10), spread(refined)
    assert spread(unrefined)[0] > 1e-7, spread(unrefined)


def test_refinement_leaves_normal_meshes_unchanged_beyond_roundoff():
    fe = build_fe(load_description("data/beam/paper_beam.toml"))  # 5 elements, dense path
    for reduction in ("guyan", "serep", "none"):
        refined = model_modes(fe, reduction=reduction, n_modes=4)
        raw = model_modes(fe, reduction=reduction, n_modes=4, refine=False)
        # to the unrefined values' own round-off (measured 2e-11 on Guyan's first mode: the
        # congruence T^T K T cancels), far below the 1e-3 of a changed model
        np.testing.assert_allclose(refined.omega, raw.omega, rtol=1e-10)
        # the Ritz vectors are the eigenvectors, same signs, mass-normalized
        np.testing.assert_allclose(refined.phi, raw.phi, atol=1e-9 * np.abs(raw.phi).max())
    model = build_model(load_description("data/beam/paper_beam.toml"), reduction="guyan")
    phi = model_modes(fe, reduction="guyan", n_modes=4).phi
    np.testing.assert_allclose(phi.T @ model.M @ phi, np.eye(4), atol=1e-12)


def test_rayleigh_ritz_on_guyan_expansion_is_the_reduced_model():
    fe = _beam(30)
    _, Ks = fe.assemble(sparse=True)
    M, K = fe.assemble()
    red = guyan(M, np.zeros_like(M), K, fe.K_s, fe.K_D, retained=fe.rotation_dofs)
    x = np.random.default_rng(5).standard_normal((fe.rotation_dofs.size, 3))
    T_x = guyan_expansion(Ks, retained=fe.rotation_dofs, x=x)
    np.testing.assert_allclose(T_x, red.T @ x, rtol=1e-10, atol=1e-12 * np.abs(T_x).max())
    # Ritz values on span(T x) are those of (x^T K_r x, x^T M_r x)
    ritz = rayleigh_ritz(fe, T_x, x)
    lam = np.linalg.eigvalsh(np.linalg.solve(np.linalg.cholesky(x.T @ red.M @ x),
                                             np.linalg.solve(np.linalg.cholesky(
                                                 x.T @ red.M @ x), x.T @ red.K @ x).T))
    np.testing.assert_allclose(ritz.lam, np.sort(lam), rtol=1e-9)
    np.testing.assert_allclose(ritz.phi.T @ red.M @ ritz.phi, np.eye(3), atol=1e-9)
