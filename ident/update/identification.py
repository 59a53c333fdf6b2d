"""From a recording and a beam description to an identified model (steps 2-3 of the workflow).

1. FRFs of a time group of the recording (H1, Welch; the window from the test's excitation);
2. modes by LSCF with automatic pole selection (:func:`ident.modal.automatic_modes`), band by band
   when ``bands`` are given (a wide band with a mode near its lower edge is better split);
3. the measured shapes (accelerometers and piezo sensors) turned into the a-priori model's
   coordinates through its recovery matrix and ``K_s``
   (:func:`ident.modal.expansion.coordinates_from_outputs`);
4. the equation-error update of ``(M, C, K)`` (:func:`ident.update.update_model`). Default:
   the exact (minimum-change) method on the real normal-mode approximation of the measured
   shapes (:func:`ident.modal.real_normal_shapes`). With as many modes as coordinates these data
   are consistent with a symmetric model (classical damping) and the result reproduces the
   measured eigenvalues exactly. Complex shapes with penalized least squares
   (``shapes="complex", method="least-squares"``) allow non-proportional damping, but on the
   shipped test their small errors in modes 4-5 move the identified frequencies by up to 14 %
   (20 noise seeds at 40 dB), where the real shapes keep every frequency within 1e-4;
5. the modal scaling of the identified model to the measured residues of the actuator FRFs
   (:func:`ident.modal.scaling.scale_to_residues`): eigendata leave each mode's scale free, and
   with it
   the input matrix ``B = -M^-1 K_D`` that a controller design needs;
6. the output rows (``K_s``, the recovery rows of the measured points) and the actuator columns
   (``K_D``) fitted to the residues of every response the model knows, piezo sensors included
   (:func:`ident.modal.scaling.fit_to_residues`, at the poles of step 2 by LSFD): the
   description's piezo constants and recovery read the identified coordinates only as well as
   the description fits the beam, and a design needs the actuator-to-sensor loop as measured.

The result carries the identified :class:`~ident.fe.model.StructuralModel` (provenance: the
recording's and the description's SHA-256, extraction and update settings) and report tables.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd
import scipy.linalg

from ident.fe.beam import build_fe, build_model, retained_dofs
from ident.fe.description import load_description
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.provenance import file_sha256, package_version
from ident.foundation.validation import check_choice
from ident.modal.automatic import automatic_modes
from ident.modal.expansion import coordinates_from_outputs
from ident.modal.extraction import local_lsfd, lsfd_pseudo_mode, real_normal_shapes
from ident.modal.frf import describe_estimation, frf_from_recording
from ident.modal.scaling import ModalScaling, ResidueFit, fit_to_residues, scale_to_residues
from ident.recording.datasets import FRFData, ModalResult
from ident.recording.reader import Recording
from ident.update.adequacy import Adequacy, check_adequacy, converged_mesh
from ident.update.equation_error import UpdateResult, UpdateTables, update_model, update_tables

__all__ = ["IDENTIFY_REDUCTIONS", "Identification", "identification_report", "identify"]

#: Reductions of the a-priori model that :func:`identify` takes: those of the beam model, and
#: ``"auto"`` (Guyan; where the adequacy check refuses it, SEREP onto the key nodes' rotations
#: of a converged mesh, then SEREP onto every rotation of the description's mesh).
IDENTIFY_REDUCTIONS = ("guyan", "serep", "none", "auto")
# damping ratio of the pseudo-mode that stands for the modes above the band in the fit of the
# out-of-band residual (small: its static part is what is kept)
_PSEUDO_DAMPING = 1e-3
# the out-of-band residual is fitted over the top of the highest band, from its top / 4
_RESIDUAL_SPAN = 4.0


@dataclass(frozen=True, eq=False)
class Identification:
    """Result of :func:`identify`.

    Attributes
    ----------
    model : StructuralModel
        The identified model (the a-priori model's labels; ``K_s``, ``K_D`` and the measured
        recovery rows fitted to the residues where ``residue_fit`` is not None).
    a_priori : StructuralModel
        The a-priori model built from the beam description.
    modes : ModalResult
        The extracted modes (at the measured DOFs).
    phi : (n, k) ndarray of complex
        The measured shapes in the model's coordinates.
    update : UpdateResult
        The equation-error update (residuals, change, identified eigenvalues, MAC).
    scaling : ModalScaling or None
        The modal scaling to the measured residues (None when it was not asked for).
    tables : UpdateTables
        ``modes`` (measured vs identified f, zeta, MAC) and ``change`` per matrix.
    frf : FRFData
        The FRFs the modes came from.
    notes : tuple of str
        What the identification chose on its own (a reduction the adequacy check picked).
    residue_fit : ResidueFit or None
        The output rows and actuator columns fitted to the residues of every response the model
        knows (None without the modal scaling).
    """

    model: StructuralModel
    a_priori: StructuralModel
    modes: ModalResult
    phi: np.ndarray
    update: UpdateResult
    scaling: ModalScaling | None
    tables: UpdateTables
    frf: FRFData
    notes: tuple[str, ...] = ()
    residue_fit: ResidueFit | None = None


# SI factor and time derivative (relative to velocity) of the response units a beam test uses
_RESPONSE_UNITS = {
    "m": (1.0, -1), "mm": (1e-3, -1), "um": (1e-6, -1),
    "m/s": (1.0, 0), "mm/s": (1e-3, 0),
    "m/s^2": (1.0, 1), "g": (9.80665, 1),
    "V": (1.0, 0), "mV": (1e-3, 0),  # piezo sensors read K_s q', a rate like velocity
}
_REFERENCE_UNITS = {"V": 1.0, "mV": 1e-3}
# forces (a hammer, a shaker's force gauge) at a measured DOF also scale the model: the modal
# mass alone sets their residues (ident.modal.scaling)
_FORCE_UNITS = {"N": 1.0, "kN": 1e3}


def _to_si_rates(modes: ModalResult, out_units: Sequence[str],
                 in_units: Sequence[str], source: str,
                 in_dofs: Sequence[str] | None = None) -> ModalResult:
    """Shapes and residues in SI rates: every response as a velocity (m/s, or V for the piezo
    sensors, which read ``K_s q'``), every reference in V (actuators) or N (forces, labelled
    by their DOF ``in_dofs``, where the model reads them).

    A displacement shape is ``1 / lam`` times the velocity shape of the same mode and an
    acceleration shape ``lam`` times it; the residues scale the same way, so mixed channels and
    the modal scaling to the residues stay consistent.
    """
    dof_labels = modes.dof_labels
    if dof_labels is None:  # ModalResult fills in default labels on construction
        raise TypeError("modes.dof_labels is None: not a ModalResult as constructed")
    factor = np.ones((modes.phi.shape[0], modes.lam.size), dtype=complex)
    for i, unit in enumerate(out_units):
        if unit not in _RESPONSE_UNITS:
            raise InputError(
                f"{source}: response {dof_labels[i]!r} is in {unit!r}; the identification "
                f"takes {', '.join(_RESPONSE_UNITS)}"
            )
        si, power = _RESPONSE_UNITS[unit]
        factor[i] = si * modes.lam ** (-power)
    L, input_labels = modes.L, modes.input_labels
    if L is not None and input_labels is not None:
        # poles and shapes come from every reference; the residues that scale the model from
        # the actuator voltages and the forces among them (other references are left out)
        units = {**_REFERENCE_UNITS, **_FORCE_UNITS}
        keep = [i for i, u in enumerate(in_units) if u in units]
        if keep:
            L = L[:, keep] / np.array([units[in_units[i]] for i in keep])[None, :]
            input_labels = tuple(
                in_dofs[i] if in_dofs is not None and in_units[i] in _FORCE_UNITS
                else input_labels[i] for i in keep)
        else:  # nothing to scale to (identify refuses to scale then)
            L, input_labels = None, None
    phi = modes.phi * factor
    return ModalResult(
        lam=modes.lam, phi=phi, dof_labels=modes.dof_labels, L=L,
        input_labels=input_labels, quality=modes.quality, method=modes.method,
        options=modes.options, source=modes.source,
    )


def _check_bands(spans: Sequence[tuple[float | None, float | None]]) -> None:
    """Bands extracted separately must not overlap: a mode in two bands would count twice."""
    edges = sorted((lo if lo is not None else 0.0, hi if hi is not None else np.inf)
                   for lo, hi in spans)
    for (lo1, hi1), (lo2, _) in itertools.pairwise(edges):
        if lo2 < hi1:
            raise InputError(f"bands [{lo1:g}, {hi1:g}] and [{lo2:g}, ...] Hz overlap: a mode "
                             "in both would be identified twice")


def _selected_group(rec: Recording, group: str | None,
                    runs: Sequence[str] | str | None) -> str:
    """A time group of the selection (its channels are those of the whole selection)."""
    from ident.recording.setup import ALL_RUNS

    if group is not None:
        return rec.group(group).name
    resolved = rec.setup.resolve_runs(rec.groups)
    names = [runs] if isinstance(runs, str) else list(runs or [])
    if names == [ALL_RUNS] or (not names and len(resolved) == 1):
        names = [r.name for r in resolved]
    if not names:  # frf_from_recording says which runs there are
        return rec.group(None).name if len(rec.groups) == 1 else next(iter(rec.groups))
    return rec.setup.run(names[0], rec.groups).groups[0]


def _check_band_range(spans: Sequence[tuple[float | None, float | None]], frf: FRFData,
                      source: str) -> None:
    """Every band inside the data: below Nyquist and within the FRFs' excited lines."""
    fs = frf.fs if frf.fs is not None else 2 * float(frf.f[-1])  # an imported set: its axis
    nyquist = fs / 2
    excited = np.ones(frf.f.size, dtype=bool)
    excited[list(frf.extra.get("unexcited_lines", []))] = False
    excited[0] = False  # the DC line carries no modal information
    lines = frf.f[excited]
    lo_data, hi_data = (float(lines[0]), float(lines[-1])) if lines.size else (0.0, 0.0)
    for lo, hi in spans:
        if lo is not None and hi is not None and lo >= hi:
            raise InputError(f"band [{lo:g}, {hi:g}] Hz: its start must be below its end")
        for edge, value in (("start", lo), ("end", hi)):
            if value is None:
                continue
            if value > nyquist:
                raise InputError(
                    f"band {edge} {value:g} Hz is above the Nyquist frequency {nyquist:g} Hz of "
                    f"{source} (sample rate {fs:g} Hz)")
            outside = value >= hi_data if edge == "start" else not lo_data < value <= hi_data
            if outside:
                raise InputError(
                    f"band {edge} {value:g} Hz is outside the frequency range of the data of "
                    f"{source}: {lo_data:g} to {hi_data:g} Hz (sample rate {fs:g} Hz, "
                    "excited lines)")


def _merge(parts: Sequence[ModalResult]) -> ModalResult:
    """Modes of several bands as one result (sorted by frequency)."""
    if len(parts) == 1:
        return parts[0]
    lam = np.concatenate([p.lam for p in parts])
    phi = np.hstack([p.phi for p in parts])
    order = np.argsort(np.abs(lam))
    quality = {k: np.concatenate([np.asarray(p.quality[k]) for p in parts])[order]
               for k in parts[0].quality if all(k in p.quality for p in parts)}
    L = None
    Ls = [p.L for p in parts if p.L is not None]
    if len(Ls) == len(parts):
        L = np.vstack(Ls)[order]
    return ModalResult(
        lam=lam[order], phi=phi[:, order], dof_labels=parts[0].dof_labels, L=L,
        input_labels=parts[0].input_labels, quality=quality, method=parts[0].method,
        options={"bands": [dict(p.options) for p in parts]}, source=parts[0].source,
    )


def identify(
    recording: str | os.PathLike[str],
    beam: str | os.PathLike[str],
    *,
    group: str | None = None,
    runs: Sequence[str] | str | None = None,
    bands: Sequence[tuple[float, float]] | None = None,
    fmin: float | None = None,
    fmax: float | None = None,
    max_order: int = 60,
    reduction: Literal["guyan", "serep", "none", "auto"] = "guyan",
    method: Literal["exact", "least-squares"] = "exact",
    shapes: Literal["real", "complex"] = "real",
    regularization: float = 1e-5,
    mac_threshold: float = 0.8,
    scale: Literal["residues", "none"] = "residues",
    response_dofs: Sequence[str] | None = None,
    sensors: bool = False,
    accelerometers: bool = True,
    nperseg: int | None = None,
    window: Literal["hann", "rectangular", "exponential"] | None = None,
    overlap: float | None = None,
    exponential_end: float = 0.01,
) -> Identification:
    """Identify ``(M, C, K)`` of the beam in ``beam`` from the modal test in ``recording``.

    Parameters
    ----------
    recording : path-like
        MCAP recording (``piezo ingest`` or ``piezo simulate-test``).
    beam : path-like
        Beam description (TOML): the a-priori model.
    group : str, optional, keyword-only
        One time group of the recording.
    runs : str or sequence of str, optional, keyword-only
        Runs of the test (``"all"``: every run; default: its only run); see
        :func:`ident.modal.frf.frf_from_recording`.
    bands : sequence of (float, float), optional, keyword-only
        Frequency bands [Hz] extracted separately and merged; default one band ``fmin..fmax``.
    fmin, fmax : float, optional, keyword-only
        The band [Hz] when ``bands`` is not given.
    max_order : int, keyword-only
        Highest LSCF model order of the stabilization diagram. A mode near the low edge of a
        wide band needs a high order: on the shipped test (10-3900 Hz) the 60 Hz mode's pole is
        still 1 % and 110 % off in frequency and damping at order 40, and selected at 60.
    reduction : {"guyan", "serep", "none", "auto"}, keyword-only
        Reduction of the a-priori model (its coordinates are the identified model's);
        ``"auto"``: Guyan onto the rotations (then onto the key nodes' rotations only);
        where the adequacy check finds that it cannot hold the measured modes, the mesh
        refined until its frequencies up to 1.5 times the band's top change by less than
        0.5 % (:func:`ident.update.adequacy.converged_mesh`)
        and reduced by SEREP onto the rotations of the description's key nodes (ends, segment
        joints, patch edges: as many coordinates as the default mesh, the refined mesh's
        lowest modes exactly); then SEREP onto every rotation of the description's mesh. The
        first model with no more coordinates than measured DOFs that the check accepts is
        used, said in ``notes`` and the provenance; none: a one-line refusal.
    method : {"exact", "least-squares"}, keyword-only
        Update method (:func:`ident.update.update_matrices`).
    shapes : {"real", "complex"}, keyword-only
        Use the real normal-mode approximation of the measured shapes, or the complex shapes
        (for non-proportional damping; pair with ``method="least-squares"``).
    regularization, mac_threshold : float, keyword-only
        Passed to the update (``regularization`` to the least-squares method only).
    scale : {"residues", "none"}, keyword-only
        Rescale the identified modes to the measured residues (needs actuator references).
    response_dofs : sequence of str, optional, keyword-only
        Measured DOFs used for the shapes (default: every recovery DOF of the model measured).
    sensors : bool, keyword-only
        Also use the piezo sensor channels. Off by default: they read strain rate, which puts the
        first bending mode tens of dB below the higher ones (coherence 0.1-0.6 at 40 dB SNR in
        the shipped test), where the accelerometers see it clearly.
    accelerometers : bool, keyword-only
        Use the structure's response channels (accelerometers, velocity or displacement
        sensors at the model's recovery DOFs); off with ``sensors=True`` uses the piezo
        sensors alone.
    nperseg, window, overlap, exponential_end : optional, keyword-only
        FRF estimation (default: chosen from the test's excitation kind and frame length,
        :func:`ident.modal.frf.choose_estimation`).

    Raises
    ------
    ValueError
        Unreadable inputs, no modes found, modes whose DOFs do not match the beam description,
        fewer modes than needed, a mode that matches no a-priori mode, or an identified model
        that would lose definiteness.
    """
    check_choice(method, "method", ("exact", "least-squares"))
    check_choice(shapes, "shapes", ("real", "complex"))
    check_choice(scale, "scale", ("residues", "none"))
    rec_path, beam_path = Path(recording), Path(beam)
    check_choice(reduction, "reduction", IDENTIFY_REDUCTIONS)
    description = load_description(beam_path)
    auto = reduction == "auto"
    a_priori = build_model(description, reduction="guyan" if reduction == "auto" else reduction)
    # the fewest coordinates "auto" can reach: the key nodes' rotations
    n_least = (retained_dofs(build_fe(description), reduction="serep",
                             retained="key rotations").size if auto else a_priori.n_dof)
    recovery_labels, sensor_labels = a_priori.recovery_labels, a_priori.sensor_labels
    if recovery_labels is None or sensor_labels is None:  # filled in on construction
        raise TypeError("the a-priori model has no labels: not a StructuralModel as constructed")
    if not (sensors or accelerometers):
        raise InputError("no measured DOFs chosen: use the accelerometers, the piezo sensors "
                         "or both")
    if bands and (fmin is not None or fmax is not None):
        raise InputError("give the extraction bands (bands) or one band (fmin, fmax), not both")
    known = ((set(recovery_labels) if accelerometers else set())
             | (set(sensor_labels) if sensors else set()))
    with Recording(rec_path) as rec:
        setup = rec.setup
        g = rec.group(_selected_group(rec, group, runs))
        responses = [c for c in g.channels if setup.channel(c).role == "response"]
        dofs = [setup.channel(c).dof for c in responses]
        use = [c for c, d in zip(responses, dofs, strict=True)
               if d in known and (response_dofs is None or d in response_dofs)]
        everything = set(recovery_labels) | set(sensor_labels)
        if len(use) < n_least:
            raise InputError(
                f"{rec_path.name}: its response DOFs match only {len(use)} measured DOFs of the "
                f"beam description {beam_path.name} (not in it: "
                f"{sorted(set(dofs) - everything)}; piezo sensors "
                f"{'used' if sensors else 'not used'}, accelerometers "
                f"{'used' if accelerometers else 'not used'}); the model needs at least "
                f"{n_least}{' (the rotations of its key nodes)' if auto else ''}"
            )
        # every response the model knows gives residues for the fit of its outputs (step 6)
        extra = [c for c, d in zip(responses, dofs, strict=True)
                 if d in everything and c not in use] if scale == "residues" else []
        frf_all = frf_from_recording(rec, group=group, runs=runs, responses=use + extra,
                                     nperseg=nperseg, window=window, overlap=overlap,
                                     exponential_end=exponential_end)
    frf = frf_all.select_outputs(use) if extra else frf_all
    spans = list(bands) if bands else [(fmin, fmax)]
    _check_bands(spans)
    _check_band_range(spans, frf, rec_path.name)
    # the whole-band extraction with physical-pole selection and per-mode refinement of
    # `piezo modes` (ident.modal.automatic): one band needs no hand-made sub-bands
    parts = [automatic_modes(frf, fmin=lo, fmax=hi, max_order=max_order).modes
             for lo, hi in spans]
    raw = _merge(parts)
    if frf.output_units is None or frf.input_units is None:  # FRFData fills in "" units
        raise TypeError("the FRFs carry no units: not an FRFData as constructed")
    modes = _to_si_rates(raw, frf.output_units, frf.input_units, rec_path.name,
                         in_dofs=frf.input_dofs)
    if modes.lam.size == 0:
        raise InputError(f"{rec_path.name}: no physical modes found in {spans} Hz")
    labels = list(modes.dof_labels or ())

    def coordinates(model: StructuralModel) -> np.ndarray:
        phi = coordinates_from_outputs(model, modes.phi, labels)
        return real_normal_shapes(phi) if shapes == "real" else phi

    used = "guyan" if auto else reduction
    notes: list[str] = []
    a_priori_record: dict[str, Any] = {"reduction": used, "retained": "rotations",
                                       "n_coordinates": a_priori.n_dof}
    if auto:
        top = max((hi for _, hi in spans if hi is not None), default=float(frf.f[-1]))
        chosen = _auto_a_priori(description, a_priori, coordinates, modes.lam,
                                n_measured=len(use), f_top=_REFINE_TOP * top,
                                mac_threshold=mac_threshold, source=beam_path.name)
        a_priori, phi, adequacy = chosen.model, chosen.phi, chosen.adequacy
        used, a_priori_record = chosen.record["reduction"], chosen.record
        notes += list(chosen.notes)
    else:
        phi = coordinates(a_priori)
        adequacy = check_adequacy(a_priori, modes.lam, phi, mac_threshold=mac_threshold)
    record: dict[str, Any] = {
        "producer": "piezo identify",
        "version": package_version(),
        "inputs": {
            "recording": {"path": rec_path.name, "sha256": file_sha256(rec_path)},
            "beam": {"path": beam_path.name, "sha256": file_sha256(beam_path)},
        },
        "extraction": {"method": modes.method, "bands [Hz]": [list(b) for b in spans],
                       "max_order": max_order, "n_modes": int(modes.lam.size),
                       "dofs": labels, "frf": frf.source, "shapes": shapes,
                       "frf estimation": frf.extra.get("estimation", {}),
                       "reduction": used, "notes": notes},
        "a priori": a_priori_record,
        "trusted band [Hz]": _trusted_band(spans, frf),
    }
    if not adequacy.adequate:
        raise InputError(adequacy.message(
            f"the a-priori model of {beam_path.name} ({used}: {a_priori.n_dof} "
            "coordinates)"))
    options = {"regularization": regularization} if method == "least-squares" else {}
    updated = update_model(
        a_priori, modes.lam, phi, method=method, mac_threshold=mac_threshold,
        provenance=record, **options,
    )
    if scale == "residues" and modes.L is None:
        raise InputError(f"{rec_path.name}: references in {sorted(set(frf.input_units))}; the "
                         "scaling to residues needs actuator voltages (V, mV) or forces (N, "
                         "kN) among them: "
                         "combine a run of the actuators (--run HAMMER PULSES), or scale none")
    scaling = scale_to_residues(updated.model, modes) if scale == "residues" else None
    fit = None
    if scaling is not None:
        try:
            fit = fit_to_residues(scaling.model, _residues_at(frf_all, raw, parts, spans,
                                                              use, rec_path.name))
        except InputError as exc:  # e.g. a least-squares update that moved a mode
            notes.append(f"outputs and actuators not fitted to the residues: {exc}")
    if fit is not None:
        try:
            residual = _out_of_band_residual(frf_all, raw, spans, fit.model)
        except InputError as exc:  # too few lines at the band's top
            residual = None
            notes.append(f"the piezo sensors' out-of-band residual was not fitted: {exc}")
        if residual is not None:
            provenance = fit.model.provenance_dict()
            provenance["out-of-band residual"] = residual
            fit = replace(fit, model=fit.model.replace(provenance=provenance))
            if not residual["used"]:
                notes.append(f"the piezo sensors' out-of-band residual is not used: "
                             f"{residual['why not used']}; a design's closed loop is "
                             "evaluated on the identified modes alone")
    actuators = set(a_priori.actuator_labels or ())
    if scaling is not None and not actuators & set(modes.input_labels or ()):
        # the force residues fix the modal masses; what the actuators do to each mode is then
        # read from the collocated sensors (ident.modal.scaling.fit_to_residues), or else the
        # description's piezo constants seen through the identified model's coordinates
        if fit is not None and "actuators" in fit.model.provenance.get("residue fit", {}):
            notes.append(
                "scaled to force residues only: the actuators' authority (B) was not measured; "
                "it comes from the piezo sensors' residues through the collocated pairs "
                "(K_D = -K_s^T / R_f), and the residual of the modes above the band is not "
                "known: check strong gains against a run of the actuators (--run with their "
                "references)")
        else:
            notes.append(
                "scaled to force residues only: the actuators' authority (B) was not measured "
                "and rests on the description's piezo constants; check designs against a run of "
                "the actuators (--run with their references)")
    model = (fit.model if fit is not None else scaling.model if scaling is not None
             else updated.model)
    return Identification(
        model=model, a_priori=a_priori,
        modes=modes, phi=phi, update=updated.result, scaling=scaling,
        tables=update_tables(updated.result), frf=frf, notes=tuple(notes), residue_fit=fit,
    )


def _out_of_band_residual(frf: FRFData, raw: ModalResult,
                          spans: Sequence[tuple[float | None, float | None]],
                          model: StructuralModel) -> dict[str, Any] | None:
    """What the modes above the band add to the piezo sensors' FRFs from the actuators: the
    upper residual ``H(w) ~ j w D1`` of a rate output, ``D1`` (sensors x actuators) in V s/V,
    beyond what the model's own modes above the band give.

    A collocated loop's zeros, and with them how far a strong gain moves a mode, depend on it.
    It is fitted over the top of the highest band (from a quarter of its top frequency) by LSFD
    at the poles there, with the lower and upper residual terms and one pseudo-mode above the
    band (:func:`ident.modal.extraction.lsfd_pseudo_mode`) at the frequency (of 1.05 to 4 times
    the band's top) that fits the FRFs best: the next mode above a band bends the FRFs near its
    top more than an upper residual term can follow. ``D1`` is the pseudo-mode's static part
    plus the upper residual term.
    None where the FRFs lack the sensors or the actuators in V."""
    sensors = [o for o, d, u in zip(frf.outputs or (), frf.output_dofs or (),
                                    frf.output_units or (), strict=True)
               if d in (model.sensor_labels or ()) and u in ("V", "mV")]
    actuators = [i for i, (name, u) in enumerate(zip(frf.inputs or (), frf.input_units or (),
                                                     strict=True))
                 if name in (model.actuator_labels or ()) and u in _REFERENCE_UNITS]
    if not sensors or not actuators:
        return None
    lo, hi = max(spans, key=lambda span: span[1] if span[1] is not None else np.inf)
    sub = frf.select_outputs(sensors)
    hi_f = hi if hi is not None else float(sub.f[-1])
    # the top of the band is where the modes above it show
    lo_f = max(lo if lo is not None else float(sub.f[1]), hi_f / _RESIDUAL_SPAN)
    f = np.abs(raw.lam) / (2 * np.pi)
    lam = raw.lam[(f >= lo_f) & (f <= hi_f)]
    w_p, d = lsfd_pseudo_mode(sub, lam, 2 * np.pi * hi_f * np.geomspace(1.05, 4.0, 28),
                              fmin=lo_f, fmax=hi_f, zeta=_PSEUDO_DAMPING)
    # residue R of an undamped pseudo-mode at a rate output: R = S / 2, H = j w S / (w_p^2 - w^2)
    D1 = 2 * d["R"][-1].real / w_p**2 + d["residuals"][3] / d["omega_c"]
    D1 = D1[:, actuators]
    out_si = np.array([_RESPONSE_UNITS[u][0] for u in sub.output_units or ()])
    in_si = np.array([_REFERENCE_UNITS[(frf.input_units or ())[i]] for i in actuators])
    D1 = D1 * out_si[:, None] / in_si[None, :]
    # the model's own modes above the band already give their part
    labels = [(sub.output_dofs or ())[k] for k in range(len(sensors))]
    names = [(frf.inputs or ())[i] for i in actuators]
    rows = [list(model.sensor_labels or ()).index(o) for o in labels]
    cols = [list(model.actuator_labels or ()).index(a) for a in names]
    w2, Phi = scipy.linalg.eigh(model.K, model.M)
    static = [np.outer(model.K_s[rows] @ Phi[:, k], -(Phi[:, k] @ model.K_D[:, cols])) / w2[k]
              for k in range(w2.size)]
    above = np.sqrt(np.abs(w2)) > 2 * np.pi * hi_f
    for k in np.flatnonzero(above):
        D1 -= static[k]
    # modes add to a collocated pair's loop with one sign (the sign of every mode's own static
    # part); a residual of the other sign is not modes above the band (an anti-aliasing
    # filter's roll-off near the band's top, a sensor circuit) and is not used
    diag = [np.array([P[i, i] for P in static]) for i in range(min(D1.shape))]
    collocated = all(np.all(v > 0) or np.all(v < 0) for v in diag)
    physical = collocated and all(np.sign(D1[i, i]) == np.sign(v[0])
                                  for i, v in enumerate(diag))
    record: dict[str, Any] = {
        "D1 [V s/V]": D1.tolist(), "sensors": labels, "actuators": names,
        "band [Hz]": [lo_f, hi_f], "pseudo-mode [Hz]": w_p / (2 * np.pi),
        "fit error [-]": float(d["fit_error"]), "used": bool(physical)}
    if not physical:
        record["why not used"] = (
            "the sensors and actuators are not collocated pairs (the modes' static parts "
            "change sign)" if not collocated else
            "its diagonal has the opposite sign of every mode's: not modes above the band")
    return record


def _residues_at(frf: FRFData, raw: ModalResult, parts: Sequence[ModalResult],
                 spans: Sequence[tuple[float | None, float | None]], used: Sequence[str],
                 source: str) -> ModalResult:
    """The modes ``raw`` extracted from the responses ``used`` of ``frf``, with their shapes at
    the other responses of ``frf`` too, in SI rates.

    The other responses' residues come from LSFD at the extracted poles, mode by mode within
    its band (:func:`ident.modal.extraction.local_lsfd`, as the extraction's own shapes); their
    shapes are the least-squares fit of those residues for the extraction's participation
    factors ``L`` (``R_r = phi_r L_r^T``)."""
    extra = [o for o in (frf.outputs or ()) if o not in used]
    phi, dofs = raw.phi, tuple(raw.dof_labels or ())
    if extra and raw.L is not None:
        other = frf.select_outputs(extra)
        phi_extra = np.zeros((len(extra), raw.lam.size), complex)
        for part, (lo, hi) in zip(parts, spans, strict=True):
            if part.lam.size == 0:
                continue
            R = local_lsfd(other, part.lam, fmin=lo, fmax=hi)["R"]
            for lam, R_r in zip(part.lam, R, strict=True):
                r = int(np.argmin(np.abs(raw.lam - lam)))
                L = raw.L[r]
                phi_extra[:, r] = R_r @ L.conj() / np.vdot(L, L).real
        phi = np.vstack([phi, phi_extra])
        dofs = dofs + tuple(other.output_dofs or ())
    unit_of = dict(zip(frf.outputs or (), frf.output_units or (), strict=True))
    units = tuple(unit_of[o] for o in [*used, *extra])
    if frf.input_units is None:  # FRFData fills in "" units
        raise TypeError("the FRFs carry no units: not an FRFData as constructed")
    full = ModalResult(lam=raw.lam, phi=phi, dof_labels=dofs, L=raw.L,
                       input_labels=raw.input_labels, method=raw.method, source=raw.source)
    return _to_si_rates(full, units, frf.input_units, source,
                        in_dofs=frf.input_dofs)


@dataclass(frozen=True, eq=False)
class _Choice:
    """The a-priori model reduction 'auto' chose, its shapes, check, notes and record."""

    model: StructuralModel
    phi: np.ndarray
    adequacy: Adequacy
    notes: tuple[str, ...]
    record: dict[str, Any]


def _auto_a_priori(description, guyan_model: StructuralModel, coordinates, lam: np.ndarray, *,
                   n_measured: int, f_top: float, mac_threshold: float,
                   source: str) -> _Choice:
    """Reduction 'auto': the first a-priori model, with no more coordinates than measured DOFs,
    that the adequacy check accepts: Guyan onto every rotation of the description's mesh, then
    (a mesh finer than the key nodes) onto its key nodes' rotations; SEREP onto the key nodes'
    rotations of the converged mesh; SEREP onto every rotation of the description's mesh.
    None: a one-line refusal naming what each one lacked."""
    tried: list[str] = []
    first: Adequacy | None = None
    for kind in ("guyan", "guyan key", "refined", "serep"):
        record: dict[str, Any] = {"reduction": "guyan" if kind.startswith("guyan") else "serep",
                                  "retained": "key rotations" if kind in ("guyan key", "refined")
                                  else "rotations"}
        if kind == "guyan":
            model = guyan_model
            what = f"Guyan onto the {model.n_dof} rotations of the description's mesh"
        elif kind == "guyan key":
            n_key = retained_dofs(build_fe(description), reduction="guyan",
                                  retained="key rotations").size
            if n_key == guyan_model.n_dof:  # the description's mesh has only its key nodes
                continue
            model = build_model(description, reduction="guyan", retained="key rotations")
            what = f"Guyan onto the rotations of its {model.n_dof} key nodes"
        elif kind == "refined":
            refinement = converged_mesh(description, f_top=f_top)
            model = build_model(refinement.description, reduction="serep",
                                retained="key rotations")
            what = (f"{refinement.summary()}, then SEREP onto the rotations of its "
                    f"{model.n_dof} key nodes (ends, segment joints, patch edges)")
            record["max_element_length [m]"] = refinement.max_element_length
        else:
            model = build_model(description, reduction="serep")
            what = f"SEREP onto the {model.n_dof} rotations of the description's mesh"
        record["n_coordinates"] = model.n_dof
        record["n_elements"] = model.provenance.get("mesh", {}).get("n_elements")
        if model.n_dof > n_measured:
            tried.append(f"{what}: {model.n_dof} coordinates, more than the {n_measured} "
                         "measured DOFs")
            continue
        phi = coordinates(model)
        adequacy = check_adequacy(model, lam, phi, mac_threshold=mac_threshold)
        first = first or adequacy
        if adequacy.adequate:
            notes = () if kind == "guyan" else (
                f"reduction auto: {'; '.join(tried)}: {what} used instead",)
            return _Choice(model, phi, adequacy, notes, record)
        tried.append(f"{what}: {'; '.join(adequacy.problems)}")
    f = np.abs(np.asarray(lam)) / (2 * np.pi)
    raise InputError(
        f"no a-priori model of {source} can hold the measured modes ({_hz_list(f)}): tried "
        f"{' | '.join(tried)}; {first.advice if first is not None else _AUTO_ADVICE}")


# "auto" refines the mesh until its frequencies up to this multiple of the band's top converge
_REFINE_TOP = 1.5
_AUTO_ADVICE = ("measure more DOFs (--sensors both), narrow the band, or describe the beam "
                "more closely")


def _hz_list(f: np.ndarray) -> str:
    return ", ".join(f"{float(v):.4g}" for v in f) + " Hz"


def identification_report(result: Identification) -> str:
    """A Markdown report: extracted modes, measured vs identified, change from the a-priori."""
    m = result.modes
    extracted = pd.DataFrame({
        "f [Hz]": np.abs(m.lam) / (2 * np.pi),
        "omega [rad/s]": np.abs(m.lam),
        "zeta [-]": -m.lam.real / np.abs(m.lam),
    }, index=pd.RangeIndex(1, m.lam.size + 1, name="mode"))
    parts = [
        "# Identification report",
        "",
        f"Recording: `{result.model.provenance['inputs']['recording']['path']}`, beam "
        f"description: `{result.model.provenance['inputs']['beam']['path']}`.",
        f"Update: {result.update.parametrization} parameters, {result.update.method}; "
        f"{result.update.message}",
        "",
        *[f"FRFs of run `{run}`: {describe_estimation(est)}."
          for run, est in result.frf.extra.get("estimation", {}).items()],
        "",
        _band_sentence(result),
        "",
        *[f"Note: {note}." for note in result.notes],
        *([""] if result.notes else []),
        "## Extracted modes",
        extracted.to_markdown(floatfmt=".6g"),
        "",
        "## Measured vs identified",
        result.tables.modes.to_markdown(floatfmt=".6g"),
        "",
        "## Change from the a-priori model",
        result.tables.change.to_markdown(floatfmt=".4g"),
        "",
    ]
    if result.scaling is not None:
        parts += [
            "## Modal scaling to the measured residues",
            "`s` multiplies the modal mass and stiffness of each mode (1: unchanged).",
            "",
            result.scaling.table.to_markdown(floatfmt=".4g"),
            "",
        ]
    if result.residue_fit is not None:
        parts += [
            "## Outputs and actuators fitted to the residues",
            "The rows of " + ", ".join(f"`{u}`" for u in result.residue_fit.updated)
            + " now reproduce each measured mode's residues at every response (misfit: the "
            "relative 2-norm over responses and references; imaginary part: what the real "
            "normal modes leave out).",
            "",
            result.residue_fit.table.to_markdown(floatfmt=".4g"),
            "",
        ]
    residual = result.model.provenance.get("out-of-band residual")
    if residual:
        D1 = pd.DataFrame(np.asarray(residual["D1 [V s/V]"]), index=list(residual["sensors"]),
                          columns=list(residual["actuators"]))
        lo, hi = residual["band [Hz]"]
        parts += [
            "## Out-of-band residual of the piezo sensors",
            f"What the modes above the band add to the sensors per actuator, `H ~ j w D1` "
            f"[V s/V], fitted over {lo:.4g}-{hi:.4g} Hz with a pseudo-mode at "
            f"{residual['pseudo-mode [Hz]']:.4g} Hz (fit error {residual['fit error [-]']:.2g}); "
            + ("`piezo design` evaluates the closed loops with it."
               if residual["used"] else f"not used: {residual['why not used']}."),
            "",
            D1.to_markdown(floatfmt=".4g"),
            "",
        ]
    return "\n".join(parts)


def _trusted_band(spans: Sequence[tuple[float | None, float | None]],
                  frf: FRFData) -> list[float]:
    """``[lo, hi]`` [Hz]: the extraction bands' span (the data's range where a band is open).

    Stored in the identified model's provenance (``"trusted band [Hz]"``): ``piezo design``
    warns when a closed loop moves a mode out of it."""
    los = [lo for lo, _ in spans if lo is not None]
    his = [hi for _, hi in spans if hi is not None]
    lo = min(los) if len(los) == len(spans) else float(frf.f[1])
    hi = max(his) if len(his) == len(spans) else float(frf.f[-1])
    return [float(lo), float(hi)]


def _band_sentence(result: Identification) -> str:
    """Where the identified model is trustworthy: the extraction bands, and its modes there."""
    f = np.abs(result.modes.lam) / (2 * np.pi)
    spans = result.model.provenance.get("extraction", {}).get("bands [Hz]", [])
    lo = min((b[0] for b in spans if b[0] is not None), default=None)
    hi = max((b[1] for b in spans if b[1] is not None), default=None)
    lo_text = f"{lo:g}" if lo is not None else f"{result.frf.f[1]:g}"
    hi_text = f"{hi:g}" if hi is not None else f"{result.frf.f[-1]:g}"
    return (f"Trustworthy band: {lo_text} to {hi_text} Hz, where the {f.size} measured modes "
            f"(1-{f.size}, {f.min():.4g} to {f.max():.4g} Hz) were fitted; outside it the "
            "identified model extrapolates, and a closed loop that moves a mode out of it is "
            "not predicted by the test.")
