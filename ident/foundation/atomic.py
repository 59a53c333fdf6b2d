"""Atomic file output: a temporary file beside the target, renamed over it at the end.

A crash or an exception while writing never leaves a partial file at the target path, and an
existing file there is replaced only once the new one is complete.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from ident.foundation.errors import InputError

__all__ = ["atomic_output", "atomic_write_bytes", "atomic_write_files", "atomic_write_text"]


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success rename it to ``path``.

    Parameters
    ----------
    path : path-like
        Final location. Its folder must exist.
    mode : {"wb", "w"}
        Binary or text (UTF-8) mode.

    Yields
    ------
    file object
        Write to it; on an exception the temporary file is removed and ``path`` is untouched.
    """
    if mode not in ("wb", "w"):
        raise InputError(f"mode must be one of 'wb', 'w', got {mode!r}")
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {target}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        # mkstemp makes the file private (0600); the output gets the usual mode (0666 & ~umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        # one literal mode per call: os.fdopen's overloads tell text from binary by it
        fh: IO[Any] = (
            os.fdopen(fd, "w", encoding="utf-8", newline="") if mode == "w"
            else os.fdopen(fd, "wb")
        )
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_output(path, "wb") as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_output(path, "w") as fh:
        fh.write(text)


def atomic_write_files(
    folder: str | os.PathLike[str], files: dict[str, bytes], *, stale: Iterable[str] = ()
) -> list[Path]:
    """Write already rendered files (name to bytes) into ``folder`` (created), each atomically.

    Render everything first and call this last: an error while rendering then leaves nothing.
    Files are written in the order given (put the record that describes the others last: it
    marks a complete run). ``stale`` names files an earlier run may have left that this one
    does not produce; they are removed first, so no old output sits beside the new record.
    """
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"cannot write into {out}: it exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    for name in set(stale) - set(files):
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    for name, data in files.items():
        atomic_write_bytes(out / name, data)
    return [out / name for name in files]
