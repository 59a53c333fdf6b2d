"""Studies: design cases, the paper's example and its reproduction, sweeps, and the end-to-end
workflow behind piezo run.
"""
