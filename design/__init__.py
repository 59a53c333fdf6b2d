"""Optimal output-feedback design for structures with piezoceramic sensors and actuators.

``design`` may import ``ident`` (its model type and validation), never the reverse.
"""

from .analysis import closed_loop_matrix, damping_table, is_stable, modal_properties
from .output_feedback import (
    METHODS,
    NoStabilizingGainError,
    OutputFeedbackResult,
    off_diagonal_penalty,
    optimal_output_feedback,
    output_feedback_cost,
)
from .simulation import TimeResponse, initial_response
from .statespace import StateSpace, from_model, from_second_order, state_space

__all__ = [
    "METHODS",
    "NoStabilizingGainError",
    "OutputFeedbackResult",
    "StateSpace",
    "TimeResponse",
    "closed_loop_matrix",
    "damping_table",
    "from_model",
    "from_second_order",
    "initial_response",
    "is_stable",
    "modal_properties",
    "off_diagonal_penalty",
    "optimal_output_feedback",
    "output_feedback_cost",
    "state_space",
]
