"""Compensators beyond static output feedback: the compensator type and closed loops, LQG, the
Kalman filter runner, spillover onto unmodelled modes, actuator limits.

Modules
-------
compensator
    Linear output-feedback controllers and the loops they close.
kalman
    A discrete Kalman filter run over a record of sensor samples (filterpy's ``KalmanFilter``).
limits
    Actuator limits: peak and rms voltage over a time history against the amplifier's limit.
lqg
    Observer-based dynamic compensators (LQG), continuous and at a controller's sample rate.
spillover
    Spillover: a controller designed on a reduced model, closed around a full model with more
    modes.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "ClosedLoop": "design.compensators.compensator",
    "Compensator": "design.compensators.compensator",
    "as_compensator": "design.compensators.compensator",
    "closed_loop": "design.compensators.compensator",
    "KalmanRun": "design.compensators.kalman",
    "run_kalman_filter": "design.compensators.kalman",
    "AMPLIFIER_RMS_LIMIT": "design.compensators.limits",
    "ActuatorLimitCheck": "design.compensators.limits",
    "LimitedDesign": "design.compensators.limits",
    "actuator_limits": "design.compensators.limits",
    "limit_table": "design.compensators.limits",
    "scale_R_for_limits": "design.compensators.limits",
    "DiscreteLQGDesign": "design.compensators.lqg",
    "LQGDesign": "design.compensators.lqg",
    "lqg": "design.compensators.lqg",
    "lqg_discrete": "design.compensators.lqg",
    "ModalStateSpace": "design.compensators.spillover",
    "ROLES": "design.compensators.spillover",
    "SpilloverResult": "design.compensators.spillover",
    "modal_state_space": "design.compensators.spillover",
    "spillover": "design.compensators.spillover",
    "spillover_table": "design.compensators.spillover",
})
