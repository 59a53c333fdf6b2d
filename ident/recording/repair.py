"""Repair and copy of recordings, record by record: :func:`repair_recording` keeps the complete
records of a recording cut off mid-write; :func:`add_to_recording` rewrites one with FRF and mode
sets added.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import IO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from ident.foundation.errors import InputError
from ident.recording.datasets import FRFData, ModalResult
from ident.recording.mcap import MAGIC, _check_structure, _read_attachment, _scan
from ident.recording.profile import RecordingError, TruncatedRecordingError, _topic_name
from ident.recording.reader import Recording
from ident.recording.setup import TestSetup
from ident.recording.writer import RecordingWriter, TimeGroupWriter

__all__ = ["RepairReport", "add_to_recording", "repair_recording"]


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
            for msg in breakup_chunk(Chunk.read(stream), validate_crc=True):
                if not isinstance(msg, Message):
                    continue  # schemas or channels inside chunks: none in this profile
                if msg.channel_id in self.groups:
                    self.groups[msg.channel_id]._emit_raw(msg.sequence, msg.data)
                elif msg.channel_id in self.other:
                    self._writer()._message(self.other[msg.channel_id], msg.log_time,
                                            msg.sequence, msg.data)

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
        name, media_type, size = _read_attachment(fh)
        w._attachment(name, media_type, size, _Limited(fh, size))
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
