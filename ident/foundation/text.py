"""Plain-text tables for the command line, without pandas.

:func:`text_table` lays out rows as ``pandas.DataFrame.to_string(index=False)`` does
(columns right-justified, one space apart; a numeric column's header one character wider
than its name), so a light command such as ``piezo beam`` prints the same table as the
DataFrame would without importing pandas, which alone takes longer than numpy and
scipy.linalg together.

Examples
--------
>>> print(text_table(["mode", "f [Hz]"], [[1, 69.28712], [2, 457.1876]],
...                  float_format=lambda v: f"{v:.6g}"))
 mode  f [Hz]
    1 69.2871
    2 457.188
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from ident.foundation.errors import InputError

__all__ = ["text_table"]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def text_table(
    columns: Sequence[str],
    rows: Sequence[Sequence[Any]],
    *,
    float_format: Callable[[float], str] = repr,
) -> str:
    """Rows as a right-justified text table with a header line.

    Parameters
    ----------
    columns : sequence of str
        Column names.
    rows : sequence of sequences
        One value per column in each row. Floats are written by ``float_format`` (NaN as
        ``NaN``), everything else by ``str``.
    float_format : callable, keyword-only

    Returns
    -------
    str
        The header and one line per row, without a final newline.
    """
    for i, row in enumerate(rows):
        if len(row) != len(columns):
            raise InputError(f"row {i} has {len(row)} values for {len(columns)} columns")

    def cell(value: Any) -> str:
        if isinstance(value, float):
            return "NaN" if math.isnan(value) else float_format(value)
        return str(value)

    cells = [[cell(v) for v in row] for row in rows]
    widths = []
    for j, name in enumerate(columns):
        numeric = bool(rows) and all(_is_number(row[j]) for row in rows)
        widths.append(max([len(name) + numeric, *(len(r[j]) for r in cells)]))
    lines = [" ".join(name.rjust(w) for name, w in zip(columns, widths, strict=True))]
    lines += [" ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]
    return "\n".join(lines)
