"""The a-priori finite element model of a beam with piezoceramic patches (pipeline step 3's
starting point): the TOML description, Euler-Bernoulli/Hermite assembly, the patches'
electromechanical constants, conditioning, reduction, calibration and the StructuralModel file.

Modules
-------
beam
    The a-priori finite element model of an active beam (the paper's Eqs. 16-28, 40-46).
calibration
    Modal calibration: give a model prescribed natural frequencies and damping ratios.
conditioning
    Signal-conditioning ("modal") feedback, Eqs. (29-38), as one coupled first-order system.
description
    The beam description: a TOML file a lab engineer writes for their specimen.
full_model
    The full (unreduced) FE model of a beam at a chosen mesh, with modal damping.
model
    The structural model shared by identification and design.
piezo
    Piezoceramic sensors and actuators on a beam: constants, location matrices, electronic
    damping.
reduction
    Reduction of a second-order model to retained coordinates: Guyan (Eq. 40) and SEREP.
refinement
    Rayleigh-Ritz refinement of beam modes from element strain energies (round-off of fine
    meshes).
"""

from ident.foundation.lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "BeamFE": "ident.fe.beam",
    "MeshRoundoffWarning": "ident.fe.beam",
    "PATCH_COLUMNS": "ident.fe.beam",
    "PatchPlacement": "ident.fe.beam",
    "REDUCTIONS": "ident.fe.beam",
    "REFINED_ROUNDOFF_ELEMENTS": "ident.fe.beam",
    "RETAINED": "ident.fe.beam",
    "ROUNDOFF_ELEMENTS": "ident.fe.beam",
    "beam_element_mass": "ident.fe.beam",
    "beam_element_stiffness": "ident.fe.beam",
    "build_fe": "ident.fe.beam",
    "build_model": "ident.fe.beam",
    "equivalent_elements": "ident.fe.beam",
    "frequency_table": "ident.fe.beam",
    "hermite_shape": "ident.fe.beam",
    "interval_elements": "ident.fe.beam",
    "model_memory": "ident.fe.beam",
    "model_modes": "ident.fe.beam",
    "patch_rows": "ident.fe.beam",
    "patch_table": "ident.fe.beam",
    "retained_dofs": "ident.fe.beam",
    "calibrate_modes": "ident.fe.calibration",
    "ConditionedSystem": "ident.fe.conditioning",
    "conditioned_system": "ident.fe.conditioning",
    "BOUNDARY_TYPES": "ident.fe.description",
    "BeamDescription": "ident.fe.description",
    "Boundary": "ident.fe.description",
    "DAMPING_MODELS": "ident.fe.description",
    "DESCRIPTION_VERSION": "ident.fe.description",
    "Damping": "ident.fe.description",
    "DescriptionError": "ident.fe.description",
    "Material": "ident.fe.description",
    "MeasurementPoint": "ident.fe.description",
    "MeshOptions": "ident.fe.description",
    "ModelOptions": "ident.fe.description",
    "PATCH_ROLES": "ident.fe.description",
    "Patch": "ident.fe.description",
    "PiezoMaterial": "ident.fe.description",
    "PointMass": "ident.fe.description",
    "SURFACES": "ident.fe.description",
    "Segment": "ident.fe.description",
    "load_description": "ident.fe.description",
    "parse_description": "ident.fe.description",
    "full_beam_model": "ident.fe.full_model",
    "mesh_for_elements": "ident.fe.full_model",
    "with_modal_damping": "ident.fe.full_model",
    "MODEL_FORMAT": "ident.fe.model",
    "MODEL_FORMAT_VERSION": "ident.fe.model",
    "ModelFileError": "ident.fe.model",
    "StructuralModel": "ident.fe.model",
    "freeze_mapping": "ident.fe.model",
    "thaw_mapping": "ident.fe.model",
    "EquivalentConstants": "ident.fe.piezo",
    "actuator_constant": "ident.fe.piezo",
    "actuator_location_matrix": "ident.fe.piezo",
    "electronic_damping": "ident.fe.piezo",
    "electronic_damping_element": "ident.fe.piezo",
    "equivalent_constants": "ident.fe.piezo",
    "sensor_constant": "ident.fe.piezo",
    "sensor_location_matrix": "ident.fe.piezo",
    "NormalModes": "ident.fe.reduction",
    "ReducedModel": "ident.fe.reduction",
    "ReductionError": "ident.fe.reduction",
    "SingularStiffnessError": "ident.fe.reduction",
    "guyan": "ident.fe.reduction",
    "guyan_expansion": "ident.fe.reduction",
    "guyan_modes": "ident.fe.reduction",
    "normal_modes": "ident.fe.reduction",
    "serep": "ident.fe.reduction",
    "BeamElements": "ident.fe.refinement",
    "element_strains": "ident.fe.refinement",
    "rayleigh_ritz": "ident.fe.refinement",
})
