"""The units vocabulary of channel maps: the units understood, their physical quantities and the
aliases accepted for them (``"m/s2"`` is ``"m/s^2"``).

A channel of a recording (:class:`ident.recording.ChannelInfo`), a DAQ CSV column header and a
UFF record name their units in this vocabulary; anything else is a :class:`UnitError`.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from ident.foundation.errors import InputError

__all__ = ["QUANTITIES", "UNITS", "UnitError", "normalize_unit", "unit_quantity"]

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
    raise UnitError(
        f"{where}: unknown unit {unit!r}; known units: {', '.join(UNITS)}"
    )


def unit_quantity(unit: str) -> str:
    """The physical quantity measured in ``unit`` (after :func:`normalize_unit`)."""
    return UNITS[normalize_unit(unit)]
