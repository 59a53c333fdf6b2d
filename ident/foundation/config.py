"""Reading the project's TOML files: typed key access whose errors name the file and key path.

The beam description (:mod:`ident.fe.description`) and the design file
(:mod:`design.studies.cases`) are TOML files a person writes. Both are read by
:func:`load_toml` and checked key by key with a :class:`Reader`: every problem raises one
exception whose message is ``FILE: KEY.PATH: what is wrong, got what was found``, e.g.
``beam.toml: patches[1].length: must be positive, got -0.01`` (array indices count from 0).
The reader raises the error class of the file format (``DescriptionError``,
``DesignFileError``, both :class:`~ident.foundation.errors.InputError`).

Examples
--------
>>> r = Reader("cases.toml")
>>> top = r.table({"duration": -1.0}, "", required=True)
>>> r.keys(top, "", {"duration", "cases"})
>>> r.number(top, "", "duration", positive=True)
Traceback (most recent call last):
...
ident.foundation.errors.InputError: cases.toml: duration: must be positive, got -1
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ident.foundation.errors import InputError

__all__ = ["Reader", "load_toml"]


def load_toml(
    path: str | os.PathLike[str], *, what: str, error: type[InputError] = InputError
) -> tuple[dict[str, Any], bytes]:
    """Read and parse a TOML file.

    Parameters
    ----------
    path : path-like
    what : str, keyword-only
        What the file is, for the messages (e.g. ``"beam description"``).
    error : subclass of InputError, keyword-only
        The exception raised.

    Returns
    -------
    (dict, bytes)
        The parsed tables and the bytes they were parsed from (for a SHA-256).

    Raises
    ------
    error
        ``PATH: cannot read the WHAT: it does not exist`` (or the system's reason), or
        ``NAME: not a valid TOML file: ...`` with the parser's line and column.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError as exc:
        raise error(f"{p}: cannot read the {what}: it does not exist") from exc
    except OSError as exc:
        raise error(f"{p}: cannot read the {what} ({exc.strerror})") from exc
    try:
        return tomllib.loads(data.decode("utf-8")), data
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{p.name}: not a valid TOML file: {exc}") from exc


class Reader:
    """Typed access to the values of a parsed TOML file; every error names ``source: key.path``.

    Methods take the table, the key path of that table (``""`` for the top level) and the key,
    and return the checked value; key paths join with ``.`` and array items are ``name[i]``.

    Parameters
    ----------
    source : str
        The file name the messages start with.
    error : subclass of InputError, keyword-only
        The exception raised (the file format's own error class).
    """

    def __init__(self, source: str, *, error: type[InputError] = InputError) -> None:
        self.source = source
        self._error = error

    def error(self, key: str, message: str) -> InputError:
        """The exception for ``key`` (a full key path, ``""`` for the file as a whole)."""
        where = f"{key}: " if key else ""
        return self._error(f"{self.source}: {where}{message}")

    @staticmethod
    def join(path: str, key: str) -> str:
        """The key path of ``key`` in the table at ``path``."""
        return f"{path}.{key}" if path else key

    def table(self, value: Any, key: str, *, required: bool) -> Mapping[str, Any]:
        """``value`` as a table; ``{}`` when it is absent (None) and not ``required``."""
        if value is None:
            if required:
                raise self.error(key, "missing")
            return {}
        if not isinstance(value, Mapping):
            raise self.error(key, f"must be a table, got {type(value).__name__}")
        return value

    def array(self, value: Any, key: str, *, required: bool) -> list[Any]:
        """``value`` as an array; ``[]`` when it is absent (None) and not ``required``."""
        if value is None:
            if required:
                raise self.error(key, "missing")
            return []
        if not isinstance(value, list):
            raise self.error(key, f"must be an array, got {type(value).__name__}")
        return value

    def keys(self, tbl: Mapping[str, Any], path: str, allowed: Iterable[str]) -> None:
        """Raise for the first key of ``tbl`` (in file order) that is not ``allowed``."""
        allowed = set(allowed)
        for k in tbl:
            if k not in allowed:
                raise self.error(self.join(path, k),
                                 f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def require(self, tbl: Mapping[str, Any], path: str, keys: Iterable[str]) -> None:
        """Raise ``missing`` for the first of ``keys`` that ``tbl`` lacks."""
        for k in keys:
            if k not in tbl:
                raise self.error(self.join(path, k), "missing")

    def version(self, tbl: Mapping[str, Any], expected: int, *, required: bool) -> int:
        """The file format's ``version`` key, which must be ``expected``."""
        if "version" not in tbl:
            if required:
                raise self.error("version", "missing")
            return expected
        value = tbl["version"]
        if isinstance(value, bool) or value != expected:
            raise self.error("version", f"must be {expected}, got {value!r}")
        return expected

    def number(
        self,
        tbl: Mapping[str, Any],
        path: str,
        key: str,
        *,
        default: float | None = None,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
        nonzero: bool = False,
    ) -> float:
        """A finite number (int or float, never a boolean), with the given bounds.

        ``default`` (when given) is returned unchecked if the key is absent; without it an
        absent key is an error.
        """
        name = self.join(path, key)
        if key not in tbl:
            if default is None:
                raise self.error(name, "missing")
            return float(default)
        return self.check_number(tbl[key], name, minimum=minimum, maximum=maximum,
                                 positive=positive, nonzero=nonzero)

    def check_number(
        self,
        value: Any,
        name: str,
        *,
        minimum: float | None = None,
        maximum: float | None = None,
        positive: bool = False,
        nonzero: bool = False,
    ) -> float:
        """``value`` (at key path ``name``) as a finite float within the bounds."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"must be a number, got {type(value).__name__} {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.error(name, f"must be positive, got {value:g}")
        if nonzero and value == 0:
            raise self.error(name, "must not be zero")
        if minimum is not None and value < minimum:
            raise self.error(name, f"must be >= {minimum:g}, got {value:g}")
        if maximum is not None and value > maximum:
            raise self.error(name, f"must be <= {maximum:g}, got {value:g}")
        return value

    def positive(self, tbl: Mapping[str, Any], path: str, key: str) -> float:
        """A required positive number."""
        return self.number(tbl, path, key, positive=True)

    def string(
        self, tbl: Mapping[str, Any], path: str, key: str, *, default: str | None = None
    ) -> str:
        """A non-empty string (``default`` when the key is absent, if given)."""
        if key not in tbl:
            if default is None:
                raise self.error(self.join(path, key), "missing")
            return default
        value = tbl[key]
        if not isinstance(value, str) or not value.strip():
            raise self.error(self.join(path, key), f"must be a non-empty string, got {value!r}")
        return value

    def choice(
        self,
        tbl: Mapping[str, Any],
        path: str,
        key: str,
        allowed: Sequence[str],
        *,
        default: str | None = None,
    ) -> str:
        """One of the strings ``allowed`` (``default`` when the key is absent, if given)."""
        value = self.string(tbl, path, key, default=default)
        if value not in tuple(allowed):
            options = ", ".join(repr(a) for a in allowed)
            raise self.error(self.join(path, key), f"must be one of {options}, got {value!r}")
        return value

    def boolean(self, tbl: Mapping[str, Any], path: str, key: str, *, default: bool) -> bool:
        """``true`` or ``false`` (``default`` when the key is absent)."""
        value = tbl.get(key, default)
        if not isinstance(value, bool):
            raise self.error(self.join(path, key), f"must be true or false, got {value!r}")
        return value
