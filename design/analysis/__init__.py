"""Analysis of closed loops: damping tables, mode matching, time responses, innovations tests,
tables and plots.
"""
