"""The virtual modal test, and the acceptance of issue 4 on the paper's model (Table 2).

Acceptance: with the two piezo sensors and the five rates theta_i' as responses and the two
piezo actuators as references, modes extracted from a virtual test with 1 % noise (SNR 40 dB)
are within 0.1 % in frequency, 5 % (relative) in damping and MAC >= 0.99 of the model's; without
noise within 1e-6 and 1e-4.
"""

from __future__ import annotations

import numpy as np
import pytest

from ident.fe.model import StructuralModel
from ident.modal.extraction import lscf, mac
from ident.modal.frf import estimate_frf
from ident.recording.reader import Recording
from ident.virtual_test import TestSystem, simulate_test


@pytest.fixture(scope="module")
def paper_system(data_dir) -> TestSystem:
    """Table 2 (corrected, data/paper/ERRATA.md): inputs a1, a2 (V); outputs s1, s2 (V) and q1..q5
    rates."""
    A, B, C = (np.loadtxt(data_dir / "paper" / f"table2_{k}.csv", delimiter=",")
               for k in "ABC")
    return TestSystem.from_state_space(A, B, C, rate_outputs=True, source="Table 2")


def _extract(test, **kw):
    window = "hann" if test.settings["excitation"] == "random" else "rectangular"
    frf = estimate_frf(test.references, test.responses, test.fs, nperseg=test.frame_length,
                       window=window)
    # the five modes span 60 Hz to 3.3 kHz; the band ends below the anti-alias cutoff
    return lscf(frf, fmin=20.0, fmax=4000.0, max_order=40, **kw)


def _compare(res, truth):
    assert res.n_modes == truth.n_modes == 5
    idx = [int(np.argmin(np.abs(res.f - f))) for f in truth.f]
    assert sorted(idx) == list(range(5))  # one extracted mode per model mode
    df = np.abs(res.f[idx] / truth.f - 1)
    dz = np.abs(res.zeta[idx] / truth.zeta - 1)
    macs = np.diag(mac(res.phi[:, idx], truth.phi))
    return df, dz, macs


@pytest.mark.parametrize("seed", [1, 2])
def test_acceptance_with_one_percent_noise(paper_system, seed):
    # burst random at 12.8 kHz, 4 s frames (0.25 Hz lines; the slowest mode decays to 2e-9
    # within each frame), 8 averages, SNR 40 dB on every channel, 24-bit ADC
    test = simulate_test(paper_system, excitation="burst", snr_db=40.0, n_averages=8, seed=seed)
    assert test.residual_decay < 1e-8
    df, dz, macs = _compare(_extract(test), test.truth)
    assert df.max() < 1e-3, df
    assert dz.max() < 0.05, dz
    assert macs.min() >= 0.99, macs


@pytest.mark.parametrize("refine", [True, False])
def test_acceptance_without_noise(paper_system, refine):
    test = simulate_test(paper_system, excitation="burst", snr_db=None, adc_bits=None, seed=3)
    df, dz, macs = _compare(_extract(test, refine=refine), test.truth)
    assert df.max() < 1e-6, df
    assert dz.max() < 1e-4, dz
    assert macs.min() >= 0.99, macs


def test_random_and_chirp_excitation(paper_system):
    # random noise with the Hann window leaks (0.25 Hz lines on a 2 Hz wide first mode): still
    # within the acceptance at 40 dB; chirps drive one actuator per frame in turn
    random = simulate_test(paper_system, excitation="random", snr_db=40.0, n_averages=16, seed=4)
    df, dz, macs = _compare(_extract(random), random.truth)
    assert df.max() < 1e-3 and dz.max() < 0.05 and macs.min() >= 0.99
    chirp = simulate_test(paper_system, excitation="chirp", snr_db=None, adc_bits=None,
                          n_averages=2, seed=5)
    df, dz, macs = _compare(_extract(chirp), chirp.truth)
    assert df.max() < 1e-6 and dz.max() < 1e-4


def test_reproducible_from_the_seed(paper_system):
    kw = {"excitation": "burst", "snr_db": 30.0, "n_averages": 2, "frame_length": 0.5}
    a = simulate_test(paper_system, seed=9, **kw)
    b = simulate_test(paper_system, seed=9, **kw)
    c = simulate_test(paper_system, seed=10, **kw)
    assert a.data.tobytes() == b.data.tobytes()
    assert not np.array_equal(a.data, c.data)


@pytest.mark.parametrize("band", [(5.0, 3000.0), (5.0, 3900.0)])
def test_burst_is_silent_after_the_gate(paper_system, band):
    """After the burst the generator is off: 5 ms after the gate the measured reference is
    below 1e-3 of the burst RMS, also when the band reaches past the anti-alias cutoff (3686
    Hz here), i.e. far below a 40 dB noise floor (1e-2). Measured: 3e-6 to 1.6e-5 for a
    3 kHz band, 2e-4 to 2.9e-4 for 3.9 kHz (over seeds 4-6); the floor is the Nyquist line,
    which the simulation keeps empty, and the gate's spectrum reaches it more as the band nears
    fs / 2. Band-limiting a zero-padded burst instead (the generator before this test) left
    0.07-0.5 of the RMS ringing through the silent part."""
    fs, T = 8192.0, 1.0
    test = simulate_test(paper_system, excitation="burst", fs=fs, frame_length=T,
                         n_averages=2, band=band, snr_db=None, adc_bits=None, seed=4)
    N, nb = test.frame_length, round(0.25 * test.frame_length)
    settle = round(0.005 * fs)
    for k in range(2):
        frame = test.references[k * N:(k + 1) * N]
        rms = np.sqrt(np.mean(frame[:nb] ** 2, axis=0))
        silent = np.abs(frame[nb + settle:]).max(axis=0)
        assert np.all(silent < 1e-3 * rms)
    # the taper is in the record; a hard gate (taper 0) is allowed, a too long one is refused
    assert test.settings["burst_taper"] == 0.01
    simulate_test(paper_system, excitation="burst", fs=fs, frame_length=T, n_averages=1,
                  burst_taper=0.0, snr_db=None)
    with pytest.raises(ValueError, match="burst_taper must be in"):
        simulate_test(paper_system, excitation="burst", fs=fs, frame_length=T, n_averages=1,
                      burst_taper=0.2)
    # a short burst gets a shorter default taper (a quarter of it); the taper does not
    # concern other excitations; a burst of fewer than 2 samples is refused
    short = simulate_test(paper_system, excitation="burst", fs=fs, frame_length=T,
                          n_averages=1, burst_fraction=0.01, snr_db=None)
    assert short.settings["burst_taper"] == pytest.approx(0.25 * round(0.01 * N) / fs)
    simulate_test(paper_system, excitation="impact", fs=fs, frame_length=T, n_averages=1,
                  burst_fraction=0.01, snr_db=None)
    with pytest.raises(ValueError, match="at least 2 are needed"):
        simulate_test(paper_system, excitation="burst", fs=fs, frame_length=T, n_averages=1,
                      burst_fraction=1e-4)


def test_noise_has_the_stated_snr(paper_system):
    kw = {"excitation": "burst", "n_averages": 2, "frame_length": 1.0, "adc_bits": None,
          "seed": 6}
    clean = simulate_test(paper_system, snr_db=None, **kw)
    noisy = simulate_test(paper_system, snr_db=20.0, **kw)  # the signal draws come first
    noise = noisy.data - clean.data
    ratio = np.sqrt(np.mean(noise**2, axis=0) / np.mean(clean.data**2, axis=0))
    # 25600 samples per channel: the RMS estimate scatters by about 1 / sqrt(2 * 25600)
    assert np.allclose(ratio, 0.1, rtol=0.02)


def test_adc_quantization_and_anti_alias_filter(paper_system):
    kw = {"excitation": "random", "n_averages": 1, "frame_length": 1.0, "snr_db": None,
          "seed": 7}
    q8 = simulate_test(paper_system, adc_bits=8, **kw)
    for col, c in enumerate(q8.setup.channels):
        step = 2 * float(c.attributes["adc_full_scale"]) / 2**8
        codes = q8.data[:, col] / step
        assert np.allclose(codes, np.round(codes), atol=1e-6)
    # a 1 kHz 8th-order Butterworth attenuates the reference at 2-4 kHz by (f/1 kHz)^8
    low = simulate_test(paper_system, adc_bits=None, aa_cutoff=1000.0, **kw)
    high = simulate_test(paper_system, adc_bits=None, aa_cutoff=6000.0, **kw)
    f = np.fft.rfftfreq(low.data.shape[0], 1 / low.fs)
    band = (f > 2000) & (f < 4000)
    U_low = np.abs(np.fft.rfft(low.references[:, 0]))[band]
    U_high = np.abs(np.fft.rfft(high.references[:, 0]))[band]
    expected = np.sqrt((1 + (f[band] / 6000) ** 16) / (1 + (f[band] / 1000) ** 16))
    assert np.allclose(U_low / U_high, expected, rtol=1e-9)


def _small_model() -> StructuralModel:
    M = np.diag([1.0, 1.0, 1.0])
    K = 4e4 * np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    return StructuralModel(M=M, C=1e-3 * K + 0.2 * M, K=K, K_s=np.array([[0.0, 1.0, 0.0]]),
                           K_D=np.array([[1.0], [0.0], [-1.0]]), units={"z": "m"},
                           recovery_labels=("z1", "z2", "z3"))


def test_impact_test_with_exponential_window():
    system = TestSystem.from_model(_small_model(), force_at=["z1", "z3"], actuators=False,
                                   sensors=False)
    assert [c.unit for c in system.inputs] == ["N", "N"]
    assert [c.name for c in system.outputs] == ["v_z1", "v_z2", "v_z3"]
    # a 2 ms half-sine (4 samples): the band-limited pulse rings (Gibbs) through the frame at
    # about 1e-7 of its peak, which the exponential window weights; a 0.5 ms pulse (one sample)
    # rings ten times more (frequency error 4e-6)
    test = simulate_test(system, excitation="impact", fs=2048.0, frame_length=8.0,
                         n_averages=4, snr_db=None, adc_bits=None, amplitude=50.0, seed=8,
                         impact_duration=2e-3)
    assert test.residual_decay < 1e-10
    frf = estimate_frf(test.references, test.responses, test.fs, nperseg=test.frame_length,
                       window="exponential", exponential_end=0.05)
    assert frf.window_decay > 0
    res = lscf(frf, fmin=2.0, fmax=600.0, max_order=20)
    truth = test.truth
    idx = [int(np.argmin(np.abs(res.f - f))) for f in truth.f]
    # the exponential window's decay is removed exactly; what remains is the pulse's ringing
    assert np.max(np.abs(res.f[idx] / truth.f - 1)) < 1e-6
    assert np.max(np.abs(res.zeta[idx] / truth.zeta - 1)) < 1e-4
    assert np.min(np.diag(mac(res.phi[:, idx], truth.phi))) > 0.999999


def test_structural_model_defaults_and_recording(tmp_path):
    model = _small_model()
    test = simulate_test(model, excitation="burst", fs=2048.0, frame_length=4.0, n_averages=2,
                         seed=1, structure="three masses")
    names = [c.name for c in test.setup.channels]
    assert names == ["a1", "s1", "v_z1", "v_z2", "v_z3"]
    assert [c.role for c in test.setup.channels] == ["reference"] + ["response"] * 4
    path = test.write(tmp_path / "test.mcap", dtype="float64")
    with Recording(path) as rec:
        assert rec.read_time().data.tobytes() == test.data.tobytes()
        assert rec.setup.excitation["excitation"] == "burst"
        assert rec.setup.excitation["seed"] == 1 and rec.setup.structure == "three masses"
        truth = rec.read_modes("model")
    assert np.array_equal(truth.lam, test.truth.lam)
    assert truth.dof_labels == ("s1", "z1", "z2", "z3")


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: TestSystem.from_state_space(np.eye(2), np.ones((2, 1)), np.ones((1, 2))),
         "asymptotically stable"),
        (lambda: TestSystem.from_state_space(-np.eye(3), np.ones((3, 1)), np.ones((1, 3)),
                                             rate_outputs=True), "even size"),
        (lambda: TestSystem.from_state_space(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)),
                                             input_names=["x"], output_names=["x"]),
         "duplicate channel names"),
        (lambda: simulate_test(TestSystem.from_state_space(-np.eye(2), np.ones((2, 1)),
                                                           np.ones((1, 2))), band=(0, 1e5)),
         "band must satisfy"),
        (lambda: simulate_test(TestSystem.from_state_space(-np.eye(2), np.ones((2, 1)),
                                                           np.ones((1, 2))),
                               excitation="sine"), "excitation must be one of"),
        # 2**2000 overflowed to an internal error; 0 bits quantized every sample to one level
        *[(lambda bits=bits: simulate_test(
            TestSystem.from_state_space(-np.eye(2), np.ones((2, 1)), np.ones((1, 2))),
            adc_bits=bits), "adc_bits must be a whole number of bits from 1 to 64")
          for bits in (0, -3, 2000)],
        (lambda: simulate_test(TestSystem.from_state_space(-np.eye(2), np.ones((2, 1)),
                                                           np.ones((1, 2))), snr_db=float("nan")),
         "snr_db must be a finite number"),
    ],
)
def test_bad_systems_and_options(build, match):
    with pytest.raises(ValueError, match=match):
        build()
