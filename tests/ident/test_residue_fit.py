"""Output rows and actuator columns fitted to measured residues: round trips with known truth.

The truth's residues are computed here from its own state space (eigenvectors of ``A``, no code
of the module under test); the model to fit is the truth with its sensor, actuator and
accelerometer matrices disturbed, which leaves its modes unchanged: eigendata cannot see the
disturbance, residues can.
"""

from __future__ import annotations

import numpy as np
import pytest

from ident.modal.scaling import fit_to_residues
from ident.recording.datasets import ModalResult


@pytest.fixture(scope="module")
def truth(calibrated_paper_beam):
    return calibrated_paper_beam


def _outputs(model, labels):
    """Velocity output rows (l, 2n) of recovery DOFs and sensors, by label."""
    n = model.n_dof
    rows = [model.K_s[model.sensor_labels.index(o)] if o in model.sensor_labels
            else model.recovery[model.recovery_labels.index(o)] for o in labels]
    return np.hstack([np.zeros((len(labels), n)), np.asarray(rows)])


def _residues(model, labels, modes=None):
    """ModalResult of ``model``'s own modes (all, or the indices ``modes`` in increasing
    frequency): ``R_r = (C v_r)(w_r B)`` from the eigenvectors of its state space."""
    ss = model.state_space()
    lam, V = np.linalg.eig(ss.A)
    W = np.linalg.inv(V)
    up = np.flatnonzero(lam.imag > 0)
    up = up[np.argsort(lam[up].imag)]
    if modes is not None:
        up = up[list(modes)]
    return ModalResult(lam=lam[up], phi=_outputs(model, labels) @ V[:, up],
                       dof_labels=tuple(labels), L=W[up] @ ss.B,
                       input_labels=tuple(model.actuator_labels))


def _frf(model, labels, f_hz):
    ss = model.state_space()
    C = _outputs(model, labels)
    return np.array([C @ np.linalg.solve(2j * np.pi * f * np.eye(ss.A.shape[0]) - ss.A, ss.B)
                     for f in f_hz])


def _disturbed(truth, rng):
    acc = [i for i, o in enumerate(truth.recovery_labels) if o.startswith("acc")]
    T = truth.recovery.copy()
    T[acc] *= 1 + 0.3 * rng.standard_normal(T[acc].shape)
    for i in range(T.shape[0]):  # other labels of an accelerometer's point ("tip") with it
        same = [j for j in acc if np.array_equal(truth.recovery[i], truth.recovery[j])]
        if i not in acc and same:
            T[i] = T[same[0]]
    return truth.replace(K_s=truth.K_s * (1 + 0.5 * rng.standard_normal(truth.K_s.shape)),
                         K_D=truth.K_D * (1 + 0.5 * rng.standard_normal(truth.K_D.shape)),
                         recovery=T)


def test_fit_reproduces_every_measured_frf(truth):
    labels = [*truth.sensor_labels, *(o for o in truth.recovery_labels if o.startswith("acc"))]
    wrong = _disturbed(truth, np.random.default_rng(3))
    f = np.array([100.0, 376.0, 1500.0, 6536.0, 20753.0])
    H_true = _frf(truth, labels, f)
    assert np.linalg.norm(_frf(wrong, labels, f) - H_true) > 0.2 * np.linalg.norm(H_true)
    result = fit_to_residues(wrong, _residues(truth, labels))
    # every mode measured: the fitted model's FRFs are the truth's; the residues are exact, so
    # what is left is rounding through eigenvectors of a stiffness spanning 1e8 to 1e10
    H = _frf(result.model, labels, f)
    assert np.allclose(H, H_true, rtol=1e-7, atol=1e-9 * np.abs(H_true).max())
    assert (result.table["residue misfit after [-]"] < 1e-7).all()
    assert (result.table["residue misfit before [-]"] > 0.05).all()
    for name in ("M", "C", "K"):  # the modes are not touched
        assert np.array_equal(getattr(result.model, name), getattr(wrong, name))
    assert set(result.updated) >= {*truth.sensor_labels, *truth.actuator_labels}
    # "tip" was the same point as the last accelerometer in the description: fitted with it
    tip, last = (truth.recovery_labels.index(o) for o in ("tip", "acc7"))
    assert np.array_equal(truth.recovery[tip], truth.recovery[last])
    assert np.array_equal(result.model.recovery[tip], result.model.recovery[last])


def test_fit_keeps_the_modes_it_did_not_measure(truth):
    """Only modes 1-3 measured: modes 4-5 keep the disturbed model's output and input
    components, modes 1-3 take the truth's residues."""
    labels = list(truth.sensor_labels)
    wrong = _disturbed(truth, np.random.default_rng(5))
    result = fit_to_residues(wrong, _residues(truth, labels, modes=[0, 1, 2]))
    fitted = _residues(result.model, labels)
    true, before = _residues(truth, labels), _residues(wrong, labels)
    for r in range(5):
        R = np.outer(fitted.phi[:, r], fitted.L[r])
        ref = true if r < 3 else before
        R_ref = np.outer(ref.phi[:, r], ref.L[r])
        assert np.allclose(R, R_ref, rtol=1e-7, atol=1e-9 * np.abs(R_ref).max()), r


def test_noisy_responses_keep_the_model(truth):
    """A response whose residue is far from a real mode's (a noisy sensor) is not fitted for
    that mode: the table says how many were."""
    labels = list(truth.sensor_labels)
    wrong = _disturbed(truth, np.random.default_rng(7))
    modes = _residues(truth, labels)
    phi = modes.phi.copy()
    phi[0, 0] *= np.exp(1j * 1.0)  # 57 degrees off the real mode
    result = fit_to_residues(wrong, modes.__class__(
        lam=modes.lam, phi=phi, dof_labels=modes.dof_labels, L=modes.L,
        input_labels=modes.input_labels))
    assert result.table.loc[1, "responses fitted"] == 1
    assert (result.table.loc[2:, "responses fitted"] == 2).all()


def test_fit_refuses_modes_the_model_does_not_have(truth):
    labels = list(truth.sensor_labels)
    modes = _residues(truth, labels)
    far = modes.__class__(lam=modes.lam * 1.05, phi=modes.phi, dof_labels=modes.dof_labels,
                          L=modes.L, input_labels=modes.input_labels)
    with pytest.raises(ValueError, match="more than 1 % from every mode"):
        fit_to_residues(truth, far)
    with pytest.raises(ValueError, match="carry no participation factors"):
        fit_to_residues(truth, modes.__class__(lam=modes.lam, phi=modes.phi,
                                               dof_labels=modes.dof_labels))


def test_hammer_only_gives_the_actuators_through_the_collocated_pairs(truth):
    """No actuator driven, a force at acc7 (also measured: a driving point): the sensors' rows
    are fitted, and the actuators' columns follow from them (K_D = -K_s^T / c): the fitted
    model's actuator-to-sensor FRFs are the truth's."""
    from ident.modal.scaling import collocated_ratio

    c = collocated_ratio(truth)
    assert c is not None and c > 0
    rng = np.random.default_rng(11)
    K_s = truth.K_s * (1 + 0.4 * rng.standard_normal(truth.K_s.shape))
    wrong = _disturbed(truth, rng).replace(K_s=K_s, K_D=-K_s.T / c)
    assert collocated_ratio(wrong) == pytest.approx(c, rel=1e-12)
    labels = [*truth.sensor_labels, *(o for o in truth.recovery_labels if o.startswith("acc"))]
    ss = truth.state_space()
    lam, V = np.linalg.eig(ss.A)
    W = np.linalg.inv(V)
    up = np.flatnonzero(lam.imag > 0)
    up = up[np.argsort(lam[up].imag)]
    n = truth.n_dof
    t = truth.recovery[truth.recovery_labels.index("acc7")]
    B_force = np.concatenate([np.zeros(n), np.linalg.solve(truth.M, t)])[:, None]
    modes = ModalResult(lam=lam[up], phi=_outputs(truth, labels) @ V[:, up],
                        dof_labels=tuple(labels), L=W[up] @ B_force, input_labels=("acc7",))
    result = fit_to_residues(wrong, modes)
    assert set(truth.actuator_labels) <= set(result.updated)
    assert (result.table["scale"] == "driving point").all()
    f = np.array([100.0, 376.0, 6536.0])
    sensors = list(truth.sensor_labels)
    H_true = _frf(truth, sensors, f)
    assert np.linalg.norm(_frf(wrong, sensors, f) - H_true) > 0.2 * np.linalg.norm(H_true)
    # exact residues: rounding through the eigenvectors, as above
    assert np.allclose(_frf(result.model, sensors, f), H_true, rtol=1e-6,
                       atol=1e-9 * np.abs(H_true).max())


def test_pseudo_mode_takes_up_the_modes_above_the_band():
    """Rate-output FRFs of five modes, three in 300-1500 Hz and two above (1760, 2430 Hz):
    the pseudo-mode lands near the first mode above, and its static part with the upper
    residual term gives the modes above's D1 = sum P_k / omega_k^2 (an upper residual term
    alone was 20-160 % off on the lab example)."""
    from ident.modal.extraction import lsfd, lsfd_pseudo_mode
    from ident.recording.datasets import FRFData

    f_k = np.array([385.5, 749.6, 1219.9, 1762.0, 2432.7])
    w_k, z_k = 2 * np.pi * f_k, np.full(5, 0.004)
    rng = np.random.default_rng(2)
    shapes = rng.standard_normal((5, 2))
    P = np.einsum("ki,kj->kij", shapes, shapes) * w_k[:, None, None] ** 2 * 1e-6
    f = np.arange(0.0, 2048.0, 0.25)
    w = 2 * np.pi * f
    H = np.einsum("fk,kij->fij", 1j * w[:, None] / (w_k**2 - w[:, None] ** 2
                                                    + 2j * z_k * w_k * w[:, None]), P)
    frf = FRFData(f=f, H=H, outputs=("s1", "s2"), inputs=("a1", "a2"))
    lam = w_k[:3] * (-z_k[:3] + 1j * np.sqrt(1 - z_k[:3] ** 2))
    w_p, d = lsfd_pseudo_mode(frf, lam, 2 * np.pi * 1500 * np.geomspace(1.05, 4.0, 28),
                              fmin=375.0, fmax=1500.0)
    # the grid's steps are 5 %: measured 3.7 % above the mode
    assert abs(w_p / w_k[3] - 1) < 0.06
    D1 = 2 * d["R"][-1].real / w_p**2 + d["residuals"][3] / d["omega_c"]
    exact = P[3] / w_k[3] ** 2 + P[4] / w_k[4] ** 2
    # measured 3.4 % of the largest entry (one pseudo-mode for two modes, on the grid)
    assert np.abs(D1 - exact).max() < 0.05 * np.abs(exact).max()
    plain = lsfd(frf, lam, fmin=375.0, fmax=1500.0)  # the upper residual term alone: 116 %
    assert np.abs(plain["residuals"][3] / plain["omega_c"] - exact).max() \
        > 0.5 * np.abs(exact).max()


def test_identify_keeps_its_model_where_the_fit_cannot_be_made(data_dir):
    """Complex shapes with the least-squares update move mode 4 of the shipped test by more
    than 1 %: identify says the outputs were not fitted and keeps the scaled model."""
    from ident.update.identification import identify

    result = identify(data_dir / "recording" / "paper_beam_test.mcap",
                      data_dir / "beam" / "paper_beam.toml", fmin=10, fmax=3900,
                      method="least-squares", shapes="complex")
    assert result.residue_fit is None
    assert any(n.startswith("outputs and actuators not fitted to the residues: measured mode")
               for n in result.notes), result.notes
    assert result.scaling is not None and result.model is result.scaling.model
