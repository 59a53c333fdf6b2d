"""Optimal output-feedback design for structures with piezoceramic sensors and actuators.

``design`` may import ``ident`` (its model type and validation), never the reverse.
"""

from .analysis import closed_loop_matrix, damping_table, is_stable, modal_properties
from .innovations import innovations_from_recording, innovations_test
from .limits import actuator_limits, scale_R_for_limits
from .lqg import Compensator, lqg, lqg_discrete
from .output_feedback import (
    METHODS,
    NoStabilizingGainError,
    OutputFeedbackResult,
    off_diagonal_penalty,
    optimal_output_feedback,
    output_feedback_cost,
)
from .simulation import TimeResponse, initial_response
from .spillover import full_beam_model, spillover
from .statespace import StateSpace, from_model, from_second_order, state_space
from .sweep import PlacementSweep, RobustnessSweep, WeightSweep, run_sweep

__all__ = [
    "METHODS",
    "Compensator",
    "NoStabilizingGainError",
    "OutputFeedbackResult",
    "PlacementSweep",
    "RobustnessSweep",
    "StateSpace",
    "TimeResponse",
    "WeightSweep",
    "actuator_limits",
    "closed_loop_matrix",
    "damping_table",
    "from_model",
    "from_second_order",
    "full_beam_model",
    "initial_response",
    "innovations_from_recording",
    "innovations_test",
    "is_stable",
    "lqg",
    "lqg_discrete",
    "modal_properties",
    "off_diagonal_penalty",
    "optimal_output_feedback",
    "output_feedback_cost",
    "run_sweep",
    "scale_R_for_limits",
    "spillover",
    "state_space",
]
