"""Analysis of closed loops: damping tables, time responses, innovations tests, tables and plots.
"""
