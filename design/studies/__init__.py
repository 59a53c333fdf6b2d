"""Studies: design cases, the paper's example and its reproduction, sweeps, and the end-to-end
workflow behind piezo run.

Modules
-------
cases
    Design files: the cases (Q, R, X0, penalty, structure) to design gains for, in TOML.
paper
    The paper's example (Tables 1-7) read from the plain files in ``data/paper``.
reproduce
    Regenerate the paper's Tables 4-7 and Figs. 5-8 from the data files.
study
    A design study: every case of a design file on one structural model.
sweep
    Design sweeps that scale out: placement, weights and Monte Carlo robustness, on Dask.
sweep_plots
    Figures of the design sweeps, spillover, actuator limits and compensator comparisons.
workflow
    The whole workflow: recording -> modes -> identified model -> gains -> tables and figures.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "DesignCase": "design.studies.cases",
    "DesignFile": "design.studies.cases",
    "DesignFileError": "design.studies.cases",
    "EXCITATIONS": "design.studies.cases",
    "ResolvedCase": "design.studies.cases",
    "TradeoffSpec": "design.studies.cases",
    "default_design_file": "design.studies.cases",
    "load_design_file": "design.studies.cases",
    "parse_design": "design.studies.cases",
    "resolve_case": "design.studies.cases",
    "PaperExample": "design.studies.paper",
    "default_data_dir": "design.studies.paper",
    "load_paper_example": "design.studies.paper",
    "printed_unit": "design.studies.paper",
    "ReproduceResult": "design.studies.reproduce",
    "default_beam_description": "design.studies.reproduce",
    "paper_initial_state": "design.studies.reproduce",
    "penalty_paragraph": "design.studies.reproduce",
    "reproduce_paper": "design.studies.reproduce",
    "write_reproduction": "design.studies.reproduce",
    "DesignStudy": "design.studies.study",
    "STUDY_FIGURES": "design.studies.study",
    "actuator_inputs_figure": "design.studies.study",
    "band_warnings": "design.studies.study",
    "case_table": "design.studies.study",
    "damping_figure": "design.studies.study",
    "design_study": "design.studies.study",
    "gain_table": "design.studies.study",
    "study_figures": "design.studies.study",
    "study_summary": "design.studies.study",
    "study_tables": "design.studies.study",
    "tip_velocity_figure": "design.studies.study",
    "tradeoff_figure": "design.studies.study",
    "write_study": "design.studies.study",
    "PATCH_KEYS": "design.studies.sweep",
    "PlacementSweep": "design.studies.sweep",
    "RobustnessSummary": "design.studies.sweep",
    "RobustnessSweep": "design.studies.sweep",
    "SWEEP_FORMAT": "design.studies.sweep",
    "SWEEP_FORMAT_VERSION": "design.studies.sweep",
    "Sweep": "design.studies.sweep",
    "SweepFolderError": "design.studies.sweep",
    "SweepResult": "design.studies.sweep",
    "WeightSweep": "design.studies.sweep",
    "check_sweep_size": "design.studies.sweep",
    "load_sweep_table": "design.studies.sweep",
    "robustness_summary": "design.studies.sweep",
    "run_sweep": "design.studies.sweep",
    "plot_actuator_voltage": "design.studies.sweep_plots",
    "plot_robustness": "design.studies.sweep_plots",
    "plot_spillover": "design.studies.sweep_plots",
    "plot_sweep": "design.studies.sweep_plots",
    "sweep_figure": "design.studies.sweep_plots",
    "WorkflowResult": "design.studies.workflow",
    "authority_table": "design.studies.workflow",
    "run_workflow": "design.studies.workflow",
    "table6_comparison": "design.studies.workflow",
    "table6_paragraph": "design.studies.workflow",
    "workflow_summary": "design.studies.workflow",
    "write_workflow": "design.studies.workflow",
})
