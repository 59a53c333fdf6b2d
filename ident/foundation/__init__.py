"""Foundation shared by ident and design: error types, argument validation, atomic output,
provenance, lazy namespaces, the state-space type and the path of the shipped data files. It
imports nothing of the project.
"""
