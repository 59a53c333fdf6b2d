"""Identification of active beams: the a-priori finite element model with piezoceramic patches,
lab modal test recordings, modal parameter extraction and equation-error model updating.

``ident`` never imports ``design``.
"""

from .model import MODEL_FORMAT, MODEL_FORMAT_VERSION, ModelFileError, StructuralModel
from .provenance import file_sha256, package_version, provenance_record
from .validation import ShapeError

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "ModelFileError",
    "ShapeError",
    "StructuralModel",
    "file_sha256",
    "package_version",
    "provenance_record",
]
