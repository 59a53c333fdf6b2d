"""The MCAP container at the byte level: records, chunks with their CRC-32, summary and footer.

The profile's writer emits uncompressed chunks whose CRC-32 runs on a worker thread beside the
writes (:class:`_RunningCrc`); the reader and repair check the footer and the summary CRC
(:func:`_check_structure`) and repair scans the data section record by record (:func:`_scan`).

References
----------
MCAP file format specification, https://mcap.dev/spec (records, chunks, summary, footer).
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode

from ident.recording.profile import RecordingError, TruncatedRecordingError

try:  # a vectorized CRC-32 (same polynomial and values as zlib's, about 5x faster) if installed
    from zlib_ng.zlib_ng import crc32 as _crc32
except ImportError:  # pragma: no cover - depends on the environment
    from zlib import crc32 as _crc32

__all__ = ["MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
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
