"""Atomic file output: a temporary file beside the target, renamed over it at the end.

A crash or an exception while writing never leaves a partial file at the target path, and an
existing file there is replaced only once the new one is complete.

The temporary file of ``NAME`` is ``.NAME.partial-<pid>-<random>`` beside it, so that what an
interrupted write leaves is recognisable, with the process that wrote it:

* an exception, Ctrl-C (SIGINT) or SIGTERM removes it: while an output is open in the main
  thread, SIGTERM raises ``SystemExit(143)`` like SIGINT raises ``KeyboardInterrupt`` (unless the
  program set its own SIGTERM handler);
* a process killed outright (SIGKILL, a crash, a power cut) cannot remove it. The next write of
  the same ``NAME`` finds it (:func:`partial_files`): if its process is gone it is removed, or,
  with ``leftovers="keep"`` (recordings, whose complete blocks ``piezo repair`` recovers), kept
  for the caller to report. A file whose process still runs is another write in progress and is
  never touched.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import tempfile
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import IO, Any, Literal

from ident.foundation.errors import InputError

__all__ = [
    "LEFTOVERS",
    "PartialFile",
    "atomic_output",
    "atomic_write_bytes",
    "atomic_write_files",
    "atomic_write_text",
    "partial_files",
]

#: What :func:`atomic_output` does with the temporary files of writes whose process is gone.
LEFTOVERS = ("remove", "keep")
_PARTIAL = re.compile(r"\.(?P<name>.+)\.partial-(?P<pid>[0-9]+)-[A-Za-z0-9_]+")
_open_partials: set[str] = set()  # temporary files this process is writing
_sigterm_depth = 0  # atomic outputs open in the main thread while our SIGTERM handler is set


@dataclass(frozen=True)
class PartialFile:
    """The temporary file of a write of an output, found beside it.

    Attributes
    ----------
    path : pathlib.Path
    pid : int
        The process that wrote it.
    running : bool
        That process still runs (on this machine; always True on Windows, where it cannot be
        checked safely): the write may be in progress.
    size : int
        Its size [bytes].
    """

    path: Path
    pid: int
    running: bool
    size: int


def _running(pid: int, path: Path) -> bool:
    if pid == os.getpid():
        return str(path) in _open_partials
    if os.name == "nt":  # os.kill(pid, 0) would send CTRL_C_EVENT there
        return True
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by another user
        return True
    return True


def partial_files(path: str | os.PathLike[str]) -> tuple[PartialFile, ...]:
    """The temporary files of writes of ``path`` (``.NAME.partial-<pid>-<random>``) beside it,
    sorted by name."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    found = []
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        for entry in os.scandir(folder):
            m = _PARTIAL.fullmatch(entry.name)
            if m is None or m["name"] != target.name or not entry.is_file(follow_symlinks=False):
                continue
            p = folder / entry.name
            with contextlib.suppress(FileNotFoundError):
                found.append(PartialFile(p, int(m["pid"]), _running(int(m["pid"]), p),
                                         entry.stat(follow_symlinks=False).st_size))
    return tuple(sorted(found, key=lambda f: f.path.name))


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM while an atomic output is open: unwind like Ctrl-C does, so it is removed."""
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """Let SIGTERM raise SystemExit in the main thread while an output is open, if the
    program left SIGTERM at its default (which kills without running any cleanup)."""
    global _sigterm_depth
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    installed = False
    if _sigterm_depth == 0 and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)
        installed = True
    if installed or _sigterm_depth:
        _sigterm_depth += 1
    try:
        yield
    finally:
        if _sigterm_depth:
            _sigterm_depth -= 1
            if _sigterm_depth == 0 and signal.getsignal(signal.SIGTERM) == _terminate:
                signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextlib.contextmanager
def atomic_output(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    leftovers: Literal["remove", "keep"] = "remove",
) -> Iterator[IO[Any]]:
    """Open a temporary file next to ``path``; on success rename it to ``path``.

    Parameters
    ----------
    path : path-like
        Final location. Its folder must exist.
    mode : {"wb", "w"}
        Binary or text (UTF-8) mode.
    leftovers : {"remove", "keep"}, keyword-only
        What to do with the temporary files of earlier writes of ``path`` whose process is
        gone (killed before it could clean up): remove them, or keep them for the caller to
        report (see :func:`partial_files`).

    Yields
    ------
    file object
        Write to it; on an exception (also SIGINT and SIGTERM) the temporary file
        ``.NAME.partial-<pid>-<random>`` is removed and ``path`` is untouched.
    """
    if mode not in ("wb", "w"):
        raise InputError(f"mode must be one of 'wb', 'w', got {mode!r}")
    # imported here: ``piezo run`` imports this module (ident.foundation.figures) before
    # numpy, which validation needs, so that its figure server starts 0.1 s sooner (issue 15)
    from ident.foundation.validation import check_choice

    check_choice(leftovers, "leftovers", LEFTOVERS)
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write {target}: folder {folder} does not exist")
    if target.is_dir():  # refused before the work, not at the rename
        raise InputError(f"cannot write {target}: it is a folder; name a file")
    if leftovers == "remove":
        for old in partial_files(target):
            if not old.running:
                with contextlib.suppress(FileNotFoundError):
                    old.path.unlink()
    with _sigterm_unwinds():
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.partial-{os.getpid()}-", dir=folder)
        _open_partials.add(tmp)
        try:
            # mkstemp makes the file private (0600); the output gets the usual mode
            # (0666 & ~umask)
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
        finally:
            _open_partials.discard(tmp)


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
