"""Analysis of closed loops: damping tables, mode matching, time responses, innovations tests,
tables and plots.

Modules
-------
damping
    Closed-loop analysis: modes of ``A`` and ``A - BGC``, and damping tables (Tables 6 and 7).
innovations
    Model validation by innovations: a model's Kalman filter run on measured sensor signals.
mode_matching
    Closed-loop modes matched to open-loop modes by their eigenvectors.
plots
    Figures: time histories (Figs. 5-8) and damping with and without control.
residual
    The modes above an identified model's band, put back as pseudo-modes (issue 11).
simulation
    Initial-condition time histories of the open and closed loop (Figs. 5-8).
tables
    Tables for people: gains and damping beside the paper's values, written as CSV and Markdown.
tradeoff
    What the actuators can buy: closed-loop damping against actuator voltage along a weight
    sweep.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "closed_loop_matrix": "design.analysis.damping",
    "damping_table": "design.analysis.damping",
    "is_stable": "design.analysis.damping",
    "lqg_damping_table": "design.analysis.damping",
    "modal_properties": "design.analysis.damping",
    "modes_from_eigenvalues": "design.analysis.damping",
    "Exclusions": "design.analysis.innovations",
    "InnovationsResult": "design.analysis.innovations",
    "NISTest": "design.analysis.innovations",
    "OutOfBandDecay": "design.analysis.innovations",
    "WhitenessTest": "design.analysis.innovations",
    "excited_references": "design.analysis.innovations",
    "format_p_value": "design.analysis.innovations",
    "free_decay_segments": "design.analysis.innovations",
    "innovations_from_recording": "design.analysis.innovations",
    "innovations_test": "design.analysis.innovations",
    "model_frequencies": "design.analysis.innovations",
    "nis_test": "design.analysis.innovations",
    "noise_covariance_from_snr": "design.analysis.innovations",
    "out_of_band_decay": "design.analysis.innovations",
    "shift_mode_frequency": "design.analysis.innovations",
    "virtual_sensing_table": "design.analysis.innovations",
    "whiteness_test": "design.analysis.innovations",
    "ModeMatch": "design.analysis.mode_matching",
    "match_modes": "design.analysis.mode_matching",
    "mode_numbers": "design.analysis.mode_matching",
    "plot_damping": "design.analysis.plots",
    "plot_innovation_autocorrelation": "design.analysis.plots",
    "plot_nis": "design.analysis.plots",
    "plot_response": "design.analysis.plots",
    "plot_tradeoff": "design.analysis.plots",
    "plot_virtual_sensing": "design.analysis.plots",
    "RESIDUAL_ABOVE": "design.analysis.residual",
    "Residual": "design.analysis.residual",
    "model_residual": "design.analysis.residual",
    "with_residual": "design.analysis.residual",
    "TimeResponse": "design.analysis.simulation",
    "compensator_response": "design.analysis.simulation",
    "default_time_step": "design.analysis.simulation",
    "initial_response": "design.analysis.simulation",
    "pluck_state": "design.analysis.simulation",
    "response_point": "design.analysis.simulation",
    "settling_time": "design.analysis.simulation",
    "flatten_columns": "design.analysis.tables",
    "gain_comparison": "design.analysis.tables",
    "innovations_table": "design.analysis.tables",
    "nis_blocks_table": "design.analysis.tables",
    "paper_comparison": "design.analysis.tables",
    "render_table": "design.analysis.tables",
    "wrap_lines": "design.analysis.tables",
    "write_table": "design.analysis.tables",
    "ActuatorVoltage": "design.analysis.tradeoff",
    "DESIGNS": "design.analysis.tradeoff",
    "TradeOff": "design.analysis.tradeoff",
    "VoltageLimitedDesign": "design.analysis.tradeoff",
    "actuator_voltage": "design.analysis.tradeoff",
    "limits_table": "design.analysis.tradeoff",
    "tradeoff": "design.analysis.tradeoff",
    "tradeoff_table": "design.analysis.tradeoff",
    "transmission_zeros": "design.analysis.tradeoff",
    "weight_for_voltage": "design.analysis.tradeoff",
})
