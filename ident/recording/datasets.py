"""The data sets a recording holds: time samples, FRFs with coherence, identified modes.

* :class:`TimeData`: samples of a time group as read back (``t0 + k / fs`` time base);
* :class:`FRFData`: a set of frequency response functions with coherence and frequency axis;
* :class:`ModalResult`: identified modes (``lam``, ``phi``, participation factors, quality);
* :class:`SpectrumData`: spectra of one kind on one frequency axis (auto and cross spectra,
  PSDs, coherence without its FRFs), as imported from lab files.

These are plain containers, validated when constructed. The estimators that produce them live in
:mod:`ident.modal` (:func:`ident.modal.frf.estimate_frf`, :func:`ident.modal.extraction.lscf`,
...); storage never imports the algorithms.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from ident.foundation.atomic import atomic_write_text
from ident.foundation.errors import InputError
from ident.foundation.validation import ShapeError, as_float_array, check_choice, check_labels

__all__ = ["SPECTRUM_KINDS", "FRFData", "ModalResult", "SpectrumData", "TimeData"]


@dataclass(frozen=True, eq=False)
class TimeData:
    """Samples read from a time group.

    Attributes
    ----------
    data : (n, c) ndarray
        Samples (stored dtype), one column per channel.
    channels : tuple of str
    fs : float
        Sample rate [Hz].
    t0 : float
        Time of the group's sample 0 [s].
    start : int
        Index in the group of the first row.
    group : str
    units : tuple of str
        Unit of each channel.
    """

    data: np.ndarray
    channels: tuple[str, ...]
    fs: float
    t0: float
    start: int
    group: str
    units: tuple[str, ...] = ()

    @property
    def t(self) -> np.ndarray:
        """Sample times ``t0 + k / fs`` [s] (never accumulated)."""
        return self.t0 + (self.start + np.arange(self.data.shape[0])) / self.fs

    def column(self, name: str) -> np.ndarray:
        """The samples of channel ``name``."""
        try:
            return self.data[:, self.channels.index(name)]
        except ValueError:
            raise InputError(f"no channel {name!r} in {self.channels}") from None


@dataclass(frozen=True, eq=False)
class FRFData:
    """A set of frequency response functions with their frequency axis.

    Attributes
    ----------
    f : (n_f,) ndarray
        Frequency axis [Hz], strictly increasing.
    H : (n_f, l, m) ndarray of complex
        ``H[k, o, i]``: response ``o`` per reference ``i`` at ``f[k]`` (units ``output/input``).
    coherence : (n_f, l) ndarray or None
        Multiple coherence of each response with all references, in [0, 1].
    outputs, inputs : tuple of str
        Channel names of the responses (length l) and the references (length m).
    output_dofs, input_dofs : tuple of str
        DOF labels (location and direction) of the responses and references.
    output_units, input_units : tuple of str
        Units of the responses and the references.
    estimator : str
        ``"H1"``, ``"H2"``, or where the FRFs came from (``"imported"``, ``"model"``).
    window : str
        Window of the estimate (``"hann"``, ``"rectangular"``, ``"exponential"``, ``"unknown"``).
    window_decay : float
        Decay rate ``1/tau`` [1/s] of an exponential window (0 otherwise). Every pole of ``H`` is
        shifted by ``-window_decay``; modal extraction adds it back.
    n_averages : int
        Number of segments averaged (0 when unknown).
    fs : float or None
        Sample rate of the time data [Hz].
    nperseg : int or None
        Segment length [samples].
    source : str
        Where the FRFs were estimated from (a time group, a file name).
    """

    f: np.ndarray
    H: np.ndarray
    coherence: np.ndarray | None = None
    outputs: tuple[str, ...] | None = None
    inputs: tuple[str, ...] | None = None
    output_dofs: tuple[str, ...] | None = None
    input_dofs: tuple[str, ...] | None = None
    output_units: tuple[str, ...] | None = None
    input_units: tuple[str, ...] | None = None
    estimator: str = "unknown"
    window: str = "unknown"
    window_decay: float = 0.0
    n_averages: int = 0
    fs: float | None = None
    nperseg: int | None = None
    source: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = as_float_array(self.f, "f", ndim=1)
        H = as_float_array(self.H, "H", ndim=3, allow_complex=True).astype(np.complex128)
        if H.shape[0] != f.size:
            raise ShapeError(f"H must have {f.size} frequency lines (as f), got shape {H.shape}")
        if f.size > 1 and np.any(np.diff(f) <= 0):
            raise InputError("f must be strictly increasing")
        _, l, m = H.shape
        coh = None
        if self.coherence is not None:
            coh = as_float_array(self.coherence, "coherence", shape=(f.size, l))
            coh.setflags(write=False)
        for arr in (f, H):
            arr.setflags(write=False)
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "coherence", coh)
        outputs = check_labels(self.outputs, "outputs", l, "y")
        inputs = check_labels(self.inputs, "inputs", m, "x")
        object.__setattr__(self, "outputs", outputs)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(
            self, "output_dofs", check_labels(self.output_dofs or outputs, "output_dofs", l, "")
        )
        object.__setattr__(
            self, "input_dofs", check_labels(self.input_dofs or inputs, "input_dofs", m, "")
        )
        for name, n in (("output_units", l), ("input_units", m)):
            units = tuple(str(u) for u in (getattr(self, name) or ("",) * n))
            if len(units) != n:
                raise ShapeError(f"{name} must have {n} entries, got {len(units)}")
            object.__setattr__(self, name, units)
        decay = float(self.window_decay)
        if not np.isfinite(decay) or decay < 0:
            raise InputError(f"window_decay must be finite and >= 0 [1/s], got {decay}")
        object.__setattr__(self, "window_decay", decay)
        object.__setattr__(self, "n_averages", int(self.n_averages))
        object.__setattr__(self, "extra", dict(self.extra))

    @property
    def omega(self) -> np.ndarray:
        """Frequency axis in rad/s."""
        return 2.0 * np.pi * self.f

    @property
    def n_outputs(self) -> int:
        """Number of responses ``l``."""
        return self.H.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of references ``m``."""
        return self.H.shape[2]

    def band(self, fmin: float | None = None, fmax: float | None = None) -> FRFData:
        """The FRFs restricted to ``fmin <= f <= fmax`` [Hz]."""
        keep = np.ones(self.f.size, dtype=bool)
        if fmin is not None:
            keep &= self.f >= fmin
        if fmax is not None:
            keep &= self.f <= fmax
        if keep.sum() < 2:
            raise InputError(
                f"the band fmin={fmin} Hz, fmax={fmax} Hz keeps fewer than 2 of the "
                f"{self.f.size} lines from {self.f[0]:g} to {self.f[-1]:g} Hz"
            )
        return self.replace(
            f=self.f[keep],
            H=self.H[keep],
            coherence=None if self.coherence is None else self.coherence[keep],
        )

    def select_outputs(self, outputs: Sequence[str]) -> FRFData:
        """The FRFs of the responses named in ``outputs`` (channel names), in that order."""
        have = list(self.outputs or ())
        missing = [o for o in outputs if o not in have]
        if missing:
            raise InputError(f"outputs: {missing} are not responses of the FRF set {have}")
        rows = [have.index(o) for o in outputs]

        def pick(values: tuple[str, ...] | None) -> tuple[str, ...] | None:
            return None if values is None else tuple(values[i] for i in rows)

        return self.replace(
            H=self.H[:, rows], outputs=tuple(outputs), output_dofs=pick(self.output_dofs),
            output_units=pick(self.output_units),
            coherence=None if self.coherence is None else self.coherence[:, rows],
        )

    def replace(self, **changes) -> FRFData:
        """A copy with the given fields replaced (validated again)."""
        names = (
            "f", "H", "coherence", "outputs", "inputs", "output_dofs", "input_dofs",
            "output_units", "input_units", "estimator", "window", "window_decay", "n_averages",
            "fs", "nperseg", "source", "extra",
        )
        unknown = set(changes) - set(names)
        if unknown:
            raise TypeError(f"unknown FRFData fields: {sorted(unknown)}")
        values = {k: getattr(self, k) for k in names}
        values.update(changes)
        return FRFData(**values)


#: Kinds of spectra (the UFF 58 function types they come from: 2, 3, 6, 9, 10, 12, 18, 20, 21,
#: 26).
SPECTRUM_KINDS = ("auto spectrum", "cross spectrum", "coherence", "psd", "esd", "spectrum",
                  "mif", "partial power", "partial coherence", "multiple coherence")


@dataclass(frozen=True, eq=False)
class SpectrumData:
    """Spectra of one kind on one frequency axis, one column per measured function.

    Attributes
    ----------
    f : (n_f,) ndarray
        Frequency axis [Hz], strictly increasing.
    values : (n_f, k) ndarray of complex
        The spectra, column ``j`` of function ``j`` (real spectra have zero imaginary part).
    kind : str
        One of :data:`SPECTRUM_KINDS` (``"psd"``, ``"spectrum"``, ``"coherence"``, ...).
    names : tuple of str
        Name of each column (the file's ID line 1, else its response DOF).
    responses, references : tuple of str
        Response and reference DOF labels of each column (``""`` when the function has none).
    units : tuple of str
        Unit label of each column as the file gives it, in plain ASCII (``"g^2/Hz"``); not
        restricted to the channel-map vocabulary.
    real : bool
        The source stored real values (ordinate types 2 and 4).
    source : str
        Where the spectra came from (a file name).
    extra : dict
        JSON-serializable extras (the UFF header fields of each column, for export).
    """

    f: np.ndarray
    values: np.ndarray
    kind: str
    names: tuple[str, ...] | None = None
    responses: tuple[str, ...] | None = None
    references: tuple[str, ...] | None = None
    units: tuple[str, ...] | None = None
    real: bool = False
    source: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice(self.kind, "kind", SPECTRUM_KINDS)
        f = as_float_array(self.f, "f", ndim=1)
        v = as_float_array(self.values, "values", ndim=2, allow_complex=True).astype(complex)
        if v.shape[0] != f.size:
            raise ShapeError(f"values must have {f.size} frequency lines (as f), got shape "
                             f"{v.shape}")
        if f.size > 1 and np.any(np.diff(f) <= 0):
            raise InputError("f must be strictly increasing")
        for arr in (f, v):
            arr.setflags(write=False)
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "values", v)
        k = v.shape[1]
        names = check_labels(self.names, "names", k, "s")
        object.__setattr__(self, "names", names)
        for key in ("responses", "references", "units"):
            labels = tuple(str(x) for x in (getattr(self, key) or ("",) * k))
            if len(labels) != k:
                raise ShapeError(f"{key} must have {k} entries, got {len(labels)}")
            object.__setattr__(self, key, labels)
        object.__setattr__(self, "real", bool(self.real))
        object.__setattr__(self, "extra", dict(self.extra))

    @property
    def n_functions(self) -> int:
        """Number of columns ``k``."""
        return self.values.shape[1]


_QUALITY_DOC = MappingProxyType({
    "mpc": "modal phase collinearity of phi [-]",
    "n_stable": "number of stable poles in the mode's cluster [-]",
    "f_scatter": "relative standard deviation of f over the cluster [-]",
    "zeta_scatter": "relative standard deviation of zeta over the cluster [-]",
    "mac_consistency": "smallest MAC of the cluster's vectors with the selected one [-]",
    "rank1_error": "second over first singular value of the residue matrix [-]",
})


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Identified modes, sorted by frequency.

    Attributes
    ----------
    lam : (n_modes,) ndarray of complex
        Complex eigenvalues [1/s], ``Im(lam) > 0`` (one of each conjugate pair).
    phi : (n_dof, n_modes) ndarray of complex
        Mode shapes at the measured DOFs, each scaled so that its largest component is 1.
    dof_labels : tuple of str
        The DOF of each row of ``phi`` (the channel map's DOF labels of the responses).
    L : (n_modes, m) ndarray of complex or None
        Participation factors at the references: the residue matrix of mode r is
        ``R_r = phi[:, r] L[r]^T`` (units of the FRF times 1/s), so the scaling is kept.
    input_labels : tuple of str
        The references of ``L``.
    quality : mapping of str to (n_modes,) ndarray
        Quality indicators (see ``ModalResult.QUALITY``), for weighting in later steps.
    method : str
        ``"lscf"``, ``"era"``, ``"model"``, ``"uff55"``, ...
    options : mapping
        JSON-serializable settings and results of the extraction (band, orders, fit error).
    source : str
        What the modes were extracted from.
    stabilization : ident.modal.extraction.StabilizationDiagram or None
        The sweep behind the selection (not stored in files).
    """

    lam: np.ndarray
    phi: np.ndarray
    dof_labels: tuple[str, ...] | None = None
    L: np.ndarray | None = None
    input_labels: tuple[str, ...] | None = None
    quality: Mapping[str, np.ndarray] = field(default_factory=dict)
    method: str = "unknown"
    options: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    # typed Any: the diagram's class belongs to the extraction algorithms, which storage does
    # not import
    stabilization: Any = None

    QUALITY = _QUALITY_DOC

    def __post_init__(self) -> None:
        lam = as_float_array(self.lam, "lam", ndim=1, allow_complex=True).astype(complex)
        n = lam.size
        phi = as_float_array(self.phi, "phi", shape=(None, n), allow_complex=True).astype(complex)
        order = np.lexsort((lam.real, np.abs(lam)))
        lam, phi = lam[order], phi[:, order]
        labels = self.dof_labels
        labels = (
            tuple(f"dof{i + 1}" for i in range(phi.shape[0]))
            if labels is None else tuple(str(s) for s in labels)
        )
        if len(labels) != phi.shape[0]:
            raise ShapeError(f"dof_labels must have {phi.shape[0]} entries, got {len(labels)}")
        L = None
        inputs: tuple[str, ...] = ()
        if self.L is not None:
            L = as_float_array(self.L, "L", shape=(n, None), allow_complex=True).astype(complex)
            L = L[order]
            inputs = (
                tuple(f"x{i + 1}" for i in range(L.shape[1]))
                if self.input_labels is None else tuple(str(s) for s in self.input_labels)
            )
            if len(inputs) != L.shape[1]:
                raise ShapeError(f"input_labels must have {L.shape[1]} entries, got {len(inputs)}")
            L.setflags(write=False)
        quality = {}
        for key, val in dict(self.quality).items():
            arr = as_float_array(val, f"quality[{key!r}]", shape=(n,))[order]
            arr.setflags(write=False)
            quality[str(key)] = arr
        for arr in (lam, phi):
            arr.setflags(write=False)
        object.__setattr__(self, "lam", lam)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "dof_labels", labels)
        object.__setattr__(self, "L", L)
        object.__setattr__(self, "input_labels", inputs)
        object.__setattr__(self, "quality", quality)
        object.__setattr__(self, "options", dict(self.options))

    # ------------------------------------------------------------------ derived
    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return self.lam.size

    @property
    def omega(self) -> np.ndarray:
        """Undamped natural frequencies ``|lam|`` [rad/s]."""
        return np.abs(self.lam)

    @property
    def f(self) -> np.ndarray:
        """Undamped natural frequencies ``|lam| / (2 pi)`` [Hz]."""
        return self.omega / (2.0 * np.pi)

    @property
    def zeta(self) -> np.ndarray:
        """Damping ratios ``-Re(lam) / |lam|`` [-]."""
        return -self.lam.real / np.abs(self.lam)

    def band(self, fmin: float | None = None, fmax: float | None = None) -> ModalResult:
        """The modes with ``fmin <= f <= fmax`` [Hz]."""
        keep = np.ones(self.n_modes, dtype=bool)
        if fmin is not None:
            keep &= self.f >= fmin
        if fmax is not None:
            keep &= self.f <= fmax
        return ModalResult(
            lam=self.lam[keep], phi=self.phi[:, keep], dof_labels=self.dof_labels,
            L=None if self.L is None else self.L[keep], input_labels=self.input_labels or None,
            quality={k: v[keep] for k, v in self.quality.items()}, method=self.method,
            options=self.options, source=self.source,
        )

    # ------------------------------------------------------------------ tables and files
    def to_dataframe(self, *, shapes: bool = True) -> pd.DataFrame:
        """One row per mode, sorted by frequency, units in the column names.

        Columns: ``mode``, ``f [Hz]``, ``omega [rad/s]``, ``zeta [-]``, ``Re lam [1/s]``,
        ``Im lam [1/s]``, the quality indicators (``<name> [-]``) and, with ``shapes``,
        ``Re phi <dof> [-]`` and ``Im phi <dof> [-]`` for every DOF.
        """
        cols: dict[str, Any] = {
            "mode": np.arange(1, self.n_modes + 1),
            "f [Hz]": self.f,
            "omega [rad/s]": self.omega,
            "zeta [-]": self.zeta,
            "Re lam [1/s]": self.lam.real,
            "Im lam [1/s]": self.lam.imag,
        }
        for key, val in self.quality.items():
            cols[f"{key} [-]"] = val
        if shapes:
            for i, dof in enumerate(self.dof_labels or ()):  # a tuple once constructed
                cols[f"Re phi {dof} [-]"] = self.phi[i].real
                cols[f"Im phi {dof} [-]"] = self.phi[i].imag
        return pd.DataFrame(cols)

    def to_csv(self, path: str | os.PathLike[str], *, shapes: bool = True) -> Path:
        """Write :meth:`to_dataframe` as CSV (floats in full precision), atomically."""
        text = self.to_dataframe(shapes=shapes).to_csv(index=False, float_format="%.17g")
        atomic_write_text(path, text)
        return Path(path)

    def to_dict(self) -> dict:
        """A JSON-serializable form (floats kept bit for bit by ``repr``)."""
        return {
            "lam": [[float(v.real), float(v.imag)] for v in self.lam],
            "phi_re": self.phi.real.tolist(),
            "phi_im": self.phi.imag.tolist(),
            "dof_labels": list(self.dof_labels or ()),  # tuples once constructed
            "L_re": None if self.L is None else self.L.real.tolist(),
            "L_im": None if self.L is None else self.L.imag.tolist(),
            "input_labels": list(self.input_labels or ()),
            "quality": {k: v.tolist() for k, v in self.quality.items()},
            "method": self.method,
            "options": self.options,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ModalResult:
        """Inverse of :meth:`to_dict`."""
        try:
            lam = np.array([complex(a, b) for a, b in d["lam"]], dtype=complex)
            n = lam.size
            phi = np.array(d["phi_re"], dtype=float).reshape(-1, n) + 1j * np.array(
                d["phi_im"], dtype=float
            ).reshape(-1, n)
            L = None
            if d.get("L_re") is not None:
                L = np.array(d["L_re"], dtype=float).reshape(n, -1) + 1j * np.array(
                    d["L_im"], dtype=float
                ).reshape(n, -1)
            return cls(
                lam=lam, phi=phi, dof_labels=d["dof_labels"], L=L,
                input_labels=d.get("input_labels") or None,
                quality={k: np.array(v, dtype=float) for k, v in d.get("quality", {}).items()},
                method=d.get("method", "unknown"), options=d.get("options", {}),
                source=d.get("source", ""),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"not a modal result record: {exc}") from exc

    def residues(self) -> np.ndarray:
        """Residue matrices ``R_r = phi_r L_r^T``, shape ``(n_modes, n_dof, m)``."""
        if self.L is None:
            raise InputError("this modal result has no participation factors L")
        return np.einsum("or,ri->roi", self.phi, self.L)
