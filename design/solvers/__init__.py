"""Solvers: Lyapunov equations and optimal static output feedback (the paper's quadratic index).
"""
