"""The MCAP container at the byte level: records, chunks with their CRC-32, summary and footer.

:class:`McapFileWriter` writes uncompressed chunks of at most ``chunk_size`` bytes of messages
(or one larger message), whose CRC-32 runs on a worker thread beside the writes
(:class:`_RunningCrc`, which also keeps a CRC-32 of each message's data on request, and can run
a check on each cache-sized piece of it just before), then the summary and footer; a file that
its owner syncs once complete is written to disk already while it is written
(:class:`_Writeback`), so that the final ``fsync`` has little left to wait for. The reader
and repair check the footer and the summary CRC (:func:`_check_structure`) and the chunks
(:func:`_chunk_header`, :func:`_chunk_crc`); the reader reads a chunk with one read
(:func:`_read_chunk`), or straight into the caller's arrays (:func:`_read_chunk_into`, one
``os.preadv``), checking its CRC-32 on the bytes just read; repair walks the data section record
by record and splits a damaged chunk into its whole message records (:func:`_split_messages`);
attachments are checked by :func:`_read_attachment`. Every
CRC-32 is ``_crc32`` of this module, looked up when called (a benchmark swaps it for zlib's, and
``_crc32_combine`` for None).

Why not the mcap library's ``Writer``: writing the same records of the profile, it reaches
0.4-0.55 of this writer's throughput (benchmarks/bench_recording.py, 500 MB, with and without
fsync); it buffers each chunk in memory and closes it only past ``chunk_size`` (a damaged
chunk then loses up to one more message), cannot stream an attachment, and leaves no
placeholder header by which repair recognises a chunk cut mid-write.

References
----------
MCAP file format specification, https://mcap.dev/spec (records, chunks, summary, footer).
"""

from __future__ import annotations

import hashlib
import io
import os
import struct
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import IO, Any, NamedTuple, Protocol

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    AttachmentIndex,
    Channel,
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

from ident.foundation.errors import InputError
from ident.recording.profile import RecordingError, TruncatedRecordingError

_crc32_combine: Callable[[int, int, int], int] | None
try:  # a vectorized CRC-32 (same polynomial and values as zlib's, about 5x faster) if installed
    from zlib_ng.zlib_ng import crc32 as _crc32
except ImportError:  # pragma: no cover - depends on the environment
    from zlib import crc32 as _crc32
try:  # CRC(a + b) from CRC(a), CRC(b) and len(b); the stdlib's zlib module does not offer it
    from zlib_ng.zlib_ng import crc32_combine as _crc32_combine
except ImportError:  # pragma: no cover - depends on the environment
    _crc32_combine = None

__all__ = ["MAGIC", "McapFileWriter"]

MAGIC = b"\x89MCAP0\r\n"
_CHUNK_HEADER = struct.Struct("<BQQQQIIQ")  # opcode, length, start, end, size, crc, len(""), len
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length of what follows
_MESSAGE_HEADER = struct.Struct("<BQHIQQ")  # opcode, length, channel, sequence, log, publish
_CHUNK_PLACEHOLDER = bytes(_CHUNK_HEADER.size)  # the header of a chunk still being written


def _record(record) -> bytes:
    b = RecordBuilder()
    record.write(b)
    return b.end()


class _RunningCrc:
    """CRC-32 of the records of a chunk (and sample checks), in order on one worker thread.

    The CRC and numpy's reductions release the GIL on large buffers, so checksumming and
    checking a block overlap the write of the next one. Buffers handed to :meth:`add` and
    :meth:`run` must stay unchanged until :meth:`wait`, which also raises the first error of
    the queued work. :meth:`add_message` also appends the CRC-32 of the message's data to a
    list (the time blocks' own checks); the chunk's CRC is then combined from it
    (``crc32_combine``: one pass over the data) where zlib-ng provides that. :meth:`cut` ends a
    chunk without waiting: its future gives the chunk's CRC once the worker gets there; a
    message that ends its chunk ends it in its own task (``cut=True``), one hand-over to the
    worker less.
    """

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="piezo-crc")
        self._pending: list[Future] = []
        self.value = 0

    def _update(self, pieces, cut: bool = False) -> int | None:
        for piece in pieces:
            self.value = _crc32(piece, self.value)
        return self._take() if cut else None

    def _update_message(self, head, data, crcs: list[int],
                        check: Callable[[memoryview, int], None] | None, piece: int,
                        cut: bool = False) -> int | None:
        value = _crc32(head, self.value)
        if check is None:
            own = _crc32(data)
        else:
            # check and checksum each cache-sized piece while it is in the core's cache: the
            # data comes from memory once for both passes
            own = 0
            view = memoryview(data)
            for start in range(0, len(view), piece):
                part = view[start:start + piece]
                check(part, start)
                own = _crc32(part, own)
        crcs.append(own)
        combine = _crc32_combine
        # CRC(head + data) from CRC(head) and CRC(data) without a second pass over the data
        self.value = combine(value, own, len(data)) if combine else _crc32(data, value)
        return self._take() if cut else None

    def _take(self) -> int:
        value, self.value = self.value, 0
        return value

    def add(self, *pieces, cut: bool = False) -> Future[int | None]:
        """Queue ``pieces``; with ``cut``, then the end of the chunk (as :meth:`cut`)."""
        fut = self._pool.submit(self._update, pieces, cut)
        self._pending.append(fut)
        return fut

    def cut(self) -> Future[int]:
        """Queue the end of a chunk: the future's result is the CRC-32 of what was added since
        the previous cut."""
        fut = self._pool.submit(self._take)
        self._pending.append(fut)
        return fut

    def add_message(self, head, data, crcs: list[int],
                    check: Callable[[memoryview, int], None] | None = None,
                    piece: int = 0, *, cut: bool = False) -> Future[int | None]:
        """Queue a message record, appending the CRC-32 of ``data`` to ``crcs``.

        With ``check``, ``check(part, offset)`` runs first on each ``piece`` bytes of ``data``
        (``part`` starting at byte ``offset``) just before that part is checksummed; its
        exception comes out of :meth:`wait`. With ``cut``, the chunk ends after the message:
        the future's result is then its CRC (as :meth:`cut`'s).
        """
        fut = self._pool.submit(self._update_message, head, data, crcs, check, piece, cut)
        self._pending.append(fut)
        return fut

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


#: Bytes written between two write-backs started by :class:`_Writeback`.
WRITEBACK_BYTES = 32 << 20


class _Writeback:
    """Writes a file's data to disk in the background, while more is being written.

    Every ``WRITEBACK_BYTES`` written (:meth:`wrote`), ``os.fdatasync`` runs on a thread of its
    own (unless the previous one still runs), so that the ``fsync`` that makes the finished
    file durable finds little left to write: the disk works while the writer does. Its error
    (a write-back error is reported once only, not again by the final ``fsync``) is raised by
    the next :meth:`wrote` or by :meth:`close`, which the owner calls before closing ``fd``.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._sync = getattr(os, "fdatasync", os.fsync)  # no fdatasync on macOS
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="piezo-sync")
        self._running: Future[None] | None = None
        self._since = 0

    def wrote(self, n: int) -> None:
        self._since += n
        if self._since < WRITEBACK_BYTES:
            return
        if self._running is not None:
            if not self._running.done():
                return
            self._running.result()  # raise its error
        self._since = 0
        self._running = self._pool.submit(self._sync, self._fd)

    def close(self) -> None:
        """Wait for the running write-back; raise its error."""
        running, self._running = self._running, None
        try:
            if running is not None:
                running.result()
        finally:
            self._pool.shutdown(wait=True)


class _Readable(Protocol):
    """A source of bytes: ``read(n)`` returns at most ``n`` bytes, ``b""`` at the end."""

    def read(self, size: int, /) -> bytes: ...


class McapFileWriter:
    """The records of one MCAP file, in order: magic and header; schemas, channels, metadata and
    attachments between uncompressed chunks of messages; data end, summary, footer and magic.

    Keeps the indexes and statistics of the summary. The CRC-32 of a chunk runs on a worker
    thread (:class:`_RunningCrc`, shut down by the owner of ``fh``); an error of that work is
    kept in ``_failed``, and the file can then only be discarded. The base of
    :class:`~ident.recording.writer.RecordingWriter`, which adds the profile's records.

    Parameters
    ----------
    fh : binary file
        Open for writing, at its start; closed by the caller.
    path : pathlib.Path
        The file's name in messages.
    chunk_size : int, keyword-only
        Largest size [bytes] of the messages of a chunk: a new chunk starts before a message
        that would take the current one past it, so a chunk holds at most ``chunk_size`` bytes
        of messages, or one larger message.
    writeback : bool, keyword-only
        ``fh`` is a file that its owner syncs to disk once complete: start writing its data to
        disk already while it is written (:class:`_Writeback`; the owner must call
        :meth:`_stop_writeback` before closing ``fh``).
    """

    def __init__(self, fh: IO[bytes], path: Path, *, chunk_size: int,
                 writeback: bool = False) -> None:
        if chunk_size <= 0:
            raise InputError(f"chunk_size must be a positive number of bytes, got {chunk_size}")
        self.path = path
        self._fh = fh
        self._chunk_size = chunk_size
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
        self._pos = fh.tell()
        self._chunk: dict[str, Any] | None = None
        # closed chunks whose header waits for its CRC: (offset, header without the CRC, CRC)
        self._unpatched: list[tuple[int, tuple[int, ...], Future[int]]] = []
        self._crc = _RunningCrc()
        self._failed: BaseException | None = None
        self._writeback = _Writeback(fh.fileno()) if writeback else None

    def _put(self, data) -> None:
        """Write at the end of the file (its position kept here: ``tell`` costs a system call
        on a buffered file)."""
        self._fh.write(data)
        n = len(data)
        self._pos += n
        if self._writeback is not None:
            try:
                self._writeback.wrote(n)
            except BaseException as exc:
                self._fail(exc)
                raise

    def _stop_writeback(self) -> None:
        """Wait for the background write-back (raising its error); none starts after this."""
        wb, self._writeback = self._writeback, None
        if wb is not None:
            wb.close()

    def _header(self, profile: str, library: str) -> None:
        self._put(MAGIC)
        self._put(_record(Header(profile=profile, library=library)))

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
        self._put(_record(schema))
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
        self._put(_record(ch))
        self._stats.channel_count += 1
        return cid

    def _metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._close_chunk()
        offset = self._pos
        rec = _record(Metadata(name=name, metadata=dict(data)))
        self._put(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._stats.metadata_count += 1

    def _attachment(self, name: str, media_type: str, size: int, src: _Readable) -> str:
        """Write an attachment record streamed from ``src``; returns the SHA-256 of its data."""
        self._close_chunk()
        offset = self._pos
        nb, mb = name.encode(), media_type.encode()
        # fields after opcode and length: log, create, name, media type, data length, data, crc
        length = 8 + 8 + 4 + len(nb) + 4 + len(mb) + 8 + size + 4
        head = struct.pack("<QQI", 0, 0, len(nb)) + nb + struct.pack("<I", len(mb)) + mb
        head += struct.pack("<Q", size)
        self._put(struct.pack("<BQ", Opcode.ATTACHMENT, length))
        self._put(head)
        crc = _crc32(head)
        sha = hashlib.sha256()
        copied = 0
        while block := src.read(1 << 20):
            copied += len(block)
            if copied > size:
                break
            self._put(block)
            crc = _crc32(block, crc)
            sha.update(block)
        if copied != size:
            raise RecordingError(f"attachment {name!r} changed size while being copied")
        self._put(struct.pack("<I", crc))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=9 + length, log_time=0, create_time=0, data_size=size,
            name=name, media_type=media_type,
        ))
        self._stats.attachment_count += 1
        return sha.hexdigest()

    def _message(self, channel_id: int, log_time: int, sequence: int, data,
                 crcs: list[int] | None = None,
                 check: Callable[[memoryview, int], None] | None = None,
                 piece: int = 0) -> None:
        """Write a message into the open chunk; with ``crcs``, append its data's CRC-32 there
        (and run ``check`` on its pieces first: :meth:`_RunningCrc.add_message`).

        A chunk is closed before a message that would take it past ``chunk_size`` bytes, so a
        damaged chunk loses at most ``chunk_size`` bytes of messages (or one larger message).
        """
        if sequence >= 1 << 32:
            raise RecordingError("too many blocks in one time group (sequence overflow)")
        n = len(data)
        if self._chunk is not None and self._chunk["size"] + _MESSAGE_HEADER.size + n > \
                self._chunk_size:
            self._close_chunk()
        if self._chunk is None:
            start = self._pos
            self._put(b"\0" * _CHUNK_HEADER.size)  # placeholder, patched on close
            self._chunk = {"start": start, "size": 0, "t0": log_time, "t1": log_time,
                           "index": {}}
        c = self._chunk
        head = _MESSAGE_HEADER.pack(Opcode.MESSAGE, 2 + 4 + 8 + 8 + n, channel_id, sequence,
                                    log_time, log_time)
        c["index"].setdefault(channel_id, []).append((log_time, c["size"]))
        # a message that fills the chunk ends it in the same task of the worker (the usual case
        # of time blocks, each about a chunk's size: one hand-over per block, not two)
        full = c["size"] + len(head) + n >= self._chunk_size
        if crcs is None:
            crc = self._crc.add(head, data, cut=full)
        else:
            crc = self._crc.add_message(head, data, crcs, check, piece, cut=full)
        self._put(head)
        self._put(data)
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
        if full:
            self._close_chunk(crc)

    def _close_chunk(self, crc: Future[Any] | None = None) -> None:
        """End the open chunk: its message indexes and chunk index now; its header (which
        holds its CRC) once the worker has computed that, so the CRC of its last block overlaps
        the write of the next one (:meth:`_patch_headers`). ``crc``: the future of the chunk's
        CRC when its last message's task already ends it (else a cut is queued here)."""
        c = self._chunk
        if c is None:
            return
        self._chunk = None
        end = self._pos
        self._unpatched.append((c["start"], (
            Opcode.CHUNK, _CHUNK_HEADER.size - 9 + c["size"], c["t0"], c["t1"], c["size"],
        ), self._crc.cut() if crc is None else crc))
        self._patch_headers(wait=len(self._unpatched) > 2)
        index_start = end
        offsets = {}
        for cid, recs in c["index"].items():
            offsets[cid] = self._pos
            self._put(_record(MessageIndex(channel_id=cid, records=recs)))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=c["t0"], message_end_time=c["t1"], chunk_start_offset=c["start"],
            chunk_length=end - c["start"], message_index_offsets=offsets,
            message_index_length=self._pos - index_start, compression="",
            compressed_size=c["size"], uncompressed_size=c["size"],
        ))
        self._stats.chunk_count += 1

    def _patch_headers(self, *, wait: bool) -> None:
        """Write the headers of closed chunks whose CRC is known (all of them with ``wait``);
        until then a chunk's header is the placeholder (zeros) that repair recognises."""
        if not any(wait or f.done() for _, _, f in self._unpatched):
            return
        # written in place with pwrite: no seek there and back, each of which flushes the file's
        # buffer (three system calls a chunk, 0.01 s of the writer's 0.2 s on 500 MB); the
        # placeholders flushed to the file first; the file's own position stays at its end
        fd = None
        if hasattr(os, "pwrite"):  # (not on Windows)
            self._fh.flush()
            fd = self._fh.fileno()
        keep = []
        for start, fields, fut in self._unpatched:
            if not (wait or fut.done()):
                keep.append((start, fields, fut))
                continue
            try:
                crc = fut.result()
            except BaseException as exc:
                self._fail(exc)
                raise
            header = _CHUNK_HEADER.pack(*fields, crc, 0, fields[4])
            if fd is None:
                self._fh.seek(start)
                self._fh.write(header)
            elif os.pwrite(fd, header, start) != len(header):
                raise OSError(f"short write of a chunk header in {self.path}")
        self._unpatched = keep
        if fd is None:
            self._fh.seek(self._pos)

    def _finish(self) -> None:
        self._close_chunk()
        self._patch_headers(wait=True)
        self._put(_record(DataEnd(data_section_crc=0)))
        summary_start = self._pos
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
        self._put(summary)
        self._put(_record(Footer(summary_start=summary_start,
                                      summary_offset_start=offset_start, summary_crc=crc)))
        self._put(MAGIC)
        try:
            self._stop_writeback()
        except BaseException as exc:
            self._fail(exc)
            raise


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


class _ChunkHeader(NamedTuple):
    """The fields of an uncompressed chunk record before its messages."""

    length: int  # of the record after opcode and length
    start: int  # message start time [ns]
    end: int  # message end time [ns]
    size: int  # bytes of message records (uncompressed size)
    crc: int  # CRC-32 of the message records (0: not computed)
    records: int  # bytes of message records as stored


def _chunk_header(raw: bytes | memoryview) -> _ChunkHeader | None:
    """The header of the uncompressed chunk record that starts ``raw``, or None if it is not one
    (another record, a compressed chunk, inconsistent sizes, or the writer's placeholder)."""
    if len(raw) < _CHUNK_HEADER.size:
        return None
    opcode, length, start, end, size, crc, clen, records = _CHUNK_HEADER.unpack_from(raw)
    if opcode != Opcode.CHUNK or clen != 0 or records != size or \
            length != _CHUNK_HEADER.size - 9 + records:
        return None
    return _ChunkHeader(length, start, end, size, crc, records)


def _chunk_crc(fh: IO[bytes], offset: int, length: int) -> tuple[_ChunkHeader | None, bool]:
    """Read the chunk record at ``offset`` (``length`` bytes after opcode and length, as the
    chunk index says) in pieces; returns its header (None if damaged) and whether its CRC-32
    matches (a CRC of 0 is "not computed" and matches)."""
    fh.seek(offset)
    head = _chunk_header(fh.read(_CHUNK_HEADER.size))
    if head is None or head.length != length:
        return None, False
    crc, left = 0, head.records
    while left:
        block = fh.read(min(1 << 20, left))
        if not block:
            return head, False
        crc = _crc32(block, crc)
        left -= len(block)
    return head, head.crc in (0, crc)


def _read_chunk(fh: io.BufferedIOBase, offset: int, length: int, buf: bytearray
                ) -> tuple[_ChunkHeader | None, memoryview, int]:
    """Read the chunk record at ``offset`` (``length`` bytes with opcode and length, as the
    chunk index says) into ``buf`` with one read; returns its header (None if damaged or cut
    short), its message records (a view on ``buf``) and their CRC-32, to compare with the
    header's (0 there: "not computed").

    ``buf`` (at least ``length`` bytes) is written in place: nothing is copied after the read,
    and the CRC-32 runs on the bytes just read (still in the processor's cache for chunks of
    about 1 MiB).
    """
    view = memoryview(buf)[:length]
    fh.seek(offset)
    got = fh.readinto(view)
    head = _chunk_header(view[:got])
    if head is None or got != length or head.length != length - 9:
        return None, view[:0], 0
    records = view[_CHUNK_HEADER.size:length]
    return head, records, _crc32(records)


#: Most buffers of one os.preadv call (POSIX guarantees 16; Linux and the BSDs allow 1024).
_IOV_MAX = max(16, min(os.sysconf("SC_IOV_MAX") if "SC_IOV_MAX" in getattr(
    os, "sysconf_names", {}) else 16, 1024))


def _read_chunk_into(fd: int, offset: int, length: int, data: Sequence[memoryview]
                     ) -> list[tuple[int, int, int]] | None:
    """Read the chunk record at ``offset`` (``length`` bytes with opcode and length) with one
    ``os.preadv`` whose buffers are its header, then each message's header and ``data[i]``: the
    message data land straight where the caller wants them, with no copy after the read.

    Returns each message's ``(channel_id, sequence, log_time)`` if the chunk is laid out as
    assumed (one message per buffer, of its exact size) and its CRC-32 matches; None if not,
    or where ``os.preadv`` is missing or would need more than ``_IOV_MAX`` buffers: the caller
    then reads the chunk with :func:`_read_chunk` (which names the damage, if any). The
    buffers of ``data`` (byte views: ``cast("B")``) may have been written either way.
    """
    if not hasattr(os, "preadv") or 1 + 2 * len(data) > _IOV_MAX:
        return None
    heads = memoryview(bytearray(_CHUNK_HEADER.size + _MESSAGE_HEADER.size * len(data)))
    iov = [heads[:_CHUNK_HEADER.size]]
    for i, d in enumerate(data):
        at = _CHUNK_HEADER.size + _MESSAGE_HEADER.size * i
        iov += [heads[at:at + _MESSAGE_HEADER.size], d]
    if os.preadv(fd, iov, offset) != length:
        return None
    head = _chunk_header(iov[0])
    if head is None or head.length != length - 9:
        return None
    out = []
    crc = 0
    for i, d in enumerate(data):
        opcode, size, channel_id, sequence, log_time, _ = _MESSAGE_HEADER.unpack(iov[1 + 2 * i])
        if opcode != Opcode.MESSAGE or size != _MESSAGE_HEADER.size - 9 + d.nbytes:
            return None
        crc = _crc32(d, _crc32(iov[1 + 2 * i], crc))  # the records' CRC, piece by piece
        out.append((channel_id, sequence, log_time))
    return out if head.crc in (0, crc) else None


class _MessageRecord(NamedTuple):
    """A message record found inside a chunk."""

    offset: int  # in the chunk's message records
    channel_id: int
    sequence: int
    log_time: int
    data: memoryview


def _split_messages(records: bytes | memoryview, *, skip_other: bool = False
                    ) -> tuple[list[_MessageRecord], int]:
    """The whole message records at the start of a chunk's ``records``, up to the first that is
    not one (another opcode, a length past the end); returns them and the bytes they cover.

    With ``skip_other``, whole records of other kinds (the schemas and channels some writers
    repeat inside chunks) are stepped over instead of ending the walk.
    """
    view = memoryview(records)
    out: list[_MessageRecord] = []
    pos, size = 0, len(view)
    while pos + 9 <= size:
        opcode, length = _RECORD_HEAD.unpack_from(view, pos)
        end = pos + 9 + length
        if end > size:
            break
        if opcode != Opcode.MESSAGE:
            if not skip_other:
                break
            pos = end
            continue
        if length < _MESSAGE_HEADER.size - 9:
            break
        _, _, channel_id, sequence, log_time, _ = _MESSAGE_HEADER.unpack_from(view, pos)
        out.append(_MessageRecord(pos, channel_id, sequence, log_time,
                                  view[pos + _MESSAGE_HEADER.size:end]))
        pos = end
    return out, pos


def _read_attachment(fh: IO[bytes], length: int) -> tuple[str, str, int]:
    """Check the attachment record whose body (``length`` bytes) starts at the position of
    ``fh``: its fields must fill the record exactly and its CRC-32 must match.

    Returns ``(name, media_type, size)``, with ``fh`` at the first byte of the data.

    Raises
    ------
    RecordingError
        The record's fields do not add up to its length, it is cut short, or its CRC fails.
    """
    start = fh.tell()
    head = fh.read(20)
    if len(head) < 20:
        raise RecordingError("an attachment record is cut short")
    n_name = struct.unpack_from("<I", head, 16)[0]
    if 20 + n_name + 4 + 8 + 4 > length:
        raise RecordingError("an attachment record's name runs past its end")
    raw_name = fh.read(n_name)
    raw_n_media = fh.read(4)
    n_media = struct.unpack("<I", raw_n_media)[0] if len(raw_n_media) == 4 else length
    if 20 + n_name + 4 + n_media + 8 + 4 > length:
        raise RecordingError("an attachment record's media type runs past its end")
    raw_media = fh.read(n_media)
    raw_size = fh.read(8)
    if len(raw_size) < 8:
        raise RecordingError("an attachment record is cut short")
    size = struct.unpack("<Q", raw_size)[0]
    name = raw_name.decode(errors="replace")
    if 20 + n_name + 4 + n_media + 8 + size + 4 != length:
        raise RecordingError(f"attachment {name!r}: its data size does not fit its record")
    data_pos = fh.tell()
    crc = _crc32(head + raw_name + raw_n_media + raw_media + raw_size)
    left = size
    while left:
        block = fh.read(min(1 << 20, left))
        if not block:  # the file ends inside the data: never loop on an empty read
            raise RecordingError(f"attachment {name!r} is cut short")
        crc = _crc32(block, crc)
        left -= len(block)
    tail = fh.read(4)
    if len(tail) < 4:
        raise RecordingError(f"attachment {name!r} is cut short")
    stored = struct.unpack("<I", tail)[0]
    if stored and stored != crc:
        raise RecordingError(f"attachment {name!r} fails its CRC check")
    try:
        decoded = (raw_name.decode(), raw_media.decode())
    except UnicodeDecodeError as exc:
        raise RecordingError(f"attachment at byte {start - 9} has an unreadable name") from exc
    fh.seek(data_pos)
    return decoded[0], decoded[1], size
