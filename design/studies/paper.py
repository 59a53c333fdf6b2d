"""The paper's example (Tables 1-7) read from the plain files in ``data/paper``.

See ``data/paper/README.md`` for where each number comes from and which entries are corrected
(data/paper/ERRATA.md). Printed values of Tables 6 and 7 are kept as text so their printed digits
are known.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pandas as pd

from ident.foundation.errors import InputError
from ident.foundation.provenance import file_sha256
from ident.foundation.resources import data_path

__all__ = ["PaperExample", "default_data_dir", "load_paper_example", "printed_unit"]

_FILES = (
    "table1_piezo.toml", "table2_A.csv", "table2_B.csv", "table2_C.csv", "table3_Q.csv",
    "table4_gains.csv", "table5_gains.csv", "table6.csv", "table7.csv",
)


@dataclass(frozen=True, eq=False)
class PaperExample:
    """The paper's cantilever example.

    Attributes
    ----------
    A : (10, 10) ndarray
        Table 2 (corrected), states ``(theta_1..5, theta_1'..5')``.
    B : (10, 2) ndarray
        Table 2, inputs: actuator voltages (V).
    C : (2, 10) ndarray
        Table 2, outputs: sensor voltages (V).
    Q : mapping of str to (10, 10) ndarray
        Table 3: ``"a"``, ``"b"``, ``"c"``.
    R, X0 : ndarray
        Identity (2 x 2 and 10 x 10), as in the paper.
    table4 : mapping of str to (2, 2) ndarray
        Table 4 gains ``G(a)``, ``G(b)``, ``G(c)`` (keys ``"a"``, ``"b"``, ``"c"``; corrected).
    table5 : mapping of str to (2, 2) ndarray
        Table 5 gains ``G_p(a)`` and ``G_s(a)`` (keys ``"p"``, ``"s"``; corrected).
    table6, table7 : pandas.DataFrame
        Printed frequencies (rad/s) and damping ratios, as text (see :func:`printed_unit`).
    piezo : mapping
        Table 1 constants of G-1195 (SI).
    sha256 : mapping of str to str
        SHA-256 of every file read.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: Mapping[str, np.ndarray]
    R: np.ndarray
    X0: np.ndarray
    table4: Mapping[str, np.ndarray]
    table5: Mapping[str, np.ndarray]
    table6: pd.DataFrame
    table7: pd.DataFrame
    piezo: Mapping[str, float]
    sha256: Mapping[str, str]


def default_data_dir() -> Path:
    """The shipped ``data/paper`` folder (:func:`ident.foundation.resources.data_path`)."""
    return data_path("paper")


def _gains(df: pd.DataFrame) -> dict[str, np.ndarray]:
    return {
        str(row.case): np.array([[row.g11, row.g12], [row.g21, row.g22]], dtype=float)
        for row in df.itertuples()
    }


def load_paper_example(data_dir: str | os.PathLike[str] | None = None) -> PaperExample:
    """Read Tables 1-7 from ``data_dir`` (default :func:`default_data_dir`).

    Raises
    ------
    ValueError
        A file is missing or does not have the expected content (the message names it).
    """
    folder = Path(data_dir) if data_dir is not None else default_data_dir()
    missing = [f for f in _FILES if not (folder / f).is_file()]
    if missing:
        raise InputError(f"paper data folder {folder} lacks {', '.join(missing)}")

    def matrix(name: str, shape: tuple[int, int]) -> np.ndarray:
        try:
            arr = np.loadtxt(folder / name, delimiter=",", ndmin=2)
        except ValueError as exc:
            raise InputError(f"{folder / name}: not a numeric CSV matrix ({exc})") from exc
        if arr.shape != shape:
            raise InputError(f"{folder / name}: expected shape {shape}, found {arr.shape}")
        return arr

    def table(name: str, **kwargs) -> pd.DataFrame:
        try:
            return pd.read_csv(folder / name, comment="#", **kwargs)
        except (ValueError, pd.errors.ParserError) as exc:
            raise InputError(f"{folder / name}: unreadable CSV ({exc})") from exc

    A = matrix("table2_A.csv", (10, 10))
    B = matrix("table2_B.csv", (10, 2))
    C = matrix("table2_C.csv", (2, 10))
    q = table("table3_Q.csv")
    try:
        Q = {case: np.diag(q[f"Q_{case}"].to_numpy(float)) for case in ("a", "b", "c")}
        table4 = _gains(table("table4_gains.csv"))
        table5 = _gains(table("table5_gains.csv"))
    except (KeyError, AttributeError) as exc:
        raise InputError(f"{folder}: Table 3-5 files lack column {exc}") from exc
    with open(folder / "table1_piezo.toml", "rb") as fh:
        piezo = tomllib.load(fh)["G-1195"]
    for arr in (A, B, C, *Q.values(), *table4.values(), *table5.values()):
        arr.setflags(write=False)
    return PaperExample(
        A=A, B=B, C=C, Q=MappingProxyType(Q), R=np.eye(2), X0=np.eye(10),
        table4=MappingProxyType(table4), table5=MappingProxyType(table5),
        table6=table("table6.csv", dtype=str), table7=table("table7.csv", dtype=str),
        piezo=MappingProxyType(dict(piezo)),
        sha256=MappingProxyType({f: file_sha256(folder / f) for f in _FILES}),
    )


def printed_unit(text: str) -> float:
    """One unit in the last significant digit of a printed number.

    Trailing zeros after the decimal point are not counted as significant: the print pads
    them (``"12,919.0"`` beside ``"12,603"``, ``"376.00"`` beside ``"375.98"``), so
    ``printed_unit("12919.0") == 1`` and ``printed_unit("0.0181") == 1e-4``.
    """
    s = text.strip().replace(",", "")
    if "e" in s.lower():
        mantissa, exp = s.lower().split("e")
        return printed_unit(mantissa) * 10.0 ** int(exp)
    if "." in s:
        whole, frac = s.split(".")
        frac = frac.rstrip("0")
        if frac:
            return 10.0 ** -len(frac)
        s = whole
    digits = s.lstrip("+-")
    stripped = digits.rstrip("0")
    return 10.0 ** (len(digits) - len(stripped)) if stripped else 1.0
