"""The recording profile ``piezo-modal-test`` (version 1): one MCAP file per modal test.

A recording holds, in one indexed file that any MCAP tool opens (docs/recording-profile.md):

* a test-setup record (:class:`~ident.recording.setup.TestSetup`): structure, date, operator,
  units, sample rate, excitation and the channel map (:class:`~ident.recording.setup.ChannelInfo`:
  name, physical quantity, unit, sensitivity, location, direction, DOF label, role: reference or
  response);
* time data, one topic ``/time/<group>`` per group of channels sampled together: blocks of raw
  little-endian floats, row-major ``(sample, channel)``, described by a JSON descriptor schema
  (dtype, shape, channel names). Block ``j`` holds samples ``j L .. (j + 1) L - 1``; its
  ``sequence`` is ``j`` and its log time ``offset + t0 + j L / fs`` in ns, an exact integer because
  ``L`` is a multiple of the smallest even count of samples lasting a whole number of ns.
  Sample times are rebuilt as ``t0 + k / fs``, never accumulated;
* FRFs with coherence and their frequency axis (``/frf/<name>``, one structured raw array) and
  extracted modes (``/modes/<name>``, JSON);
* every original lab file as an attachment, byte for byte, with its SHA-256 in a ``piezo.original``
  metadata record;
* optionally ``/preview/<group>``: a min/max envelope at a low rate in JSON with a JSON Schema,
  which Foxglove plots.

This module holds what writer, reader and repair share: the profile's names and encodings, its
errors, the JSON descriptors of raw arrays, the schemas of the JSON topics and the time base of
the blocks.

References
----------
MCAP file format specification, https://mcap.dev/spec (records, chunks, summary, footer).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from ident.foundation.errors import InputError

__all__ = [
    "DESCRIPTOR_ENCODING",
    "PROFILE",
    "PROFILE_VERSION",
    "RAW_ENCODING",
    "Damage",
    "LeftoverRecordingWarning",
    "RecordingError",
    "TruncatedRecordingError",
]

PROFILE = "piezo-modal-test"
PROFILE_VERSION = "1"
#: Message encoding of raw array messages (time blocks, FRFs): little-endian bytes, row-major.
RAW_ENCODING = "piezo.raw-array"
#: Schema encoding of the JSON descriptor of a raw array (dtype, shape, names).
DESCRIPTOR_ENCODING = "piezo.array-descriptor+json"


class RecordingError(InputError):
    """A recording cannot be read or written: not a recording, corrupt, or inconsistent."""


class TruncatedRecordingError(RecordingError):
    """A recording was cut off mid-write: it has no footer or summary (see repair_recording)."""


class LeftoverRecordingWarning(UserWarning):
    """The temporary file of an interrupted write of a recording was found beside it (its
    process is gone); the message names the ``piezo repair`` command that recovers it."""


@dataclass(frozen=True)
class Damage:
    """A damaged record of a recording, as found by ``Recording.verify_chunks`` or repair.

    Attributes
    ----------
    offset : int
        Byte offset of the record in the file.
    record : str
        What the record is: ``"chunk"``, ``"attachment"``, ``"metadata"`` or ``"record"``
        (one whose kind cannot be read).
    problem : str
        What is wrong and what it held, e.g. ``"fails its CRC check (blocks 2-3 of run1)"``.
    """

    offset: int
    record: str
    problem: str

    def __str__(self) -> str:
        return f"{self.record} at byte {self.offset} {self.problem}"


def _freeze_json(value: Any, name: str) -> Any:
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be JSON-serializable: {exc}") from exc


# ---------------------------------------------------------------------------------------------
# Raw arrays and their descriptors
# ---------------------------------------------------------------------------------------------
def _dtype_to_json(dt: np.dtype) -> Any:
    if dt.fields is None:
        return dt.newbyteorder("<").str if dt.byteorder not in ("|",) else dt.str
    return [
        [name, _dtype_to_json(sub.base)] + ([list(sub.shape)] if sub.shape else [])
        for name, (sub, *_) in dt.fields.items()
    ]


def _dtype_from_json(spec: Any) -> np.dtype:
    if isinstance(spec, str):
        return np.dtype(spec)
    return np.dtype([(f[0], f[1], tuple(f[2])) if len(f) > 2 else (f[0], f[1]) for f in spec])


def _descriptor(kind: str, dtype: np.dtype, shape: Sequence[int], **extra: Any) -> bytes:
    d = {"kind": kind, "dtype": _dtype_to_json(dtype), "shape": list(shape), "order": "C",
         "byte_order": "little"}
    d.update(extra)
    return json.dumps(d).encode()


_MODES_SCHEMA = json.dumps({
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "piezo.Modes",
    "description": "Modes of a modal test: complex eigenvalues lam [1/s] as [re, im], mode "
                   "shapes phi at the DOFs dof_labels, participation factors L, quality.",
    "type": "object",
    "properties": {
        "lam": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "phi_re": {"type": "array"}, "phi_im": {"type": "array"},
        "dof_labels": {"type": "array", "items": {"type": "string"}},
        "quality": {"type": "object"}, "method": {"type": "string"},
    },
    "required": ["lam", "phi_re", "phi_im", "dof_labels"],
}).encode()


def _preview_schema(channels: Sequence[str]) -> bytes:
    env = {"type": "object", "properties": {"min": {"type": "number"}, "max": {"type": "number"}}}
    return json.dumps({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "piezo.Preview",
        "description": "min/max envelope of each channel over one preview interval",
        "type": "object",
        "properties": {c: env for c in channels},
    }).encode()


def _exact_step(fs: float) -> int:
    """Smallest sample count lasting a whole number of ns at rate ``fs`` (0 if very large)."""
    q = (Fraction(10**9) / Fraction(fs)).denominator
    return q if q <= 1 << 20 else 0


def _block_log_time(offset_ns: int, t0: float, fs: float, first_sample: int) -> int:
    """Log time [ns] of sample ``first_sample``: ``offset + round(t0 1e9) + k 1e9 / fs``."""
    t = round(Fraction(t0) * 10**9) + Fraction(10**9) * first_sample / Fraction(fs)
    return offset_ns + round(t)


def _topic_name(name: str) -> str:
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        raise InputError(f"name must be letters, digits or _.-, got {name!r}")
    return name
