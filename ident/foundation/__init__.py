"""Foundation shared by ident and design: error types, argument validation, atomic output,
provenance, lazy namespaces and the state-space type. It imports nothing of the project.
"""
