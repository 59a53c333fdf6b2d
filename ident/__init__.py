"""Identification of active beams: the a-priori finite element model with piezoceramic patches,
lab modal test recordings, modal parameter extraction and equation-error model updating.

``ident`` never imports ``design``.
"""

from .beam import BeamFE, build_fe, build_model, frequency_table, patch_table
from .calibration import calibrate_modes
from .conditioning import ConditionedSystem, conditioned_system
from .description import BeamDescription, DescriptionError, load_description, parse_description
from .expansion import (
    ModePairing,
    coordinates_from_outputs,
    expand_dynamic,
    expand_serep,
    pair_modes,
)
from .frf import FRFData, estimate_frf
from .identification import Identification, identification_report, identify
from .ingest import ingest
from .modal import ModalResult, era, extract_modes, lscf, mac
from .model import MODEL_FORMAT, MODEL_FORMAT_VERSION, ModelFileError, StructuralModel
from .piezo import actuator_constant, electronic_damping, equivalent_constants, sensor_constant
from .provenance import file_sha256, package_version, provenance_record
from .recording import ChannelInfo, Recording, RecordingWriter, TestSetup, repair_recording
from .reduction import (
    NormalModes,
    ReducedModel,
    ReductionError,
    SingularStiffnessError,
    guyan,
    normal_modes,
    serep,
)
from .scaling import ModalScaling, scale_to_residues
from .uff import export_uff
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
from .virtual_test import TestSystem, simulate_test

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "BeamDescription",
    "BeamFE",
    "ChannelInfo",
    "ConditionedSystem",
    "DefinitenessError",
    "DescriptionError",
    "FRFData",
    "Identification",
    "ModalResult",
    "ModalScaling",
    "ModePairing",
    "ModelFileError",
    "ModelUpdate",
    "NormalModes",
    "Recording",
    "RecordingWriter",
    "ReducedModel",
    "ReductionError",
    "ShapeError",
    "SingularStiffnessError",
    "StructuralModel",
    "TestSetup",
    "TestSystem",
    "UpdateResult",
    "UpdateTables",
    "actuator_constant",
    "build_fe",
    "build_model",
    "calibrate_modes",
    "conditioned_system",
    "coordinates_from_outputs",
    "electronic_damping",
    "equivalent_constants",
    "era",
    "estimate_frf",
    "expand_dynamic",
    "expand_serep",
    "export_uff",
    "extract_modes",
    "file_sha256",
    "frequency_table",
    "guyan",
    "identification_report",
    "identify",
    "ingest",
    "load_description",
    "lscf",
    "mac",
    "normal_modes",
    "package_version",
    "pair_modes",
    "parse_description",
    "patch_table",
    "provenance_record",
    "repair_recording",
    "scale_to_residues",
    "sensor_constant",
    "serep",
    "simulate_test",
    "update_matrices",
    "update_model",
    "update_tables",
]
