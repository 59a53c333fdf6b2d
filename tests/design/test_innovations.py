"""Model validation by innovations: the true model passes the whiteness test on a virtual
recording at 40 dB SNR, a model with one frequency 5 % off fails; the test statistics against
their distributions; free-decay segments; virtual sensing of the tip velocity."""

from __future__ import annotations

import re

import numpy as np
import pytest
import scipy.linalg

from design.analysis.innovations import (
    free_decay_segments,
    innovations_from_recording,
    innovations_test,
    nis_test,
    noise_covariance_from_snr,
    shift_mode_frequency,
    virtual_sensing_table,
    whiteness_test,
)
from ident import build_model, load_description
from ident.fe.full_model import with_modal_damping
from ident.foundation.errors import InputError
from ident.recording.setup import ChannelInfo
from ident.virtual_test import TestSystem, simulate_test

RATIOS = (0.0178, 0.0041, 0.0038, 0.0022, 0.0023)  # Table 6, no control
FS = 12800.0
SNR_DB = 40.0
SENSORS = ("y_pair1", "y_pair2")
REFERENCES = ("u_pair1", "u_pair2")


@pytest.fixture(scope="module")
def model(data_dir):
    beam = load_description(data_dir / "beam" / "paper_beam.toml")
    return build_model(with_modal_damping(beam, RATIOS), reduction="guyan")


@pytest.fixture(scope="module")
def recording(model, tmp_path_factory):
    """Impact test through the piezo actuators, 40 dB on every channel, written as MCAP.

    The anti-alias filter is set at fs / 4 so that it removes the pulse's content above fs / 2,
    which the virtual test (by design) leaves out rather than aliasing: with the default
    0.45 fs the recorded free decays would carry that truncation, which no linear model
    predicts."""
    plant = model.state_space()
    A, B, C = plant.A, plant.B, plant.C
    tip = model.recovery_outputs(quantity="velocity")[[model.recovery_labels.index("tip")]]
    system = TestSystem(
        A=A, B=B, C=np.vstack([C, tip]),
        inputs=tuple(ChannelInfo(n, "V", role="reference") for n in REFERENCES),
        outputs=(*(ChannelInfo(n, "V") for n in SENSORS), ChannelInfo("v_tip", "m/s")),
        source="paper beam, Guyan, identified damping",
    )
    test = simulate_test(system, excitation="impact", fs=FS, frame_length=0.25, n_averages=4,
                         snr_db=SNR_DB, aa_cutoff=0.25 * FS, seed=0)
    path = tmp_path_factory.mktemp("rec") / "impact.mcap"
    test.write(path)
    return path, test


def _detuned(model, mode: int, factor: float):
    """The structural model with the undamped frequency of one mode times ``factor``.

    ``K' = K + (factor^2 - 1) omega_k^2 M phi_k phi_k^T M`` (``phi^T M phi = 1``) moves mode
    ``k`` alone: ``K' phi_j = omega_j^2 M phi_j`` for ``j != k``."""
    w2, Phi = scipy.linalg.eigh(model.K, model.M)
    Mp = model.M @ Phi[:, mode - 1]
    K = model.K + (factor**2 - 1) * w2[mode - 1] * np.outer(Mp, Mp)
    return model.replace(K=0.5 * (K + K.T))


def _validate(model, path):
    return innovations_from_recording(
        model, path, sensors=SENSORS, references=REFERENCES, measured={"tip": "v_tip"},
        snr_db=SNR_DB)


def test_true_model_passes_on_a_40_dB_virtual_recording(model, recording):
    path, _ = recording
    res, measured = _validate(model, path)
    assert res.whiteness.white and res.whiteness.p_value >= 0.01
    assert res.nis_test.consistent
    assert res.passed
    assert len(res.segments) == 4  # one free decay per frame (the pretrigger stretch is short)
    assert res.whiteness.n_samples > 10000
    # virtual sensing: the filtered tip velocity against the measured one (which carries 1 %
    # noise itself at 40 dB): within 2 %
    table = virtual_sensing_table(res, measured)
    assert table.loc[0, "relative rms error [-]"] < 0.02
    assert table.loc[0, "correlation [-]"] > 0.999


@pytest.mark.parametrize("mode", [1, 2, 3, 4, 5])
def test_one_frequency_5_percent_off_fails(model, recording, mode):
    path, _ = recording
    wrong = _detuned(model, mode, 1.05)
    w_true = np.sqrt(scipy.linalg.eigh(model.K, model.M, eigvals_only=True))
    w_wrong = np.sqrt(scipy.linalg.eigh(wrong.K, wrong.M, eigvals_only=True))
    assert w_wrong[mode - 1] / w_true[mode - 1] == pytest.approx(1.05, rel=1e-12)
    others = np.delete(np.arange(5), mode - 1)
    assert np.allclose(w_wrong[others], w_true[others], rtol=1e-12)
    res, _ = _validate(wrong, path)
    assert not res.whiteness.white
    assert res.whiteness.p_value < 1e-6
    assert not res.passed


def test_arrays_and_recording_give_the_same_statistics(model, recording):
    path, test = recording
    res_rec, _ = _validate(model, path)
    plant = model.state_space()
    A, C = plant.A, plant.C
    y = test.data[:, 2:4]
    segs = free_decay_segments(test.data[:, :2], FS, frame_length=test.frame_length)
    res = innovations_test(A, C, y, dt=1 / FS, V=noise_covariance_from_snr(y, SNR_DB),
                           segments=segs)
    assert segs == res_rec.segments
    # the recording stores float64 samples: the same numbers
    assert res.whiteness.statistic == pytest.approx(res_rec.whiteness.statistic, rel=1e-12)


def test_shift_mode_frequency_of_a_state_matrix(model):
    A = model.state_space().A
    A2 = shift_mode_frequency(A, 2, 1.05)
    lam = np.sort(np.abs(np.linalg.eigvals(A)))[::2]
    lam2 = np.sort(np.abs(np.linalg.eigvals(A2)))[::2]
    assert lam2[1] / lam[1] == pytest.approx(1.05, rel=1e-9)
    assert np.allclose(np.delete(lam2, 1), np.delete(lam, 1), rtol=1e-9)


def test_noise_free_free_decay_is_predicted_exactly(model):
    """No noise in the data, a filter tuned for 60 dB: after the first samples the innovations
    vanish relative to the signal, and the virtual tip velocity is the true one."""
    plant = model.state_space()
    A, C = plant.A, plant.C
    dt = 1 / FS
    x0 = np.linalg.solve(model.K, model.recovery[model.recovery_labels.index("tip")])
    x = np.concatenate([x0 * 1e-3 / x0.max(), np.zeros(5)])
    Ad = scipy.linalg.expm(A * dt)
    X = [x]
    for _ in range(1999):
        X.append(Ad @ X[-1])
    X = np.array(X)
    y = X @ C.T
    tip = model.recovery_outputs(quantity="velocity")[[model.recovery_labels.index("tip")]]
    res = innovations_test(A, C, y, dt=dt, V=noise_covariance_from_snr(y, 60.0), Z=tip,
                           z_labels=("tip",))
    late = slice(100, None)
    # the data are exact: the innovations fall far below the assumed noise (1e-3 of the rms)
    assert np.max(np.abs(res.innovations[late])) < 1e-5 * np.max(np.abs(y))
    err = np.abs(res.z[late, 0] - (X @ tip.T)[late, 0])
    assert np.max(err) < 1e-5 * np.max(np.abs(X @ tip.T))


def test_statistics_on_white_and_coloured_sequences():
    rng = np.random.default_rng(11)
    e = rng.standard_normal((20000, 2))
    white = whiteness_test(e, lags=20)
    assert white.white and white.dof == 80
    assert np.all(np.abs(white.autocorrelation) < 4 * white.bound)
    # AR(1) with coefficient 0.1: rho(1) = 0.1, far outside the band of +-0.014
    ar = e.copy()
    for k in range(1, ar.shape[0]):
        ar[k] += 0.1 * ar[k - 1]
    coloured = whiteness_test(ar, lags=20)
    assert not coloured.white and coloured.autocorrelation[0] == pytest.approx(0.1, abs=0.02)
    # NIS of N(0, I) innovations is chi2(2) per sample
    nis = np.sum(e**2, axis=1)
    assert nis_test(nis, 2).consistent
    assert not nis_test(1.2 * nis, 2).consistent


def test_portmanteau_p_values_are_uniform_for_white_noise():
    # under H0 the p-value is uniform: over 200 white sequences about alpha of them fail
    rng = np.random.default_rng(3)
    p = np.array([whiteness_test(rng.standard_normal((2000, 2)), lags=10).p_value
                  for _ in range(200)])
    assert 0.35 < np.mean(p) < 0.65
    assert np.mean(p < 0.05) < 0.12


def test_free_decay_segments_of_pulses():
    fs = 1000.0
    u = np.zeros((3000, 1))
    u[500:505, 0] = 1.0
    u[2000:2003, 0] = -2.0
    segs = free_decay_segments(u, fs, settle=0.01, min_length=50, frame_length=1500)
    # quiet before 490, between 515 and 1990 (cut at the frame boundary 1500), after 2013
    assert segs == ((0, 490), (515, 1500), (1500, 1990), (2013, 3000))


def test_bad_input(model, recording):
    path, _ = recording
    with pytest.raises(ValueError, match="give the sensor noise as V or as snr_db"):
        innovations_from_recording(model, path, sensors=SENSORS, references=REFERENCES)
    with pytest.raises(ValueError, match="sensors must name 2 channels"):
        innovations_from_recording(model, path, sensors=SENSORS[:1], references=REFERENCES,
                                   snr_db=40.0)
    with pytest.raises(ValueError, match="segments must not overlap"):
        plant = model.state_space()
        A, C = plant.A, plant.C
        innovations_test(A, C, np.zeros((1000, 2)), dt=1e-4, V=np.eye(2),
                         segments=[(0, 600), (500, 1000)])


def test_nis_blocks_follow_the_segments_and_p_values_print(model, recording):
    from design.analysis.innovations import format_p_value
    from design.analysis.tables import nis_blocks_table

    path, _ = recording
    res, _ = _validate(model, path)
    table = nis_blocks_table(res, block=500)
    # one group per segment (numbered as in res.segments), every used sample in one block
    assert sorted(table["segment"].unique()) == list(range(1, len(res.segments) + 1))
    assert table["samples"].sum() == int(res.used.sum())
    for k, (start, stop) in enumerate(res.segments):
        t = table.loc[table["segment"] == k + 1, "t [s]"]
        assert start * res.dt <= t.min() and t.max() < stop * res.dt
    assert format_p_value(0.0) == "p < 1e-300" and format_p_value(0.2041) == "p = 0.204"


@pytest.mark.parametrize(("snr_db", "what"), [(1e6, "underflows"), (-4000.0, "overflows")])
def test_an_snr_beyond_double_precision_is_named(snr_db, what):
    match = re.escape(f"snr_db = {snr_db:g} dB: the noise variance rms^2 10^(-snr/10) {what} "
                      "double precision")
    with pytest.raises(InputError, match=match):
        noise_covariance_from_snr(np.ones((10, 2)), snr_db)


@pytest.mark.parametrize("v", [1e-30, 1e-320])
def test_a_noise_far_below_the_signal_is_bad_input_without_warnings(model, v):
    """Below ~1e-10 of the prior the covariance update loses definiteness (the Cholesky of S
    fails); far below it the update overflows first (1e-320: NaN in filterpy's products).
    Both are the same InputError, and no RuntimeWarning escapes (filterwarnings = error)."""
    plant = model.state_space()
    A, C = plant.A, plant.C
    dt = 1 / FS
    x0 = np.linalg.solve(model.K, model.recovery[model.recovery_labels.index("tip")])
    x = np.concatenate([x0 * 1e-3 / x0.max(), np.zeros(5)])
    Ad = scipy.linalg.expm(A * dt)
    X = [x]
    for _ in range(499):
        X.append(Ad @ X[-1])
    y = np.array(X) @ C.T
    with pytest.raises(InputError, match="the filter's innovation covariance lost positive "
                       "definiteness: V is too small against the signal"):
        innovations_test(A, C, y, dt=dt, V=v * np.eye(2))
