"""A uniform aluminium cantilever, the paper's beam without its patches (they add nodes), as
a beam description: the mesh tests' subject (closed-form frequencies, sparse baseline)."""

from __future__ import annotations

from collections.abc import Sequence

E, RHO, B, H, LENGTH = 68.9e9, 2700.0, 0.0165, 0.0044, 0.2286  # Pa, kg/m^3, m, m, m
EI, RHOA = E * B * H**3 / 12, RHO * B * H  # N m^2, kg/m


def cantilever_toml(max_element_length: float, *, mirrored: bool = False, scale: float = 1.0,
                    points: Sequence[tuple[str, float]] = ()) -> str:
    """The description (TOML): clamped at x = 0 (``mirrored``: at x = L), E and rho both times
    ``scale`` (the same frequencies), the measurement points ``(name, position [m])``."""
    left, right = ("free", "clamped") if mirrored else ("clamped", "free")
    measured = "".join(f'[[measurement_points]]\nname = "{name}"\nposition = {x!r}\n'
                       for name, x in points)
    return f"""
version = 1
[materials.al]
modulus = {E * scale!r}
density = {RHO * scale!r}
[[segments]]
length = {LENGTH!r}
width = {B!r}
thickness = {H!r}
material = "al"
[boundary.left]
type = "{left}"
[boundary.right]
type = "{right}"
{measured}[mesh]
max_element_length = {max_element_length!r}
"""
