"""The beam description: a TOML file a lab engineer writes for their specimen.

The format is documented, with a complete example, in ``docs/beam-description.md``. In short
(SI units throughout: m, kg, Pa, ohm, F/m):

- ``[materials.NAME]``: ``modulus`` and ``density`` for the beam; piezoceramics also need ``d31``,
  ``permittivity`` (epsilon_33^T) and ``g31`` (IEEE notation, as in the paper's Table 1);
- ``[[segments]]``: beam segments from the left end (x = 0) to the right: ``length``, ``width``,
  ``thickness`` and either ``material`` or inline ``modulus`` and ``density``;
- ``[boundary.left]``, ``[boundary.right]``: ``type`` = clamped, pinned, free or spring, with
  ``translational_stiffness`` / ``rotational_stiffness`` where the type allows them;
- ``[[patches]]``: piezoceramic patches (``role`` sensor, actuator or pair, ``position`` of the
  left edge, ``length``, ``width``, ``thickness``, ``material``, ``surface`` top or bottom,
  ``polarity`` +1 or -1, ``feedback_resistance`` R_f for sensors);
- ``[[point_masses]]``, ``[[measurement_points]]``, ``[mesh]``, ``[model]``, ``[damping]``.

:func:`load_description` reads a file, :func:`parse_description` a mapping (what ``tomllib``
returns); both validate everything once and return a frozen :class:`BeamDescription`. Every problem
raises :class:`DescriptionError` naming the file and the TOML key path, e.g.
``beam.toml: patches[1].length: must be positive, got -0.01`` (array indices count from 0).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ident.fe.model import freeze_mapping, thaw_mapping
from ident.foundation.config import Reader, load_toml
from ident.foundation.errors import InputError

__all__ = [
    "BOUNDARY_TYPES",
    "DAMPING_MODELS",
    "DESCRIPTION_VERSION",
    "PATCH_ROLES",
    "SURFACES",
    "BeamDescription",
    "Boundary",
    "Damping",
    "DescriptionError",
    "Material",
    "MeasurementPoint",
    "MeshOptions",
    "ModelOptions",
    "Patch",
    "PiezoMaterial",
    "PointMass",
    "Segment",
    "load_description",
    "parse_description",
]

DESCRIPTION_VERSION = 1
BOUNDARY_TYPES = ("clamped", "pinned", "free", "spring")
PATCH_ROLES = ("sensor", "actuator", "pair")
SURFACES = ("top", "bottom")
DAMPING_MODELS = ("none", "rayleigh", "modal")

# Two positions closer than this fraction of the beam length are the same point (a patch edge that
# meets a segment joint or another patch's edge up to the rounding of decimal input).
POSITION_RTOL = 1e-9

_PIEZO_KEYS = ("modulus", "d31", "permittivity", "g31", "density")


class DescriptionError(InputError):
    """A beam description is invalid; the message names the file and the TOML key path."""


# ---------------------------------------------------------------------------------------------
# The description's parts (frozen dataclasses)
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """An elastic material of a beam segment.

    Attributes
    ----------
    name : str
        The ``[materials.NAME]`` key, or ``""`` for inline constants.
    modulus : float
        Young's modulus E, Pa.
    density : float
        Mass density rho, kg/m^3.
    """

    name: str
    modulus: float
    density: float


@dataclass(frozen=True)
class PiezoMaterial:
    """Piezoceramic constants in IEEE notation (the paper's Table 1).

    Attributes
    ----------
    name : str
        The ``[materials.NAME]`` key.
    modulus : float
        Y_11^E = 1/s_11^E, Pa.
    d31 : float
        Piezoelectric strain constant, m/V.
    permittivity : float
        epsilon_33^T, F/m.
    g31 : float
        Piezoelectric voltage constant, V m/N.
    density : float
        kg/m^3.
    """

    name: str
    modulus: float
    d31: float
    permittivity: float
    g31: float
    density: float


@dataclass(frozen=True)
class Segment:
    """A uniform beam segment; segments follow each other from x = 0.

    Attributes
    ----------
    start, length : float
        Left end x and length, m.
    width, thickness : float
        Cross-section b and t (= 2h in the paper), m.
    material : Material
    """

    start: float
    length: float
    width: float
    thickness: float
    material: Material

    @property
    def end(self) -> float:
        """Right end x, m."""
        return self.start + self.length


@dataclass(frozen=True)
class Boundary:
    """Support at one end of the beam.

    Attributes
    ----------
    type : {"clamped", "pinned", "free", "spring"}
    translational_stiffness : float
        Spring on the translation w, N/m (``spring`` only).
    rotational_stiffness : float
        Spring on the rotation theta, N m/rad (``spring`` and ``pinned``).
    """

    type: str
    translational_stiffness: float = 0.0
    rotational_stiffness: float = 0.0


@dataclass(frozen=True)
class Patch:
    """A piezoceramic patch bonded to one surface (or, for a pair, one on each surface).

    Attributes
    ----------
    name : str
        Label of its sensor and/or actuator channel.
    role : {"sensor", "actuator", "pair"}
        ``pair``: a collocated sensor on ``surface`` and actuator on the opposite surface, as in
        the paper's active beam element (sensor at z = +h, actuator at z = -h).
    start, length : float
        Left edge x and length along the beam, m.
    width, thickness : float
        b^s or b^a, and delta, m.
    material : PiezoMaterial
    surface : {"top", "bottom"}
        Surface of the sensor (or the actuator, for ``role = "actuator"``).
    polarity : int
        +1 or -1: wiring of the electrodes; -1 flips the sign of the channel.
    feedback_resistance : float or None
        R_f of the sensor's current amplifier, ohm (sensors and pairs).
    """

    name: str
    role: str
    start: float
    length: float
    width: float
    thickness: float
    material: PiezoMaterial
    surface: str
    polarity: int
    feedback_resistance: float | None

    @property
    def end(self) -> float:
        """Right edge x, m."""
        return self.start + self.length

    @property
    def has_sensor(self) -> bool:
        """True for sensors and pairs."""
        return self.role in ("sensor", "pair")

    @property
    def has_actuator(self) -> bool:
        """True for actuators and pairs."""
        return self.role in ("actuator", "pair")

    @property
    def surfaces(self) -> tuple[str, ...]:
        """The surfaces the patch occupies (both for a pair)."""
        return SURFACES if self.role == "pair" else (self.surface,)

    @property
    def actuator_surface(self) -> str:
        """Surface of the actuator: the opposite one for a pair."""
        if self.role == "pair":
            return "bottom" if self.surface == "top" else "top"
        return self.surface


@dataclass(frozen=True)
class PointMass:
    """A concentrated mass (tip mass, accelerometer).

    Attributes
    ----------
    name : str
    position : float
        x, m.
    mass : float
        kg.
    rotary_inertia : float
        kg m^2 about the bending axis.
    """

    name: str
    position: float
    mass: float
    rotary_inertia: float = 0.0


@dataclass(frozen=True)
class MeasurementPoint:
    """Where an accelerometer or a vibrometer reads translation.

    Attributes
    ----------
    name : str
        Label of the recovered translation.
    position : float
        x, m.
    """

    name: str
    position: float


@dataclass(frozen=True)
class MeshOptions:
    """Mesh control. Nodes are always at the ends, segment joints and patch edges.

    Attributes
    ----------
    max_element_length : float or None
        Each interval between those nodes is split into equal elements no longer than this, m.
    """

    max_element_length: float | None = None


@dataclass(frozen=True)
class ModelOptions:
    """Modelling options (the paper neglects the patches' mass and stiffness).

    Attributes
    ----------
    include_patch_mass : bool
        Add rho_p b_p delta to the mass per length under each patch.
    include_patch_stiffness : bool
        Composite bending stiffness about the shifted neutral axis under each patch.
    """

    include_patch_mass: bool = False
    include_patch_stiffness: bool = False


@dataclass(frozen=True)
class Damping:
    """Viscous damping of the a-priori model (the paper's FE model has none).

    Attributes
    ----------
    model : {"none", "rayleigh", "modal"}
    alpha : float
        Rayleigh mass coefficient, 1/s: C = alpha M + beta K.
    beta : float
        Rayleigh stiffness coefficient, s.
    ratios : tuple of float
        Modal damping ratios zeta of the model's first modes (further modes undamped).
    """

    model: str = "none"
    alpha: float = 0.0
    beta: float = 0.0
    ratios: tuple[float, ...] = ()


@dataclass(frozen=True, eq=False)
class BeamDescription:
    """A validated beam description.

    Attributes
    ----------
    name : str
    segments : tuple of Segment
    left, right : Boundary
        Supports at x = 0 and x = length.
    patches : tuple of Patch
        In file order; sensors and actuators are numbered in this order.
    point_masses : tuple of PointMass
    measurement_points : tuple of MeasurementPoint
    mesh : MeshOptions
    options : ModelOptions
    damping : Damping
    source : str or None
        File name it was read from (``None`` for a mapping).
    sha256 : str or None
        SHA-256 of the file's bytes.
    raw : mapping
        The parsed TOML as given (read-only); :meth:`to_dict` returns an editable copy.
    """

    name: str
    segments: tuple[Segment, ...]
    left: Boundary
    right: Boundary
    patches: tuple[Patch, ...]
    point_masses: tuple[PointMass, ...]
    measurement_points: tuple[MeasurementPoint, ...]
    mesh: MeshOptions
    options: ModelOptions
    damping: Damping
    source: str | None
    sha256: str | None
    raw: Mapping[str, Any]

    @property
    def length(self) -> float:
        """Total beam length, m."""
        return self.segments[-1].end

    @property
    def sensors(self) -> tuple[Patch, ...]:
        """Patches with a sensor, in order (sensor j is row j of K_s)."""
        return tuple(p for p in self.patches if p.has_sensor)

    @property
    def actuators(self) -> tuple[Patch, ...]:
        """Patches with an actuator, in order (actuator j is column j of K_D)."""
        return tuple(p for p in self.patches if p.has_actuator)

    def error(self, key: str, message: str) -> DescriptionError:
        """A :class:`DescriptionError` for ``key`` of this description (for later checks)."""
        return DescriptionError(f"{self.source or 'description'}: {key}: {message}")

    def to_dict(self) -> dict[str, Any]:
        """An editable deep copy of the TOML mapping; change it and :func:`parse_description` it."""
        return thaw_mapping(self.raw)


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------
def load_description(path: str | os.PathLike[str]) -> BeamDescription:
    """Read and validate a beam description file (TOML).

    Parameters
    ----------
    path : path-like
        The ``.toml`` file.

    Returns
    -------
    BeamDescription
        With ``source`` the file name and ``sha256`` the SHA-256 of the bytes that were parsed.

    Raises
    ------
    DescriptionError
        The file is missing, is not TOML, or its content is invalid (the message names the key).
    """
    p = Path(path)
    mapping, data = load_toml(p, what="beam description", error=DescriptionError)
    return parse_description(mapping, source=p.name, sha256=hashlib.sha256(data).hexdigest())


def parse_description(
    mapping: Mapping[str, Any], *, source: str | None = None, sha256: str | None = None
) -> BeamDescription:
    """Validate a beam description given as a mapping (the result of ``tomllib.load``).

    Parameters
    ----------
    mapping : mapping
        The TOML tables; it is not modified.
    source : str, optional, keyword-only
        Name used in error messages and provenance.
    sha256 : str, optional, keyword-only
        SHA-256 of the source file.

    Returns
    -------
    BeamDescription

    Raises
    ------
    DescriptionError
        Unknown keys, missing or non-positive values, overlapping patches, a patch off the beam,
        missing material constants, ...; the message names the TOML key path.
    """
    r = Reader(source or "description", error=DescriptionError)
    top = r.table(mapping, "", required=True)
    r.keys(top, "", {
        "version", "name", "materials", "segments", "boundary", "patches", "point_masses",
        "measurement_points", "mesh", "model", "damping",
    })
    r.version(top, DESCRIPTION_VERSION, required=False)
    name = r.string(top, "", "name", default="")
    materials = r.table(top.get("materials", {}), "materials", required=True)
    for mat_name in materials:
        mat = r.table(materials[mat_name], f"materials.{mat_name}", required=True)
        r.keys(mat, f"materials.{mat_name}", {*_PIEZO_KEYS, "description"})
        if "description" in mat:
            r.string(mat, f"materials.{mat_name}", "description")
    segments = _segments(r, top, materials)
    length = segments[-1].end
    boundary = r.table(top.get("boundary"), "boundary", required=True)
    r.keys(boundary, "boundary", {"left", "right"})
    left = _boundary(r, boundary, "left")
    right = _boundary(r, boundary, "right")
    patches = _patches(r, top, materials, segments)
    point_masses = _point_masses(r, top, length)
    measurement_points = _measurement_points(r, top, length)
    mesh = _mesh(r, top)
    options = _options(r, top)
    damping = _damping(r, top)
    return BeamDescription(
        name=name,
        segments=segments,
        left=left,
        right=right,
        patches=patches,
        point_masses=point_masses,
        measurement_points=measurement_points,
        mesh=mesh,
        options=options,
        damping=damping,
        source=source,
        sha256=sha256,
        raw=freeze_mapping(mapping),
    )


# ---------------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------------
def _segments(r: Reader, top: Mapping, materials: Mapping) -> tuple[Segment, ...]:
    items = r.array(top.get("segments"), "segments", required=True)
    if not items:
        raise r.error("segments", "needs at least one [[segments]] table")
    out: list[Segment] = []
    x = 0.0
    for i, item in enumerate(items):
        key = f"segments[{i}]"
        seg = r.table(item, key, required=True)
        r.keys(seg, key, {"length", "width", "thickness", "material", "modulus", "density"})
        inline = [k for k in ("modulus", "density") if k in seg]
        if "material" in seg and inline:
            raise r.error(
                f"{key}.{inline[0]}", "give either material or inline modulus and density, "
                "not both"
            )
        if "material" in seg:
            mat_name = r.string(seg, key, "material")
            mat = _material(r, materials, mat_name, ("modulus", "density"), f"{key}.material")
            material = Material(mat_name, mat["modulus"], mat["density"])
        else:
            material = Material(
                "", r.positive(seg, key, "modulus"), r.positive(seg, key, "density")
            )
        seg_len = r.positive(seg, key, "length")
        out.append(Segment(
            start=x, length=seg_len, width=r.positive(seg, key, "width"),
            thickness=r.positive(seg, key, "thickness"), material=material,
        ))
        x += seg_len
    for i, segment in enumerate(out):
        if segment.length <= POSITION_RTOL * x:
            raise r.error(f"segments[{i}].length", f"{segment.length:g} m is too short for a "
                          f"beam of {x:g} m")
    return tuple(out)


def _material(
    r: Reader, materials: Mapping, name: str, needed: Sequence[str], used_by: str
) -> dict[str, float]:
    if name not in materials:
        known = ", ".join(sorted(materials)) or "none"
        raise r.error(used_by, f"unknown material {name!r} (defined: {known})")
    mat = materials[name]
    for k in needed:
        if k not in mat:
            raise r.error(f"materials.{name}.{k}", f"missing (needed by {used_by})")
    # d31 and g31 carry the sign of the material's polarization (negative for many PZTs)
    signed = ("d31", "g31")
    out = {k: r.positive(mat, f"materials.{name}", k) for k in needed if k not in signed}
    for k in signed:
        if k in needed:
            out[k] = r.number(mat, f"materials.{name}", k, nonzero=True)
    return out


def _boundary(r: Reader, boundary: Mapping, side: str) -> Boundary:
    key = f"boundary.{side}"
    tbl = r.table(boundary.get(side), key, required=True)
    r.keys(tbl, key, {"type", "translational_stiffness", "rotational_stiffness"})
    kind = r.choice(tbl, key, "type", BOUNDARY_TYPES)
    allowed = {
        "clamped": (), "free": (), "pinned": ("rotational_stiffness",),
        "spring": ("translational_stiffness", "rotational_stiffness"),
    }[kind]
    for k in ("translational_stiffness", "rotational_stiffness"):
        if k in tbl and k not in allowed:
            raise r.error(f"{key}.{k}", f"not allowed for type = {kind!r}")
    kt = r.number(tbl, key, "translational_stiffness", default=0.0, minimum=0.0)
    kr = r.number(tbl, key, "rotational_stiffness", default=0.0, minimum=0.0)
    if kind == "spring" and kt == 0.0 and kr == 0.0:
        raise r.error(
            key, "type = 'spring' needs a positive translational_stiffness or "
            "rotational_stiffness (use type = 'free' for none)"
        )
    return Boundary(kind, kt, kr)


def _patches(
    r: Reader, top: Mapping, materials: Mapping, segments: tuple[Segment, ...]
) -> tuple[Patch, ...]:
    items = r.array(top.get("patches", []), "patches", required=True)
    length = segments[-1].end
    tol = POSITION_RTOL * length
    out: list[Patch] = []
    for i, item in enumerate(items):
        key = f"patches[{i}]"
        tbl = r.table(item, key, required=True)
        r.keys(tbl, key, {
            "name", "role", "position", "length", "width", "thickness", "material", "surface",
            "polarity", "feedback_resistance",
        })
        role = r.choice(tbl, key, "role", PATCH_ROLES)
        start = r.number(tbl, key, "position", minimum=0.0)
        p_len = r.positive(tbl, key, "length")
        if p_len <= tol:
            raise r.error(f"{key}.length", f"{p_len:g} m is too short for a beam of {length:g} m")
        if start + p_len > length + tol:
            raise r.error(
                key, f"patch off the beam: it spans x = {start:g} .. {start + p_len:g} m, "
                f"the beam ends at {length:g} m"
            )
        mat_name = r.string(tbl, key, "material")
        mat = _material(r, materials, mat_name, _PIEZO_KEYS, f"{key}.material")
        polarity = tbl.get("polarity", 1)
        if isinstance(polarity, bool) or polarity not in (1, -1):
            raise r.error(f"{key}.polarity", f"must be 1 or -1, got {polarity!r}")
        if role == "actuator":
            if "feedback_resistance" in tbl:
                raise r.error(
                    f"{key}.feedback_resistance", "only sensors and pairs have a feedback "
                    "resistance"
                )
            r_f = None
        else:
            r_f = r.positive(tbl, key, "feedback_resistance")
        patch = Patch(
            name=r.string(tbl, key, "name", default=f"P{i + 1}"),
            role=role,
            start=start,
            length=p_len,
            width=r.positive(tbl, key, "width"),
            thickness=r.positive(tbl, key, "thickness"),
            material=PiezoMaterial(mat_name, **mat),
            surface=r.choice(tbl, key, "surface", SURFACES, default="top"),
            polarity=int(polarity),
            feedback_resistance=r_f,
        )
        _check_patch_on_segments(r, key, patch, segments, tol)
        out.append(patch)
    _check_unique(r, "patches", [p.name for p in out])
    _check_overlaps(r, out, tol)
    return tuple(out)


def _check_patch_on_segments(
    r: Reader, key: str, patch: Patch, segments: tuple[Segment, ...], tol: float
) -> None:
    under = [s for s in segments if s.start < patch.end - tol and s.end > patch.start + tol]
    if len({s.thickness for s in under}) > 1:
        raise r.error(key, "spans segments of different thickness (split it into two patches)")
    narrowest = min(s.width for s in under)
    if patch.width > narrowest * (1 + POSITION_RTOL):
        raise r.error(
            f"{key}.width", f"{patch.width:g} m exceeds the beam width {narrowest:g} m under it"
        )


def _check_overlaps(r: Reader, patches: list[Patch], tol: float) -> None:
    for j, pj in enumerate(patches):
        for i in range(j):
            pi = patches[i]
            shared = set(pi.surfaces) & set(pj.surfaces)
            if shared and pj.start < pi.end - tol and pi.start < pj.end - tol:
                raise r.error(
                    f"patches[{j}]", f"overlaps patches[{i}] ({pi.name!r}) on the "
                    f"{sorted(shared)[0]} surface: x = {pj.start:g} .. {pj.end:g} m against "
                    f"{pi.start:g} .. {pi.end:g} m"
                )


def _point_masses(r: Reader, top: Mapping, length: float) -> tuple[PointMass, ...]:
    items = r.array(top.get("point_masses", []), "point_masses", required=True)
    out = []
    for i, item in enumerate(items):
        key = f"point_masses[{i}]"
        tbl = r.table(item, key, required=True)
        r.keys(tbl, key, {"name", "position", "mass", "rotary_inertia"})
        out.append(PointMass(
            name=r.string(tbl, key, "name", default=f"mass{i + 1}"),
            position=_position(r, tbl, key, length),
            mass=r.positive(tbl, key, "mass"),
            rotary_inertia=r.number(tbl, key, "rotary_inertia", default=0.0, minimum=0.0),
        ))
    _check_unique(r, "point_masses", [p.name for p in out])
    return tuple(out)


def _measurement_points(r: Reader, top: Mapping, length: float) -> tuple[MeasurementPoint, ...]:
    items = r.array(top.get("measurement_points", []), "measurement_points", required=True)
    out = []
    for i, item in enumerate(items):
        key = f"measurement_points[{i}]"
        tbl = r.table(item, key, required=True)
        r.keys(tbl, key, {"name", "position"})
        name = r.string(tbl, key, "name")
        if name == "tip" or _is_nodal_label(name):
            raise r.error(
                f"{key}.name", f"{name!r} is reserved for the recovered nodal DOFs and the tip"
            )
        out.append(MeasurementPoint(name, _position(r, tbl, key, length)))
    _check_unique(r, "measurement_points", [p.name for p in out])
    return tuple(out)


def _position(r: Reader, tbl: Mapping, path: str, length: float) -> float:
    """``position`` of a point on the beam, x in [0, length] m."""
    x = r.number(tbl, path, "position")
    if x < 0 or x > length * (1 + POSITION_RTOL):
        raise r.error(
            r.join(path, "position"), f"off the beam: x = {x:g} m, the beam spans "
            f"0 .. {length:g} m"
        )
    return min(x, length)


def _is_nodal_label(name: str) -> bool:
    for prefix in ("w_", "theta_"):
        if name.startswith(prefix) and name[len(prefix):].isdigit():
            return True
    return False


def _mesh(r: Reader, top: Mapping) -> MeshOptions:
    tbl = r.table(top.get("mesh", {}), "mesh", required=True)
    r.keys(tbl, "mesh", {"max_element_length"})
    if "max_element_length" not in tbl:
        return MeshOptions()
    return MeshOptions(r.positive(tbl, "mesh", "max_element_length"))


def _options(r: Reader, top: Mapping) -> ModelOptions:
    tbl = r.table(top.get("model", {}), "model", required=True)
    r.keys(tbl, "model", {"include_patch_mass", "include_patch_stiffness"})
    return ModelOptions(
        include_patch_mass=r.boolean(tbl, "model", "include_patch_mass", default=False),
        include_patch_stiffness=r.boolean(tbl, "model", "include_patch_stiffness", default=False),
    )


def _damping(r: Reader, top: Mapping) -> Damping:
    tbl = r.table(top.get("damping", {}), "damping", required=True)
    r.keys(tbl, "damping", {"model", "alpha", "beta", "ratios"})
    model = r.choice(tbl, "damping", "model", DAMPING_MODELS, default="none")
    allowed = {"none": (), "rayleigh": ("alpha", "beta"), "modal": ("ratios",)}[model]
    for k in ("alpha", "beta", "ratios"):
        if k in tbl and k not in allowed:
            raise r.error(f"damping.{k}", f"not used by model = {model!r}")
    if model == "modal":
        values = r.array(tbl.get("ratios"), "damping.ratios", required=True)
        ratios = tuple(
            r.check_number(v, f"damping.ratios[{i}]", minimum=0.0)
            for i, v in enumerate(values)
        )
        if not ratios:
            raise r.error("damping.ratios", "needs at least one damping ratio")
        return Damping(model, ratios=ratios)
    return Damping(
        model,
        alpha=r.number(tbl, "damping", "alpha", default=0.0, minimum=0.0),
        beta=r.number(tbl, "damping", "beta", default=0.0, minimum=0.0),
    )


def _check_unique(r: Reader, key: str, names: list[str]) -> None:
    seen: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in seen:
            raise r.error(f"{key}[{i}].name", f"{n!r} is already used by {key}[{seen[n]}]")
        seen[n] = i
