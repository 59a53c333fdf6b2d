"""Provenance of outputs: the project version and the SHA-256 of every input file."""

from __future__ import annotations

import hashlib
import os
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["file_sha256", "package_version", "provenance_record"]

_DIST = "piezo-vibration"


def package_version() -> str:
    """The installed version of the project (``"unknown"`` when run from an uninstalled tree)."""
    try:
        return metadata.version(_DIST)
    except metadata.PackageNotFoundError:
        return "unknown"


def file_sha256(path: str | os.PathLike[str], *, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, as lowercase hex, read in chunks (bounded memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def provenance_record(
    inputs: dict[str, str | os.PathLike[str]] | None = None, **extra: Any
) -> dict[str, Any]:
    """A JSON-serializable record: producer, version and inputs' SHA-256.

    Parameters
    ----------
    inputs : dict of str to path-like, optional
        Role of each input file (e.g. ``"beam"``, ``"recording"``) and its path.
    **extra
        Further JSON-serializable settings to record (method, options, ...).
    """
    record: dict[str, Any] = {"producer": _DIST, "version": package_version(), "inputs": {}}
    for role, path in (inputs or {}).items():
        p = Path(path)
        record["inputs"][role] = {"path": p.name, "sha256": file_sha256(p)}
    record.update(extra)
    return record
