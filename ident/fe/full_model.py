"""The full (unreduced) FE model of a beam at a chosen mesh, with modal damping.

A design model keeps a few modes (Guyan condensation onto the rotations, Eq. 40); the beam it
stands for has many more. :func:`full_beam_model` builds that beam from the same description:
every node's translation and rotation (``build_model(..., reduction="none")``) on a mesh of
exactly ``n_elements`` elements (:func:`mesh_for_elements`), with modal damping
(:func:`with_modal_damping`): given ratios for the first modes and one ratio for the rest. It is
the plant on which :func:`design.compensators.spillover.spillover` closes a reduced design's
gain.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from ident.fe.beam import build_fe, build_model, interval_elements, model_memory
from ident.fe.description import BeamDescription, parse_description
from ident.fe.model import StructuralModel
from ident.foundation.errors import InputError
from ident.foundation.limits import check_size

__all__ = ["full_beam_model", "mesh_for_elements", "with_modal_damping"]


def mesh_for_elements(description: BeamDescription, n_elements: int) -> float:
    """A ``mesh.max_element_length`` that gives exactly ``n_elements`` elements.

    The mesh has nodes at the ends, segment joints and patch edges, and splits each interval
    between them into equal elements no longer than the maximum length (docs/beam-description.md);
    the element count is a step function of that length, and a length inside a step is returned.

    Parameters
    ----------
    description : BeamDescription
    n_elements : int

    Returns
    -------
    float
        Maximum element length, m.

    Raises
    ------
    ValueError
        ``n_elements`` is fewer than the intervals between required nodes, or no length gives
        exactly that many (the message names the nearest counts).
    ResourceLimitError
        The dense model of ``n_elements`` elements would exceed the memory limit
        (:mod:`ident.foundation.limits`).
    """
    if isinstance(n_elements, bool) or not isinstance(n_elements, int) or n_elements < 1:
        raise InputError(f"n_elements must be a positive integer, got {n_elements!r}")
    # the full model built on the mesh is dense (reduction "none"): check before the search
    check_size("n_elements", model_memory(n_elements), detail=f"{n_elements} elements")
    raw = description.to_dict()
    raw.pop("mesh", None)
    base = build_fe(parse_description(raw, source=description.source))
    intervals = np.diff(base.x)
    if n_elements < intervals.size:
        raise InputError(
            f"n_elements must be at least {intervals.size} (the intervals between the ends, "
            f"segment joints and patch edges), got {n_elements}"
        )

    def count(h: float) -> int:
        return sum(interval_elements(intervals.tolist(), h))

    breaks = np.unique(np.concatenate([intervals / k for k in range(1, n_elements + 1)]))[::-1]
    found = []
    for hi, lo in itertools.pairwise(breaks):
        h = 0.5 * (hi + lo)
        c = count(h)
        found.append(c)
        if c == n_elements:
            return float(h)
        if c > n_elements:
            break
    below = max((c for c in found if c < n_elements), default=None)
    above = min((c for c in found if c > n_elements), default=None)
    raise InputError(
        f"no element length gives exactly {n_elements} elements on this beam "
        f"(nearest: {below} and {above})"
    )


def with_modal_damping(
    description: BeamDescription, ratios: Sequence[float], *, n_elements: int | None = None,
    residual_zeta: float | None = None,
) -> BeamDescription:
    """A copy of the description with modal damping (and optionally a mesh of ``n_elements``).

    Parameters
    ----------
    description : BeamDescription
    ratios : sequence of float
        Damping ratios of the first modes (e.g. the identified ones).
    n_elements : int, optional, keyword-only
        Mesh the beam with exactly this many elements (:func:`mesh_for_elements`).
    residual_zeta : float, optional, keyword-only
        Damping ratio of every further mode of the unreduced model (default: undamped).

    Returns
    -------
    BeamDescription
    """
    raw = description.to_dict()
    zeta = [float(z) for z in ratios]
    if n_elements is not None:
        raw["mesh"] = {"max_element_length": mesh_for_elements(description, n_elements)}
    if residual_zeta is not None:
        if not (math.isfinite(residual_zeta) and 0 <= residual_zeta < 1):
            raise InputError(f"residual_zeta must be in [0, 1), got {residual_zeta!r}")
        n_dof = build_fe(parse_description(raw, source=description.source)).n_dof
        zeta = zeta + [float(residual_zeta)] * max(0, n_dof - len(zeta))
    raw["damping"] = {"model": "modal", "ratios": zeta}
    return parse_description(raw, source=description.source, sha256=description.sha256)


def full_beam_model(
    description: BeamDescription,
    *,
    n_elements: int = 40,
    damping_ratios: Sequence[float] = (),
    residual_zeta: float = 0.0,
) -> StructuralModel:
    """The unreduced FE model of a beam description on a mesh of ``n_elements`` elements.

    Parameters
    ----------
    description : BeamDescription
    n_elements : int, keyword-only
        Exactly this many Hermite elements.
    damping_ratios : sequence of float, keyword-only
        Modal damping ratios of the first modes.
    residual_zeta : float, keyword-only
        Damping ratio of every further mode.

    Returns
    -------
    StructuralModel
        ``build_model(..., reduction="none")``: translations and rotations of every free node.
    """
    desc = with_modal_damping(description, damping_ratios, n_elements=n_elements,
                              residual_zeta=residual_zeta)
    return build_model(desc, reduction="none")
