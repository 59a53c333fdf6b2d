"""Design files: the cases (Q, R, X0, penalty, structure) to design gains for, in TOML.

Format (version 1; every key is checked, unknown keys are an error)::

    version = 1
    duration = 0.25            # s, time histories (optional)
    tip_deflection = 1e-3      # m, initial static tip deflection of the time histories

    [defaults]                 # optional; applies to every case unless the case sets it
    R = "identity"             # "identity", a number (times I), a list (diagonal) or rows
    X0 = "identity"
    method = "newton"          # or "moerder-calise"
    structure = "full"         # "full", "diagonal" or rows of true/false

    [[cases]]
    name = "Q(a)"
    Q = [1.0, 6.218e-4, ...]   # a list is the diagonal; rows give a full matrix
    penalty = 1e17             # optional: Eq. 59 weight on the off-diagonal gains (nu), or
                               # rows of per-element weights

Matrices are checked against the model's sizes when the cases are run (:func:`resolve_case`),
so a design file can be read without a model.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from design.solvers.output_feedback import METHODS, off_diagonal_penalty
from ident.foundation.errors import InputError
from ident.foundation.provenance import file_sha256
from ident.foundation.resources import data_path

__all__ = [
    "DesignCase",
    "DesignFile",
    "DesignFileError",
    "ResolvedCase",
    "default_design_file",
    "load_design_file",
    "parse_design",
    "resolve_case",
]

_TOP = {"version", "duration", "tip_deflection", "defaults", "cases"}
_CASE = {"name", "Q", "R", "X0", "penalty", "structure", "method"}
_DEFAULTS = _CASE - {"name", "Q"}


class DesignFileError(InputError):
    """A design file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class DesignCase:
    """One design case as written in the file (matrix specifications, not yet sized).

    Attributes
    ----------
    name : str
    Q, R, X0 : str, float, list
        ``"identity"``, a number (times identity), a list (diagonal) or a list of rows.
    penalty : float, list or None
        ``nu`` of Eq. (59) (off-diagonal weight) or rows of per-element weights.
    structure : str or list
        ``"full"``, ``"diagonal"`` or rows of booleans (True = free).
    method : str
        ``"newton"`` or ``"moerder-calise"``.
    """

    name: str
    Q: Any
    R: Any = "identity"
    X0: Any = "identity"
    penalty: Any = None
    structure: Any = "full"
    method: str = "newton"


@dataclass(frozen=True)
class DesignFile:
    """A parsed design file.

    Attributes
    ----------
    cases : tuple of DesignCase
    duration : float
        Time-history length, s.
    tip_deflection : float
        Initial static tip deflection of the time histories, m.
    source : str
        File name (or ``"<dict>"``).
    sha256 : str or None
        SHA-256 of the file read.
    """

    cases: tuple[DesignCase, ...]
    duration: float = 0.25
    tip_deflection: float = 1e-3
    source: str = "<dict>"
    sha256: str | None = None


@dataclass(frozen=True, eq=False)
class ResolvedCase:
    """A case with its matrices sized for a model with ``n`` states, ``m`` inputs, ``r`` outputs."""

    name: str
    Q: np.ndarray
    R: np.ndarray
    X0: np.ndarray
    penalty: np.ndarray | None
    structure: np.ndarray
    method: str


def default_design_file() -> Path:
    """``data/design/paper_cases.toml``: the paper's three Q cases (Table 3), R = X0 = I."""
    return data_path("design", "paper_cases.toml")


def load_design_file(path: str | os.PathLike[str]) -> DesignFile:
    """Read and check a design file.

    Raises
    ------
    DesignFileError
        The file is missing, not TOML, or has unknown, missing or ill-typed keys.
    """
    p = Path(path)
    if not p.is_file():
        raise DesignFileError(f"design file {p} does not exist")
    try:
        with open(p, "rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise DesignFileError(f"{p}: not valid TOML ({exc})") from exc
    design = parse_design(raw, source=p.name)
    return DesignFile(
        cases=design.cases, duration=design.duration, tip_deflection=design.tip_deflection,
        source=p.name, sha256=file_sha256(p),
    )


def parse_design(raw: Mapping[str, Any], *, source: str = "<dict>") -> DesignFile:
    """Check a design given as a mapping (the content of a design file)."""

    def fail(key: str, what: str) -> DesignFileError:
        return DesignFileError(f"{source}: {key}: {what}")

    unknown = set(raw) - _TOP
    if unknown:
        raise fail(sorted(unknown)[0], f"unknown key (allowed: {', '.join(sorted(_TOP))})")
    if raw.get("version") != 1:
        raise fail("version", f"must be 1, got {raw.get('version')!r}")
    duration = _positive(raw.get("duration", 0.25), "duration", fail)
    tip = _positive(raw.get("tip_deflection", 1e-3), "tip_deflection", fail)
    defaults = raw.get("defaults", {})
    if not isinstance(defaults, Mapping):
        raise fail("defaults", "must be a table")
    bad = set(defaults) - _DEFAULTS
    if bad:
        raise fail(f"defaults.{sorted(bad)[0]}", "unknown key")
    cases_raw = raw.get("cases")
    if not isinstance(cases_raw, list) or not cases_raw:
        raise fail("cases", "must be a non-empty array of tables ([[cases]])")
    cases = []
    names = set()
    for i, case in enumerate(cases_raw):
        key = f"cases[{i}]"
        if not isinstance(case, Mapping):
            raise fail(key, "must be a table")
        bad = set(case) - _CASE
        if bad:
            allowed = ", ".join(sorted(_CASE))
            raise fail(f"{key}.{sorted(bad)[0]}", f"unknown key (allowed: {allowed})")
        for required in ("name", "Q"):
            if required not in case:
                raise fail(f"{key}.{required}", "missing")
        name = case["name"]
        if not isinstance(name, str) or not name:
            raise fail(f"{key}.name", "must be a non-empty string")
        if name in names:
            raise fail(f"{key}.name", f"duplicate case name {name!r}")
        if name == "no control":
            raise fail(f"{key}.name", "'no control' is reserved for the open loop")
        names.add(name)
        merged = {**defaults, **case}
        method = merged.get("method", "newton")
        if method not in METHODS:
            raise fail(f"{key}.method", f"must be one of {', '.join(METHODS)}, got {method!r}")
        for mkey in ("Q", "R", "X0", "penalty", "structure"):
            if mkey in merged:
                _check_spec(merged[mkey], f"{key}.{mkey}", mkey, fail)
        cases.append(DesignCase(
            name=name, Q=merged["Q"], R=merged.get("R", "identity"),
            X0=merged.get("X0", "identity"), penalty=merged.get("penalty"),
            structure=merged.get("structure", "full"), method=method,
        ))
    return DesignFile(cases=tuple(cases), duration=duration, tip_deflection=tip, source=source)


def _positive(value, key, fail) -> float:
    if (isinstance(value, bool) or not isinstance(value, int | float) or not value > 0
            or not math.isfinite(value)):
        raise fail(key, f"must be a positive number, got {value!r}")
    return float(value)


def _check_spec(value, key, kind, fail) -> None:
    """Types only; sizes are checked against the model in :func:`resolve_case`."""
    if kind == "structure":
        if value in ("full", "diagonal"):
            return
        if isinstance(value, list) and all(
            isinstance(row, list) and all(isinstance(v, bool) for v in row) for row in value
        ):
            return
        raise fail(key, "must be 'full', 'diagonal' or rows of true/false")
    if kind == "penalty" and value is None:
        return
    if value == "identity" and kind != "penalty":
        return
    if isinstance(value, bool):
        raise fail(key, "must be a number or a list of numbers, got a boolean")
    if isinstance(value, int | float):
        return
    if isinstance(value, list) and value:
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return
        if all(isinstance(row, list) and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in row)
               for row in value):
            return
    raise fail(key, "must be 'identity', a number, a list (diagonal) or a list of rows")


def _matrix(spec, size: int, key: str) -> np.ndarray:
    if isinstance(spec, str):  # "identity"
        return np.eye(size)
    if isinstance(spec, int | float):
        return float(spec) * np.eye(size)
    arr = np.asarray(spec, dtype=float)
    if arr.ndim == 1:
        if arr.size != size:
            raise DesignFileError(f"{key}: diagonal has {arr.size} entries, the model needs {size}")
        return np.diag(arr)
    if arr.shape != (size, size):
        raise DesignFileError(f"{key}: matrix is {arr.shape}, the model needs ({size}, {size})")
    return arr


def resolve_case(case: DesignCase, n: int, m: int, r: int, *, source: str = "") -> ResolvedCase:
    """Size a case's matrices for a model with ``n`` states, ``m`` inputs and ``r`` outputs.

    Raises
    ------
    DesignFileError
        A matrix does not fit the model (the message names the case and key).
    """
    prefix = f"{source + ': ' if source else ''}case {case.name!r}"
    if case.penalty is None:
        penalty = None
    elif isinstance(case.penalty, int | float):
        penalty = off_diagonal_penalty(float(case.penalty), (m, r))
    else:
        penalty = np.asarray(case.penalty, dtype=float)
        if penalty.shape != (m, r):
            raise DesignFileError(f"{prefix}.penalty: is {penalty.shape}, the gain is ({m}, {r})")
    if case.structure == "full":
        structure = np.ones((m, r), dtype=bool)
    elif case.structure == "diagonal":
        structure = np.eye(m, r, dtype=bool)
    else:
        structure = np.asarray(case.structure, dtype=bool)
        if structure.shape != (m, r):
            raise DesignFileError(
                f"{prefix}.structure: is {structure.shape}, the gain is ({m}, {r})"
            )
    return ResolvedCase(
        name=case.name,
        Q=_matrix(case.Q, n, f"{prefix}.Q"),
        R=_matrix(case.R, m, f"{prefix}.R"),
        X0=_matrix(case.X0, n, f"{prefix}.X0"),
        penalty=penalty,
        structure=structure,
        method=case.method,
    )
