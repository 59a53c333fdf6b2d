"""Foundation shared by ident and design: error types, argument validation, atomic output,
provenance, lazy namespaces, the state-space type, the path of the shipped data files, the
TOML reader of the project's input files (config), figures (figures) and plain-text tables
(text). It imports nothing of the project.

Modules
-------
atomic
    Atomic file output: a temporary file beside the target, renamed over it at the end.
collector
    The cyclic garbage collector around start-up imports, and in forked workers.
config
    Reading the project's TOML files: typed key access whose errors name the file and key path.
errors
    The project's exception hierarchy.
figures
    Figures: a new axes (or the one given), a figure as PNG (written atomically), and figures.
lazy
    Lazy package namespaces (PEP 562).
limits
    Resource guards: a size that scales memory is checked against a limit before it is
    allocated.
outputs
    A command's outputs: never one of its inputs, and all of them or none.
provenance
    Provenance of outputs: the project version and the SHA-256 of every input file.
resources
    The project's shipped data files, found the same way from a checkout and from a wheel.
statespace
    The project's one state-space type (Eqs. 39, 47-52).
text
    Plain-text tables for the command line, without pandas.
threads
    BLAS threads: one thread for the small-matrix work, where more threads only wait for a core.
units
    The units vocabulary of channel maps: units, their quantities, aliases and ratio labels.
validation
    Validation at the public boundary: one helper per kind of check.
warm_figures
    Imported by the figure workers' fork server: matplotlib loaded and warmed up once.
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "LEFTOVERS": "ident.foundation.atomic",
    "PartialFile": "ident.foundation.atomic",
    "atomic_output": "ident.foundation.atomic",
    "atomic_write_bytes": "ident.foundation.atomic",
    "atomic_write_files": "ident.foundation.atomic",
    "atomic_write_text": "ident.foundation.atomic",
    "partial_files": "ident.foundation.atomic",
    "freeze_and_resume": "ident.foundation.collector",
    "imports_uncollected": "ident.foundation.collector",
    "pause_collection": "ident.foundation.collector",
    "Reader": "ident.foundation.config",
    "load_toml": "ident.foundation.config",
    "InputError": "ident.foundation.errors",
    "NumericalError": "ident.foundation.errors",
    "PiezoError": "ident.foundation.errors",
    "DISPLAY_COLUMNS": "ident.foundation.figures",
    "FIGURE_PROCESSES_ENV": "ident.foundation.figures",
    "FigureDrawer": "ident.foundation.figures",
    "MARGINS": "ident.foundation.figures",
    "axes": "ident.foundation.figures",
    "envelope": "ident.foundation.figures",
    "figure_png": "ident.foundation.figures",
    "figure_processes": "ident.foundation.figures",
    "minor_ticks_in_view": "ident.foundation.figures",
    "new_figure": "ident.foundation.figures",
    "plain_log_labels": "ident.foundation.figures",
    "lazy_exports": "ident.foundation.lazy",
    "DEFAULT_MAX_MEMORY": "ident.foundation.limits",
    "MAX_MEMORY_ENV": "ident.foundation.limits",
    "ResourceLimitError": "ident.foundation.limits",
    "check_size": "ident.foundation.limits",
    "format_bytes": "ident.foundation.limits",
    "max_memory": "ident.foundation.limits",
    "parse_bytes": "ident.foundation.limits",
    "StagedOutputs": "ident.foundation.outputs",
    "check_outputs": "ident.foundation.outputs",
    "same_file": "ident.foundation.outputs",
    "staged_outputs": "ident.foundation.outputs",
    "write_files": "ident.foundation.outputs",
    "file_sha256": "ident.foundation.provenance",
    "package_version": "ident.foundation.provenance",
    "provenance_record": "ident.foundation.provenance",
    "data_path": "ident.foundation.resources",
    "StateSpace": "ident.foundation.statespace",
    "accepts_system": "ident.foundation.statespace",
    "as_state_space": "ident.foundation.statespace",
    "check_sample_time": "ident.foundation.statespace",
    "from_model": "ident.foundation.statespace",
    "from_second_order": "ident.foundation.statespace",
    "is_system": "ident.foundation.statespace",
    "state_space": "ident.foundation.statespace",
    "text_table": "ident.foundation.text",
    "BLAS_ENV_VARS": "ident.foundation.threads",
    "BLAS_THREADS_ENV": "ident.foundation.threads",
    "blas_threads": "ident.foundation.threads",
    "cli_blas_threads": "ident.foundation.threads",
    "QUANTITIES": "ident.foundation.units",
    "UNITS": "ident.foundation.units",
    "UnitError": "ident.foundation.units",
    "normalize_unit": "ident.foundation.units",
    "split_unit_ratio": "ident.foundation.units",
    "unit_quantity": "ident.foundation.units",
    "unit_text": "ident.foundation.units",
    "ShapeError": "ident.foundation.validation",
    "as_float_array": "ident.foundation.validation",
    "as_square_matrix": "ident.foundation.validation",
    "check_choice": "ident.foundation.validation",
    "check_labels": "ident.foundation.validation",
    "check_positive_definite": "ident.foundation.validation",
    "check_positive_semidefinite": "ident.foundation.validation",
    "check_symmetric": "ident.foundation.validation",
})
