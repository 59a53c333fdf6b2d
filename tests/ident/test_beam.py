"""The beam FE model against Euler-Bernoulli closed forms, and the paper's beam as a model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from ident.fe.beam import (
    beam_element_mass,
    beam_element_stiffness,
    build_fe,
    build_model,
    hermite_shape,
)
from ident.fe.description import load_description, parse_description
from ident.foundation.provenance import file_sha256

L = 0.2286  # the paper's beam: 22.86 cm, 1.65 x 0.44 cm aluminium (data/beam/paper_beam.toml)
E, RHO, B, T = 68.9e9, 2700.0, 0.0165, 0.0044
EI, RHOA = E * B * T**3 / 12, RHO * B * T
OMEGA_REF = math.sqrt(EI / (RHOA * L**4))  # omega_n = (beta_n L)^2 * OMEGA_REF


@pytest.fixture(scope="module")
def paper_raw(data_dir):
    return load_description(data_dir / "beam" / "paper_beam.toml").to_dict()


def _bare(raw, left, right, n_elements=None, **extra):
    """The paper's beam without patches, with other supports and a uniform mesh."""
    d = {k: v for k, v in raw.items() if k != "patches"}
    d["boundary"] = {"left": left, "right": right}
    if n_elements:
        d["mesh"] = {"max_element_length": L / n_elements}
    d.update(extra)
    return parse_description(d)


def _roots(f, printed):
    """Roots of a characteristic equation, refined from printed values to full precision."""
    return np.array([brentq(f, x - 0.3, x + 0.3, xtol=1e-14) for x in printed])


CANTILEVER = (1.8751, 4.6941, 7.8548, 10.9955, 14.1372)  # issue 3 / textbook beta_n L
FREE_FREE = (4.7300, 7.8532, 10.9956, 14.1372, 17.2788)
CASES = {
    # supports, beta_n L of the first five flexible modes, number of rigid-body modes
    "cantilever": (("clamped", "free"),
                   _roots(lambda x: math.cos(x) * math.cosh(x) + 1, CANTILEVER), 0),
    "free-free": (("free", "free"),
                  _roots(lambda x: math.cos(x) * math.cosh(x) - 1, FREE_FREE), 2),
    "pinned-pinned": (("pinned", "pinned"), np.pi * np.arange(1, 6), 0),
}


def test_closed_form_roots_match_the_printed_values():
    # printed to 5 significant digits: the refined roots round to them
    for printed, (_, roots, _) in ((CANTILEVER, CASES["cantilever"]),
                                   (FREE_FREE, CASES["free-free"])):
        assert np.all(np.abs(roots - np.array(printed)) <= 0.6e-4)


def _errors(raw, case, n_elements, solver="dense"):
    (left, right), beta_l, n_rigid = CASES[case]
    fe = build_fe(_bare(raw, {"type": left}, {"type": right}, n_elements))
    modes = fe.normal_modes(5 + n_rigid, solver=solver)
    return modes, modes.omega[n_rigid:] / (beta_l**2 * OMEGA_REF) - 1


@pytest.mark.parametrize("case", list(CASES))
def test_first_five_frequencies_within_0p1_percent_at_20_elements(paper_raw, case):
    _, err = _errors(paper_raw, case, 20)
    # acceptance: 0.1 %; the reference roots are exact to 1e-14, so the tolerance is all FE error
    assert np.all(np.abs(err) < 1e-3), err
    # consistent mass with conforming elements is a Rayleigh-Ritz bound: never below the exact
    # (the smallest error here, ~5e-8, is far above the eigensolver's round-off, ~1e-12)
    assert np.all(err > 0), err


@pytest.mark.parametrize("case", list(CASES))
def test_error_falls_as_h_to_the_fourth(paper_raw, case):
    errs = np.array([_errors(paper_raw, case, n)[1] for n in (10, 20, 40)])
    # observed order log2(e_h / e_h/2) of modes 3-5 (large enough to stay clear of round-off);
    # theory for Hermite cubics: h^(2(p+1-m)) = h^4 for omega^2, and so for omega. The O(h^6)
    # term makes the coarse pair approach 4 from below: allow 0.25 there, 0.1 on the fine pair.
    order = np.log2(errs[:-1, 2:] / errs[1:, 2:])
    assert np.all(np.abs(order[0] - 4) < 0.25), order
    assert np.all(np.abs(order[1] - 4) < 0.1), order


def test_free_free_rigid_body_modes(paper_raw):
    fe = build_fe(_bare(paper_raw, {"type": "free"}, {"type": "free"}, 20))
    modes = fe.normal_modes(fe.n_dof, solver="dense")
    # two zero eigenvalues, computed as round-off: |lam| <= n eps lam_max (backward stability of
    # the symmetric-definite solver), ~1e-2 (rad/s)^2 here against lam_3 ~ 7.5e6
    assert np.all(np.abs(modes.lam[:2]) <= fe.n_dof * np.finfo(float).eps * modes.lam[-1])
    assert modes.lam[2] > 1e6 * fe.n_dof * np.finfo(float).eps * modes.lam[-1]
    x = fe.x
    rigid = np.zeros((fe.n_dof, 2))
    rigid[0::2, 0], rigid[0::2, 1], rigid[1::2, 1] = 1.0, x, 1.0  # translation, rotation
    # the two computed rigid modes span {w = 1, w = x} exactly (residual of the projection)
    phi = modes.phi[:, :2]
    coef, *_ = np.linalg.lstsq(rigid, phi, rcond=None)
    assert np.linalg.norm(rigid @ coef - phi) < 1e-8 * np.linalg.norm(phi)


@pytest.mark.parametrize("case", ["cantilever", "free-free"])
def test_sparse_shift_invert_matches_dense(paper_raw, case):
    dense, _ = _errors(paper_raw, case, 40, solver="dense")
    sparse, _ = _errors(paper_raw, case, 40, solver="sparse")
    n_rigid = CASES[case][2]
    # both solvers converge to machine precision on the flexible modes
    np.testing.assert_allclose(sparse.omega[n_rigid:], dense.omega[n_rigid:], rtol=1e-9)


def test_element_matrices_by_quadrature():
    Le, rhoA, EIe = 0.037, 0.19, 8.07
    xg, wg = np.polynomial.legendre.leggauss(4)  # exact for the degree-6 products
    xi = 0.5 * (xg + 1)
    M = sum(w * 0.5 * Le * rhoA * np.outer(*[hermite_shape(s, Le)[0]] * 2)
            for s, w in zip(xi, wg, strict=True))
    np.testing.assert_allclose(beam_element_mass(rhoA, Le), M, rtol=1e-13, atol=0)

    def d2N(s):  # second derivatives of the Hermite cubics, 1/m
        return np.array([(-6 + 12 * s) / Le**2, (-4 + 6 * s) / Le, (6 - 12 * s) / Le**2,
                         (-2 + 6 * s) / Le])

    K = sum(w * 0.5 * Le * EIe * np.outer(d2N(s), d2N(s)) for s, w in zip(xi, wg, strict=True))
    np.testing.assert_allclose(beam_element_stiffness(EIe, Le), K, rtol=1e-13, atol=1e-9)
    # derivative of the shape functions used for recovery and rotary inertia
    s, h = 0.3, 1e-6
    fd = (hermite_shape(s + h, Le)[0] - hermite_shape(s - h, Le)[0]) / (2 * h * Le)
    np.testing.assert_allclose(hermite_shape(s, Le)[1], fd, rtol=1e-8)


def test_static_tip_load_and_recovery_are_exact(paper_raw):
    # cubic static deflection w = P x^2 (3L - x)/(6 EI) lies in the element space: exact
    raw = {**paper_raw, "patches": [], "measurement_points": [{"name": "m", "position": 0.1}]}
    fe = build_fe(parse_description({**raw, "mesh": {"max_element_length": 0.03}}))
    _, K = fe.assemble()
    F = np.zeros(fe.n_dof)
    F[fe.dof_labels.index(f"w_{fe.n_nodes - 1}")] = 1.0
    q = np.linalg.solve(K, F)
    w = lambda x: x**2 * (3 * L - x) / (6 * EI)  # noqa: E731
    np.testing.assert_allclose(fe.output_rows @ q, [w(0.1), w(L)], rtol=1e-10)


def _tip_attachment_roots(k_t, k_r, m, J, n):
    """beta L of a cantilever with a tip spring k_t, k_r, mass m and rotary inertia J.

    w = A (cosh - cos) + B (sinh - sin) satisfies the clamp; at x = L:
    EI w'' + (k_r - J omega^2) w' = 0 and EI w''' - (k_t - m omega^2) w = 0.
    """
    def det(bl):
        b = bl / L
        om2 = bl**4 * OMEGA_REF**2
        c, s, ch, sh = math.cos(bl), math.sin(bl), math.cosh(bl), math.sinh(bl)
        kr, kt = k_r - J * om2, k_t - m * om2
        row1 = [EI * b**2 * (ch + c) + kr * b * (sh + s), EI * b**2 * (sh + s) + kr * b * (ch - c)]
        row2 = [EI * b**3 * (sh - s) - kt * (ch - c), EI * b**3 * (ch + c) - kt * (sh - s)]
        return row1[0] * row2[1] - row1[1] * row2[0]

    grid = np.linspace(0.3, 12.0, 4000)
    vals = np.array([det(g) for g in grid])
    brackets = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[:n]
    return np.array([brentq(det, grid[i], grid[i + 1], xtol=1e-14) for i in brackets])


def test_tip_mass_rotary_inertia_and_springs_against_closed_form(paper_raw):
    m_beam = RHOA * L
    m, J = 0.3 * m_beam, 1e-7
    k_t, k_r = 2.0 * EI / L**3, 0.5 * EI / L
    desc = _bare(paper_raw, {"type": "clamped"},
                 {"type": "spring", "translational_stiffness": k_t, "rotational_stiffness": k_r},
                 40, point_masses=[{"position": L, "mass": m, "rotary_inertia": J}])
    omega = build_fe(desc).normal_modes(3, solver="dense").omega
    ref = _tip_attachment_roots(k_t, k_r, m, J, 3) ** 2 * OMEGA_REF
    # 40 elements: the FE error of the first three modes is < 1e-5 (see the convergence test)
    np.testing.assert_allclose(omega, ref, rtol=1e-5)


def test_point_mass_between_nodes_uses_the_shape_functions(paper_raw):
    # a mass at mid-element (consistent) and the same mass at a node of a mesh that has one there
    # converge to the same frequencies; at h^4 their difference at 40 elements is < 1e-5
    def omega(n, x):
        d = _bare(paper_raw, {"type": "clamped"}, {"type": "free"}, n,
                  point_masses=[{"position": x, "mass": 0.01}])
        return build_fe(d).normal_modes(3, solver="dense").omega

    np.testing.assert_allclose(omega(40, 0.5 * L / 40 * 31), omega(80, 0.5 * L / 40 * 31),
                               rtol=1e-5)


def test_mesh_has_nodes_at_patch_edges_and_refines(paper_raw):
    d = parse_description(paper_raw)
    fe = build_fe(d)
    assert fe.n_elements == 5  # the paper's 5-element cantilever
    edges = [0.0] + [x for p in d.patches for x in (p.start, p.end)] + [L]
    np.testing.assert_array_equal(fe.x, edges)
    fine = build_fe(parse_description({**paper_raw, "mesh": {"max_element_length": 0.005}}))
    assert fine.element_length.max() <= 0.005
    assert all(np.any(np.abs(fine.x - e) < 1e-15) for e in edges)
    # K_s still acts on the patch-edge rotations only: the element spans telescope
    k = fine.placements[0].k_s[0]
    row = fine.K_s[0]
    a, b = (fine.dof_labels.index(f"theta_{n}") for n in (fine.placements[0].node_a,
                                                           fine.placements[0].node_b))
    expect = np.zeros(fine.n_dof)
    expect[a], expect[b] = -k, k
    np.testing.assert_allclose(row, expect, rtol=0, atol=1e-12 * k)


def test_element_scaling_assembles_linearly(paper_raw):
    fe = build_fe(parse_description({**paper_raw, "mesh": {"max_element_length": 0.02}}))
    rng = np.random.default_rng(3)
    a, b = rng.uniform(0.5, 1.5, fe.n_elements), rng.uniform(0.5, 1.5, fe.n_elements)
    M, K = fe.assemble(mass_scale=a, stiffness_scale=b)
    # the same sum built element by element through the DOF map
    M2, K2 = np.zeros_like(M), np.zeros_like(K)
    for e in range(fe.n_elements):
        d = fe.element_free_dofs[e]
        keep = d >= 0
        ix = np.ix_(d[keep], d[keep])
        M2[ix] += a[e] * fe.element_mass[e][np.ix_(keep, keep)]
        K2[ix] += b[e] * fe.element_stiffness[e][np.ix_(keep, keep)]
    np.testing.assert_allclose(M, M2, rtol=1e-14, atol=0)
    np.testing.assert_allclose(K, K2, rtol=1e-14, atol=0)
    # the per-element global matrices give the same sums
    M_e, K_e = fe.global_element_matrices("mass"), fe.global_element_matrices("stiffness")
    np.testing.assert_allclose(sum(ai * m.toarray() for ai, m in zip(a, M_e, strict=True)), M,
                               rtol=1e-13, atol=1e-16 * np.abs(M).max())
    np.testing.assert_allclose(sum(bi * k.toarray() for bi, k in zip(b, K_e, strict=True)), K,
                               rtol=1e-13, atol=1e-16 * np.abs(K).max())
    Ms, Ks = fe.assemble(sparse=True, mass_scale=a, stiffness_scale=b)
    np.testing.assert_allclose(Ms.toarray(), M, rtol=1e-14)
    np.testing.assert_allclose(Ks.toarray(), K, rtol=1e-14)


def test_patch_mass_adds_the_patch_layers(paper_raw):
    raw = {**paper_raw, "boundary": {"left": {"type": "free"}, "right": {"type": "free"}}}
    with_mass = {**raw, "model": {"include_patch_mass": True}}
    totals = []
    for r in (raw, with_mass):
        fe = build_fe(parse_description(r))
        M, _ = fe.assemble()
        u = np.zeros(fe.n_dof)
        u[fe.translation_dofs] = 1.0  # rigid translation: u^T M u is the total mass
        totals.append(u @ M @ u)
    patch_layers = 2 * 7600.0 * 0.0165 * 0.000254 * (0.0191 + 0.0396)  # a pair: two layers
    np.testing.assert_allclose(totals[0], RHOA * L, rtol=1e-13)
    np.testing.assert_allclose(totals[1] - totals[0], patch_layers, rtol=1e-10)


def test_patch_stiffness_composite_section(paper_raw):
    # one top sensor: the neutral axis moves up; check EI and the lever arm against a direct
    # integration over the layered section, minimizing the bending energy over the axis position
    raw = {**paper_raw, "model": {"include_patch_stiffness": True}}
    raw["patches"] = [dict(paper_raw["patches"][0], role="sensor")]
    fe = build_fe(parse_description(raw))
    e = fe.placements[0].elements[0]
    delta, Yp = 0.000254, 6.3e10
    z = np.linspace(-T / 2, T / 2 + delta, 400001)
    Ez = np.where(z <= T / 2, E, Yp)
    zn = np.trapezoid(Ez * z, z) / np.trapezoid(Ez, z)  # where the axial force vanishes
    EI_ref = B * np.trapezoid(Ez * (z - zn) ** 2, z)
    # the trapezoid rule on 4e5 intervals with one kink: relative error ~1e-9
    np.testing.assert_allclose(fe.EI[e], EI_ref, rtol=1e-7)
    np.testing.assert_allclose(fe.placements[0].sensor_lever_arm[0], T / 2 - zn, rtol=1e-6)
    assert fe.EI[0] == pytest.approx(EI, rel=1e-14)  # elements without patches unchanged


def test_paper_model_for_the_design(data_dir):
    path = data_dir / "beam" / "paper_beam.toml"
    model = build_model(load_description(path), reduction="guyan")
    assert model.n_dof == 5 and model.n_sensors == 2 and model.n_actuators == 2
    assert model.dof_labels == ("theta_1", "theta_2", "theta_3", "theta_4", "theta_5")
    labels = model.recovery_labels
    assert labels[:10] == tuple(f"{q}_{i}" for i in range(1, 6) for q in ("w", "theta"))
    assert labels[-1] == "tip"
    T = model.recovery
    # the tip is node 5; the rotations are recovered as themselves (identity rows)
    np.testing.assert_array_equal(T[labels.index("tip")], T[labels.index("w_5")])
    np.testing.assert_array_equal(T[1:10:2], np.eye(5))
    # Eqs. (43) and (46): pair 1 between nodes 1-2, pair 2 between nodes 3-4
    k_s, k_d = model.K_s[0, 1], -model.K_D[1, 0]
    np.testing.assert_array_equal(model.K_s, k_s * np.array([[-1, 1, 0, 0, 0], [0, 0, -1, 1, 0.]]))
    np.testing.assert_array_equal(model.K_D, k_d * np.array([[1, 0], [-1, 0], [0, 1], [0, -1],
                                                             [0, 0.]]))
    prov = model.provenance
    assert prov["inputs"]["beam"]["sha256"] == file_sha256(path)
    assert prov["reduction"]["method"] == "guyan"
    assert prov["mesh"]["n_elements"] == 5


def test_model_file_round_trip_is_bit_exact(data_dir, tmp_path):
    from ident.fe.model import StructuralModel

    desc = load_description(data_dir / "beam" / "paper_beam.toml")
    for reduction in ("guyan", "serep", "none"):
        model = build_model(desc, reduction=reduction)
        back = StructuralModel.load(model.save(tmp_path / f"{reduction}.npz"))
        assert back.equals(model)
        for key in ("M", "C", "K", "K_s", "K_D", "recovery"):
            assert getattr(back, key).tobytes() == getattr(model, key).tobytes()
        assert back.provenance["reduction"]["method"] == reduction


def test_damping_options(paper_raw):
    from ident.fe.reduction import normal_modes

    zeta = [0.0178, 0.0041, 0.0038]  # Table 6's first three, no control
    model = build_model(parse_description({**paper_raw, "damping": {"model": "modal",
                                                                    "ratios": zeta}}))
    modes = normal_modes(model.M, model.K)
    modal_c = modes.phi.T @ model.C @ modes.phi
    # Phi^T C Phi = diag(2 zeta omega), further modes undamped
    expect = np.diag(2 * np.array([*zeta, 0, 0]) * modes.omega)
    np.testing.assert_allclose(modal_c, expect, atol=1e-9 * np.abs(expect).max())
    ray = build_model(parse_description({**paper_raw, "damping": {"model": "rayleigh",
                                                                  "alpha": 2.0, "beta": 1e-6}}))
    np.testing.assert_allclose(ray.C, 2.0 * ray.M + 1e-6 * ray.K, rtol=1e-14)
    with pytest.raises(ValueError, match=r"damping\.ratios: lists 6 damping ratios"):
        build_model(parse_description({**paper_raw, "damping": {"model": "modal",
                                                               "ratios": [0.01] * 6}}))
