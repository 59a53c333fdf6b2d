"""Compensators beyond static output feedback: the compensator type and closed loops, LQG, the
Kalman filter runner, spillover onto unmodelled modes, actuator limits.
"""
