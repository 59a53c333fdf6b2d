"""Frequency response functions from time data: H1 and H2 with Welch averaging, and coherence.

The estimators average segment spectra of the reference signals ``x`` (forces, actuator
voltages) and the response signals ``y`` (accelerations, velocities, sensor voltages):

.. math::

    G_{xx} = \\sum_s X_s X_s^H, \\quad G_{yx} = \\sum_s Y_s X_s^H, \\quad
    H_1 = G_{yx} G_{xx}^{-1}, \\quad H_2 = G_{yy} / G_{xy}\\ (\\text{one reference}),

with ``X_s = DFT(w x_s)`` the windowed segment spectra (Bendat and Piersol, ch. 7-9). The
multiple coherence of output ``o`` is ``gamma_o^2 = (H_1 G_xx H_1^H)_oo / (G_yy)_oo``; with a single
reference it is the ordinary coherence ``|G_yx|^2 / (G_xx G_yy)``.

The exponential window ``w[k] = exp(-k / (fs tau))``, applied to references and responses alike,
turns the measured system into the same system with every pole shifted by ``-1/tau`` (the
windowed signals are the original ones times ``exp(-t/tau)``, so ``H_w(s) = H(s + 1/tau)``).
:class:`FRFData` keeps that decay rate as ``window_decay`` so that modal extraction removes it.

References
----------
J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*, 4th ed.,
Wiley, 2010.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ident.foundation.errors import InputError
from ident.foundation.validation import ShapeError, as_float_array, check_choice
from ident.recording.datasets import FRFData

if TYPE_CHECKING:
    from ident.recording.reader import Recording

_WINDOWS = {"burst": "rectangular", "chirp": "rectangular", "impact": "exponential"}

__all__ = [
    "ESTIMATORS",
    "WINDOWS",
    "WelchAverager",
    "detect_impacts",
    "estimate_frf",
    "frf_from_recording",
    "segment_starts",
]

WINDOWS = ("hann", "rectangular", "exponential")
ESTIMATORS = ("H1", "H2")


def _window(kind: str, n: int, fs: float, exponential_end: float) -> tuple[np.ndarray, float]:
    """The window (n,) and its exponential decay rate [1/s] (0 unless exponential)."""
    if kind == "hann":
        # periodic Hann (the DFT-even form used for spectral estimation)
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n), 0.0
    if kind == "rectangular":
        return np.ones(n), 0.0
    if not 0.0 < exponential_end < 1.0:
        raise InputError(f"exponential_end must be in (0, 1), got {exponential_end}")
    # w[k] = exp(-decay k / fs) with w[n] = exponential_end at the end of the segment
    decay = -np.log(exponential_end) * fs / n
    return np.exp(-decay * np.arange(n) / fs), float(decay)


class WelchAverager:
    """Accumulate segment spectra for H1/H2 and coherence, one segment at a time.

    :func:`estimate_frf` feeds it the segments of arrays in memory; a reader of a long recording
    feeds it segments read one by one (memory bounded by a segment).

    Parameters
    ----------
    n_inputs, n_outputs : int
        References ``m`` and responses ``l``.
    fs : float
        Sample rate [Hz].
    nperseg : int
        Segment length [samples].
    window, exponential_end, force_window, estimator
        As in :func:`estimate_frf`.
    """

    def __init__(self, n_inputs: int, n_outputs: int, fs: float, nperseg: int, *,
                 window: str = "hann", exponential_end: float = 0.01,
                 force_window: float | None = None, estimator: str = "H1") -> None:
        check_choice(window, "window", WINDOWS)
        check_choice(estimator, "estimator", ESTIMATORS)
        self.fs = float(fs)
        if not np.isfinite(self.fs) or self.fs <= 0:
            raise InputError(f"fs must be a positive sample rate [Hz], got {fs}")
        if estimator == "H2" and n_inputs != 1:
            raise InputError(f"estimator 'H2' needs exactly one reference, got {n_inputs}")
        self.m, self.l, self.nperseg = int(n_inputs), int(n_outputs), int(nperseg)
        self.window, self.estimator = window, estimator
        self.w, self.decay = _window(window, self.nperseg, self.fs, exponential_end)
        self.wx = self.w.copy()
        if force_window is not None:
            if window != "exponential":
                raise InputError("force_window applies to the exponential (impact) window only")
            self.wx[round(force_window * self.fs):] = 0.0
        n_f = self.nperseg // 2 + 1
        self.Gxx = np.zeros((n_f, self.m, self.m), dtype=complex)
        self.Gyx = np.zeros((n_f, self.l, self.m), dtype=complex)
        self.Gyy = np.zeros((n_f, self.l), dtype=float)
        self.count = 0

    def add(self, x: np.ndarray, y: np.ndarray) -> None:
        """Add one segment: references ``(nperseg, m)`` and responses ``(nperseg, l)``."""
        if x.shape != (self.nperseg, self.m) or y.shape != (self.nperseg, self.l):
            raise ShapeError(
                f"segment must be x {(self.nperseg, self.m)} and y {(self.nperseg, self.l)}, got "
                f"{x.shape} and {y.shape}"
            )
        X = np.fft.rfft(self.wx[:, None] * x, axis=0)  # (n_f, m)
        Y = np.fft.rfft(self.w[:, None] * y, axis=0)  # (n_f, l)
        self.Gxx += X[:, :, None] * X.conj()[:, None, :]
        self.Gyx += Y[:, :, None] * X.conj()[:, None, :]
        self.Gyy += np.abs(Y) ** 2
        self.count += 1

    def result(self, **labels: Any) -> FRFData:
        """The FRFs and multiple coherence of the segments so far (labels as in FRFData)."""
        if self.count < self.m:
            raise InputError(
                f"{self.count} segment(s) cannot separate {self.m} references: need at least "
                f"{self.m} averages (longer record or shorter nperseg)"
            )
        # lines whose G_xx is (numerically) singular carry no information on H: a reference
        # power below 1e-10 of the largest line's (1e-5 in amplitude, far below any noise floor
        # of real data) gives H = 0 and coherence 0 there, listed in extra["unexcited_lines"]
        eig = np.linalg.eigvalsh(self.Gxx)
        excited = eig[:, 0] > 1e-10 * max(float(eig[:, -1].max()), np.finfo(float).tiny)
        if not excited.any():
            raise InputError("the references carry no excitation (G_xx = 0 at every line)")
        H1 = np.zeros_like(self.Gyx)
        # H1 Gxx = Gyx  ->  H1^T = Gxx^-T Gyx^T, solved line by line
        H1[excited] = np.swapaxes(np.linalg.solve(
            np.swapaxes(self.Gxx[excited], 1, 2), np.swapaxes(self.Gyx[excited], 1, 2)), 1, 2)
        if self.estimator == "H1":
            H = H1
        else:
            H = np.zeros_like(H1)
            H[excited, :, 0] = self.Gyy[excited] / self.Gyx[excited, :, 0].conj()
            H[~np.isfinite(H)] = 0.0
        # multiple coherence: (H1 Gxx H1^H)_oo / Gyy_oo
        explained = np.einsum("koi,kij,koj->ko", H1, self.Gxx, H1.conj()).real
        with np.errstate(divide="ignore", invalid="ignore"):
            coherence = np.where(self.Gyy > 0, explained / self.Gyy, 0.0)
        coherence[~excited] = 0.0
        f = np.arange(self.nperseg // 2 + 1) * self.fs / self.nperseg
        extra = {"unexcited_lines": np.flatnonzero(~excited).tolist()} if not excited.all() else {}
        return FRFData(
            f=f, H=H, coherence=np.clip(coherence, 0.0, 1.0), estimator=self.estimator,
            window=self.window, window_decay=self.decay, n_averages=self.count, fs=self.fs,
            nperseg=self.nperseg, extra=extra, **labels,
        )


def segment_starts(n: int, nperseg: int, noverlap: int) -> range:
    """Start indices of the full segments of a record of ``n`` samples."""
    if not 2 <= nperseg <= n:
        raise InputError(f"nperseg must be between 2 and the record length {n}, got {nperseg}")
    if not 0 <= noverlap < nperseg:
        raise InputError(f"noverlap must be in [0, nperseg), got {noverlap}")
    return range(0, n - nperseg + 1, nperseg - noverlap)


def estimate_frf(
    x: np.ndarray,
    y: np.ndarray,
    fs: float,
    *,
    nperseg: int | None = None,
    noverlap: int | None = None,
    starts: Sequence[int] | None = None,
    window: Literal["hann", "rectangular", "exponential"] = "hann",
    exponential_end: float = 0.01,
    force_window: float | None = None,
    estimator: Literal["H1", "H2"] = "H1",
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    input_dofs: Sequence[str] | None = None,
    output_dofs: Sequence[str] | None = None,
    input_units: Sequence[str] | None = None,
    output_units: Sequence[str] | None = None,
    source: str = "",
) -> FRFData:
    """Estimate FRFs and coherence from references ``x`` and responses ``y`` (Welch averaging).

    Parameters
    ----------
    x : (n, m) array_like
        Reference signals (forces, actuator voltages), one column per reference.
    y : (n, l) array_like
        Response signals, one column per response, sampled with ``x``.
    fs : float
        Sample rate [Hz].
    nperseg : int, optional, keyword-only
        Segment length [samples]; defaults to the whole record. The frequency resolution is
        ``fs / nperseg``.
    noverlap : int, optional, keyword-only
        Overlap of consecutive segments [samples]; defaults to ``nperseg // 2`` for the Hann
        window and 0 otherwise (transient and burst frames must not overlap).
    starts : sequence of int, optional, keyword-only
        Explicit segment start indices (e.g. from :func:`detect_impacts`); replaces the regular
        segmentation.
    window : {"hann", "rectangular", "exponential"}, keyword-only
        Hann for random excitation; rectangular for burst and periodic excitation that is fully
        contained in each segment; exponential for impact tests.
    exponential_end : float, keyword-only
        Value of the exponential window at the end of the segment (default 1 %).
    force_window : float, optional, keyword-only
        With the exponential window: length [s] of a transient (force) window applied to the
        references only, zeroing the reference after the impact.
    estimator : {"H1", "H2"}, keyword-only
        H1 (noise on the responses) or H2 (noise on the reference; one reference only).
    inputs, outputs, input_dofs, output_dofs, input_units, output_units : sequence of str
        Labels carried into the result.
    source : str, keyword-only
        Where the time data came from.

    Returns
    -------
    FRFData
        ``H`` of shape ``(nperseg // 2 + 1, l, m)`` on ``f = k fs / nperseg``, and the multiple
        coherence.

    Raises
    ------
    ValueError
        Fewer segments than references (``G_xx`` singular at every line), inconsistent shapes,
        H2 with more than one reference, or references without any excitation.

    Notes
    -----
    Lines where ``G_xx`` is singular (no excitation: outside the excited band, at the spectral
    zeros of an impact pulse) get ``H = 0`` and coherence 0; their indices are listed in
    ``extra["unexcited_lines"]``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal((4096, 1))
    >>> y = 2.0 * x
    >>> frf = estimate_frf(x, y, 1000.0, nperseg=256)
    >>> bool(np.allclose(frf.H[1:-1, 0, 0], 2.0))
    True
    """
    x = as_float_array(x, "x", ndim=2)
    y = as_float_array(y, "y", shape=(x.shape[0], None))
    n = x.shape[0]
    nperseg = n if nperseg is None else int(nperseg)
    avg = WelchAverager(x.shape[1], y.shape[1], fs, nperseg, window=window,
                        exponential_end=exponential_end, force_window=force_window,
                        estimator=estimator)
    if starts is None:
        if noverlap is None:
            noverlap = nperseg // 2 if window == "hann" else 0
        starts = segment_starts(n, nperseg, noverlap)
    starts = [int(s) for s in starts]
    if not starts or min(starts) < 0 or max(starts) + nperseg > n:
        raise InputError(
            f"segment starts must lie in [0, {n - nperseg}] for nperseg={nperseg}, got "
            f"{starts[:3]}{'...' if len(starts) > 3 else ''}"
        )
    for s in starts:
        avg.add(x[s:s + nperseg], y[s:s + nperseg])
    return avg.result(
        outputs=outputs, inputs=inputs, output_dofs=output_dofs, input_dofs=input_dofs,
        output_units=output_units, input_units=input_units, source=source,
    )


def detect_impacts(
    force: np.ndarray,
    fs: float,
    *,
    threshold: float = 0.1,
    pretrigger: float = 0.0,
    min_spacing: float,
) -> np.ndarray:
    """Start indices of impact frames: where ``|force|`` first exceeds ``threshold`` x its peak.

    Parameters
    ----------
    force : (n,) array_like
        Hammer force [N].
    fs : float
        Sample rate [Hz].
    threshold : float, keyword-only
        Trigger level as a fraction of the largest ``|force|``.
    pretrigger : float, keyword-only
        Time [s] kept before each trigger.
    min_spacing : float, keyword-only
        Dead time [s] after a trigger (double hits within it are ignored).

    Returns
    -------
    (n_hits,) ndarray of int
        Frame start indices (trigger index minus the pretrigger, clipped at 0).
    """
    force = as_float_array(force, "force", ndim=1)
    level = threshold * np.max(np.abs(force), initial=0.0)
    if level <= 0:
        raise InputError("force has no impact (it is zero everywhere)")
    above = np.flatnonzero(np.abs(force) >= level)
    hits: list[int] = []
    dead = round(min_spacing * fs)
    for k in above:
        if not hits or k - hits[-1] >= dead:
            hits.append(int(k))
    pre = round(pretrigger * fs)
    return np.maximum(np.asarray(hits) - pre, 0)


def frf_from_recording(
    rec: Recording,
    *,
    group: str | None = None,
    references: Sequence[str] | None = None,
    responses: Sequence[str] | None = None,
    window: str | None = None,
    nperseg: int | None = None,
    overlap: float | None = None,
    estimator: str = "H1",
    exponential_end: float = 0.01,
    progress: bool = False,
) -> FRFData:
    """H1/H2 FRFs of a time group, frame by frame (memory bounded by one frame).

    ``progress`` shows a bar on stderr (when it is a terminal). Defaults come from the
    recording: references and responses from the channel map's roles,
    the window from the excitation (rectangular for burst and chirp, exponential for impact,
    Hann otherwise), the frame length from the setup's ``frame_samples``.
    """
    g = rec.group(group)
    setup = rec.setup
    refs = list(references or [c for c in g.channels if setup.channel(c).role == "reference"])
    resps = list(responses or [c for c in g.channels if setup.channel(c).role == "response"])
    if not refs or not resps:
        raise InputError(
            f"group {g.name!r} needs references and responses (found {refs} and {resps})"
        )
    exc = setup.excitation.get("excitation", setup.excitation.get("type", ""))
    window = window or _WINDOWS.get(exc, "hann")
    if nperseg is not None and int(nperseg) < 2:  # 0 is a mistake, not "the default"
        raise InputError(f"nperseg must be at least 2 samples, got {nperseg}")
    nperseg = int(nperseg or setup.excitation.get("frame_samples") or 0)
    if nperseg <= 0:
        raise InputError("the recording does not state a frame length: give nperseg")
    overlap = (0.5 if window == "hann" else 0.0) if overlap is None else overlap
    if not 0 <= overlap < 1:
        raise InputError(f"overlap must be in [0, 1), got {overlap}")
    avg = WelchAverager(len(refs), len(resps), g.fs, nperseg, window=window,
                        exponential_end=exponential_end, estimator=estimator)
    starts = segment_starts(g.n_samples, nperseg, round(overlap * nperseg))
    from tqdm import tqdm

    for s in tqdm(starts, desc="frf", unit="frame", disable=not progress or None, leave=False):
        seg = rec.read_time(g.name, channels=refs + resps, start=s, stop=s + nperseg).data
        seg = seg.astype(float)
        avg.add(seg[:, : len(refs)], seg[:, len(refs):])
    ch_in = [setup.channel(c) for c in refs]
    ch_out = [setup.channel(c) for c in resps]
    return avg.result(
        inputs=refs, outputs=resps, input_dofs=[c.dof for c in ch_in],
        output_dofs=[c.dof for c in ch_out], input_units=[c.unit for c in ch_in],
        output_units=[c.unit for c in ch_out], source=f"time/{g.name}",
    )
