"""FRF estimation: H1/H2 against closed forms, MIMO separation, coherence, windows."""

from __future__ import annotations

import numpy as np
import pytest

from ident.modal.frf import WelchAverager, detect_impacts, estimate_frf
from ident.recording.datasets import FRFData

FS = 1000.0
N = 512


def _periodic(rng, n_periods: int, m: int) -> np.ndarray:
    """Random signals periodic in N samples (no leakage with the rectangular window)."""
    one = rng.standard_normal((N, m))
    return np.tile(one, (n_periods, 1)) if m else one


def _circular(x: np.ndarray, H: np.ndarray) -> np.ndarray:
    """y = the periodic response of x (period N) through the FRF H (N//2+1, l, m)."""
    n_p = x.shape[0] // N
    X = np.fft.rfft(x[:N], axis=0)
    Y = np.einsum("koi,ki->ko", H, X)
    return np.tile(np.fft.irfft(Y, n=N, axis=0), (n_p, 1))


def _two_pole(f: np.ndarray) -> np.ndarray:
    """Closed-form FRF of a discrete system: H(z) = 1 / (1 - 1.6 z^-1 + 0.8 z^-2)."""
    z = np.exp(2j * np.pi * f / FS)
    return 1.0 / (1 - 1.6 / z + 0.8 / z**2)


def test_h1_and_h2_recover_a_closed_form_frf():
    rng = np.random.default_rng(0)
    f = np.fft.rfftfreq(N, 1 / FS)
    H = _two_pole(f)[:, None, None]
    x = np.zeros((4 * N, 1))
    for p in range(4):  # a different periodic signal in each segment keeps every segment exact
        x[p * N:(p + 1) * N] = rng.standard_normal((N, 1))
    y = np.vstack([_circular(x[p * N:(p + 1) * N], H) for p in range(4)])
    for est in ("H1", "H2"):
        frf = estimate_frf(x, y, FS, nperseg=N, window="rectangular", estimator=est)
        # periodic segments: the estimate is exact up to rounding (relative 1e-12)
        assert np.allclose(frf.H, H, rtol=1e-12, atol=0), est
        assert np.allclose(frf.coherence, 1.0, atol=1e-12)
        assert frf.n_averages == 4 and frf.window_decay == 0.0
    assert np.array_equal(frf.f, f)


def test_mimo_h1_separates_two_references():
    rng = np.random.default_rng(1)
    f = np.fft.rfftfreq(N, 1 / FS)
    H = np.stack([np.stack([_two_pole(f), 2 / (1 + 0 * f)]), np.stack([-_two_pole(f) ** 2,
                  0.5 * np.exp(-2j * np.pi * f / FS)])]).transpose(2, 0, 1)  # (n_f, 2, 2)
    segs = [rng.standard_normal((N, 2)) for _ in range(6)]
    x = np.vstack(segs)
    y = np.vstack([_circular(s, H) for s in segs])
    frf = estimate_frf(x, y, FS, nperseg=N, window="rectangular")
    assert np.allclose(frf.H, H, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="cannot separate 2 references"):
        estimate_frf(x[:N], y[:N], FS, nperseg=N, window="rectangular")
    with pytest.raises(ValueError, match="'H2' needs exactly one reference"):
        estimate_frf(x, y, FS, nperseg=N, estimator="H2")


def test_coherence_of_noisy_output_follows_the_snr():
    # y = x + e with var(e) = var(x) / 4: expected coherence 1 / (1 + 1/4) = 0.8
    rng = np.random.default_rng(2)
    x = rng.standard_normal((400 * N, 1))
    y = x + 0.5 * rng.standard_normal(x.shape)
    frf = estimate_frf(x, y, FS, nperseg=N, window="hann", noverlap=0)
    # 400 averages: the estimate scatters by about 1/sqrt(400) of (1 - gamma^2) per line
    assert abs(np.mean(frf.coherence[1:-1]) - 0.8) < 0.005
    assert abs(np.mean(frf.H[1:-1].real) - 1.0) < 0.01


def test_exponential_window_shifts_poles_by_its_decay():
    # x = impulse, y[k] = a^k: windowed by exp(-d k / fs) the FRF is 1 / (1 - a w z^-1) with
    # w = exp(-d / fs)
    a = 0.95
    x = np.zeros((N, 1))
    x[0] = 1.0
    y = (a ** np.arange(N))[:, None]
    frf = estimate_frf(x, y, FS, nperseg=N, window="exponential", exponential_end=0.01)
    decay = -np.log(0.01) * FS / N
    assert frf.window_decay == pytest.approx(decay, rel=1e-15)
    z = np.exp(2j * np.pi * frf.f / FS)
    expected = 1.0 / (1 - a * np.exp(-decay / FS) / z)
    # truncation at N samples leaves (a w)^N ~ 1e-14 of the response
    assert np.allclose(frf.H[:, 0, 0], expected, rtol=1e-12, atol=1e-13)


def test_force_window_zeroes_the_reference_after_the_impact():
    x = np.zeros((N, 1))
    x[0] = 1.0
    x[300] = 0.5  # a double hit after the force window: ignored
    y = np.ones((N, 1))
    a = estimate_frf(x, y, FS, nperseg=N, window="exponential", force_window=0.1)
    x1 = x.copy()
    x1[300] = 0.0
    b = estimate_frf(x1, y, FS, nperseg=N, window="exponential")
    assert np.allclose(a.H, b.H, rtol=1e-14)
    with pytest.raises(ValueError, match="exponential"):
        estimate_frf(x, y, FS, nperseg=N, window="hann", force_window=0.1)


def test_averager_accumulates_like_the_array_estimate():
    rng = np.random.default_rng(3)
    x, y = rng.standard_normal((4 * N, 2)), rng.standard_normal((4 * N, 3))
    ref = estimate_frf(x, y, FS, nperseg=N, noverlap=N // 2)
    avg = WelchAverager(2, 3, FS, N)
    for s in range(0, 3 * N + 1, N // 2):
        avg.add(x[s:s + N], y[s:s + N])
    got = avg.result()
    assert np.array_equal(got.H, ref.H) and got.n_averages == ref.n_averages == 7


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window": "kaiser"}, "window must be one of"),
        ({"estimator": "H3"}, "estimator must be one of"),
        ({"nperseg": 1}, "nperseg must be between 2"),
        ({"nperseg": N, "noverlap": N}, r"noverlap must be in \[0, nperseg\)"),
        ({"nperseg": N, "starts": [4 * N]}, "segment starts must lie in"),
        ({"window": "exponential", "exponential_end": 1.5}, r"exponential_end must be in \(0, 1\)"),
    ],
)
def test_bad_options_are_named(kwargs, match):
    rng = np.random.default_rng(4)
    x, y = rng.standard_normal((4 * N, 1)), rng.standard_normal((4 * N, 1))
    with pytest.raises(ValueError, match=match):
        estimate_frf(x, y, FS, **kwargs)


def test_frf_data_validation_and_band():
    f = np.arange(10.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        FRFData(f=f[::-1], H=np.ones((10, 1, 1)))
    with pytest.raises(ValueError, match="10 frequency lines"):
        FRFData(f=f, H=np.ones((9, 1, 1)))
    frf = FRFData(f=f, H=np.ones((10, 2, 1)), output_units=("m", "V"))
    assert frf.band(2, 5).f.tolist() == [2, 3, 4, 5]
    with pytest.raises(ValueError, match="keeps fewer than 2"):
        frf.band(20, 30)


def test_detect_impacts_finds_frames_and_skips_double_hits():
    force = np.zeros(5000)
    for k in (100, 1100, 1105, 3100):
        force[k] = 10.0
    starts = detect_impacts(force, FS, threshold=0.5, pretrigger=0.01, min_spacing=0.5)
    assert starts.tolist() == [90, 1090, 3090]
    with pytest.raises(ValueError, match="no impact"):
        detect_impacts(np.zeros(10), FS, min_spacing=0.1)


def test_unexcited_lines_give_zero_and_are_listed():
    # a reference with no content above 100 Hz: those lines carry no information on H
    rng = np.random.default_rng(5)
    f = np.fft.rfftfreq(N, 1 / FS)
    segs = []
    for _ in range(3):
        X = np.fft.rfft(rng.standard_normal(N))
        X[f > 100] = 0.0
        segs.append(np.fft.irfft(X, n=N)[:, None])
    x = np.vstack(segs)
    H = _two_pole(f)[:, None, None]
    y = np.vstack([_circular(s, H) for s in segs])
    frf = estimate_frf(x, y, FS, nperseg=N, window="rectangular")
    low = (f > 0) & (f <= 100)
    assert np.allclose(frf.H[low], H[low], rtol=1e-10)
    assert np.all(frf.H[f > 100] == 0) and np.all(frf.coherence[f > 100] == 0)
    assert frf.extra["unexcited_lines"] == np.flatnonzero(f > 100).tolist()
    with pytest.raises(ValueError, match="no excitation"):
        estimate_frf(np.zeros((N, 1)), y[:N], FS, nperseg=N)
