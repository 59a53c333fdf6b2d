"""The adequacy check before an update: can the a-priori model hold the measured modes?

The measured modes here are the a-priori model's own (computed by scipy.linalg.eigh,
independently of the module under test), then spoiled one way at a time.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from ident.fe.beam import build_fe, build_model
from ident.fe.description import load_description
from ident.update.adequacy import check_adequacy, converged_mesh


@pytest.fixture(scope="module")
def model(data_dir):
    return build_model(load_description(data_dir / "beam" / "paper_beam.toml"),
                       reduction="guyan")


@pytest.fixture(scope="module")
def own_modes(model):
    w2, phi = sla.eigh(model.K, model.M)
    omega = np.sqrt(w2)
    zeta = 0.01
    lam = omega * (-zeta + 1j * np.sqrt(1 - zeta**2))
    return lam, phi.astype(complex)


def test_the_models_own_modes_are_adequate(model, own_modes):
    lam, phi = own_modes
    result = check_adequacy(model, lam, phi)
    assert result.adequate and result.problems == () and result.advice == ""
    assert list(result.pairs) == list(range(1, model.n_dof + 1))  # numbered from 1
    assert np.allclose(result.mac, 1.0)
    assert np.allclose(result.f_a_priori, np.abs(lam) / (2 * np.pi), rtol=1e-6)


def test_more_modes_than_coordinates_is_refused_with_what_to_change(model, own_modes):
    lam, phi = own_modes
    n = model.n_dof
    extra_lam = np.append(lam, 1.3 * lam[-1])
    extra_phi = np.hstack([phi, phi[:, -1:]])
    result = check_adequacy(model, extra_lam, extra_phi)
    assert not result.adequate
    text = result.message("the a-priori model of beam.toml")
    assert "\n" not in text
    assert f"{n + 1} measured modes" in text and f"{n} coordinates" in text
    assert f"keeps modes 1-{n}" in text and "refine the mesh" in text


def test_a_shape_no_a_priori_mode_resembles_is_named_from_1(model, own_modes):
    lam, phi = own_modes
    bad = phi.copy()
    bad[:, 2] = [1.0, -1.0, 1.0, -1.0, 1.0][: phi.shape[0]]
    result = check_adequacy(model, lam, bad, mac_threshold=0.95)
    assert not result.adequate
    assert any("measured mode 3 " in p and "matches no a-priori mode" in p
               for p in result.problems), result.problems


def test_two_measured_modes_on_one_a_priori_mode(model, own_modes):
    lam, phi = own_modes
    twice = phi.copy()
    twice[:, 1] = phi[:, 0]
    result = check_adequacy(model, lam, twice, mac_threshold=0.0)
    assert not result.adequate
    assert any("measured modes 1, 2" in p and "same a-priori mode 1" in p
               for p in result.problems), result.problems


def test_a_mode_far_above_the_models_highest_is_refused(model, own_modes):
    lam, phi = own_modes
    high = lam.copy()
    high[-1] = 2.0 * lam[-1]
    result = check_adequacy(model, high, phi)
    assert not result.adequate
    assert any(f"measured mode(s) {model.n_dof} " in p and "lie above" in p
               for p in result.problems), result.problems


@pytest.mark.slow
def test_auto_reduction_takes_serep_when_guyan_is_refused(data_dir, monkeypatch):
    """The switch itself: the adequacy check is made to refuse the first (Guyan) model; "auto"
    then identifies on SEREP and says so, and a fixed "guyan" refuses in one line."""
    import ident.update.identification as identification

    real = identification.check_adequacy
    calls = []

    def refuse_first(model, lam, phi, **kw):
        result = real(model, lam, phi, **kw)
        calls.append(model)
        if len(calls) == 1:
            from dataclasses import replace

            return replace(result, adequate=False, problems=("refused for the test",),
                           advice="change something")
        return result

    monkeypatch.setattr(identification, "check_adequacy", refuse_first)
    rec = data_dir / "recording" / "paper_beam_test.mcap"
    beam = data_dir / "beam" / "paper_beam.toml"
    result = identification.identify(rec, beam, fmin=10, fmax=3900, reduction="auto")
    # the other note: the paper recording's out-of-band residual is not used (its sign)
    notes = [note for note in result.notes if note.startswith("reduction auto")]
    assert len(notes) == 1, result.notes
    assert notes[0].startswith(
        "reduction auto: Guyan onto the 5 rotations of the description's mesh: refused for the "
        "test: mesh refined to max_element_length = "), result.notes
    assert notes[0].endswith("then SEREP onto the rotations of its 5 key nodes (ends, "
                             "segment joints, patch edges) used instead"), result.notes
    assert result.model.provenance["extraction"]["reduction"] == "serep"
    assert result.model.provenance["a priori"]["retained"] == "key rotations"
    assert "Note: reduction auto: Guyan onto" in identification.identification_report(result)
    calls.clear()
    with pytest.raises(ValueError, match=r"^the a-priori model of paper_beam.toml \(guyan: 5 "
                                         r"coordinates\) cannot hold the measured modes: "
                                         r"refused for the test; change something$"):
        identification.identify(rec, beam, fmin=10, fmax=3900, reduction="guyan")


LAB_BEAM = Path(__file__).resolve().parents[2] / "data" / "lab_example" / "nominal_beam.toml"


def _with_mesh(description, h):
    return dataclasses.replace(description,
                               mesh=dataclasses.replace(description.mesh, max_element_length=h))


def test_serep_onto_the_key_rotations_keeps_the_fine_meshs_lowest_modes():
    """SEREP onto the key nodes' rotations of a fine mesh: the default mesh's coordinates
    (rotations at the patch edges and the free end: 5 on the clamped lab beam) and the fine
    full model's lowest 5 frequencies, against scipy's eigh of the full model."""
    d = _with_mesh(load_description(LAB_BEAM), 0.01)
    fe = build_fe(d)
    model = build_model(d, reduction="serep", retained="key rotations")
    nodes = [int(label.split("_")[1]) for label in model.dof_labels]
    # the key nodes: patch edges 0.01, 0.04, 0.12, 0.15 m and the tip (the root is clamped)
    assert np.allclose(fe.x[nodes], [0.01, 0.04, 0.12, 0.15, 0.30], atol=1e-12)
    M, K = fe.assemble()
    w2 = sla.eigh(K, M, eigvals_only=True)[:5]
    f_full = np.sqrt(w2) / (2 * np.pi)
    f_model = np.sqrt(sla.eigh(model.K, model.M, eigvals_only=True)) / (2 * np.pi)
    # SEREP reproduces the retained modes to round-off of the two eigensolvers
    assert np.allclose(f_model, f_full, rtol=1e-8)
    assert model.provenance["reduction"]["retained"] == "key rotations"
    default = build_model(load_description(LAB_BEAM), reduction="guyan")
    assert len(default.dof_labels) == model.n_dof
    with pytest.raises(ValueError, match="retained"):
        build_model(d, reduction="none", retained="key rotations")
    with pytest.raises(ValueError, match="retained"):
        build_model(d, reduction="serep", retained="translations")


def _frequencies(fe, n):
    M, K = fe.assemble()
    return np.sqrt(sla.eigh(K, M, eigvals_only=True)[:n]) / (2 * np.pi)


def test_converged_mesh_stops_where_halving_no_longer_moves_the_frequencies():
    d = load_description(LAB_BEAM)
    result = converged_mesh(d, f_top=2250.0, rtol=0.005)
    assert result.converged and result.change <= 0.005
    assert result.f[-1] > 2250.0 and result.f[-2] < 2250.0  # the band, and one more mode
    # independently: the mesh of half its length moves them by less than rtol, the mesh of
    # twice its length (the previous one) by more than the change it reports
    finer = build_fe(_with_mesh(d, result.max_element_length / 2))
    f_finer = _frequencies(finer, result.f.size)
    assert np.max(np.abs(result.f / f_finer - 1)) < 0.005
    coarser = build_fe(_with_mesh(d, 2 * result.max_element_length))
    f_coarser = _frequencies(coarser, result.f.size)
    assert np.isclose(np.max(np.abs(f_coarser / result.f - 1)), result.change, rtol=1e-6)
    assert result.description.segments == d.segments and result.description.mesh != d.mesh
    assert "mesh refined to max_element_length" in result.summary()
    with pytest.raises(ValueError, match="f_top"):
        converged_mesh(d, f_top=-1.0)
