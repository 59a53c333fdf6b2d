"""The units vocabulary of channel maps: units, their quantities, aliases and ratio labels.

The units understood, their physical quantities and the aliases accepted for them (``"m/s2"``
is ``"m/s^2"``), and combined labels of ratios (``"(m/s)/N"``, ``"(1/N)*(m/s²)"``) split into
the units of numerator and denominator.

A channel of a recording (:class:`ident.recording.ChannelInfo`), a DAQ CSV column header and a
UFF record name their units in this vocabulary; anything else is a :class:`UnitError`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from functools import cache
from types import MappingProxyType

from ident.foundation.errors import InputError

__all__ = ["QUANTITIES", "UNITS", "UnitError", "normalize_unit", "split_unit_ratio",
           "unit_quantity", "unit_text"]

#: Units understood in channel maps (and their physical quantity). Aliases map to these.
UNITS: Mapping[str, str] = MappingProxyType({
    "m": "displacement", "mm": "displacement", "um": "displacement",
    "m/s": "velocity", "mm/s": "velocity",
    "m/s^2": "acceleration", "g": "acceleration",
    "rad": "rotation", "rad/s": "angular velocity", "rad/s^2": "angular acceleration",
    "N": "force", "kN": "force", "N m": "moment",
    "V": "voltage", "mV": "voltage",
    "Pa": "pressure", "m/m": "strain", "ustrain": "strain",
    "A": "current", "C": "charge", "pC": "charge",
    "-": "dimensionless",
})
QUANTITIES = tuple(sorted(set(UNITS.values())))
_UNIT_ALIASES = MappingProxyType({
    "m/s2": "m/s^2", "m/s**2": "m/s^2", "m/s²": "m/s^2", "m s^-2": "m/s^2", "ms^-2": "m/s^2",
    "µm": "um", "μm": "um", "mm/s2": None, "rad/s2": "rad/s^2", "rad/s²": "rad/s^2",
    "nm": None, "Nm": "N m", "N*m": "N m", "N.m": "N m", "volt": "V", "volts": "V",
    "newton": "N", "µstrain": "ustrain", "μstrain": "ustrain", "microstrain": "ustrain",
    "1": "-", "": None, "none": None,
})


# superscripts (UTF-8, and the Latin-1 ones) and what a Latin-1 reading of UTF-8 makes of them
_SUPERSCRIPTS = {"\u00c2\u00b2": "^2", "\u00c2\u00b3": "^3", "\u00c2\u00b9": "^1",
                 "\u00b2": "^2", "\u00b3": "^3", "\u00b9": "^1", "\u2070": "^0",
                 "\u2074": "^4", "\u207b\u00b9": "^-1", "\u207b\u00b2": "^-2",
                 "\u207b\u00b3": "^-3", "\u00c2\u00b5": "u", "\u00b5": "u", "\u03bc": "u",
                 "\u00b7": "*", "\u22c5": "*", "**": "^"}
# the atoms a label is made of; the units of the vocabulary are products of powers of these
_ATOMS = ("m", "mm", "um", "s", "rad", "g", "N", "kN", "V", "mV", "Pa", "A", "C", "pC", "Hz",
          "ustrain")
_TOKEN = re.compile(r"\s*(\(|\)|/|\*|\^\s*[-+]?\d+|[-+]?\d+(?![A-Za-z])|[A-Za-z]+|\s+)")


class UnitError(InputError):
    """A unit outside the vocabulary :data:`UNITS`."""


def normalize_unit(unit: str, *, where: str = "unit") -> str:
    """The canonical spelling of ``unit`` (``"m/s2"`` -> ``"m/s^2"``).

    Raises
    ------
    UnitError
        The unit is not in :data:`UNITS` (the message lists the known units).

    Examples
    --------
    >>> normalize_unit("m/s2"), unit_quantity("mV")
    ('m/s^2', 'voltage')
    """
    u = str(unit).strip()
    if u in UNITS:
        return u
    alias = _UNIT_ALIASES.get(u, _UNIT_ALIASES.get(u.lower(), False))
    if isinstance(alias, str):
        return alias
    if alias is False:  # not an alias known to be refused: compare the powers of its atoms
        pw = _powers(u)
        if pw is not None and pw:
            target = tuple(sorted(pw.items()))
            for name, upw in _vocabulary_powers():
                if upw == target and name != "m/m":
                    return name
    raise UnitError(
        f"{where}: unknown unit {unit!r}; known units: {', '.join(UNITS)}"
    )


def unit_quantity(unit: str) -> str:
    """The physical quantity measured in ``unit`` (after :func:`normalize_unit`)."""
    return UNITS[normalize_unit(unit)]


def unit_text(label: str) -> str:
    """A unit label in plain ASCII: superscripts as powers (``"m/s²"`` -> ``"m/s^2"``), micro as
    ``u``, a middle dot as ``*``; UTF-8 read as Latin-1 (``"Â²"``) is repaired first.

    Examples
    --------
    >>> unit_text("(1/N)*(m/s²)"), unit_text("g\u00c2\u00b2/Hz")
    ('(1/N)*(m/s^2)', 'g^2/Hz')
    """
    s = str(label).strip()
    for sup, plain in _SUPERSCRIPTS.items():
        s = s.replace(sup, plain)
    return s


def _powers(label: str) -> dict[str, int] | None:
    """The atoms of a label with their powers (``"(m/s)/N"`` -> m^1 s^-1 N^-1), or None."""
    text = unit_text(label)
    if text in ("-", "1", ""):
        return {}
    pos, tokens = 0, []
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if not m or m.end() == pos:
            return None
        if m.group(1).strip():
            tokens.append(m.group(1).replace(" ", ""))
        pos = m.end()

    def term(i: int) -> tuple[dict[str, int], int] | None:
        # one factor (an atom, a number 1 or a parenthesis) with its optional power
        if i >= len(tokens):
            return None
        t = tokens[i]
        if t == "(":
            inner = expr(i + 1)
            if inner is None or inner[1] >= len(tokens) or tokens[inner[1]] != ")":
                return None
            got, i = inner[0], inner[1] + 1
        elif t == "1":
            got, i = {}, i + 1
        elif t in _ATOMS:
            got, i = {t: 1}, i + 1
        else:
            return None
        if i < len(tokens) and tokens[i].startswith("^"):
            n = int(tokens[i][1:])
            got, i = {k: v * n for k, v in got.items()}, i + 1
        elif i < len(tokens) and re.fullmatch(r"[-+]?\d+", tokens[i]) and t in _ATOMS:
            got, i = {k: v * int(tokens[i]) for k, v in got.items()}, i + 1  # m/s2
        return got, i

    def expr(i: int) -> tuple[dict[str, int], int] | None:
        first = term(i)
        if first is None:
            return None
        acc, i = dict(first[0]), first[1]
        while i < len(tokens) and tokens[i] != ")":
            sign = -1 if tokens[i] == "/" else 1
            if tokens[i] in ("/", "*"):
                i += 1
            nxt = term(i)  # a product without an operator: "N m"
            if nxt is None:
                return None
            for k, v in nxt[0].items():
                acc[k] = acc.get(k, 0) + sign * v
            i = nxt[1]
        return {k: v for k, v in acc.items() if v}, i

    got = expr(0)
    if got is None or got[1] != len(tokens):
        return None
    return got[0]


@cache
def _vocabulary_powers() -> tuple[tuple[str, tuple[tuple[str, int], ...]], ...]:
    out = []
    for u in UNITS:
        pw = _powers(u) if u not in ("m/m", "-") else {}
        if pw is not None:
            out.append((u, tuple(sorted(pw.items()))))
    return tuple(out)


def split_unit_ratio(
    label: str, *, where: str = "unit", denominator_quantity: str = ""
) -> tuple[str, str]:
    """Split a combined label of a ratio into the units of numerator and denominator.

    FRF files often give one label for the whole ratio, ``"(m/s)/N"`` or ``"(1/N)*(m/s²)"``,
    with the denominator's own label left empty. The label is parsed into powers of
    atoms (``m``, ``s``, ``N``, ``g``, ``V``, ...), and the pair of vocabulary units whose ratio
    has these powers is returned. Where the powers do not decide (they cancel, as in
    ``"g/g"``, or nothing is above the line, as in ``"1/N"``), the label's own last top-level
    ``/`` does: each side must be a known unit.

    Parameters
    ----------
    label : str
        The combined label; Latin-1 or UTF-8 superscripts and ``^n``, ``**n`` powers accepted.
    where : str, keyword-only
        Where the label came from, for the error message.
    denominator_quantity : str, keyword-only
        The quantity of the denominator when known (``"force"``): picks among several pairs.

    Returns
    -------
    (str, str)
        Canonical units of numerator and denominator (``("m/s^2", "N")``).

    Raises
    ------
    UnitError
        The label is not a ratio of two vocabulary units, or more than one pair fits and no
        quantity decides.

    Examples
    --------
    >>> split_unit_ratio("(1/N)*(m/s²)"), split_unit_ratio("(m/s)/N")
    (('m/s^2', 'N'), ('m/s', 'N'))
    """
    pw = _powers(label)
    if pw is None:
        raise UnitError(f"{where}: unit label {label!r} is not a product of powers of known "
                        f"units ({', '.join(_ATOMS)})")
    vocab = _vocabulary_powers()
    target = tuple(sorted(pw.items()))
    pairs = []
    for num, npw in vocab:
        for den, dpw in vocab:
            ratio = dict(npw)
            for k, v in dpw:
                ratio[k] = ratio.get(k, 0) - v
            if tuple(sorted((k, v) for k, v in ratio.items() if v)) == target:
                pairs.append((num, den))
    if denominator_quantity:
        pairs = [pr for pr in pairs if UNITS[pr[1]] == denominator_quantity] or pairs
    # a ratio's denominator is an excitation: prefer force, then voltage, then the rest
    rank = {"force": 0, "voltage": 1}
    pairs.sort(key=lambda pr: (rank.get(UNITS[pr[1]], 2), UNITS[pr[0]] == "dimensionless"))
    if not pairs:
        raise UnitError(f"{where}: unit label {label!r} is not the ratio of two known units; "
                        f"known units: {', '.join(UNITS)}")
    best = rank.get(UNITS[pairs[0][1]], 2)
    tied = [pr for pr in pairs if rank.get(UNITS[pr[1]], 2) == best]
    if not target or pairs[0][0] in ("m/m", "-") or (len(tied) > 1 and best == 2):
        # the powers do not decide ("g/g", "V/V" cancel; "1/N" has no powers above the line):
        # the label's own top-level division does, or nothing does
        written = _written_ratio(label)
        if written is None:
            raise UnitError(
                f"{where}: unit label {label!r} is ambiguous ("
                + ("its units cancel" if not target else
                   ", ".join(f"{a} per {b}" for a, b in tied[:6]))
                + "): write it as numerator/denominator, each a known unit "
                f"({', '.join(UNITS)})")
        return written
    return pairs[0]


def _written_ratio(label: str) -> tuple[str, str] | None:
    """``label`` split at its last top-level ``/`` into two vocabulary units (each side
    without its enclosing parentheses), or None when it is not written so."""
    text = unit_text(label).strip()
    depth, cut = 0, -1
    for i, c in enumerate(text):
        depth += (c == "(") - (c == ")")
        if c == "/" and depth == 0:
            cut = i
    if cut < 0:
        return None
    sides = []
    for side in (text[:cut].strip(), text[cut + 1:].strip()):
        if side.startswith("(") and side.endswith(")"):
            side = side[1:-1].strip()
        try:
            sides.append(normalize_unit(side))
        except UnitError:
            return None
    return sides[0], sides[1]
