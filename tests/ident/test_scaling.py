"""Modal scaling to measured residues: a synthetic round trip with known truth."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ident.modal.scaling import scale_to_residues
from ident.virtual_test import TestSystem


@pytest.fixture(scope="module")
def truth(calibrated_paper_beam):
    return calibrated_paper_beam


def _rescaled(model, s):
    """The same eigendata with modal masses and stiffnesses multiplied by s (classical C)."""
    w2, Phi = scipy.linalg.eigh(model.K, model.M)
    Pinv = np.linalg.inv(Phi)
    Cm = Phi.T @ model.C @ Phi
    r = np.sqrt(s)
    return model.replace(
        M=Pinv.T @ (s[:, None] * Pinv), K=Pinv.T @ ((s * w2)[:, None] * Pinv),
        C=Pinv.T @ (r[:, None] * Cm * r[None, :]) @ Pinv,
    )


def test_scaling_recovers_the_true_input_matrix(truth):
    modes = TestSystem.from_model(truth).modes()  # exact residues at the actuators
    wrong = _rescaled(truth, np.array([1.3, 0.7, 2.0, 1.1, 0.5]))
    lam_wrong = np.sort_complex(np.linalg.eigvals(wrong.state_space().A))
    lam_true = np.sort_complex(np.linalg.eigvals(truth.state_space().A))
    assert np.allclose(lam_wrong, lam_true, rtol=1e-10)  # eigendata cannot tell them apart
    B_wrong = wrong.state_space().B
    B_true = truth.state_space().B
    assert np.linalg.norm(B_wrong - B_true) > 0.1 * np.linalg.norm(B_true)
    result = scale_to_residues(wrong, modes)
    B = result.model.state_space().B
    # exact residues and classical damping: the scaling is exact to rounding (~1e-10 through
    # the eigen-decompositions of a model whose stiffness spans 1e8 to 1e10)
    assert np.allclose(B, B_true, rtol=1e-8, atol=1e-8 * np.abs(B_true).max())
    assert np.allclose(result.factors, [1 / 1.3, 1 / 0.7, 0.5, 1 / 1.1, 2.0], rtol=1e-8)
    assert (result.table["residue misfit after [-]"] < 1e-8).all()
    lam = np.sort_complex(np.linalg.eigvals(result.model.state_space().A))
    assert np.allclose(lam, lam_true, rtol=1e-10)


def test_scaling_needs_actuator_residues(truth):
    modes = TestSystem.from_model(truth).modes()
    with pytest.raises(ValueError, match="carry no participation factors"):
        scale_to_residues(truth, modes.__class__(lam=modes.lam, phi=modes.phi,
                                                 dof_labels=modes.dof_labels))
    hammer = TestSystem.from_model(truth, force_at=["tip"], actuators=False).modes()
    unknown = hammer.__class__(lam=hammer.lam, phi=hammer.phi, dof_labels=hammer.dof_labels,
                               L=hammer.L, input_labels=("nowhere",))
    with pytest.raises(ValueError, match="reference 'nowhere' is neither an actuator"):
        scale_to_residues(truth, unknown)


@pytest.mark.parametrize("force_at", [["tip"], ["acc3"], ["tip", "acc3"]])
def test_force_residues_alone_scale_the_model(truth, force_at):
    """An impact test (forces at measured DOFs, no actuator voltages) fixes each modal mass, and
    with it the actuators' B, exactly as the actuator residues do (residues from the virtual
    test's modal model of the truth; the scaling never sees the truth's B)."""
    modes = TestSystem.from_model(truth, force_at=force_at, actuators=False).modes()
    assert tuple(modes.input_labels) == tuple(force_at)
    wrong = _rescaled(truth, np.array([1.3, 0.7, 2.0, 1.1, 0.5]))
    result = scale_to_residues(wrong, modes)
    B, B_true = result.model.state_space().B, truth.state_space().B
    # the same rounding bound as the actuator case above
    assert np.allclose(B, B_true, rtol=1e-8, atol=1e-8 * np.abs(B_true).max())
    assert np.allclose(result.factors, [1 / 1.3, 1 / 0.7, 0.5, 1 / 1.1, 2.0], rtol=1e-8)


def test_channel_units_are_converted_before_scaling(truth):
    """The same test recorded in mm/s and m/s^2 gives the same B (was silently 1000x off)."""
    from ident.recording.datasets import ModalResult
    from ident.update.identification import _to_si_rates

    modes = TestSystem.from_model(truth, sensors=False).modes()  # velocities in m/s, refs in V
    units = ["mm/s", "m/s^2"] * (modes.phi.shape[0] // 2) + ["m/s"] * (modes.phi.shape[0] % 2)
    factor = np.array([[1e3] * modes.lam.size if u == "mm/s" else
                       modes.lam if u == "m/s^2" else [1.0] * modes.lam.size for u in units])
    as_recorded = ModalResult(lam=modes.lam, phi=modes.phi * factor, dof_labels=modes.dof_labels,
                              L=modes.L / 1e3, input_labels=modes.input_labels)  # refs in mV
    si = _to_si_rates(as_recorded, units, ["mV"] * modes.L.shape[1], "test")
    assert np.allclose(si.phi, modes.phi, rtol=1e-12)
    B = scale_to_residues(truth, si).model.state_space().B
    assert np.allclose(B, truth.state_space().B, rtol=1e-8, atol=1e-8 * np.abs(B).max())
    with pytest.raises(ValueError, match="is in 'N'; the identification takes"):
        _to_si_rates(as_recorded, ["N"] * len(units), ["V"] * 2, "test")
