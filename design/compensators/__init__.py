"""Compensators beyond static output feedback: LQG, spillover onto unmodelled modes, actuator
limits.
"""
