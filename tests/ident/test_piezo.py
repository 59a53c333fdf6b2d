"""Piezo constants (Eqs. 7, 14), location matrices (Eqs. 43, 46) and electronic damping (Eq. 25)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ident.fe.beam import build_fe, build_model
from ident.fe.description import load_description, parse_description
from ident.fe.piezo import (
    electronic_damping,
    electronic_damping_element,
    equivalent_constants,
    sensor_location_matrix,
)

K_S_TABLE2 = 407.4  # V s/rad, Table 2 (matrix C), both sensors, R_f = 1 MOhm


@pytest.fixture(scope="module")
def paper(data_dir):
    return load_description(data_dir / "beam" / "paper_beam.toml")


def test_equivalent_constants_invert_back_to_the_d_form(paper):
    mat = paper.patches[0].material
    c = equivalent_constants(mat)
    assert c.e31 == pytest.approx(1.79e-10 * 6.3e10, rel=1e-15)  # 11.277 C/m^2
    # Eq. (2)-(3): the inverse of the paper's Eq. (1) must give back the IEEE d-form constants:
    # Delta beta = s_11^E = 1/Y, Delta H = d31, Delta C11 = epsilon_33^T
    delta = 1.0 / (c.beta * c.C11 - c.H**2)
    assert delta * c.beta == pytest.approx(1 / mat.modulus, rel=1e-12)
    assert delta * c.H == pytest.approx(mat.d31, rel=1e-12)
    assert delta * c.C11 == pytest.approx(mat.permittivity, rel=1e-12)
    assert c.e31 == pytest.approx(c.H / c.beta, rel=1e-14)  # beta^-1 H = e31
    # Table 1's g31 is not d31/epsilon^T exactly: 5 % apart (printed to 3 digits)
    assert c.g31_mismatch == pytest.approx(1.14e-2 * 1.65e-8 / 1.79e-10 - 1, rel=1e-12)
    assert 0.04 < c.g31_mismatch < 0.06


def test_k_s_matches_table_2(paper, data_dir):
    fe = build_fe(paper)
    for pl in fe.placements:
        # b = 1.65 cm, h = 0.22 cm (half the 0.44 cm thickness), e31 = d31 Y, R_f = 1 MOhm
        assert pl.k_s == pytest.approx([0.0165 * 0.0022 * 11.277 * 1e6], rel=1e-12)
        # acceptance: within 1 % of Table 2 (the paper prints 4 digits; we get 409.36, +0.48 %)
        assert abs(pl.k_s[0] / K_S_TABLE2 - 1) < 0.01
    model = build_model(paper)
    C_table = np.loadtxt(data_dir / "paper" / "table2_C.csv", delimiter=",")
    # the sensor rows of Table 2's C = [0, K_s] have the model's signs and magnitudes (1 %)
    np.testing.assert_array_equal(np.sign(model.K_s), np.sign(C_table[:, 5:]))
    np.testing.assert_allclose(model.K_s, C_table[:, 5:], rtol=0.01)


def test_k_d_sign_and_units_from_a_static_actuation(paper):
    # Eq. (15): m^b = EI w'' - k_d v_d. A cantilever with no load has m^b = 0, so under the
    # actuator w'' = +k_d v / EI (k_d in N m/V, so k_d v/EI in 1/m) and zero elsewhere: the
    # rotation grows by k_d v L_p / EI across the patch and is constant outside it.
    fe = build_fe(paper)
    model = build_model(paper, reduction="none")
    v = 10.0  # V on actuator 1
    q = np.linalg.solve(model.K, -model.K_D @ np.array([v, 0.0]))  # K q = -K_D u
    theta = {lab: q[i] for i, lab in enumerate(model.dof_labels) if lab.startswith("theta")}
    pl = fe.placements[0]
    k_d = pl.k_d[0]
    assert k_d > 0 and k_d == pytest.approx(0.0165 * 0.0022 * 11.277, rel=1e-12)  # C = N m/V
    EI = 68.9e9 * 0.0165 * 0.0044**3 / 12
    jump = k_d * v * paper.patches[0].length / EI
    # Hermite cubics represent this piecewise-quadratic deflection exactly
    assert theta["theta_1"] == pytest.approx(0.0, abs=1e-12 * jump)
    for node in (2, 3, 4, 5):
        assert theta[f"theta_{node}"] == pytest.approx(jump, rel=1e-10)


@pytest.mark.parametrize(
    ("change", "sensor_sign", "actuator_sign"),
    [
        ({}, 1, -1),  # the paper's pair: sensor top, actuator bottom (Eqs. 43, 46)
        ({"polarity": -1}, -1, 1),
        ({"surface": "bottom"}, -1, 1),
        ({"surface": "bottom", "polarity": -1}, 1, -1),
    ],
)
def test_surface_and_polarity_signs(paper, change, sensor_sign, actuator_sign):
    raw = paper.to_dict()
    raw["patches"][0].update(change)
    fe = build_fe(parse_description(raw))
    a, b = (fe.dof_labels.index(f"theta_{n}") for n in (1, 2))
    k_s, k_d = fe.placements[0].k_s[0], fe.placements[0].k_d[0]
    assert (fe.K_s[0, a], fe.K_s[0, b]) == (-sensor_sign * k_s, sensor_sign * k_s)
    # K_D column: s p k_d (e_b - e_a)
    assert (fe.K_D[a, 0], fe.K_D[b, 0]) == (-actuator_sign * k_d, actuator_sign * k_d)


def test_single_sensor_and_actuator_roles(paper):
    raw = paper.to_dict()
    raw["patches"][0]["role"] = "sensor"
    del raw["patches"][1]["feedback_resistance"]
    raw["patches"][1]["role"] = "actuator"
    desc = parse_description(raw)
    model = build_model(desc)
    assert (model.n_sensors, model.n_actuators) == (1, 1)
    assert model.sensor_labels == ("pair1",) and model.actuator_labels == ("pair2",)
    assert build_fe(desc).placements[1].k_s is None
    # a top actuator (the default surface) has the opposite sign of a pair's bottom actuator
    k_d = build_fe(desc).placements[1].k_d[0]
    np.testing.assert_array_equal(model.K_D[:, 0], k_d * np.array([0, 0, -1, 1, 0]))


def _quadratic_eigenvalues(M, C, K):
    n = M.shape[0]
    Z, I = np.zeros((n, n)), np.eye(n)
    return scipy.linalg.eig(np.block([[Z, I], [-K, -C]]), np.block([[I, Z], [Z, M]]),
                            right=False)


def test_rate_feedback_closed_loop_second_order_equals_state_space(paper):
    raw = paper.to_dict()
    raw["damping"] = {"model": "modal", "ratios": [0.0178, 0.0041, 0.0038, 0.0022, 0.0023]}
    desc = parse_description(raw)
    fe = build_fe(desc)
    model = build_model(desc)
    G = np.diag([2.0e-3, 5.0e-3])  # u = -G y; large enough to move the damping visibly
    # second-order form: C_ED assembled element by element from Eq. (25) (each patch is one
    # element of the 5-element mesh), on the free DOFs, then onto the retained rotations (Guyan
    # keeps them as identity rows, and C_ED acts on rotations only)
    C_ED = np.zeros((fe.n_dof, fe.n_dof))
    for j, pl in enumerate(fe.placements):
        (e,) = pl.elements
        d = fe.element_free_dofs[e]
        keep = d >= 0
        ce = electronic_damping_element(pl.k_s[0], pl.k_d[0], G[j, j])
        C_ED[np.ix_(d[keep], d[keep])] += ce[np.ix_(keep, keep)]
    rot = fe.rotation_dofs
    C_ED_r = C_ED[np.ix_(rot, rot)]
    np.testing.assert_allclose(C_ED_r, electronic_damping(model.K_s, model.K_D, G),
                               rtol=1e-14, atol=0)
    lam_2nd = _quadratic_eigenvalues(model.M, model.C + C_ED_r, model.K)
    plant = model.state_space()
    A, Bm, Cm = plant.A, plant.B, plant.C
    lam_ss = np.linalg.eigvals(A - Bm @ G @ Cm)  # Eq. (44), (50-52)
    nearest = np.min(np.abs(lam_ss[:, None] - lam_2nd[None, :]), axis=1)
    # two eigen-solvers on matrices with entries up to ~1e9: agreement to ~1e-10 relative
    assert np.all(nearest <= 1e-9 * np.abs(lam_ss))
    # the gains damp (positive G with the paper's pair signs): every mode more damped than open
    zeta_open = -np.sort_complex(np.linalg.eigvals(A))[::2].real
    zeta_closed = -np.sort_complex(lam_ss)[::2].real
    assert np.all(zeta_closed >= zeta_open) and np.any(zeta_closed > 1.5 * zeta_open)


def test_location_matrix_bad_dof():
    with pytest.raises(ValueError, match=r"spans\[0\]: DOF 7 is not in 0\.\.4"):
        sensor_location_matrix([[(1, 7, 1.0)]], 5)
    with pytest.raises(ValueError, match="G must have shape"):
        electronic_damping(np.ones((2, 5)), np.ones((5, 2)), np.ones((3, 3)))
