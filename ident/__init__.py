"""Identification of active beams: the a-priori finite element model with piezoceramic patches,
lab modal test recordings, modal parameter extraction and equation-error model updating.

``ident`` never imports ``design``.
"""

from .beam import BeamFE, build_fe, build_model, frequency_table, patch_table
from .conditioning import ConditionedSystem, conditioned_system
from .description import BeamDescription, DescriptionError, load_description, parse_description
from .expansion import ModePairing, expand_dynamic, expand_serep, pair_modes
from .model import MODEL_FORMAT, MODEL_FORMAT_VERSION, ModelFileError, StructuralModel
from .piezo import actuator_constant, electronic_damping, equivalent_constants, sensor_constant
from .provenance import file_sha256, package_version, provenance_record
from .reduction import (
    NormalModes,
    ReducedModel,
    ReductionError,
    SingularStiffnessError,
    guyan,
    normal_modes,
    serep,
)
from .update import (
    DefinitenessError,
    ModelUpdate,
    UpdateResult,
    UpdateTables,
    update_matrices,
    update_model,
    update_tables,
)
from .validation import ShapeError

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "BeamDescription",
    "BeamFE",
    "ConditionedSystem",
    "DefinitenessError",
    "DescriptionError",
    "ModePairing",
    "ModelFileError",
    "ModelUpdate",
    "NormalModes",
    "ReducedModel",
    "ReductionError",
    "ShapeError",
    "SingularStiffnessError",
    "StructuralModel",
    "UpdateResult",
    "UpdateTables",
    "actuator_constant",
    "build_fe",
    "build_model",
    "conditioned_system",
    "electronic_damping",
    "equivalent_constants",
    "expand_dynamic",
    "expand_serep",
    "file_sha256",
    "frequency_table",
    "guyan",
    "load_description",
    "normal_modes",
    "package_version",
    "pair_modes",
    "parse_description",
    "patch_table",
    "provenance_record",
    "sensor_constant",
    "serep",
    "update_matrices",
    "update_model",
    "update_tables",
]
