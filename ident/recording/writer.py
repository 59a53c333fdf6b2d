"""The recording of a modal test: one MCAP file per test (profile ``piezo-modal-test``, version 1).

A recording holds, in one indexed file that any MCAP tool opens (docs/recording-profile.md):

* a test-setup record (:class:`TestSetup`): structure, date, operator, units, sample rate,
  excitation and the channel map (:class:`ChannelInfo`: name, physical quantity, unit,
  sensitivity, location, direction, DOF label, role: reference or response);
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

Writing streams (memory bounded by one block, not the file) into a temporary file renamed at the
end (:func:`~ident.atomic.atomic_output`); a recording cut off before its summary is detected by
:class:`Recording` and its complete blocks are recovered by :func:`repair_recording`.

References
----------
MCAP file format specification, https://mcap.dev/spec (records, chunks, summary, footer).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import mimetypes
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from fractions import Fraction
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Literal

import numpy as np
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import breakup_chunk

from ident.foundation.atomic import atomic_output

try:  # a vectorized CRC-32 (same polynomial and values as zlib's, about 5x faster) if installed
    from zlib_ng.zlib_ng import crc32 as _crc32
except ImportError:  # pragma: no cover - depends on the environment
    from zlib import crc32 as _crc32
from ident.foundation.errors import InputError
from ident.foundation.provenance import package_version
from ident.foundation.units import QUANTITIES, UNITS, normalize_unit
from ident.foundation.validation import check_choice
from ident.recording.datasets import FRFData, ModalResult, TimeData

__all__ = [
    "DESCRIPTOR_ENCODING",
    "PROFILE",
    "PROFILE_VERSION",
    "RAW_ENCODING",
    "ROLES",
    "AttachmentInfo",
    "ChannelInfo",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "RepairReport",
    "TestSetup",
    "TimeGroupInfo",
    "TimeGroupWriter",
    "TruncatedRecordingError",
    "add_to_recording",
    "repair_recording",
]

PROFILE = "piezo-modal-test"
PROFILE_VERSION = "1"
#: Message encoding of raw array messages (time blocks, FRFs): little-endian bytes, row-major.
RAW_ENCODING = "piezo.raw-array"
#: Schema encoding of the JSON descriptor of a raw array (dtype, shape, names).
DESCRIPTOR_ENCODING = "piezo.array-descriptor+json"
MAGIC = b"\x89MCAP0\r\n"

ROLES = ("reference", "response")
TIME_DTYPES = ("float32", "float64")


class RecordingError(InputError):
    """A recording cannot be read or written: not a recording, corrupt, or inconsistent."""


class TruncatedRecordingError(RecordingError):
    """A recording was cut off mid-write: it has no footer or summary (see repair_recording)."""


# ---------------------------------------------------------------------------------------------
# Setup: the channel map and the test metadata
# ---------------------------------------------------------------------------------------------
_NAME = re.compile(r"^[A-Za-z0-9_.\-+ ]+$")


@dataclass(frozen=True)
class ChannelInfo:
    """One measured channel.

    Attributes
    ----------
    name : str
        Unique channel name.
    unit : str
        Unit of the stored samples (engineering units, see :data:`UNITS`).
    quantity : str
        Physical quantity (derived from ``unit`` when empty; must agree with it).
    role : {"reference", "response"}
        References are the excitation (force, actuator voltage); responses are measured.
    location : str
        Measurement point (node number or name).
    direction : str
        Measured direction at the point (``"+Z"``, ``"-Y"``, ``"scalar"``, ...).
    dof : str
        DOF label used for mode shapes (defaults to ``location + direction``, or the name).
    sensitivity : float or None
        Transducer sensitivity as calibrated (informational; samples are in ``unit``).
    sensitivity_unit : str
        Unit of the sensitivity (e.g. ``"mV/(m/s^2)"``).
    attributes : mapping of str to str
        Format-specific extras kept for export (UFF ID lines, node numbers, ...).
    """

    name: str
    unit: str
    quantity: str = ""
    role: Literal["reference", "response"] = "response"
    location: str = ""
    direction: str = ""
    dof: str = ""
    sensitivity: float | None = None
    sensitivity_unit: str = ""
    attributes: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        name = str(self.name).strip()
        if not name or not _NAME.match(name):
            raise InputError(
                f"channel name {self.name!r} must be non-empty letters, digits, spaces or _.-+"
            )
        object.__setattr__(self, "name", name)
        unit = normalize_unit(self.unit, where=f"channel {name!r}")
        object.__setattr__(self, "unit", unit)
        quantity = self.quantity or UNITS[unit]
        check_choice(quantity, f"channel {name!r} quantity", QUANTITIES)
        if UNITS[unit] != quantity and unit not in ("V", "-"):
            raise InputError(
                f"channel {name!r}: quantity {quantity!r} does not match unit {unit!r} "
                f"({UNITS[unit]})"
            )
        object.__setattr__(self, "quantity", quantity)
        check_choice(self.role, f"channel {name!r} role", ROLES)
        dof = self.dof or (f"{self.location}{self.direction}" if self.location else name)
        object.__setattr__(self, "dof", str(dof))
        if self.sensitivity is not None:
            s = float(self.sensitivity)
            if not (np.isfinite(s) and s > 0):
                raise InputError(f"channel {name!r}: sensitivity must be positive, got {s}")
            object.__setattr__(self, "sensitivity", s)
        attrs = {str(k): str(v) for k, v in dict(self.attributes).items()}
        object.__setattr__(self, "attributes", MappingProxyType(attrs))

    def to_dict(self) -> dict:
        """JSON-serializable form."""
        return {
            "name": self.name, "unit": self.unit, "quantity": self.quantity, "role": self.role,
            "location": self.location, "direction": self.direction, "dof": self.dof,
            "sensitivity": self.sensitivity, "sensitivity_unit": self.sensitivity_unit,
            "attributes": dict(self.attributes),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ChannelInfo:
        """Inverse of :meth:`to_dict` (unknown keys are an error)."""
        known = {
            "name", "unit", "quantity", "role", "location", "direction", "dof", "sensitivity",
            "sensitivity_unit", "attributes",
        }
        unknown = set(d) - known
        if unknown:
            raise InputError(f"channel map entry has unknown keys {sorted(unknown)}")
        if "name" not in d or "unit" not in d:
            raise InputError(f"channel map entry needs 'name' and 'unit', got {dict(d)}")
        return cls(**{k: ("" if v is None and k not in ("sensitivity",) else v)
                      for k, v in d.items()})


def _freeze_json(value: Any, name: str) -> Any:
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be JSON-serializable: {exc}") from exc


@dataclass(frozen=True)
class TestSetup:
    """The test-setup record of a recording.

    Attributes
    ----------
    channels : tuple of ChannelInfo
        The channel map (unique names).
    structure : str
        What was tested.
    date : str
        When (ISO 8601).
    operator : str
        Who.
    sample_rate : float or None
        Nominal sample rate [Hz] (each time group keeps its own exact rate).
    excitation : mapping
        How the structure was excited (``{"type": "impact" | "random" | "burst" | "chirp" | ...}``
        with the signal's parameters).
    units : mapping of str to str
        Units of the axes and of derived quantities (time ``s``, frequency ``Hz``).
    geometry : mapping of str to (x, y, z)
        Node coordinates [m] (from UFF 15/2411).
    notes : str
    extra : mapping
        Further JSON-serializable information (UFF 151 header, 164 units, ...).
    """

    __test__ = False  # not a pytest test class despite the name

    channels: tuple[ChannelInfo, ...]
    structure: str = ""
    date: str = ""
    operator: str = ""
    sample_rate: float | None = None
    excitation: Mapping[str, Any] = field(default_factory=dict)
    units: Mapping[str, str] = field(default_factory=lambda: {"time": "s", "frequency": "Hz"})
    geometry: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    notes: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        channels = tuple(
            c if isinstance(c, ChannelInfo) else ChannelInfo.from_dict(c) for c in self.channels
        )
        names = [c.name for c in channels]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"duplicate channel names in the channel map: {dup}")
        object.__setattr__(self, "channels", channels)
        if self.sample_rate is not None:
            fs = float(self.sample_rate)
            if not (np.isfinite(fs) and fs > 0):
                raise InputError(f"sample_rate must be positive [Hz], got {fs}")
            object.__setattr__(self, "sample_rate", fs)
        object.__setattr__(self, "excitation", _freeze_json(dict(self.excitation), "excitation"))
        object.__setattr__(self, "units", {str(k): str(v) for k, v in dict(self.units).items()})
        geom = {}
        for node, xyz in dict(self.geometry).items():
            v = tuple(float(c) for c in xyz)
            if len(v) != 3:
                raise InputError(f"geometry of node {node!r} must be (x, y, z), got {xyz}")
            geom[str(node)] = v
        object.__setattr__(self, "geometry", geom)
        object.__setattr__(self, "extra", _freeze_json(dict(self.extra), "extra"))

    def channel(self, name: str) -> ChannelInfo:
        """The channel called ``name``."""
        for c in self.channels:
            if c.name == name:
                return c
        names = [c.name for c in self.channels]
        raise InputError(f"no channel {name!r} in the channel map ({names})")

    @property
    def references(self) -> tuple[ChannelInfo, ...]:
        """The reference channels."""
        return tuple(c for c in self.channels if c.role == "reference")

    @property
    def responses(self) -> tuple[ChannelInfo, ...]:
        """The response channels."""
        return tuple(c for c in self.channels if c.role == "response")

    def to_dict(self) -> dict:
        """JSON-serializable form."""
        return {
            "channels": [c.to_dict() for c in self.channels], "structure": self.structure,
            "date": self.date, "operator": self.operator, "sample_rate": self.sample_rate,
            "excitation": self.excitation, "units": dict(self.units),
            "geometry": {k: list(v) for k, v in self.geometry.items()}, "notes": self.notes,
            "extra": self.extra,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TestSetup:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["channels"] = tuple(ChannelInfo.from_dict(c) for c in d.get("channels", ()))
        return cls(**d)

    def replace(self, **changes: Any) -> TestSetup:
        """A copy with fields replaced."""
        d = self.to_dict()
        d.update(changes)
        if "channels" in changes:
            d["channels"] = [c.to_dict() if isinstance(c, ChannelInfo) else c
                             for c in changes["channels"]]
        return TestSetup.from_dict(d)

    def check_channels(self, names: Sequence[str], source: str) -> None:
        """Raise unless ``names`` are channels of the map (naming ``source`` and the mismatch)."""
        known = {c.name for c in self.channels}
        missing = [n for n in names if n not in known]
        if missing:
            raise InputError(
                f"{source}: channels {missing} of the data are not in the channel map "
                f"({sorted(known)})"
            )


# ---------------------------------------------------------------------------------------------
# Raw arrays and their descriptors
# ---------------------------------------------------------------------------------------------
def _dtype_to_json(dt: np.dtype) -> Any:
    if dt.fields is None:
        return dt.newbyteorder("<").str if dt.byteorder not in ("|",) else dt.str
    return [
        [name, _dtype_to_json(sub.base)] + ([list(sub.shape)] if sub.shape else [])
        for name, (sub, _) in dt.fields.items()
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


# ---------------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------------
_CHUNK_HEADER = struct.Struct("<BQQQQIIQ")  # opcode, length, start, end, size, crc, len(""), len
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish


def _record(record) -> bytes:
    b = RecordBuilder()
    record.write(b)
    return b.end()


class _RunningCrc:
    """CRC-32 of the records of a chunk (and sample checks), in order on one worker thread.

    The CRC and numpy's reductions release the GIL on large buffers, so checksumming and
    checking a block overlap the write of the next one. Buffers handed to :meth:`add` and
    :meth:`run` must stay unchanged until :meth:`wait`, which also raises the first error of
    the queued work.
    """

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="piezo-crc")
        self._pending: list[Future] = []
        self.value = 0

    def _update(self, pieces) -> None:
        for piece in pieces:
            self.value = _crc32(piece, self.value)

    def add(self, *pieces) -> None:
        self._pending.append(self._pool.submit(self._update, pieces))

    def run(self, fn: Callable[..., None], *args: Any) -> None:
        """Queue ``fn(*args)`` behind the checksums (its exception comes out of wait)."""
        self._pending.append(self._pool.submit(fn, *args))

    def wait(self) -> int:
        pending, self._pending = self._pending, []
        error = None
        for fut in pending:
            exc = fut.exception()
            if exc is not None and error is None:
                error = exc
        if error is not None:
            raise error
        return self.value

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class TimeGroupWriter:
    """Streams the samples of one time group into a recording (see RecordingWriter.time_group).

    Call :meth:`write` with consecutive samples ``(n, channels)`` of any length; whole blocks are
    written as they fill, the rest on :meth:`close`.
    """

    def __init__(self, owner: RecordingWriter, name: str, channels: Sequence[str], fs: float,
                 t0: float, dtype: str, block_length: int | None,
                 preview_rate: float | None) -> None:
        self._owner = owner
        self.name = name
        self.channels = tuple(channels)
        self.fs = float(fs)
        self.t0 = float(t0)
        self.dtype = np.dtype(dtype).newbyteorder("<")
        nch = len(self.channels)
        step = _exact_step(self.fs)
        unit = math.lcm(2, step) if step else 2
        if block_length is None:
            # about 1 MiB per block: the per-message cost stays small at GB/s rates
            target = max(1, (1 << 20) // (nch * self.dtype.itemsize))
            block_length = max(unit, unit * round(target / unit))
        block_length = int(block_length)
        if block_length <= 0 or block_length % unit:
            raise InputError(
                f"block_length must be a positive multiple of {unit} at fs={self.fs:g} Hz "
                f"(so that block start times are whole ns), got {block_length}"
            )
        self.block_length = block_length
        self.exact_log_time = bool(step)
        # log time of block j: base + j * step_ns (exact integers when exact_log_time)
        self._log_base = _block_log_time(owner.log_time_offset_ns, self.t0, self.fs, 0)
        self._log_step = (
            _block_log_time(0, 0.0, self.fs, block_length) if self.exact_log_time else None
        )
        self._buf = np.empty((block_length, nch), dtype=self.dtype)
        self._fill = 0
        self._block = 0
        self._short = False
        self.n_samples = 0
        self._closed = False
        if _block_log_time(owner.log_time_offset_ns, self.t0, self.fs, 0) < 0:
            raise InputError(
                f"time group {name!r}: t0 = {self.t0} s lies before the recording's time origin; "
                f"create the writer with log_time_offset_ns >= {-round(self.t0 * 1e9)}"
            )
        schema = owner._schema(
            f"piezo.TimeBlock.{name}", DESCRIPTOR_ENCODING,
            _descriptor("time-block", self.dtype, [-1, nch], axes=["sample", "channel"],
                        channels=list(self.channels)),
        )
        meta = {
            "group": name, "fs": repr(self.fs), "t0": repr(self.t0),
            "block_length": str(block_length),
            "log_time_offset_ns": str(owner.log_time_offset_ns),
            "exact_log_time": "true" if self.exact_log_time else "false",
        }
        self._channel_id = owner._channel(f"/time/{name}", RAW_ENCODING, schema, meta)
        self._preview = None
        if preview_rate is not None:
            self._preview = _PreviewWriter(owner, name, self.channels, self.fs, self.t0,
                                           float(preview_rate))

    def write(self, samples: np.ndarray) -> None:
        """Append consecutive samples ``(n, n_channels)`` (any float dtype; stored as declared).

        Raises
        ------
        ValueError
            Wrong number of columns, or NaN/inf samples (with the sample and channel named).
        """
        if self._closed:
            raise RecordingError(f"time group {self.name!r} is closed")
        x = np.asarray(samples)
        if x.ndim != 2 or x.shape[1] != len(self.channels):
            raise InputError(
                f"time group {self.name!r}: samples must have shape (n, {len(self.channels)}), "
                f"got {x.shape}"
            )
        self._owner._check_open()
        # NaN/inf are looked for on the worker thread, overlapping the writes; the error comes
        # out of the wait at the end of this call, and the recording is then discarded
        self._owner._crc.run(self._check_finite, x, self.n_samples)
        if self._preview is not None:
            self._preview.add(x)
        i = 0
        n = x.shape[0]
        L = self.block_length
        while i < n:
            if self._fill == 0 and n - i >= L:
                # whole blocks straight from the input (converted to the stored dtype)
                self._emit(np.ascontiguousarray(x[i:i + L], dtype=self.dtype))
                i += L
                continue
            take = min(L - self._fill, n - i)
            self._owner._crc_wait()  # the buffer may still be checksummed
            self._buf[self._fill:self._fill + take] = x[i:i + take]
            self._fill += take
            i += take
            if self._fill == L:
                self._emit(self._buf)
                self._fill = 0
        self._owner._crc_wait()  # release the caller's array; raise a bad sample
        self.n_samples += n

    def _check_finite(self, x: np.ndarray, first: int) -> None:
        # a finite sum proves every sample finite (one pass, no temporary array); an overflow
        # of the sum (huge but finite samples) falls back to the element-wise check
        with np.errstate(over="ignore", invalid="ignore"):
            total = x.sum()
        if np.isfinite(total) or np.all(np.isfinite(x)):
            return
        bad = np.argwhere(~np.isfinite(x))[0]
        raise InputError(
            f"time group {self.name!r}: sample {first + int(bad[0])} of channel "
            f"{self.channels[int(bad[1])]!r} is {x[tuple(bad)]} (NaN or inf samples)"
        )

    def _emit(self, block: np.ndarray) -> None:
        if self._log_step is not None:
            log_time = self._log_base + self._block * self._log_step
        else:
            log_time = _block_log_time(self._owner.log_time_offset_ns, self.t0, self.fs,
                                       self._block * self.block_length)
        self._owner._message(self._channel_id, log_time, self._block, memoryview(block).cast("B"))
        self._block += 1

    def _emit_raw(self, sequence: int, data: bytes) -> None:
        """Re-emit a stored block (repair and copy): ``sequence`` must be the next block."""
        row = self.dtype.itemsize * len(self.channels)
        n, rest = divmod(len(data), row)
        if sequence != self._block or rest or not 0 < n <= self.block_length or self._short:
            raise RecordingError(
                f"block {sequence} of group {self.name!r} does not follow block {self._block - 1}"
            )
        self._short = n < self.block_length
        self._emit(np.frombuffer(data, dtype=self.dtype).reshape(n, len(self.channels)))
        self.n_samples += n

    def close(self) -> None:
        """Write the last (partial) block and the group's summary record."""
        if self._closed:
            return
        if self._fill:
            self._emit(self._buf[:self._fill].copy())
            self._fill = 0
            self._owner._crc_wait()
        if self._preview is not None:
            self._preview.close()
        self._owner._metadata("piezo.group", {
            "name": self.name, "n_samples": str(self.n_samples), "n_blocks": str(self._block),
        })
        self._closed = True


class _PreviewWriter:
    """Min/max envelope of a group in bins of ``round(fs / rate)`` samples, as JSON messages."""

    def __init__(self, owner, group, channels, fs, t0, rate):
        if not (np.isfinite(rate) and 0 < rate <= fs):
            raise InputError(f"preview_rate must be in (0, fs={fs:g}] Hz, got {rate}")
        self._owner = owner
        self._channels = channels
        self._fs, self._t0 = fs, t0
        self._bin = max(1, round(fs / rate))
        schema = owner._schema("piezo.Preview", "jsonschema", _preview_schema(channels))
        self._id = owner._channel(f"/preview/{group}", "json", schema,
                                  {"group": group, "bin_samples": str(self._bin)})
        self._carry = np.zeros((0, len(channels)))
        self._start = 0

    def add(self, x: np.ndarray) -> None:
        x = np.concatenate([self._carry, np.asarray(x, dtype=float)])
        n_full = (x.shape[0] // self._bin) * self._bin
        if n_full:
            self._publish(x[:n_full].reshape(-1, self._bin, x.shape[1]))
        self._carry = x[n_full:]

    def _publish(self, bins: np.ndarray) -> None:
        lo, hi = bins.min(axis=1), bins.max(axis=1)
        for b in range(bins.shape[0]):
            msg = {c: {"min": float(lo[b, i]), "max": float(hi[b, i])}
                   for i, c in enumerate(self._channels)}
            t = _block_log_time(self._owner.log_time_offset_ns, self._t0, self._fs, self._start)
            self._owner._message(self._id, t, 0, json.dumps(msg).encode())
            self._start += bins.shape[1]

    def close(self) -> None:
        if self._carry.shape[0]:
            self._publish(self._carry[None])


def _creation_time() -> str:
    """Now, or ``SOURCE_DATE_EPOCH`` when set (reproducible builds: the same inputs give the
    same file, bit for bit)."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    when = datetime.fromtimestamp(int(epoch), UTC) if epoch else datetime.now(UTC)
    return when.isoformat(timespec="seconds")


class RecordingWriter:
    """Write a recording (streaming, atomic: a temporary file renamed over ``path`` on close).

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file to create (replaced only when the new one is complete).
    setup : TestSetup
        The test-setup record, written first.
    log_time_offset_ns : int, keyword-only
        Log time [ns] of the time origin ``t = 0`` (raise it for groups with ``t0 < 0``).
    provenance : mapping, optional, keyword-only
        JSON-serializable record of how the recording was made.
    chunk_size : int, keyword-only
        Target size [bytes] of the MCAP chunks (uncompressed).

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> setup = TestSetup(channels=(ChannelInfo("f", "N", role="reference"), ChannelInfo("a", "g")))
    >>> path = Path(tempfile.mkdtemp()) / "rec.mcap"
    >>> with RecordingWriter(path, setup) as rec:
    ...     g = rec.time_group("run1", ["f", "a"], fs=1000.0)
    ...     g.write(np.zeros((100, 2)))
    >>> Recording(path).groups["run1"].n_samples
    100
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        setup: TestSetup,
        *,
        log_time_offset_ns: int = 0,
        provenance: Mapping[str, Any] | None = None,
        chunk_size: int = 4 * 1024 * 1024,
    ) -> None:
        if not isinstance(setup, TestSetup):
            raise TypeError(f"setup must be a TestSetup, got {type(setup).__name__}")
        self.path = Path(path)
        self.setup = setup
        self.log_time_offset_ns = int(log_time_offset_ns)
        if self.log_time_offset_ns < 0:
            raise InputError(f"log_time_offset_ns must be >= 0, got {log_time_offset_ns}")
        self._chunk_size = int(chunk_size)
        self._stack = contextlib.ExitStack()
        self._fh: IO[bytes] = self._stack.enter_context(atomic_output(self.path, "wb"))
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[str, int] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._stats = Statistics(
            message_count=0, schema_count=0, channel_count=0, attachment_count=0,
            metadata_count=0, chunk_count=0, message_start_time=0, message_end_time=0,
            channel_message_counts={},
        )
        self._groups: dict[str, TimeGroupWriter] = {}
        self._chunk: dict[str, Any] | None = None
        self._crc = _RunningCrc()
        self._stack.callback(self._crc.shutdown)
        self._done = False
        self._failed: BaseException | None = None
        try:
            self._fh.write(MAGIC)
            self._fh.write(_record(Header(profile=PROFILE,
                                          library=f"piezo-vibration/{package_version()}")))
            self._metadata("piezo.recording", {
                "profile": PROFILE, "version": PROFILE_VERSION,
                "log_time_offset_ns": str(self.log_time_offset_ns),
                "created": _creation_time(),
                "provenance": json.dumps(_freeze_json(dict(provenance or {}), "provenance")),
            })
            self._metadata("piezo.setup", {"json": json.dumps(setup.to_dict())})
        except BaseException:
            self.abort()
            raise

    # ------------------------------------------------------------------ context
    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def abort(self) -> None:
        """Discard the recording: the temporary file is removed, ``path`` is untouched."""
        if not self._done:
            self._done = True
            self._stack.__exit__(RecordingError, RecordingError("aborted"), None)

    # ------------------------------------------------------------------ public content
    def time_group(
        self,
        name: str,
        channels: Sequence[str],
        fs: float,
        *,
        t0: float = 0.0,
        dtype: Literal["float32", "float64"] = "float64",
        block_length: int | None = None,
        preview_rate: float | None = None,
    ) -> TimeGroupWriter:
        """Open a time group: channels sampled together at ``fs`` [Hz] from ``t0`` [s].

        Parameters
        ----------
        name : str
            Group name (topic ``/time/<name>``).
        channels : sequence of str
            Channel names (from the channel map), the columns of the samples.
        fs : float
            Exact sample rate [Hz].
        t0 : float, keyword-only
            Time of the first sample [s].
        dtype : {"float32", "float64"}, keyword-only
            Stored sample type (kept bit for bit).
        block_length : int, optional, keyword-only
            Samples per block; default about 1 MiB per block, a multiple of the exact-ns step.
        preview_rate : float, optional, keyword-only
            Rate [Hz] of a min/max preview topic ``/preview/<name>`` (none by default).
        """
        self._check_open()
        if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.\-]+$", name):
            raise InputError(f"group name must be letters, digits or _.-, got {name!r}")
        if name in self._groups:
            raise InputError(f"time group {name!r} already exists in {self.path}")
        check_choice(dtype, "dtype", TIME_DTYPES)
        fs = float(fs)
        if not (np.isfinite(fs) and fs > 0):
            raise InputError(f"fs must be a positive sample rate [Hz], got {fs}")
        channels = [str(c) for c in channels]
        if not channels:
            raise InputError(f"time group {name!r} needs at least one channel")
        dup = sorted({c for c in channels if channels.count(c) > 1})
        if dup:
            raise InputError(f"time group {name!r}: duplicate channel names {dup}")
        self.setup.check_channels(channels, f"time group {name!r}")
        g = TimeGroupWriter(self, name, channels, fs, float(t0), dtype, block_length, preview_rate)
        self._groups[name] = g
        return g

    def add_frf(self, frf: FRFData, name: str = "H1") -> None:
        """Store a set of FRFs (with coherence and frequency axis) as topic ``/frf/<name>``."""
        self._check_open()
        if not isinstance(frf, FRFData):
            raise TypeError(f"frf must be FRFData, got {type(frf).__name__}")
        n_f, l, m = frf.H.shape
        fields = [("f", "<f8"), ("H", "<c16", (l, m))]
        if frf.coherence is not None:
            fields.append(("coherence", "<f8", (l,)))
        arr = np.zeros(n_f, dtype=np.dtype(fields))
        arr["f"] = frf.f
        arr["H"] = frf.H
        if frf.coherence is not None:
            arr["coherence"] = frf.coherence
        info = {
            "outputs": list(frf.outputs), "inputs": list(frf.inputs),
            "output_dofs": list(frf.output_dofs), "input_dofs": list(frf.input_dofs),
            "output_units": list(frf.output_units), "input_units": list(frf.input_units),
            "estimator": frf.estimator, "window": frf.window, "window_decay": frf.window_decay,
            "n_averages": frf.n_averages, "fs": frf.fs, "nperseg": frf.nperseg,
            "source": frf.source, "extra": _freeze_json(frf.extra, "frf.extra"),
        }
        schema = self._schema("piezo.FRF", DESCRIPTOR_ENCODING,
                              _descriptor("frf", arr.dtype, [-1], axes=["frequency"]))
        cid = self._channel(f"/frf/{_topic_name(name)}", RAW_ENCODING, schema,
                            {"info": json.dumps(info)})
        self._message(cid, self.log_time_offset_ns, 0, arr.tobytes())

    def add_modes(self, modes: ModalResult, name: str = "modes") -> None:
        """Store extracted modes as topic ``/modes/<name>`` (JSON)."""
        self._check_open()
        if not isinstance(modes, ModalResult):
            raise TypeError(f"modes must be a ModalResult, got {type(modes).__name__}")
        schema = self._schema("piezo.Modes", "jsonschema", _MODES_SCHEMA)
        cid = self._channel(f"/modes/{_topic_name(name)}", "json", schema, {})
        self._message(cid, self.log_time_offset_ns, 0, json.dumps(modes.to_dict()).encode())

    def attach_file(
        self,
        path: str | os.PathLike[str],
        *,
        name: str | None = None,
        media_type: str | None = None,
        role: str = "original",
    ) -> str:
        """Attach a file byte for byte (streamed in chunks); returns its SHA-256.

        A ``piezo.original`` metadata record names the attachment with its SHA-256, size, media
        type and role.
        """
        self._check_open()
        p = Path(path)
        size = p.stat().st_size
        name = name or p.name
        media_type = media_type or mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        with open(p, "rb") as src:
            return self._attachment(name, media_type, size, src, role=role)

    def attach_bytes(
        self, name: str, data: bytes, *, media_type: str, role: str = "original"
    ) -> str:
        """Attach ``data`` under ``name``; returns its SHA-256."""
        self._check_open()
        return self._attachment(name, media_type, len(data), io.BytesIO(data), role=role)

    def close(self) -> Path:
        """Close open groups, write the summary and footer, and rename into place."""
        if self._done:
            return self.path
        if self._failed is not None:
            self.abort()
            raise RecordingError(
                f"recording {self.path} was discarded after an error: {self._failed}"
            )
        try:
            for g in self._groups.values():
                g.close()
            self._finish()
        except BaseException:
            self.abort()
            raise
        self._done = True
        self._stack.close()
        return self.path

    # ------------------------------------------------------------------ low level
    def _check_open(self) -> None:
        if self._done:
            raise RecordingError(f"recording {self.path} is already closed")
        if self._failed is not None:
            raise RecordingError(
                f"recording {self.path} is discarded after an error: {self._failed}"
            )

    def _fail(self, exc: BaseException) -> None:
        """Remember an error of a write: the recording can only be discarded from now on."""
        if self._failed is None:
            self._failed = exc

    def _crc_wait(self) -> int:
        try:
            return self._crc.wait()
        except BaseException as exc:
            self._fail(exc)
            raise

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        for sid, s in self._schemas.items():
            if s.name == name and s.encoding == encoding and s.data == data:
                return sid
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=name, encoding=encoding, data=data)
        self._schemas[sid] = schema
        self._close_chunk()
        self._fh.write(_record(schema))
        self._stats.schema_count += 1
        return sid

    def _channel(self, topic: str, encoding: str, schema_id: int, meta: Mapping[str, str]) -> int:
        if topic in self._topics:
            raise InputError(f"topic {topic} already exists in {self.path}")
        cid = len(self._channels) + 1
        ch = Channel(id=cid, topic=topic, message_encoding=encoding, metadata=dict(meta),
                     schema_id=schema_id)
        self._channels[cid] = ch
        self._topics[topic] = cid
        self._close_chunk()
        self._fh.write(_record(ch))
        self._stats.channel_count += 1
        return cid

    def _metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._close_chunk()
        offset = self._fh.tell()
        rec = _record(Metadata(name=name, metadata=dict(data)))
        self._fh.write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._stats.metadata_count += 1

    def _attachment(self, name: str, media_type: str, size: int, src: IO[bytes],
                    role: str = "original") -> str:
        self._close_chunk()
        offset = self._fh.tell()
        nb, mb = name.encode(), media_type.encode()
        # fields after opcode and length: log, create, name, media type, data length, data, crc
        length = 8 + 8 + 4 + len(nb) + 4 + len(mb) + 8 + size + 4
        head = struct.pack("<QQI", 0, 0, len(nb)) + nb + struct.pack("<I", len(mb)) + mb
        head += struct.pack("<Q", size)
        self._fh.write(struct.pack("<BQ", Opcode.ATTACHMENT, length))
        self._fh.write(head)
        crc = _crc32(head)
        sha = hashlib.sha256()
        copied = 0
        while block := src.read(1 << 20):
            copied += len(block)
            if copied > size:
                break
            self._fh.write(block)
            crc = _crc32(block, crc)
            sha.update(block)
        if copied != size:
            raise RecordingError(f"attachment {name!r} changed size while being copied")
        self._fh.write(struct.pack("<I", crc))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=9 + length, log_time=0, create_time=0, data_size=size,
            name=name, media_type=media_type,
        ))
        self._stats.attachment_count += 1
        digest = sha.hexdigest()
        self._metadata("piezo.original", {
            "name": name, "sha256": digest, "size": str(size), "media_type": media_type,
            "role": role,
        })
        return digest

    def _message(self, channel_id: int, log_time: int, sequence: int, data) -> None:
        if sequence >= 1 << 32:
            raise RecordingError("too many blocks in one time group (sequence overflow)")
        if self._chunk is None:
            start = self._fh.tell()
            self._fh.write(b"\0" * _CHUNK_HEADER.size)  # placeholder, patched on close
            self._chunk = {"start": start, "size": 0, "t0": log_time, "t1": log_time,
                           "index": {}}
            self._crc_wait()
            self._crc.value = 0
        c = self._chunk
        n = len(data)
        head = _MESSAGE_HEADER.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + n, channel_id, sequence,
                                    log_time, log_time)
        c["index"].setdefault(channel_id, []).append((log_time, c["size"]))
        self._crc.add(head, data)
        self._fh.write(head)
        self._fh.write(data)
        c["size"] += len(head) + n
        c["t0"] = min(c["t0"], log_time)
        c["t1"] = max(c["t1"], log_time)
        s = self._stats
        if s.message_count == 0:
            s.message_start_time = log_time
        s.message_start_time = min(s.message_start_time, log_time)
        s.message_end_time = max(s.message_end_time, log_time)
        s.message_count += 1
        s.channel_message_counts[channel_id] = s.channel_message_counts.get(channel_id, 0) + 1
        if c["size"] >= self._chunk_size:
            self._close_chunk()

    def _close_chunk(self) -> None:
        c = self._chunk
        if c is None:
            return
        self._chunk = None
        end = self._fh.tell()
        self._fh.seek(c["start"])
        self._fh.write(_CHUNK_HEADER.pack(
            Opcode.CHUNK, _CHUNK_HEADER.size - 9 + c["size"], c["t0"], c["t1"], c["size"],
            self._crc_wait(), 0, c["size"],
        ))
        self._fh.seek(end)
        index_start = end
        offsets = {}
        for cid, recs in c["index"].items():
            offsets[cid] = self._fh.tell()
            self._fh.write(_record(MessageIndex(channel_id=cid, records=recs)))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=c["t0"], message_end_time=c["t1"], chunk_start_offset=c["start"],
            chunk_length=end - c["start"], message_index_offsets=offsets,
            message_index_length=self._fh.tell() - index_start, compression="",
            compressed_size=c["size"], uncompressed_size=c["size"],
        ))
        self._stats.chunk_count += 1

    def _finish(self) -> None:
        self._close_chunk()
        self._fh.write(_record(DataEnd(data_section_crc=0)))
        summary_start = self._fh.tell()
        groups: list[tuple[int, list]] = [
            (Opcode.SCHEMA, list(self._schemas.values())),
            (Opcode.CHANNEL, list(self._channels.values())),
            (Opcode.STATISTICS, [self._stats]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        summary = bytearray()
        offsets = []
        for opcode, records in groups:
            if not records:
                continue
            start = summary_start + len(summary)
            for r in records:
                summary += _record(r)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=start,
                                         group_length=summary_start + len(summary) - start))
        offset_start = summary_start + len(summary)
        for o in offsets:
            summary += _record(o)
        crc = _crc32(summary)
        crc = _crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._fh.write(summary)
        self._fh.write(_record(Footer(summary_start=summary_start,
                                      summary_offset_start=offset_start, summary_crc=crc)))
        self._fh.write(MAGIC)


def _topic_name(name: str) -> str:
    if not isinstance(name, str) or not re.match(r"^[A-Za-z0-9_.\-]+$", name):
        raise InputError(f"name must be letters, digits or _.-, got {name!r}")
    return name


# ---------------------------------------------------------------------------------------------
# Reader
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TimeGroupInfo:
    """A time group of a recording.

    Attributes
    ----------
    name : str
    channels : tuple of str
    fs : float
        Sample rate [Hz].
    t0 : float
        Time of sample 0 [s].
    dtype : str
        Stored sample type (``"float32"`` or ``"float64"``).
    n_samples : int
    block_length : int
        Samples per block (the last one may be shorter).
    topic : str
    """

    name: str
    channels: tuple[str, ...]
    fs: float
    t0: float
    dtype: str
    n_samples: int
    block_length: int
    topic: str

    @property
    def duration(self) -> float:
        """Length of the record ``n_samples / fs`` [s]."""
        return self.n_samples / self.fs


@dataclass(frozen=True)
class AttachmentInfo:
    """An attached file: name, media type, size [bytes], SHA-256 and role (``"original"``)."""

    name: str
    media_type: str
    size: int
    sha256: str
    role: str
    offset: int


def _check_structure(fh: IO[bytes], path: Path) -> None:
    fh.seek(0, io.SEEK_END)
    size = fh.tell()
    fh.seek(0)
    head = fh.read(8)
    if head != MAGIC:
        raise RecordingError(f"{path} is not an MCAP recording (no MCAP magic at the start)")
    footer_len = 9 + 20
    if size < 8 + footer_len + 8:
        raise TruncatedRecordingError(
            f"{path} was cut off mid-write ({size} bytes, no summary); "
            f"'piezo repair {path.name}' recovers its complete blocks"
        )
    fh.seek(size - 8)
    tail = fh.read(8)
    fh.seek(size - 8 - footer_len)
    foot = fh.read(footer_len)
    if tail != MAGIC or foot[0] != Opcode.FOOTER or struct.unpack("<Q", foot[1:9])[0] != 20:
        raise TruncatedRecordingError(
            f"{path} was cut off mid-write (no footer and summary at the end); "
            f"'piezo repair {path.name}' recovers its complete blocks"
        )
    summary_start, offset_start, crc = struct.unpack("<QQI", foot[9:])
    if summary_start == 0 or summary_start >= size:
        raise TruncatedRecordingError(f"{path} has no summary section; run 'piezo repair'")
    if crc:
        fh.seek(summary_start)
        body = fh.read(size - 8 - footer_len - summary_start)
        check = _crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start),
                           _crc32(body))
        if check != crc:
            raise RecordingError(f"{path} is corrupt: the summary section fails its CRC check")


class Recording:
    """Read a recording through its index.

    Parameters
    ----------
    path : path-like

    Raises
    ------
    TruncatedRecordingError
        The file was cut off mid-write (no footer/summary): use :func:`repair_recording`.
    RecordingError
        Not an MCAP file, not of this profile, or corrupt.

    Notes
    -----
    Use as a context manager (or call :meth:`close`). Reads seek to the chunks that hold the
    requested blocks (chunk index of the summary); chunk CRCs are checked.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise RecordingError(f"recording {self.path} does not exist")
        self._fh = open(self.path, "rb")  # closed by close() or on a failed open
        try:
            self._open()
        except BaseException:
            self._fh.close()
            raise

    def _open(self) -> None:
        _check_structure(self._fh, self.path)
        self._fh.seek(0)
        try:
            self._reader = SeekingReader(self._fh, validate_crcs=True)
            header = self._reader.get_header()
            summary = self._reader.get_summary()
            metadata = list(self._reader.iter_metadata())
        except (McapError, struct.error, ValueError, UnicodeDecodeError) as exc:
            raise RecordingError(f"{self.path} is corrupt: {exc}") from exc
        if header.profile != PROFILE:
            raise RecordingError(
                f"{self.path} is an MCAP file but not a {PROFILE} recording "
                f"(profile {header.profile!r})"
            )
        if summary is None:
            raise TruncatedRecordingError(f"{self.path} has no summary; run 'piezo repair'")
        self._summary = summary
        meta: dict[str, list[dict[str, str]]] = {}
        for m in metadata:
            meta.setdefault(m.name, []).append(m.metadata)
        try:
            rec = meta["piezo.recording"][0]
            if rec["version"] != PROFILE_VERSION:
                raise RecordingError(
                    f"{self.path} has recording profile version {rec['version']}, this program "
                    f"reads version {PROFILE_VERSION}"
                )
            self.log_time_offset_ns = int(rec["log_time_offset_ns"])
            self.provenance = json.loads(rec.get("provenance", "{}"))
            self.setup = TestSetup.from_dict(json.loads(meta["piezo.setup"][0]["json"]))
        except (KeyError, IndexError, json.JSONDecodeError, TypeError) as exc:
            raise RecordingError(f"{self.path} lacks a readable setup record ({exc})") from exc
        counts = {g["name"]: int(g["n_samples"]) for g in meta.get("piezo.group", [])}
        groups = {}
        self._topics: dict[str, Channel] = {}
        for ch in summary.channels.values():
            self._topics[ch.topic] = ch
            if not ch.topic.startswith("/time/"):
                continue
            name = ch.metadata["group"]
            desc = json.loads(summary.schemas[ch.schema_id].data)
            if name not in counts:
                raise TruncatedRecordingError(
                    f"{self.path}: time group {name!r} was never closed; run 'piezo repair'"
                )
            groups[name] = TimeGroupInfo(
                name=name, channels=tuple(desc["channels"]), fs=float(ch.metadata["fs"]),
                t0=float(ch.metadata["t0"]), dtype=np.dtype(desc["dtype"]).name,
                n_samples=counts[name], block_length=int(ch.metadata["block_length"]),
                topic=ch.topic,
            )
        self.groups: Mapping[str, TimeGroupInfo] = MappingProxyType(groups)
        originals = {o["name"]: o for o in meta.get("piezo.original", [])}
        self.attachments = tuple(
            AttachmentInfo(
                name=a.name, media_type=a.media_type, size=a.data_size,
                sha256=originals.get(a.name, {}).get("sha256", ""),
                role=originals.get(a.name, {}).get("role", ""), offset=a.offset,
            )
            for a in summary.attachment_indexes
        )

    # ------------------------------------------------------------------ context
    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()

    # ------------------------------------------------------------------ listing
    @property
    def frf_names(self) -> tuple[str, ...]:
        """Names of the FRF sets (topics ``/frf/<name>``)."""
        return tuple(t[len("/frf/"):] for t in self._topics if t.startswith("/frf/"))

    @property
    def mode_names(self) -> tuple[str, ...]:
        """Names of the mode sets (topics ``/modes/<name>``)."""
        return tuple(t[len("/modes/"):] for t in self._topics if t.startswith("/modes/"))

    @property
    def message_counts(self) -> dict[str, int]:
        """Number of messages per topic."""
        counts = self._summary.statistics.channel_message_counts if self._summary.statistics else {}
        return {ch.topic: counts.get(cid, 0) for cid, ch in self._summary.channels.items()}

    def group(self, name: str | None = None) -> TimeGroupInfo:
        """The time group ``name`` (or the only one)."""
        if name is None:
            if len(self.groups) != 1:
                raise InputError(
                    f"{self.path} has {len(self.groups)} time groups {sorted(self.groups)}; "
                    "name one"
                )
            return next(iter(self.groups.values()))
        if name not in self.groups:
            raise InputError(f"{self.path} has no time group {name!r} ({sorted(self.groups)})")
        return self.groups[name]

    # ------------------------------------------------------------------ time data
    def _sample_range(self, g: TimeGroupInfo, t_start, t_stop, start, stop) -> tuple[int, int]:
        if (t_start is not None or t_stop is not None) and (start is not None or stop is not None):
            raise InputError("give a time range (t_start, t_stop) or a sample range, not both")
        k0, k1 = 0 if start is None else int(start), g.n_samples if stop is None else int(stop)
        if t_start is not None:
            # first k with t0 + k / fs >= t_start, evaluated as the returned times are
            k = max(0, math.ceil((float(t_start) - g.t0) * g.fs) - 1)
            while g.t0 + k / g.fs < t_start:
                k += 1
            k0 = k
        if t_stop is not None:
            k = max(0, math.ceil((float(t_stop) - g.t0) * g.fs) - 1)
            while g.t0 + k / g.fs < t_stop:
                k += 1
            k1 = k
        k0, k1 = max(0, min(k0, g.n_samples)), max(0, min(k1, g.n_samples))
        return k0, max(k0, k1)

    def iter_time(
        self,
        group: str | None = None,
        *,
        channels: Sequence[str] | None = None,
        t_start: float | None = None,
        t_stop: float | None = None,
        start: int | None = None,
        stop: int | None = None,
    ) -> Iterator[TimeData]:
        """Stream the samples of a group block by block, trimmed to the exact range.

        Parameters
        ----------
        group : str, optional
            Group name (default: the only group).
        channels : sequence of str, optional, keyword-only
            Channels to return (default all), in this order.
        t_start, t_stop : float, optional, keyword-only
            Time range ``[t_start, t_stop)`` [s]: samples with ``t0 + k / fs`` in it.
        start, stop : int, optional, keyword-only
            Sample index range ``[start, stop)`` instead.
        """
        g = self.group(group)
        cols = self._columns(g, channels)
        k0, k1 = self._sample_range(g, t_start, t_stop, start, stop)
        if k1 <= k0:
            return
        L = g.block_length
        j0, j1 = k0 // L, (k1 - 1) // L
        first = _block_log_time(self.log_time_offset_ns, g.t0, g.fs, j0 * L)
        last = _block_log_time(self.log_time_offset_ns, g.t0, g.fs, j1 * L)
        units = tuple(self.setup.channel(g.channels[c]).unit for c in cols)
        expected = j0
        try:
            for _, _, msg in self._reader.iter_messages(
                topics=[g.topic], starting_at=first, ending_at=last
            ):
                if msg.sequence != expected:
                    raise RecordingError(
                        f"{self.path}: group {g.name!r} block {expected} is missing "
                        f"(found block {msg.sequence})"
                    )
                block = np.frombuffer(msg.data, dtype=np.dtype(g.dtype).newbyteorder("<"))
                block = block.reshape(-1, len(g.channels))
                b0 = msg.sequence * L
                lo, hi = max(k0 - b0, 0), min(k1 - b0, block.shape[0])
                yield TimeData(data=block[lo:hi, cols], channels=tuple(g.channels[c] for c in cols),
                               fs=g.fs, t0=g.t0, start=b0 + lo, group=g.name, units=units)
                expected += 1
        except (McapError, struct.error) as exc:
            raise RecordingError(f"{self.path} is corrupt: {exc}") from exc
        except ValueError as exc:  # CRC validation errors of the mcap reader
            if isinstance(exc, RecordingError):
                raise
            raise RecordingError(f"{self.path} is corrupt: {exc}") from exc
        if expected != j1 + 1:
            raise RecordingError(f"{self.path}: group {g.name!r} blocks {expected}..{j1} missing")

    def read_time(
        self,
        group: str | None = None,
        *,
        channels: Sequence[str] | None = None,
        t_start: float | None = None,
        t_stop: float | None = None,
        start: int | None = None,
        stop: int | None = None,
    ) -> TimeData:
        """All samples of a group (or a range of it) in one array; see :meth:`iter_time`."""
        g = self.group(group)
        cols = self._columns(g, channels)
        k0, k1 = self._sample_range(g, t_start, t_stop, start, stop)
        out = np.empty((k1 - k0, len(cols)), dtype=np.dtype(g.dtype))
        for piece in self.iter_time(group, channels=channels, t_start=t_start, t_stop=t_stop,
                                    start=start, stop=stop):
            out[piece.start - k0:piece.start - k0 + piece.data.shape[0]] = piece.data
        names = tuple(g.channels[c] for c in cols)
        return TimeData(data=out, channels=names, fs=g.fs, t0=g.t0, start=k0, group=g.name,
                        units=tuple(self.setup.channel(n).unit for n in names))

    def _columns(self, g: TimeGroupInfo, channels: Sequence[str] | None) -> list[int]:
        if channels is None:
            return list(range(len(g.channels)))
        out = []
        for c in channels:
            if c not in g.channels:
                raise InputError(f"group {g.name!r} has no channel {c!r} ({list(g.channels)})")
            out.append(g.channels.index(c))
        return out

    # ------------------------------------------------------------------ FRFs and modes
    def _single(self, topic: str):
        if topic not in self._topics:
            raise InputError(f"{self.path} has no topic {topic}")
        try:
            for schema, channel, msg in self._reader.iter_messages(topics=[topic]):
                return schema, channel, msg
        except (McapError, struct.error, ValueError) as exc:
            raise RecordingError(f"{self.path} is corrupt: {exc}") from exc
        raise RecordingError(f"{self.path}: topic {topic} has no message")

    def _pick(self, names: tuple[str, ...], name: str | None, kind: str) -> str:
        if name is not None:
            if name not in names:
                raise InputError(f"{self.path} has no {kind} {name!r} (it has {list(names)})")
            return name
        if len(names) != 1:
            raise InputError(f"{self.path} has {len(names)} {kind} sets {list(names)}; name one")
        return names[0]

    def read_frf(self, name: str | None = None) -> FRFData:
        """The FRF set ``name`` (or the only one)."""
        name = self._pick(self.frf_names, name, "FRF")
        schema, channel, msg = self._single(f"/frf/{name}")
        desc = json.loads(schema.data)
        arr = np.frombuffer(msg.data, dtype=_dtype_from_json(desc["dtype"]))
        info = json.loads(channel.metadata["info"])
        return FRFData(
            f=arr["f"].copy(), H=arr["H"].copy(),
            coherence=arr["coherence"].copy() if "coherence" in arr.dtype.names else None,
            **{k: info[k] for k in ("outputs", "inputs", "output_dofs", "input_dofs",
                                    "output_units", "input_units", "estimator", "window",
                                    "window_decay", "n_averages", "fs", "nperseg", "source")},
            extra=info.get("extra", {}),
        )

    def read_modes(self, name: str | None = None) -> ModalResult:
        """The mode set ``name`` (or the only one)."""
        name = self._pick(self.mode_names, name, "mode")
        _, _, msg = self._single(f"/modes/{name}")
        return ModalResult.from_dict(json.loads(msg.data))

    # ------------------------------------------------------------------ attachments
    def attachment(self, name: str) -> AttachmentInfo:
        """The attachment called ``name``."""
        for a in self.attachments:
            if a.name == name:
                return a
        raise InputError(f"{self.path} has no attachment {name!r}")

    def iter_attachment(self, name: str, *, chunk: int = 1 << 20) -> Iterator[bytes]:
        """Stream the bytes of an attachment (bounded memory)."""
        a = self.attachment(name)
        self._fh.seek(a.offset + 9 + 16)
        n = struct.unpack("<I", self._fh.read(4))[0]
        self._fh.seek(n, io.SEEK_CUR)
        n = struct.unpack("<I", self._fh.read(4))[0]
        self._fh.seek(n, io.SEEK_CUR)
        size = struct.unpack("<Q", self._fh.read(8))[0]
        pos = self._fh.tell()
        left = size
        while left:
            self._fh.seek(pos)
            block = self._fh.read(min(chunk, left))
            if not block:
                raise RecordingError(f"{self.path}: attachment {name!r} is cut short")
            pos += len(block)
            left -= len(block)
            yield block

    def extract_attachment(self, name: str, dest: str | os.PathLike[str]) -> Path:
        """Write an attachment to ``dest`` (atomically), checking its SHA-256."""
        a = self.attachment(name)
        sha = hashlib.sha256()
        with atomic_output(dest, "wb") as out:
            for block in self.iter_attachment(name):
                sha.update(block)
                out.write(block)
            if a.sha256 and sha.hexdigest() != a.sha256:
                raise RecordingError(f"{self.path}: attachment {name!r} fails its SHA-256 check")
        return Path(dest)

    def attachment_sha256(self, name: str) -> str:
        """SHA-256 of the stored bytes of an attachment (recomputed)."""
        sha = hashlib.sha256()
        for block in self.iter_attachment(name):
            sha.update(block)
        return sha.hexdigest()


# ---------------------------------------------------------------------------------------------
# Sequential scan: repair and copy
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_recording` recovered.

    Attributes
    ----------
    complete : bool
        The source had its footer and summary (nothing was cut off).
    samples : mapping of str to int
        Recovered samples per time group.
    blocks : mapping of str to int
        Recovered blocks per time group.
    attachments : tuple of str
        Recovered attachments.
    lost_bytes : int
        Bytes of the source after its last complete data record (0 when complete).
    output : pathlib.Path
    """

    complete: bool
    samples: Mapping[str, int]
    blocks: Mapping[str, int]
    attachments: tuple[str, ...]
    lost_bytes: int
    output: Path


def _scan(fh: IO[bytes], size: int) -> Iterator[tuple[int, int, int]]:
    """Yield ``(offset, opcode, length)`` of each complete data-section record."""
    pos = 8
    while pos + 9 <= size:
        fh.seek(pos)
        opcode, length = struct.unpack("<BQ", fh.read(9))
        if pos + 9 + length > size or opcode == 0 or opcode > 0x0F:
            return
        yield pos, opcode, length
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            return
        pos += 9 + length


class _Copier:
    """State of a record-by-record rewrite of a recording (repair and add_to_recording)."""

    def __init__(self, dst: Path, skip_topics: Sequence[str]) -> None:
        self.dst = dst
        self.skip = set(skip_topics)
        self.meta: dict[str, dict[str, str]] = {}
        self.schemas: dict[int, Schema] = {}
        self.writer: RecordingWriter | None = None
        self.groups: dict[int, TimeGroupWriter] = {}
        self.other: dict[int, int] = {}
        self.attachments: list[str] = []

    def record(self, fh: IO[bytes], opcode: int, length: int) -> None:
        """Copy one record whose body starts at the current position of ``fh``."""
        if opcode == Opcode.ATTACHMENT:
            self._attachment(fh)
            return
        if opcode not in (Opcode.METADATA, Opcode.SCHEMA, Opcode.CHANNEL, Opcode.CHUNK):
            return  # headers and indexes are rebuilt by the writer
        stream = ReadDataStream(io.BytesIO(fh.read(length)))
        if opcode == Opcode.METADATA:
            m = Metadata.read(stream)
            if m.name in ("piezo.recording", "piezo.setup"):
                self.meta[m.name] = m.metadata
            if self.writer is None and {"piezo.recording", "piezo.setup"} <= set(self.meta):
                rec = self.meta["piezo.recording"]
                self.writer = RecordingWriter(
                    self.dst, TestSetup.from_dict(json.loads(self.meta["piezo.setup"]["json"])),
                    log_time_offset_ns=int(rec["log_time_offset_ns"]),
                    provenance=json.loads(rec.get("provenance", "{}")),
                )
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(stream)
            self.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            self._channel(Channel.read(stream))
        else:
            for rec in breakup_chunk(Chunk.read(stream), validate_crc=True):
                if not hasattr(rec, "sequence"):
                    continue  # schemas or channels inside chunks: none in this profile
                if rec.channel_id in self.groups:
                    self.groups[rec.channel_id]._emit_raw(rec.sequence, rec.data)
                elif rec.channel_id in self.other:
                    self._writer()._message(self.other[rec.channel_id], rec.log_time,
                                            rec.sequence, rec.data)

    def _writer(self) -> RecordingWriter:
        if self.writer is None:
            raise RecordingError("the setup record is missing before the data")
        return self.writer

    def _channel(self, ch: Channel) -> None:
        w = self._writer()
        if ch.topic in self.skip:
            return
        schema = self.schemas[ch.schema_id]
        if ch.topic.startswith("/time/"):
            desc = json.loads(schema.data)
            self.groups[ch.id] = w.time_group(
                ch.metadata["group"], desc["channels"], float(ch.metadata["fs"]),
                t0=float(ch.metadata["t0"]), dtype=np.dtype(desc["dtype"]).name,
                block_length=int(ch.metadata["block_length"]),
            )
        else:
            sid = w._schema(schema.name, schema.encoding, schema.data)
            self.other[ch.id] = w._channel(ch.topic, ch.message_encoding, sid, ch.metadata)

    def _attachment(self, fh: IO[bytes]) -> None:
        w = self._writer()
        head = fh.read(16)
        raw_name = fh.read(struct.unpack("<I", fh.read(4))[0])
        raw_media = fh.read(struct.unpack("<I", fh.read(4))[0])
        size = struct.unpack("<Q", fh.read(8))[0]
        data_pos = fh.tell()
        crc = _crc32(head + struct.pack("<I", len(raw_name)) + raw_name
                         + struct.pack("<I", len(raw_media)) + raw_media + struct.pack("<Q", size))
        left = size
        while left:
            block = fh.read(min(1 << 20, left))
            crc = _crc32(block, crc)
            left -= len(block)
        stored = struct.unpack("<I", fh.read(4))[0]
        name = raw_name.decode()
        if stored and stored != crc:
            raise RecordingError(f"attachment {name!r} fails its CRC check")
        fh.seek(data_pos)
        w._attachment(name, raw_media.decode(), size, _Limited(fh, size))
        self.attachments.append(name)


def _copy(src: Path, dst: Path, *, skip_topics: Sequence[str] = (), strict: bool,
          extra: Callable[[RecordingWriter], None] | None = None) -> RepairReport:
    """Rewrite ``src`` into ``dst`` record by record, keeping every complete record.

    With ``strict``, damage is an error; otherwise the copy stops before the first damaged or
    incomplete record (repair).
    """
    copier = _Copier(dst, skip_topics)
    with open(src, "rb") as fh:
        if fh.read(8) != MAGIC:
            raise RecordingError(f"{src} is not an MCAP recording (no MCAP magic at the start)")
        size = os.fstat(fh.fileno()).st_size
        try:
            _check_structure(fh, src)
            complete = True
        except RecordingError:
            complete = False
        end, data_end = 8, False
        try:
            for pos, opcode, length in _scan(fh, size):
                if opcode == Opcode.DATA_END:
                    data_end, end = True, pos + 9 + length
                    break
                fh.seek(pos + 9)
                try:
                    copier.record(fh, opcode, length)
                except (McapError, struct.error, KeyError, ValueError, UnicodeDecodeError,
                        zlib.error) as exc:
                    if strict or copier.writer is None:
                        raise RecordingError(f"{src} cannot be copied: {exc}") from exc
                    break  # repair: keep what came before the damaged record
                end = pos + 9 + length
            if copier.writer is None:
                raise RecordingError(
                    f"{src} cannot be repaired: it ends before its setup record ({size} bytes)"
                )
            if strict and not (complete and data_end):
                raise TruncatedRecordingError(f"{src} was cut off mid-write; run 'piezo repair'")
            groups = copier.groups.values()
            samples = {g.name: g.n_samples for g in groups}
            blocks = {g.name: g._block for g in groups}
            if extra is not None:
                extra(copier.writer)
            copier.writer.close()
        except BaseException:
            if copier.writer is not None:
                copier.writer.abort()
            raise
    return RepairReport(
        complete=complete, samples=MappingProxyType(samples), blocks=MappingProxyType(blocks),
        attachments=tuple(copier.attachments), lost_bytes=0 if complete else size - end,
        output=dst,
    )


class _Limited(io.RawIOBase):
    """A read-only view of the next ``n`` bytes of a file."""

    def __init__(self, fh: IO[bytes], n: int) -> None:
        self._fh, self._left = fh, n

    def read(self, size: int = -1) -> bytes:
        size = self._left if size < 0 else min(size, self._left)
        data = self._fh.read(size)
        self._left -= len(data)
        return data


def repair_recording(
    path: str | os.PathLike[str], output: str | os.PathLike[str]
) -> RepairReport:
    """Recover the complete records of a recording cut off mid-write into a new recording.

    Every record before the cut (setup, complete chunks of time blocks, attachments) is kept;
    each time group ends at its last complete block. The output is written atomically; the
    input is not modified.

    Parameters
    ----------
    path : path-like
        The damaged (or complete) recording.
    output : path-like
        The repaired recording (must differ from ``path``).

    Returns
    -------
    RepairReport
    """
    src, dst = Path(path), Path(output)
    if not src.is_file():
        raise RecordingError(f"recording {src} does not exist")
    if dst.resolve() == src.resolve():
        raise InputError("repair writes a new file: output must differ from the input")
    return _copy(src, dst, strict=False)


def add_to_recording(
    path: str | os.PathLike[str],
    *,
    frfs: Mapping[str, FRFData] | None = None,
    modes: Mapping[str, ModalResult] | None = None,
    output: str | os.PathLike[str] | None = None,
) -> Path:
    """Rewrite a recording with FRF and mode sets added (same-named sets are replaced).

    The recording is copied record by record into ``output`` (default: ``path`` itself,
    replaced atomically once the new file is complete).
    """
    src = Path(path)
    Recording(src).close()  # refuses cut-off or corrupt recordings
    dst = Path(output) if output is not None else src
    frfs, modes = dict(frfs or {}), dict(modes or {})
    skip = [f"/frf/{_topic_name(n)}" for n in frfs] + [f"/modes/{_topic_name(n)}" for n in modes]

    def extra(w: RecordingWriter) -> None:
        for n, frf in frfs.items():
            w.add_frf(frf, n)
        for n, m in modes.items():
            w.add_modes(m, n)

    _copy(src, dst, skip_topics=skip, extra=extra, strict=True)
    return dst
