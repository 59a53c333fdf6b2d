"""Signal processing and modes (pipeline step 2): FRF estimation from a recording, modal extraction
(LSCF, ERA, LSFD), modal scaling, mode-shape expansion and their plots.

Modules
-------
automatic
    Automatic whole-band modal extraction: sub-band LSCF sweeps, selection with reasons,.
expansion
    Mode shapes between measured DOFs and model DOFs: mode pairing (MAC) and expansion.
extraction
    Modal parameter extraction: poly-reference LSCF (PolyMAX) with LSFD, ERA, stabilization.
frf
    Frequency response functions from time data: H1 and H2 with Welch averaging, and coherence.
plots
    Figures of a modal test: stabilization diagram, FRF magnitude and phase, coherence.
scaling
    Modal scaling from measured residues: the input matrix of an identified model.
selection
    Physical-pole selection with reasons: noise floor, modal significance, mains lines, edges.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "CANDIDATE_COLUMNS": "ident.modal.automatic",
    "ModalExtraction": "ident.modal.automatic",
    "automatic_modes": "ident.modal.automatic",
    "sub_bands": "ident.modal.automatic",
    "ModePairing": "ident.modal.expansion",
    "coordinates_from_outputs": "ident.modal.expansion",
    "expand_dynamic": "ident.modal.expansion",
    "expand_serep": "ident.modal.expansion",
    "pair_modes": "ident.modal.expansion",
    "METHODS": "ident.modal.extraction",
    "PoleCluster": "ident.modal.extraction",
    "STATUS_LABELS": "ident.modal.extraction",
    "SelectionCriteria": "ident.modal.extraction",
    "StabilizationDiagram": "ident.modal.extraction",
    "era": "ident.modal.extraction",
    "extract_modes": "ident.modal.extraction",
    "impulse_response": "ident.modal.extraction",
    "local_lsfd": "ident.modal.extraction",
    "lscf": "ident.modal.extraction",
    "lscf_diagram": "ident.modal.extraction",
    "lsfd": "ident.modal.extraction",
    "lsfd_pseudo_mode": "ident.modal.extraction",
    "mac": "ident.modal.extraction",
    "modes_from_state_space": "ident.modal.extraction",
    "mpc": "ident.modal.extraction",
    "pole_clusters": "ident.modal.extraction",
    "real_normal_shapes": "ident.modal.extraction",
    "refine_poles": "ident.modal.extraction",
    "select_poles": "ident.modal.extraction",
    "varpro_poles": "ident.modal.extraction",
    "ESTIMATORS": "ident.modal.frf",
    "Estimation": "ident.modal.frf",
    "LEAKAGE_LIMIT_DB": "ident.modal.frf",
    "LeakageWarning": "ident.modal.frf",
    "WINDOWS": "ident.modal.frf",
    "WelchAverager": "ident.modal.frf",
    "choose_estimation": "ident.modal.frf",
    "describe_estimation": "ident.modal.frf",
    "detect_impacts": "ident.modal.frf",
    "estimate_frf": "ident.modal.frf",
    "frf_from_recording": "ident.modal.frf",
    "segment_starts": "ident.modal.frf",
    "plot_candidates": "ident.modal.plots",
    "plot_coherence": "ident.modal.plots",
    "plot_frf": "ident.modal.plots",
    "plot_stabilization": "ident.modal.plots",
    "ModalScaling": "ident.modal.scaling",
    "ResidueFit": "ident.modal.scaling",
    "collocated_ratio": "ident.modal.scaling",
    "fit_to_residues": "ident.modal.scaling",
    "scale_to_residues": "ident.modal.scaling",
    "REASONS": "ident.modal.selection",
    "band_edge": "ident.modal.selection",
    "cmif": "ident.modal.selection",
    "cmif_peak": "ident.modal.selection",
    "mains_harmonic": "ident.modal.selection",
    "modal_significance": "ident.modal.selection",
    "noise_floor": "ident.modal.selection",
    "seen_mpc": "ident.modal.selection",
})
