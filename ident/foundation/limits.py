"""Resource guards: a size that scales memory is checked against a limit before it is allocated.

An absurd setting (a mesh of 1e-7 m elements, a simulation of 1e9 s, a model order of 100000)
must be refused in one line that names the option, the estimate and the limit, not end in a
``MemoryError`` or the kernel's out-of-memory killer. Each public function that allocates in
proportion to its arguments estimates the bytes first and calls :func:`check_size`.

The limit is :data:`DEFAULT_MAX_MEMORY` (8 GiB), or the environment variable
``PIEZO_MAX_MEMORY`` (bytes, or a number with a unit ``K``, ``M``, ``G``, ``T``, binary: ``16G``
is 16 GiB), or the ``limit`` argument of :func:`check_size`. The estimates count the largest
arrays a computation holds at once, not every temporary: they are meant to catch settings that
are wrong by orders of magnitude, with a factor of a few in hand.

Examples
--------
>>> from ident.foundation.limits import ResourceLimitError, check_size, format_bytes
>>> format_bytes(3 * 2**30)
'3 GiB'
>>> try:
...     check_size("--frame-length", 1e15, limit=2**30)
... except ResourceLimitError as exc:
...     print(str(exc).split(" (set")[0])
--frame-length: would need about 909 TiB of memory, above the limit of 1 GiB
"""

from __future__ import annotations

import math
import os
import re

from ident.foundation.errors import InputError

__all__ = [
    "DEFAULT_MAX_MEMORY",
    "MAX_MEMORY_ENV",
    "ResourceLimitError",
    "check_size",
    "format_bytes",
    "max_memory",
    "parse_bytes",
]

MAX_MEMORY_ENV = "PIEZO_MAX_MEMORY"
DEFAULT_MAX_MEMORY = 8 * 2**30  # 8 GiB: a laptop's working memory, far above any real test

_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40, "P": 2**50}


class ResourceLimitError(InputError):
    """A setting would need more memory than the limit: the message names it and both sizes."""


def parse_bytes(text: str) -> int:
    """Bytes of a size like ``"8G"``, ``"500M"``, ``"1.5GiB"`` or ``"123456"`` (binary units).

    Raises
    ------
    InputError
        Not a positive size; the message quotes the text.
    """
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([KMGTP]?)(?:I?B)?\s*",
                     text.upper())
    size = float(m.group(1)) * _UNITS[m.group(2)] if m is not None else math.nan
    # at least one byte, and finite (1e400 parses to inf)
    if not (math.isfinite(size) and size >= 1):
        raise InputError(f"{text!r} is not a memory size (examples: 8G, 500M, 2000000000)")
    return int(size)


def max_memory() -> int:
    """The memory limit in bytes: ``PIEZO_MAX_MEMORY`` if set, else :data:`DEFAULT_MAX_MEMORY`."""
    text = os.environ.get(MAX_MEMORY_ENV)
    if not text:
        return DEFAULT_MAX_MEMORY
    try:
        return parse_bytes(text)
    except InputError as exc:
        raise InputError(f"{MAX_MEMORY_ENV}: {exc}") from None


def format_bytes(n: float) -> str:
    """``n`` bytes with a binary unit and 3 significant digits: ``'152 TiB'``."""
    if not math.isfinite(n):
        return "an unbounded amount"
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    raise AssertionError("unreachable")  # pragma: no cover


def check_size(name: str, estimate_bytes: float, *, limit: int | None = None,
               detail: str = "") -> None:
    """Refuse a setting whose memory estimate exceeds the limit.

    Parameters
    ----------
    name : str
        The option or key responsible, as the user wrote it (``"--max-order"``,
        ``"beam.toml: [mesh] max_element_length"``).
    estimate_bytes : float
        Bytes the computation would hold (inf or nan: unbounded, refused).
    limit : int, optional, keyword-only
        Limit in bytes (default: :func:`max_memory`).
    detail : str, keyword-only
        What the setting amounts to (``"2.3e+06 elements"``), put in the message.

    Raises
    ------
    ResourceLimitError
        ``NAME: DETAIL would need about X of memory, above the limit of Y (set PIEZO_MAX_MEMORY to
        raise it)``.
    """
    cap = max_memory() if limit is None else int(limit)
    if math.isfinite(estimate_bytes) and estimate_bytes <= cap:
        return
    what = f"{detail} would need" if detail else "would need"
    raise ResourceLimitError(
        f"{name}: {what} about {format_bytes(estimate_bytes)} of memory, above the limit of "
        f"{format_bytes(cap)} (set {MAX_MEMORY_ENV} to raise it)"
    )
