"""Foundation shared by ident and design: error types, argument validation, atomic output,
provenance, lazy namespaces, the state-space type, the path of the shipped data files, the
TOML reader of the project's input files (config), figures (figures) and plain-text tables
(text). It imports nothing of the project.
"""
