"""Spillover: the paper's G(a) on a 40-element full model of the paper's beam, a destabilizing
case, the mesh, the modal form, passivity of collocated rate feedback and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from design.compensators.compensator import closed_loop
from design.compensators.spillover import modal_state_space, spillover, spillover_table
from design.studies.paper import load_paper_example
from ident import build_fe, build_model, load_description
from ident.fe.full_model import full_beam_model, mesh_for_elements, with_modal_damping

EX = load_paper_example()
GA = EX.table4["a"]
# the identified open-loop damping ratios (Table 6, no control)
RATIOS = (0.0178, 0.0041, 0.0038, 0.0022, 0.0023)
RESIDUAL_ZETA = 0.002  # a typical structural damping ratio for the modes the paper did not see


@pytest.fixture(scope="module")
def beam(data_dir):
    return load_description(data_dir / "beam" / "paper_beam.toml")


@pytest.fixture(scope="module")
def models(beam):
    reduced = build_model(with_modal_damping(beam, RATIOS), reduction="guyan")
    full = full_beam_model(beam, n_elements=40, damping_ratios=RATIOS,
                           residual_zeta=RESIDUAL_ZETA)
    return reduced, full


def test_mesh_of_exactly_40_elements(beam):
    h = mesh_for_elements(beam, 40)
    raw = beam.to_dict()
    raw["mesh"] = {"max_element_length": h}
    from ident import parse_description

    fe = build_fe(parse_description(raw))
    assert fe.n_elements == 40
    # patch edges stay nodes
    for p in beam.patches:
        assert np.min(np.abs(fe.x - p.start)) < 1e-12 and np.min(np.abs(fe.x - p.end)) < 1e-12
    with pytest.raises(ValueError, match="n_elements must be at least 5"):
        mesh_for_elements(beam, 3)


def test_modal_form_has_the_model_eigenvalues(models):
    reduced, _ = models
    modal = modal_state_space(reduced)
    A, B, C, omega = modal.system.A, modal.system.B, modal.system.C, modal.omega
    A0 = reduced.state_space().A
    lam = np.sort_complex(np.linalg.eigvals(A))
    lam0 = np.sort_complex(np.linalg.eigvals(A0))
    assert np.max(np.abs(lam - lam0) / np.abs(lam0)) < 1e-10
    # the same inputs and outputs: equal frequency responses
    plant = reduced.state_space()
    Ar, Br, Cr = plant.A, plant.B, plant.C
    for w in (300.0, 3000.0):
        H = C @ np.linalg.solve(1j * w * np.eye(10) - A, B)
        H0 = Cr @ np.linalg.solve(1j * w * np.eye(10) - Ar, Br)
        assert np.max(np.abs(H - H0)) < 1e-9 * np.max(np.abs(H0))
    assert np.allclose(omega, np.sqrt(np.sort(np.linalg.eigvals(
        np.linalg.solve(reduced.M, reduced.K)).real)), rtol=1e-10)


def test_G_a_on_the_40_element_model_lists_residual_mode_damping(models):
    reduced, full = models
    assert full.n_dof == 80  # 40 elements, clamped: 40 free nodes x (w, theta)
    res = spillover(reduced, full, GA)
    table = spillover_table(res)
    assert len(table) == 80
    assert (table["role"] == "designed").sum() == 5
    assert (table["role"] == "spillover").sum() == 75
    residual = table[table["role"] == "spillover"]
    assert residual["zeta closed [-]"].notna().all()
    assert np.allclose(residual["zeta open [-]"], RESIDUAL_ZETA, rtol=1e-6)
    assert res.stable and res.design_stable
    # G(a) is not passive (G + G^T is indefinite): it takes damping from some residual mode
    assert res.min_zeta_spillover < RESIDUAL_ZETA
    assert 0 < res.min_zeta_spillover
    low, high = res.gain_margin
    assert low == 0.0 and 1.0 < high < 2.5


def test_destabilizing_spillover_is_detected(models):
    reduced, full = models
    G = 2.5 * GA
    res = spillover(reduced, full, G, margins=False)
    assert res.design_stable  # the reduced model cannot see it
    assert not res.stable and res.spectral_abscissa > 0
    assert res.unstable_modes
    assert all(res.role[i - 1] == "spillover" for i in res.unstable_modes)
    assert res.min_zeta_spillover < 0 < res.min_zeta_designed
    # the gain margin of G(a) predicts it: stable just below k_high, unstable just above
    high = spillover(reduced, full, GA, rtol=1e-4).gain_margin[1]
    plant = modal_state_space(full).system
    A, B, C = plant.A, plant.B, plant.C
    assert closed_loop(A, B, C, 0.999 * high * GA).is_stable()
    assert not closed_loop(A, B, C, 1.001 * high * GA).is_stable()


def test_collocated_positive_gain_never_destabilizes(beam):
    """Rate sensors collocated with moment actuators (K_D = -(k_d/k_s) K_s^T for the paper's
    pairs) with a gain whose symmetric part is positive definite only add damping: the closed
    loop of the full model with undamped residual modes has no decaying-rate below zero."""
    reduced = build_model(with_modal_damping(beam, RATIOS), reduction="guyan")
    full = full_beam_model(beam, n_elements=40, damping_ratios=RATIOS, residual_zeta=0.0)
    G = np.array([[4e-4, 5e-5], [7e-5, 3.5e-4]])  # G + G^T positive definite
    res = spillover(reduced, full, G, margins=False)
    # undamped residual modes stay at zeta >= 0 up to round-off of the eigenvalues
    assert res.min_zeta_spillover > -1e-9
    assert np.all(res.zeta[5:] >= res.zeta_open[5:] - 1e-9)


def test_missing_sensor_label(models):
    reduced, full = models
    other = reduced.replace(sensor_labels=(reduced.sensor_labels[0], "elsewhere"))
    with pytest.raises(ValueError, match=r"no sensors \['elsewhere'\]"):
        spillover(other, full, GA)


def test_spillover_figure(models):
    from design.studies.sweep_plots import plot_spillover

    reduced, full = models
    lines = plot_spillover(spillover(reduced, full, GA, margins=False), n_modes=20)
    assert [ln.get_label() for ln in lines] == [
        "open loop", "closed loop, designed", "closed loop, spillover"]
    assert len(lines[1].get_xdata()) == 5 and len(lines[2].get_xdata()) == 15


@pytest.mark.parametrize("discrete", [False, True])
def test_lqg_compensator_modes_are_told_apart(models, discrete):
    """An observer-based compensator designed on the reduced model adds its own modes; with a
    discrete one (20 kHz) the high FE modes alias in frequency, and still every full-model mode
    is classed by its continuous rank."""
    from design.compensators.lqg import lqg, lqg_discrete

    reduced, full = models
    plant = reduced.state_space()
    A, B, C = plant.A, plant.B, plant.C
    kwargs = {"W": np.diag([0.0] * 5 + [1.0] * 5), "V": 1e-6 * np.eye(2)}
    design = (lqg_discrete(A, B, C, EX.Q["a"], EX.R, dt=5e-5, **kwargs) if discrete
              else lqg(A, B, C, EX.Q["a"], EX.R, **kwargs))
    res = spillover(reduced, full, design, margins=False)
    roles = np.array(res.role)
    lam_k = np.linalg.eigvals(design.compensator.A)
    assert (roles == "designed").sum() == 5
    assert (roles == "spillover").sum() == 75
    assert (roles == "compensator").sum() == int(np.sum(lam_k.imag >= 0))
    assert res.design_stable
