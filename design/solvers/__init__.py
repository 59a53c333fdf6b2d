"""Solvers: Lyapunov and Riccati equations, zero-order-hold discretization, balancing, and optimal
static output feedback (the paper's quadratic index).
"""
