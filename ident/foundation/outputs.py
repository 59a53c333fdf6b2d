"""A command's outputs: never one of its inputs, and all of them or none.

:func:`check_outputs` refuses, before any work, an output path that is one of the command's
inputs or another of its outputs (after following symlinks, ``./`` and ``..``; by
``os.path.samefile`` when both exist, so hard links count too), and an output folder that
is an input file or holds an input the command would overwrite.

:func:`staged_outputs` collects the outputs of one command as temporary files beside their
targets and renames them into place only once the whole command succeeded; on an exception
every staged file is removed and no target is touched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from ident.foundation.errors import InputError

__all__ = ["StagedOutputs", "check_outputs", "same_file", "staged_outputs", "write_files"]

PathLike = str | os.PathLike[str]


def same_file(a: PathLike, b: PathLike) -> bool:
    """Whether ``a`` and ``b`` name the same file (symlinks, ``./``, hard links followed)."""
    with contextlib.suppress(OSError):
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def _paths(value: PathLike | Iterable[PathLike] | None) -> list[Path]:
    if value is None:
        return []
    if isinstance(value, (str, os.PathLike)):
        return [Path(value)]
    return [Path(v) for v in value if v is not None]


def check_outputs(
    *,
    inputs: Mapping[str, PathLike | Iterable[PathLike] | None],
    outputs: Mapping[str, PathLike | None] | None = None,
    folders: Mapping[str, tuple[PathLike | None, Iterable[str]]] | None = None,
) -> None:
    """Refuse outputs that would overwrite an input or another output, in one line.

    Parameters
    ----------
    inputs : mapping of str to path-like, paths or None
        What each input is, as the message should name it (``"the input recording REC"``,
        ``"the beam description --beam"``), to its path or paths (None: not given).
    outputs : mapping of str to path-like or None, optional
        Output option (``"-o"``, ``"--plot"``) to its path (None: not given).
    folders : mapping of str to (path-like or None, suffixes), optional
        Output folder option (``"--out"``) to its path and the suffixes of the files the
        command writes into it (``(".csv", ".png")``): an input file directly inside the
        folder with one of these suffixes could be overwritten.

    Raises
    ------
    InputError
        ``-o R.mcap is the input recording REC; choose another output``.
    """
    named_inputs = [(label, p) for label, value in inputs.items() for p in _paths(value)]
    given = [(opt, Path(p)) for opt, p in (outputs or {}).items() if p is not None]
    for i, (opt, out) in enumerate(given):
        for label, p in named_inputs:
            if same_file(out, p):
                raise InputError(f"{opt} {out} is {label}; choose another output")
        for other, out2 in given[:i]:
            if same_file(out, out2):
                raise InputError(f"{opt} {out} is also the output {other} {out2}; choose "
                                 "another output")
    for opt, (folder, suffixes) in (folders or {}).items():
        if folder is None:
            continue
        suffixes = tuple(suffixes)
        for label, p in named_inputs:
            if same_file(folder, p):
                raise InputError(f"{opt} {folder} is {label}; choose another output folder")
            if p.suffix.lower() in suffixes and same_file(p.parent, folder):
                raise InputError(f"{opt} {folder} holds {p.name}, {label}, which this command "
                                 f"could overwrite (it writes {', '.join(suffixes)} files "
                                 "there); choose another output folder")
        for other, out in given:
            if same_file(folder, out):
                raise InputError(f"{opt} {folder} is also the output {other}; choose another "
                                 "output folder")


class StagedOutputs:
    """The outputs of one command, staged beside their targets; see :func:`staged_outputs`."""

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []
        self._stale: list[Path] = []
        self._created: list[Path] = []  # folders made for the outputs, removed on discard

    def path(self, target: PathLike) -> Path:
        """A new temporary file beside ``target`` to write instead of it (same suffix).

        Fails at once (``OSError``) if the folder is missing or not writable, so call it
        before the work that produces the output.
        """
        target = Path(target)
        folder = target.parent if str(target.parent) else Path(".")
        if not folder.is_dir():
            raise InputError(f"cannot write {target}: folder {folder} does not exist")
        if target.is_dir():  # checked now: renaming over it at the end would fail
            raise InputError(f"cannot write {target}: it is a folder")
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".staged{target.suffix}",
                                   dir=folder)
        os.close(fd)
        self._staged.append((Path(tmp), target))
        return Path(tmp)

    def files(self, folder: PathLike, files: Mapping[str, bytes], *,
              stale: Iterable[str] = ()) -> list[Path]:
        """Stage already rendered files (name to bytes) for ``folder`` (created if missing).

        ``stale`` names files an earlier run may have left that this one does not produce;
        they are removed at the commit, so no old output sits beside the new ones.
        """
        out = Path(folder)
        if out.exists() and not out.is_dir():
            raise InputError(f"cannot write into {out}: it exists and is not a folder")
        if not out.exists():
            out.mkdir(parents=True)
            self._created.append(out)
        for name, data in files.items():
            self.path(out / name).write_bytes(data)
        self._stale += [out / name for name in set(stale) - set(files)]
        return [out / name for name in files]

    @property
    def targets(self) -> tuple[Path, ...]:
        """The final paths, in staging order."""
        return tuple(target for _, target in self._staged)

    def commit(self) -> None:
        """Rename every staged file over its target, in staging order."""
        umask = os.umask(0)
        os.umask(umask)
        for tmp, _ in self._staged:
            # mkstemp makes the file private (0600); outputs get the usual 0666 & ~umask
            os.chmod(tmp, 0o666 & ~umask)
        for path in self._stale:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
        for tmp, target in self._staged:
            os.replace(tmp, target)
        self._staged.clear()
        self._stale.clear()
        self._created.clear()

    def discard(self) -> None:
        """Remove every staged file; the targets are untouched."""
        for tmp, _ in self._staged:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):  # only if still empty
                folder.rmdir()
        self._staged.clear()
        self._stale.clear()
        self._created.clear()


@contextlib.contextmanager
def staged_outputs() -> Iterator[StagedOutputs]:
    """Stage a command's outputs; rename them into place only if the block succeeds.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     target = pathlib.Path(d, "a.txt")
    ...     try:
    ...         with staged_outputs() as st:
    ...             _ = st.path(target).write_text("a")
    ...             raise KeyError("the second output failed")
    ...     except KeyError:
    ...         pass
    ...     sorted(p.name for p in pathlib.Path(d).iterdir())
    []
    """
    staged = StagedOutputs()
    try:
        yield staged
    except BaseException:
        staged.discard()
        raise
    try:
        staged.commit()
    except BaseException:
        staged.discard()
        raise


def write_files(
    folder: PathLike, files: Mapping[str, bytes], *, stale: Iterable[str] = ()
) -> list[Path]:
    """Write already rendered files (name to bytes) into ``folder`` (created): all or none.

    Like :func:`ident.foundation.atomic.atomic_write_files`, but every file is staged first and
    they are renamed into place together: a failure while writing any of them leaves the
    folder as it was (and removes it if this call created it).
    """
    with staged_outputs() as staged:
        return staged.files(folder, files, stale=stale)
