"""Optimal output-feedback design for structures with piezoceramic sensors and actuators.

``design`` may import ``ident`` (its model type and validation), never the reverse.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "closed_loop_matrix": "design.analysis.damping",
    "damping_table": "design.analysis.damping",
    "is_stable": "design.analysis.damping",
    "modal_properties": "design.analysis.damping",
    "innovations_from_recording": "design.analysis.innovations",
    "innovations_test": "design.analysis.innovations",
    "TimeResponse": "design.analysis.simulation",
    "initial_response": "design.analysis.simulation",
    "actuator_limits": "design.compensators.limits",
    "scale_R_for_limits": "design.compensators.limits",
    "Compensator": "design.compensators.lqg",
    "lqg": "design.compensators.lqg",
    "lqg_discrete": "design.compensators.lqg",
    "full_beam_model": "design.compensators.spillover",
    "spillover": "design.compensators.spillover",
    "METHODS": "design.solvers.output_feedback",
    "NoStabilizingGainError": "design.solvers.output_feedback",
    "OutputFeedbackResult": "design.solvers.output_feedback",
    "off_diagonal_penalty": "design.solvers.output_feedback",
    "optimal_output_feedback": "design.solvers.output_feedback",
    "output_feedback_cost": "design.solvers.output_feedback",
    "PlacementSweep": "design.studies.sweep",
    "RobustnessSweep": "design.studies.sweep",
    "WeightSweep": "design.studies.sweep",
    "run_sweep": "design.studies.sweep",
    "StateSpace": "ident.foundation.statespace",
    "from_model": "ident.foundation.statespace",
    "from_second_order": "ident.foundation.statespace",
    "state_space": "ident.foundation.statespace",
})
