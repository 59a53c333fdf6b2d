"""The a-priori finite element model of an active beam (the paper's Eqs. 16-28, 40-46).

Hermite cubic Euler-Bernoulli elements with DOFs ``(w_{i-1}, theta_{i-1}, w_i, theta_i)``
(Eq. 18), ``theta = w'`` (Eq. 21), and the consistent mass matrix. The paper's print of the
element stiffness (Eq. 19) is garbled (data/paper/ERRATA.md); the standard matrices used here are

.. math::

    K^e = \\frac{EI}{L^3}\\begin{bmatrix} 12 & 6L & -12 & 6L \\\\ 6L & 4L^2 & -6L & 2L^2 \\\\
    -12 & -6L & 12 & -6L \\\\ 6L & 2L^2 & -6L & 4L^2 \\end{bmatrix}, \\qquad
    M^e = \\frac{\\rho A L}{420}\\begin{bmatrix} 156 & 22L & 54 & -13L \\\\
    22L & 4L^2 & 13L & -3L^2 \\\\ 54 & 13L & 156 & -22L \\\\ -13L & -3L^2 & -22L & 4L^2
    \\end{bmatrix}.

:func:`build_fe` meshes a :class:`~ident.fe.description.BeamDescription` (nodes at the ends, the
segment joints and every patch edge, optionally refined) and returns a :class:`BeamFE` holding the
per-element matrices and the DOF map, so that an element-level identification can scale element
matrices (:meth:`BeamFE.assemble`). :func:`build_model` turns a description into the shared
:class:`~ident.fe.model.StructuralModel` (full, Guyan- or SEREP-reduced).

Global DOF numbering: node i has ``w_i`` at ``2 i`` and ``theta_i`` at ``2 i + 1``; node 0 is at
x = 0 (the left end). Constrained DOFs (clamped: w and theta; pinned: w) are removed; the
remaining "free" DOFs keep this order.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np
import scipy.sparse

from ident.fe.description import POSITION_RTOL, BeamDescription, Patch
from ident.fe.model import StructuralModel
from ident.fe.piezo import (
    actuator_constant,
    actuator_location_matrix,
    sensor_constant,
    sensor_location_matrix,
)
from ident.fe.reduction import (
    NormalModes,
    ReductionError,
    guyan,
    guyan_expansion,
    guyan_modes,
    normal_modes,
    serep,
)
from ident.fe.refinement import rayleigh_ritz
from ident.foundation.errors import InputError
from ident.foundation.limits import check_size
from ident.foundation.provenance import provenance_record
from ident.foundation.validation import as_float_array, check_choice

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "PATCH_COLUMNS",
    "REDUCTIONS",
    "REFINED_ROUNDOFF_ELEMENTS",
    "RETAINED",
    "ROUNDOFF_ELEMENTS",
    "BeamFE",
    "MeshRoundoffWarning",
    "PatchPlacement",
    "beam_element_mass",
    "beam_element_stiffness",
    "build_fe",
    "build_model",
    "equivalent_elements",
    "frequency_table",
    "hermite_shape",
    "interval_elements",
    "model_memory",
    "model_modes",
    "patch_rows",
    "patch_table",
    "retained_dofs",
]

REDUCTIONS = ("guyan", "serep", "none")
Reduction = Literal["guyan", "serep", "none"]

#: The coordinates a Guyan or SEREP reduction keeps: the rotations of every node, or those of the
#: description's key nodes only (ends, segment joints, patch edges: the nodes of the default mesh),
#: so that a refined mesh keeps as few coordinates as the default one.
RETAINED = ("rotations", "key rotations")
Retained = Literal["rotations", "key rotations"]

# Above this many free DOFs the model is assembled sparse and its modes are computed with the
# sparse shift-invert solver. Speed: for 10 modes the two are even at a few hundred DOFs, the
# sparse one is 100 times faster at 2,000. Accuracy (benchmarks/bench_beam.py): the dense eigh's
# round-off on the first frequency of a cantilever is 8e-7 at 100 elements and 6e-6 at 200,
# shift-invert's 2e-7 or less up to 500: past about 100 DOFs the sparse solver is also the
# more accurate one.
SPARSE_MODES_ABOVE = 100


# Round-off: the stiffness of a fourth-order operator has a condition number ~ N^4, and the
# rounding of the assembled stiffness alone moves the first eigenvalue by about ROUNDOFF_REL N^4
# (relative; measured 1e-5 to 5e-5 at 1,000 elements, 4e-2 at 5,000, 4e-2 to 8e-2 at 10,000),
# whatever the eigensolver, while the discretization error of the Hermite element falls as h^4.
# Measured on the paper's cantilever (benchmarks/bench_beam.py, docs/beam-description.md):
# round-off overtakes the discretization error of the first frequency at 70-100 elements and of
# the fourth and fifth at about 500; beyond ROUNDOFF_ELEMENTS a finer mesh makes every one of the
# first five eigenvalues of the assembled matrices less accurate (build_model's model).
ROUNDOFF_ELEMENTS = 600
ROUNDOFF_REL = 2e-17
# The frequencies refined from element strain energies (model_modes, ident.fe.refinement): the
# Ritz values are second order in the eigenvectors' error, so their round-off grows as N^8,
# about REFINED_ROUNDOFF_REL (N / 10^4)^8 on the first frequency (1e-12 or less up to 3,000,
# 2e-11 at 4,000, 6e-10 at 5,000, 1e-7 at 10,000); it overtakes the discretization error of the
# first frequency at 500-1,000 elements (both below 1e-13 there) and of the fifth at 3,000-4,000:
# beyond REFINED_ROUNDOFF_ELEMENTS a finer mesh makes every one of the first five refined
# frequencies less accurate.
REFINED_ROUNDOFF_ELEMENTS = 4000
REFINED_ROUNDOFF_REL = 1e-7


class MeshRoundoffWarning(UserWarning):
    """The mesh is so fine that round-off, not discretization, limits the frequencies."""


def equivalent_elements(x: np.ndarray) -> float:
    """Uniform-mesh equivalent of a mesh for round-off: ``(sum_e (L / h_e)^3)^(1/4)``.

    An element of length h contributes stiffness ~ EI/h^3, and the round-off it causes in the
    first eigenvalue grows like ``(L/h)^3``: for N equal elements the sum is ``N^4``.

    Parameters
    ----------
    x : (n_nodes,) array_like
        Node coordinates, m.
    """
    x = np.asarray(x, float)
    h = np.diff(x)
    return float(np.sum(((x[-1] - x[0]) / h) ** 3) ** 0.25)


# ---------------------------------------------------------------------------------------------
# Element matrices
# ---------------------------------------------------------------------------------------------
def beam_element_stiffness(EI: np.ndarray | float, L: np.ndarray | float) -> np.ndarray:
    """Euler-Bernoulli element stiffness matrices (the corrected Eq. 19).

    Parameters
    ----------
    EI : float or (n_el,) array_like
        Flexural rigidity, N m^2.
    L : float or (n_el,) array_like
        Element length, m.

    Returns
    -------
    (n_el, 4, 4) ndarray (or (4, 4) for scalars)
        On ``(w_a, theta_a, w_b, theta_b)``, N/m, N/rad, N m/rad.
    """
    EI_, L_ = np.broadcast_arrays(np.asarray(EI, float), np.asarray(L, float))
    o, L1 = np.ones_like(L_), L_
    k = np.stack([
        np.stack([12 * o, 6 * L1, -12 * o, 6 * L1], -1),
        np.stack([6 * L1, 4 * L1**2, -6 * L1, 2 * L1**2], -1),
        np.stack([-12 * o, -6 * L1, 12 * o, -6 * L1], -1),
        np.stack([6 * L1, 2 * L1**2, -6 * L1, 4 * L1**2], -1),
    ], -2)
    return (EI_ / L_**3)[..., None, None] * k


def beam_element_mass(rhoA: np.ndarray | float, L: np.ndarray | float) -> np.ndarray:
    """Consistent mass matrices of the Hermite cubic element.

    Parameters
    ----------
    rhoA : float or (n_el,) array_like
        Mass per length, kg/m.
    L : float or (n_el,) array_like
        Element length, m.

    Returns
    -------
    (n_el, 4, 4) ndarray (or (4, 4) for scalars)
        ``rho A L / 420 [...]`` on ``(w_a, theta_a, w_b, theta_b)``.
    """
    rhoA_, L_ = np.broadcast_arrays(np.asarray(rhoA, float), np.asarray(L, float))
    o, L1 = np.ones_like(L_), L_
    m = np.stack([
        np.stack([156 * o, 22 * L1, 54 * o, -13 * L1], -1),
        np.stack([22 * L1, 4 * L1**2, 13 * L1, -3 * L1**2], -1),
        np.stack([54 * o, 13 * L1, 156 * o, -22 * L1], -1),
        np.stack([-13 * L1, -3 * L1**2, -22 * L1, 4 * L1**2], -1),
    ], -2)
    return (rhoA_ * L_ / 420.0)[..., None, None] * m


def hermite_shape(xi: float, L: float) -> tuple[np.ndarray, np.ndarray]:
    """Hermite cubic shape functions and their x-derivatives at ``xi = (x - x_a)/L``.

    Returns
    -------
    N, dN : (4,) ndarray
        ``w(x) = N @ (w_a, theta_a, w_b, theta_b)`` and ``w'(x) = dN @ (...)``.
    """
    N = np.array([
        1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
        L * (xi**3 - xi**2),
    ])
    dN = np.array([
        (-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2, (6 * xi - 6 * xi**2) / L,
        3 * xi**2 - 2 * xi,
    ])
    return N, dN


# ---------------------------------------------------------------------------------------------
# The FE model
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PatchPlacement:
    """Where a patch sits in the mesh, and its constants.

    Attributes
    ----------
    patch : Patch
    node_a, node_b : int
        Nodes at its left and right edge.
    elements : (k,) ndarray of int
        Elements it covers.
    sensor_lever_arm, actuator_lever_arm : (k,) ndarray
        Distance h from the neutral axis to the bonded surface on each element, m (half the beam
        thickness unless the patch stiffness shifts the neutral axis).
    k_s : (k,) ndarray or None
        Sensor constant (Eq. 7) on each element, V s/rad (the same on all for a uniform section).
    k_d : (k,) ndarray or None
        Actuator constant (Eq. 14) on each element, N m/V.
    sensor_sign, actuator_sign : int
        ``s p``: +1 top / -1 bottom surface times the wiring polarity.
    """

    patch: Patch
    node_a: int
    node_b: int
    elements: np.ndarray
    sensor_lever_arm: np.ndarray
    actuator_lever_arm: np.ndarray
    k_s: np.ndarray | None
    k_d: np.ndarray | None
    sensor_sign: int
    actuator_sign: int

    def __post_init__(self) -> None:
        _read_only(self)


def _read_only(obj: object) -> None:
    """Make the ndarray fields of a frozen result read-only (they are shared, never copied)."""
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)


@dataclass(frozen=True, eq=False)
class BeamFE:
    """Finite element model of a beam description in physical (free) DOFs.

    Attributes
    ----------
    description : BeamDescription
    x : (n_nodes,) ndarray
        Node coordinates, m.
    element_nodes : (n_el, 2) ndarray of int
    element_length, EI, rhoA : (n_el,) ndarray
        m, N m^2, kg/m (including the patches when the description asks for it).
    element_stiffness, element_mass : (n_el, 4, 4) ndarray
        Element matrices on ``(w_a, theta_a, w_b, theta_b)``.
    element_dofs : (n_el, 4) ndarray of int
        Global DOF indices (``2 node`` for w, ``2 node + 1`` for theta) of each element.
    free_dofs : (n,) ndarray of int
        Global indices of the unconstrained DOFs; the model's DOF j is ``free_dofs[j]``.
    element_free_dofs : (n_el, 4) ndarray of int
        Position of each element DOF among the free DOFs, -1 where constrained.
    dof_labels : tuple of str
        ``"w_i"`` / ``"theta_i"`` of the free DOFs.
    K_support : (n, n) scipy.sparse.csr_array
        Spring supports, not part of any element.
    M_point : (n, n) scipy.sparse.csr_array
        Point masses (consistent with the element shape functions), not part of any element.
    K_s : (r, n) ndarray
        Sensor location matrix on the free DOFs (Eq. 43).
    K_D : (n, m) ndarray
        Actuator location matrix on the free DOFs (Eq. 46).
    output_rows : (p, n) ndarray
        Translations at the measurement points, then at the right end (``"tip"``).
    output_labels : tuple of str
    placements : tuple of PatchPlacement
    sensor_labels, actuator_labels : tuple of str
    """

    description: BeamDescription
    x: np.ndarray
    element_nodes: np.ndarray
    element_length: np.ndarray
    EI: np.ndarray
    rhoA: np.ndarray
    element_stiffness: np.ndarray
    element_mass: np.ndarray
    element_dofs: np.ndarray
    free_dofs: np.ndarray
    element_free_dofs: np.ndarray
    dof_labels: tuple[str, ...]
    K_support: scipy.sparse.csr_array
    M_point: scipy.sparse.csr_array
    K_s: np.ndarray
    K_D: np.ndarray
    output_rows: np.ndarray
    output_labels: tuple[str, ...]
    placements: tuple[PatchPlacement, ...]
    sensor_labels: tuple[str, ...]
    actuator_labels: tuple[str, ...]

    def __post_init__(self) -> None:
        _read_only(self)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return self.x.size

    @property
    def n_elements(self) -> int:
        """Number of elements."""
        return self.element_length.size

    @property
    def n_dof(self) -> int:
        """Number of free DOFs."""
        return self.free_dofs.size

    @property
    def rotation_dofs(self) -> np.ndarray:
        """Positions of the free rotations among the free DOFs."""
        return np.flatnonzero(self.free_dofs % 2 == 1)

    @property
    def translation_dofs(self) -> np.ndarray:
        """Positions of the free translations among the free DOFs."""
        return np.flatnonzero(self.free_dofs % 2 == 0)

    @overload
    def assemble(
        self,
        *,
        sparse: Literal[False] = False,
        stiffness_scale: np.ndarray | None = None,
        mass_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]: ...

    @overload
    def assemble(
        self,
        *,
        sparse: Literal[True],
        stiffness_scale: np.ndarray | None = None,
        mass_scale: np.ndarray | None = None,
    ) -> tuple[scipy.sparse.csr_array, scipy.sparse.csr_array]: ...

    @overload
    def assemble(
        self,
        *,
        sparse: bool,
        stiffness_scale: np.ndarray | None = None,
        mass_scale: np.ndarray | None = None,
    ) -> (
        tuple[np.ndarray, np.ndarray] | tuple[scipy.sparse.csr_array, scipy.sparse.csr_array]
    ): ...

    def assemble(
        self,
        *,
        sparse: bool = False,
        stiffness_scale: np.ndarray | None = None,
        mass_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray] | tuple[scipy.sparse.csr_array, scipy.sparse.csr_array]:
        """Assemble the global mass and stiffness matrices on the free DOFs.

        Parameters
        ----------
        sparse : bool, keyword-only
            Return ``scipy.sparse.csr_array`` (banded, for large meshes) instead of dense arrays.
        stiffness_scale, mass_scale : (n_el,) array_like, optional, keyword-only
            Factors on each element's matrix (element-level updating); the supports and point
            masses are not scaled.

        Returns
        -------
        M, K : (n, n) ndarray or csr_array
            ``sum_e a_e M^e + M_point`` and ``sum_e b_e K^e + K_support``.
        """
        n_el = self.n_elements
        a = np.ones(n_el) if mass_scale is None else as_float_array(
            mass_scale, "mass_scale", shape=(n_el,)
        )
        b = np.ones(n_el) if stiffness_scale is None else as_float_array(
            stiffness_scale, "stiffness_scale", shape=(n_el,)
        )
        d = self.element_free_dofs
        rows = np.broadcast_to(d[:, :, None], (n_el, 4, 4))
        cols = np.broadcast_to(d[:, None, :], (n_el, 4, 4))
        keep = (rows >= 0) & (cols >= 0)
        r, c = rows[keep], cols[keep]
        m_data = (a[:, None, None] * self.element_mass)[keep]
        k_data = (b[:, None, None] * self.element_stiffness)[keep]
        n = self.n_dof
        if sparse:
            M = scipy.sparse.coo_array((m_data, (r, c)), shape=(n, n)).tocsr() + self.M_point
            K = scipy.sparse.coo_array((k_data, (r, c)), shape=(n, n)).tocsr() + self.K_support
            return M.tocsr(), K.tocsr()
        M = self.M_point.toarray()
        K = self.K_support.toarray()
        np.add.at(M, (r, c), m_data)
        np.add.at(K, (r, c), k_data)
        return M, K

    def global_element_matrices(
        self, kind: Literal["mass", "stiffness"]
    ) -> list[scipy.sparse.csr_array]:
        """Each element's matrix placed on the free DOFs (for element-level updating).

        Parameters
        ----------
        kind : {"mass", "stiffness"}

        Returns
        -------
        list of (n, n) scipy.sparse.csr_array
            ``M_e`` or ``K_e`` of every element, with the constrained rows and columns dropped:
            ``sum_e a_e M_e + M_point`` is ``assemble(mass_scale=a)[0]``. In reduced coordinates
            use ``T.T @ K_e @ T`` with the reduction's T.
        """
        check_choice(kind, "kind", ("mass", "stiffness"))
        mats = self.element_mass if kind == "mass" else self.element_stiffness
        n = self.n_dof
        out = []
        for d, m in zip(self.element_free_dofs, mats, strict=True):
            keep = d >= 0
            r = np.repeat(d[keep], keep.sum())
            c = np.tile(d[keep], keep.sum())
            out.append(scipy.sparse.csr_array(
                (m[np.ix_(keep, keep)].ravel(), (r, c)), shape=(n, n)
            ))
        return out

    def shift(self) -> float:
        """A negative shift for the sparse eigensolver, of the order of the first eigenvalue.

        ``-min(EI) / (max(rhoA) L^4)`` (rad/s)^2: below every eigenvalue (so ``K - sigma M`` is
        nonsingular even with rigid-body modes) and close enough for fast convergence.
        """
        return -float(self.EI.min() / (self.rhoA.max() * self.description.length**4))

    def normal_modes(
        self, n_modes: int, *, solver: Literal["auto", "dense", "sparse"] = "auto"
    ) -> NormalModes:
        """The lowest ``n_modes`` undamped modes of the full (unreduced) model.

        Parameters
        ----------
        n_modes : int
        solver : {"auto", "dense", "sparse"}, keyword-only
            ``auto``: sparse shift-invert (``eigsh``) above ``SPARSE_MODES_ABOVE`` DOFs.
        """
        check_choice(solver, "solver", ("auto", "dense", "sparse"))
        sparse = solver == "sparse" or (solver == "auto" and self.n_dof > SPARSE_MODES_ABOVE)
        M, K = self.assemble(sparse=sparse)
        return normal_modes(M, K, n_modes=n_modes, sigma=self.shift())


def build_fe(description: BeamDescription) -> BeamFE:
    """Mesh a beam description and build its element matrices, DOF map and piezo matrices.

    Parameters
    ----------
    description : BeamDescription

    Returns
    -------
    BeamFE

    Raises
    ------
    ResourceLimitError
        The mesh (``mesh.max_element_length``) has more elements than the memory limit allows
        (:mod:`ident.foundation.limits`).
    """
    d = description
    _check_mesh(d, dense=False)
    x = _mesh_nodes(d)
    n_nodes = x.size
    n_el = n_nodes - 1
    element_nodes = np.stack([np.arange(n_el), np.arange(1, n_el + 1)], axis=1)
    L = np.diff(x)
    mid = 0.5 * (x[:-1] + x[1:])
    seg_idx = np.searchsorted([s.end for s in d.segments], mid)
    seg_idx = np.minimum(seg_idx, len(d.segments) - 1)
    segs = [d.segments[i] for i in seg_idx]

    covering = {"top": np.full(n_el, -1), "bottom": np.full(n_el, -1)}
    nodes_of = []
    for j, p in enumerate(d.patches):
        a, b = _node_at(x, p.start, d.length), _node_at(x, p.end, d.length)
        nodes_of.append((a, b))
        for surface in p.surfaces:
            covering[surface][a:b] = j
    EI, rhoA, z_n = _sections(d, segs, covering)
    thickness = np.array([s.thickness for s in segs])
    lever = {"top": 0.5 * thickness - z_n, "bottom": 0.5 * thickness + z_n}

    element_dofs = np.concatenate([2 * element_nodes[:, :1] + [0, 1],
                                   2 * element_nodes[:, 1:] + [0, 1]], axis=1)
    constrained = set(_constrained(d.left.type, 0)) | set(_constrained(d.right.type, n_nodes - 1))
    free = np.array([k for k in range(2 * n_nodes) if k not in constrained], dtype=np.intp)
    free_index = np.full(2 * n_nodes, -1, dtype=np.intp)
    free_index[free] = np.arange(free.size)
    labels = tuple(f"{'w' if k % 2 == 0 else 'theta'}_{k // 2}" for k in free)

    placements = []
    sensor_spans: list[list[tuple[int, int, float]]] = []
    actuator_spans: list[list[tuple[int, int, float]]] = []
    for j, (p, (a, b)) in enumerate(zip(d.patches, nodes_of, strict=True)):
        els = np.arange(a, b)
        h_s, h_a = lever[p.surface][els], lever[p.actuator_surface][els]
        s_sign = (1 if p.surface == "top" else -1) * p.polarity
        a_sign = (1 if p.actuator_surface == "top" else -1) * p.polarity
        k_s = k_d = None
        if p.has_sensor:
            r_f = p.feedback_resistance
            if r_f is None:  # the description reader requires it; a Patch made in code may not
                raise d.error(f"patches[{j}].feedback_resistance",
                              f"the {p.role} {p.name!r} needs the feedback resistance R_f of "
                              "its sensor amplifier")
            k_s = np.array([sensor_constant(
                p.material, width=p.width, lever_arm=h, feedback_resistance=r_f
            ) for h in h_s])
            sensor_spans.append([
                (2 * int(e) + 1, 2 * int(e) + 3, s_sign * float(k))
                for e, k in zip(els, k_s, strict=True)
            ])
        if p.has_actuator:
            k_d = np.array([actuator_constant(p.material, width=p.width, lever_arm=h)
                            for h in h_a])
            actuator_spans.append([
                (2 * int(e) + 1, 2 * int(e) + 3, a_sign * float(k))
                for e, k in zip(els, k_d, strict=True)
            ])
        placements.append(PatchPlacement(
            patch=p, node_a=a, node_b=b, elements=els, sensor_lever_arm=h_s,
            actuator_lever_arm=h_a, k_s=k_s, k_d=k_d, sensor_sign=s_sign, actuator_sign=a_sign,
        ))
    n_all = 2 * n_nodes
    K_s = sensor_location_matrix(sensor_spans, n_all)[:, free]
    K_D = actuator_location_matrix(actuator_spans, n_all)[free, :]

    out_rows, out_labels = [], []
    for mp in d.measurement_points:
        out_rows.append(_interpolation_row(x, mp.position, n_all)[0])
        out_labels.append(mp.name)
    out_rows.append(_interpolation_row(x, d.length, n_all)[0])
    out_labels.append("tip")
    output_rows = np.array(out_rows)[:, free]

    M_point = scipy.sparse.csr_array((n_all, n_all))
    for pm in d.point_masses:
        N, dN = _interpolation_row(x, pm.position, n_all)
        M_point = M_point + scipy.sparse.csr_array(
            pm.mass * np.outer(N, N) + pm.rotary_inertia * np.outer(dN, dN)
        )
    K_support = scipy.sparse.lil_array((n_all, n_all))
    for boundary, node in ((d.left, 0), (d.right, n_nodes - 1)):
        K_support[2 * node, 2 * node] = boundary.translational_stiffness
        K_support[2 * node + 1, 2 * node + 1] = boundary.rotational_stiffness

    return BeamFE(
        description=d,
        x=x,
        element_nodes=element_nodes,
        element_length=L,
        EI=EI,
        rhoA=rhoA,
        element_stiffness=beam_element_stiffness(EI, L),
        element_mass=beam_element_mass(rhoA, L),
        element_dofs=element_dofs,
        free_dofs=free,
        element_free_dofs=free_index[element_dofs],
        dof_labels=labels,
        K_support=scipy.sparse.csr_array(K_support.tocsr()[free][:, free]),
        M_point=scipy.sparse.csr_array(M_point[free][:, free]),
        K_s=K_s,
        K_D=K_D,
        output_rows=output_rows,
        output_labels=tuple(out_labels),
        placements=tuple(placements),
        sensor_labels=tuple(_channel(p, "sensor") for p in d.sensors),
        actuator_labels=tuple(_channel(p, "actuator") for p in d.actuators),
    )


def _warn_roundoff(fe: BeamFE, *, refined: bool, stacklevel: int) -> None:
    """Warn (MeshRoundoffWarning) where round-off overtakes discretization error.

    ``refined``: in the modes refined from element energies (:func:`model_modes`); else in the
    assembled matrices and the eigenvalues computed from them (:func:`build_model`).
    """
    n_eq = equivalent_elements(fe.x)
    limit = REFINED_ROUNDOFF_ELEMENTS if refined else ROUNDOFF_ELEMENTS
    if n_eq <= limit:
        return
    d = fe.description
    if refined:
        what = "in the frequencies refined from element energies"
        size = min(REFINED_ROUNDOFF_REL * (n_eq / 1e4) ** 8, 0.05)
    else:
        what = "in the assembled matrices"
        size = min(ROUNDOFF_REL * n_eq**4, 0.05)
    warnings.warn(MeshRoundoffWarning(
        f"{d.source or 'description'}: mesh.max_element_length: the mesh is as fine as "
        f"{n_eq:.0f} equal elements, beyond the {limit} where round-off overtakes "
        f"discretization error {what} (round-off alone moves the first frequency by the order "
        f"of {size:.0e}, relative; docs/beam-description.md): a coarser mesh is more accurate"),
        stacklevel=stacklevel + 1)


def _channel(patch: Patch, role: str) -> str:
    """Channel label of a patch's sensor or actuator: the patch name, suffixed for a pair.

    A collocated pair is one patch name with two channels; they need distinct labels (a test
    records the actuator voltage and the sensor voltage side by side).
    """
    return f"{patch.name}_{role}" if patch.role == "pair" else patch.name


def _key_nodes(d: BeamDescription) -> list[float]:
    """The positions that must be nodes: ends, segment joints, patch edges (merged within tol)."""
    length = d.length
    tol = POSITION_RTOL * length
    key = sorted({0.0, length, *(s.end for s in d.segments),
                  *(p.start for p in d.patches), *(p.end for p in d.patches)})
    merged = [key[0]]
    for xk in key[1:]:
        if xk - merged[-1] > tol:
            merged.append(xk)
    merged[-1] = length
    return merged


def interval_elements(lengths: Sequence[float], h_max: float | None) -> list[int]:
    """Elements of each interval between key nodes when split to at most ``h_max`` [m] each.

    The mesh's rule (docs/beam-description.md): at least one element per interval; ``None``
    means no limit.
    """
    # the relative slack keeps an interval of exactly k * h_max at k elements
    return [1 if h_max is None else max(1, math.ceil(L / h_max * (1 - 1e-9))) for L in lengths]


def _interval_elements(d: BeamDescription, merged: list[float]) -> list[int]:
    """Elements of each interval between key nodes: split to at most max_element_length."""
    return interval_elements([xb - xa for xa, xb in itertools.pairwise(merged)],
                             d.mesh.max_element_length)


# Bytes per element of the sparse path (build_fe's element data, the sparse M and K, the SuperLU
# factors of K_oo and of the bordered system, ARPACK's Lanczos vectors): measured 4.3 KB per
# element from 1,000 to 50,000 elements (piezo beam's peak RSS, benchmarks/bench_beam.py), twice
# that in hand. The dense model built from it (M, K, C and the reduction's workspace) holds about
# 4 full n_dof x n_dof float64 arrays.
_SPARSE_BYTES_PER_ELEMENT = 8192
_DENSE_MATRICES = 4


def model_memory(n_elements: int, *, dense: bool = True) -> float:
    """Estimated bytes to build the model of a mesh of ``n_elements`` elements.

    Parameters
    ----------
    n_elements : int
        Elements of the mesh (``2 (n_elements + 1)`` DOFs before the supports).
    dense : bool, keyword-only
        Count the dense model matrices (:func:`build_model`), not only the sparse path
        (:func:`build_fe`, :meth:`BeamFE.assemble` with ``sparse=True``, :func:`model_modes`).

    Returns
    -------
    float
        Bytes: about 8 KiB per element for the sparse path (linear in the element count), plus,
        if dense, about four dense ``n_dof x n_dof`` float64 matrices.
    """
    n_dof = 2.0 * (n_elements + 1)
    dense_bytes = _DENSE_MATRICES * 8.0 * n_dof**2 if dense else 0.0
    return dense_bytes + _SPARSE_BYTES_PER_ELEMENT * n_elements


def _check_mesh(d: BeamDescription, *, dense: bool) -> None:
    """Refuse a mesh whose sparse model (dense: whose dense matrices) exceed the memory limit."""
    n_el = sum(_interval_elements(d, _key_nodes(d)))
    n_dof = 2 * (n_el + 1)
    estimate = model_memory(n_el, dense=dense)
    h_max = d.mesh.max_element_length
    size = "no limit" if h_max is None else f"{h_max:g} m"
    check_size(f"{d.source or 'description'}: mesh.max_element_length", estimate,
               detail=f"{size} gives {n_el:.3g} elements ({n_dof:.3g} DOFs), which")


def _mesh_nodes(d: BeamDescription) -> np.ndarray:
    """Nodes at the ends, segment joints and patch edges; intervals split to the maximum size."""
    merged = _key_nodes(d)
    counts = _interval_elements(d, merged)
    pieces = [np.linspace(xa, xb, n + 1)[:-1]
              for (xa, xb), n in zip(itertools.pairwise(merged), counts, strict=True)]
    return np.append(np.concatenate(pieces), d.length)


def _node_at(x: np.ndarray, pos: float, length: float) -> int:
    i = int(np.argmin(np.abs(x - pos)))
    if abs(x[i] - pos) > 2 * POSITION_RTOL * length:  # _mesh_nodes puts a node at every edge
        raise RuntimeError(f"internal error: no node at patch edge x = {pos} m")
    return i


def _sections(d: BeamDescription, segs: list, covering: dict) -> tuple:
    """Per element EI, rho A and the neutral-axis offset z_n (m, from the beam's mid-plane)."""
    E = np.array([s.material.modulus for s in segs])
    b = np.array([s.width for s in segs])
    t = np.array([s.thickness for s in segs])
    rho = np.array([s.material.density for s in segs])
    EA, EAz, EI0 = E * b * t, np.zeros_like(E), E * b * t**3 / 12
    rhoA = rho * b * t
    layers = []
    for surface, sign in (("top", 1.0), ("bottom", -1.0)):
        for e in np.flatnonzero(covering[surface] >= 0):
            p = d.patches[covering[surface][e]]
            layers.append((e, sign, p))
            if d.options.include_patch_mass:
                rhoA[e] += p.material.density * p.width * p.thickness
    z_n = np.zeros_like(E)
    EI = EI0.copy()
    if d.options.include_patch_stiffness and layers:
        EA_tot, EAz = EA.copy(), EAz.copy()
        for e, sign, p in layers:
            zc = sign * (0.5 * t[e] + 0.5 * p.thickness)
            EA_p = p.material.modulus * p.width * p.thickness
            EA_tot[e] += EA_p
            EAz[e] += EA_p * zc
        z_n = EAz / EA_tot
        # parallel-axis theorem about the composite neutral axis
        EI = EI0 + EA * z_n**2
        for e, sign, p in layers:
            zc = sign * (0.5 * t[e] + 0.5 * p.thickness)
            Y_p = p.material.modulus
            EI[e] += Y_p * p.width * p.thickness**3 / 12 + Y_p * p.width * p.thickness * (
                zc - z_n[e]
            ) ** 2
    return EI, rhoA, z_n


def _constrained(kind: str, node: int) -> tuple[int, ...]:
    return {"clamped": (2 * node, 2 * node + 1), "pinned": (2 * node,)}.get(kind, ())


def _interpolation_row(x: np.ndarray, pos: float, n_all: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows giving w(pos) and w'(pos) from all global DOFs (Hermite interpolation)."""
    e = int(np.clip(np.searchsorted(x, pos, side="right") - 1, 0, x.size - 2))
    L = x[e + 1] - x[e]
    N, dN = hermite_shape((pos - x[e]) / L, L)
    row, drow = np.zeros(n_all), np.zeros(n_all)
    row[2 * e:2 * e + 4] = N
    drow[2 * e:2 * e + 4] = dN
    return row, drow


# ---------------------------------------------------------------------------------------------
# The shared model
# ---------------------------------------------------------------------------------------------
def build_model(
    description: BeamDescription,
    *,
    reduction: Reduction = "guyan",
    n_modes: int | None = None,
    retained: Retained = "rotations",
) -> StructuralModel:
    """Build the :class:`~ident.fe.model.StructuralModel` of a beam description.

    Parameters
    ----------
    description : BeamDescription
    reduction : {"guyan", "serep", "none"}, keyword-only
        ``guyan``: condense all translations onto the rotations (the paper, Eq. 40); ``serep``:
        reduce onto the rotations with the lowest modes; ``none``: all free DOFs.
    n_modes : int, optional, keyword-only
        SEREP only: modes used (default and maximum: the number of rotations retained).
    retained : {"rotations", "key rotations"}, keyword-only
        Guyan and SEREP: keep the rotations of every node, or only those of the key nodes
        (ends, segment joints, patch edges; :data:`RETAINED`). SEREP onto the key rotations of
        a refined mesh gives a model with the default mesh's coordinates and the refined mesh's
        lowest modes exactly.

    Returns
    -------
    StructuralModel
        ``M q'' + C q' + K q = -K_D u``, ``y = K_s q'``, ``z = T q``. DOF labels ``theta_i``
        (and ``w_i`` without reduction); the recovery rows are every free physical DOF
        (``w_i``, ``theta_i``), then the measurement points, then ``tip`` (translation at the
        right end). Damping from the description's ``[damping]`` (none by default).
        Provenance: project version, the description file's SHA-256, reduction and mesh.

    Raises
    ------
    DescriptionError
        The structure has rigid-body modes that the reduction cannot represent (key
        ``boundary``): Guyan needs a nonsingular translational stiffness block, SEREP onto the
        rotations cannot see a rigid translation; or the modal damping lists more ratios than
        the model has modes (key ``damping.ratios``).
    ResourceLimitError
        The mesh (``mesh.max_element_length``) is so fine that the model's dense matrices
        would exceed the memory limit (:mod:`ident.foundation.limits`).
    """
    check_choice(reduction, "reduction", REDUCTIONS)
    if n_modes is not None and reduction != "serep":
        raise InputError("n_modes applies to reduction='serep' only")
    check_choice(retained, "retained", RETAINED)
    if retained != "rotations" and reduction == "none":
        raise InputError("retained applies to reduction='guyan' or 'serep' only")
    _check_mesh(description, dense=True)
    fe = build_fe(description)
    _warn_roundoff(fe, refined=False, stacklevel=2)
    T, (M_r, _, K_r, K_s, K_D, R), kept = _reduce(fe, reduction, n_modes, retained)
    C_r = _damping(description, M_r, K_r)
    recovery = np.vstack([T, R])
    model = StructuralModel(
        M=M_r, C=C_r, K=K_r, K_s=K_s, K_D=K_D, recovery=recovery,
        dof_labels=tuple(fe.dof_labels[i] for i in kept),
        recovery_labels=fe.dof_labels + fe.output_labels,
        sensor_labels=fe.sensor_labels,
        actuator_labels=fe.actuator_labels,
        units={
            "q": "rad" if reduction != "none" else "m (w_*), rad (theta_*)",
            "y": "V", "u": "V", "z": "m (w_*, measurement points, tip), rad (theta_*)",
            "x": "m", "t": "s",
        },
        provenance=_provenance(description, fe, reduction, n_modes, kept.size, retained),
    )
    return model


def retained_dofs(fe: BeamFE, *, reduction: Reduction,
                  retained: Retained = "rotations") -> np.ndarray:
    """Positions among the free DOFs of the model's coordinates ``q``: the rotations (Guyan,
    SEREP; with ``retained="key rotations"`` those of the key nodes only) or all free DOFs
    (``none``)."""
    check_choice(reduction, "reduction", REDUCTIONS)
    check_choice(retained, "retained", RETAINED)
    if reduction == "none":
        return np.arange(fe.n_dof)
    if retained == "rotations":
        return fe.rotation_dofs
    d = fe.description
    key = [2 * _node_at(fe.x, pos, d.length) + 1 for pos in _key_nodes(d)]
    return np.flatnonzero(np.isin(fe.free_dofs, key))


def _reduction_error(d: BeamDescription, reduction: str, exc: ReductionError) -> Exception:
    """The description's error for a reduction that the supports make impossible."""
    return d.error(
        "boundary", f"the structure has rigid-body modes (left {d.left.type}, "
        f"right {d.right.type}) that the {reduction} reduction onto the "
        f"rotations cannot represent: {exc}; add a support or a spring, or use "
        "reduction 'none'"
    )


def _reduce(fe: BeamFE, reduction: Reduction, n_modes: int | None,
            retained: Retained = "rotations") -> tuple:
    """``(T, (M, C, K, K_s, K_D, R), retained)`` of the reduced model, C = 0, all dense.

    Above ``SPARSE_MODES_ABOVE`` free DOFs the full matrices are assembled sparse and the
    reduction factorizes them sparse (:mod:`ident.fe.reduction`); the reduced model is dense.
    """
    retained_at = retained_dofs(fe, reduction=reduction, retained=retained)
    if reduction == "none":  # the model is the full one, dense
        M_d, K_d = fe.assemble()
        return np.eye(fe.n_dof), (M_d, np.zeros_like(M_d), K_d, fe.K_s, fe.K_D,
                                  fe.output_rows), retained_at
    sparse = fe.n_dof > SPARSE_MODES_ABOVE
    M, K = fe.assemble(sparse=sparse)
    C = scipy.sparse.csc_array(M.shape) if sparse else np.zeros_like(M)
    try:
        if reduction == "guyan":
            red = guyan(M, C, K, fe.K_s, fe.K_D, retained=retained_at,
                        recovery=fe.output_rows)
        else:
            red = serep(M, C, K, fe.K_s, fe.K_D, retained=retained_at, n_modes=n_modes,
                        recovery=fe.output_rows, sigma=fe.shift())
    except ReductionError as exc:
        raise _reduction_error(fe.description, reduction, exc) from exc
    return red.T, (red.M, red.C, red.K, red.K_s, red.K_D, red.recovery), retained_at


def model_modes(
    fe: BeamFE, *, reduction: Reduction = "guyan", n_modes: int,
    retained: Retained = "rotations", refine: bool = True,
) -> NormalModes:
    """The lowest undamped modes of the model :func:`build_model` makes, without making it.

    Parameters
    ----------
    fe : BeamFE
    reduction : {"guyan", "serep", "none"}, keyword-only
        As for :func:`build_model` (SEREP with its default modes, one per rotation).
    n_modes : int, keyword-only
        How many modes, at most the model's DOFs.
    retained : {"rotations", "key rotations"}, keyword-only
        As for :func:`build_model`.
    refine : bool, keyword-only
        Refine the modes by Rayleigh-Ritz with the stiffness as element strain energies
        (:func:`~ident.fe.refinement.rayleigh_ritz`, on the modes expanded to the physical DOFs):
        free of the round-off of the assembled stiffness (relative ``2e-17 N^4`` on the first
        frequency of N elements), at a cost linear in N. ``False``: the eigensolver's values.

    Returns
    -------
    NormalModes
        ``phi`` in the model's coordinates ``q``, mass-normalized. Up to ``SPARSE_MODES_ABOVE``
        free DOFs (or when the modes asked for are most of the model's) from the dense model;
        above, on sparse factorizations with memory linear in the element count:
        :func:`~ident.fe.reduction.guyan_modes` for Guyan, ``eigsh`` of the full model for
        ``none`` and SEREP (whose reduced model has the full model's first modes exactly, with
        shapes ``phi`` at the rotations).

    Warns
    -----
    MeshRoundoffWarning
        The mesh is finer than where round-off overtakes discretization error in the modes
        returned: :data:`REFINED_ROUNDOFF_ELEMENTS` equivalent elements refined,
        :data:`ROUNDOFF_ELEMENTS` unrefined.

    Raises
    ------
    DescriptionError
        The reduction cannot represent the structure's rigid-body modes (as for
        :func:`build_model`). Sparse SEREP checks the modes it computes: they must be
        independent at the rotations.
    """
    check_choice(reduction, "reduction", REDUCTIONS)
    retained_at = retained_dofs(fe, reduction=reduction, retained=retained)
    n_model = retained_at.size
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or not (
            1 <= n_modes <= n_model):
        raise InputError(f"n_modes must be in 1..{n_model} (the model's DOFs), got {n_modes!r}")
    _warn_roundoff(fe, refined=refine, stacklevel=2)
    if fe.n_dof <= SPARSE_MODES_ABOVE or 3 * n_modes >= n_model:
        T, (M_r, _, K_r, *_), _ = _reduce(fe, reduction, None, retained)
        modes = normal_modes(M_r, K_r, n_modes=n_modes)
        return rayleigh_ritz(fe, T @ modes.phi, modes.phi) if refine else modes
    M, K = fe.assemble(sparse=True)
    try:
        if reduction == "guyan":
            modes = guyan_modes(M, K, retained=retained_at, n_modes=n_modes, sigma=fe.shift())
            if not refine:
                return modes
            return rayleigh_ritz(fe, guyan_expansion(K, retained=retained_at, x=modes.phi),
                                 modes.phi)
        modes = normal_modes(M, K, n_modes=n_modes, sigma=fe.shift())
        if refine:
            modes = rayleigh_ritz(fe, modes.phi)
        if reduction == "none":
            return modes
        phi_r = modes.phi[retained_at]
        sv = np.linalg.svd(phi_r, compute_uv=False)
        if sv[-1] <= 1e-10 * sv[0]:  # serep()'s test, on the modes computed
            raise ReductionError(
                "the modes are not independent at the retained DOFs (Phi_r is rank deficient, "
                "e.g. a rigid translation seen by no retained rotation)"
            )
        # SEREP's reduced model has eigenvectors Phi_r, M_r-normalized (M_r = Phi_r^-T Phi_r^-1)
        return NormalModes(omega=modes.omega, phi=phi_r, lam=modes.lam)
    except ReductionError as exc:
        raise _reduction_error(fe.description, reduction, exc) from exc


def _damping(d: BeamDescription, M: np.ndarray, K: np.ndarray) -> np.ndarray:
    if d.damping.model == "rayleigh":
        return d.damping.alpha * M + d.damping.beta * K
    if d.damping.model == "modal":
        zeta = np.asarray(d.damping.ratios)
        if zeta.size > M.shape[0]:
            raise d.error(
                "damping.ratios", f"lists {zeta.size} damping ratios, the model has "
                f"{M.shape[0]} modes"
            )
        modes = normal_modes(M, K, n_modes=zeta.size)
        # C = M Phi diag(2 zeta omega) Phi^T M gives Phi^T C Phi = diag(2 zeta omega)
        MPhi = M @ modes.phi
        C = MPhi @ np.diag(2 * zeta * modes.omega) @ MPhi.T
        return 0.5 * (C + C.T)
    return np.zeros_like(M)


def _provenance(d: BeamDescription, fe: BeamFE, reduction: str, n_modes: int | None,
                n_kept: int, retained: str) -> dict:
    record = provenance_record()
    record["inputs"]["beam"] = {"path": d.source, "sha256": d.sha256}
    record["command"] = "build_model"
    serep_modes = (n_modes or n_kept) if reduction == "serep" else None
    record["reduction"] = {
        "method": reduction,
        "retained": retained if reduction != "none" else "all free DOFs",
        "n_modes": serep_modes,
    }
    record["mesh"] = {
        "n_elements": fe.n_elements, "n_nodes": fe.n_nodes, "x_nodes [m]": fe.x.tolist(),
    }
    record["options"] = {
        "include_patch_mass": d.options.include_patch_mass,
        "include_patch_stiffness": d.options.include_patch_stiffness,
        "damping": d.damping.model,
    }
    return record


# ---------------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------------
PATCH_COLUMNS = ("name", "role", "surface", "x_a [m]", "x_b [m]", "nodes", "k_s [V s/rad]",
                 "k_d [N m/V]")


def patch_rows(fe: BeamFE) -> list[dict[str, Any]]:
    """One dict per patch, keyed by :data:`PATCH_COLUMNS` (see :func:`patch_table`).

    Plain Python values (str, float), for callers that print without pandas.
    """
    rows = []
    for pl in fe.placements:
        p = pl.patch
        rows.append({
            "name": p.name, "role": p.role, "surface": p.surface,
            "x_a [m]": float(fe.x[pl.node_a]), "x_b [m]": float(fe.x[pl.node_b]),
            "nodes": f"{pl.node_a}-{pl.node_b}",
            "k_s [V s/rad]": float(np.mean(pl.k_s)) if pl.k_s is not None else math.nan,
            "k_d [N m/V]": float(np.mean(pl.k_d)) if pl.k_d is not None else math.nan,
        })
    return rows


def patch_table(fe: BeamFE) -> pd.DataFrame:
    """One row per patch: role, extent, nodes and constants.

    Columns: ``name``, ``role``, ``surface``, ``x_a [m]``, ``x_b [m]``, ``nodes``,
    ``k_s [V s/rad]``, ``k_d [N m/V]`` (the element average for a non-uniform section; NaN where
    the patch has no sensor or actuator).
    """
    import pandas as pd

    return pd.DataFrame(patch_rows(fe), columns=list(PATCH_COLUMNS))


def frequency_table(model: StructuralModel, *, n_modes: int | None = None) -> pd.DataFrame:
    """Undamped natural frequencies of a model: columns ``mode``, ``omega [rad/s]``, ``f [Hz]``."""
    import pandas as pd

    modes = normal_modes(model.M, model.K, n_modes=n_modes)
    return pd.DataFrame({
        "mode": np.arange(1, modes.omega.size + 1),
        "omega [rad/s]": modes.omega,
        "f [Hz]": modes.f,
    })

