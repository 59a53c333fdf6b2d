"""The structural model shared by identification and design.

A :class:`StructuralModel` is a second-order model in (reduced) generalized coordinates ``q``,

.. math::

    M \\ddot q + C \\dot q + K q = -K_D u, \\qquad y = K_s \\dot q, \\qquad z = T q,

with the paper's sign conventions: rate sensors ``y = K_s q'`` (Eq. 42) and actuator moments
``K_D u`` entering with the minus sign of Eq. (51), so that ``u = -G y`` gives the closed loop
``M q'' + (C - K_D G K_s) q' + K q = 0`` of Eqs. (44, 47). ``T`` (``recovery``) recovers the
physical DOFs (translations at measurement points, the tip) from ``q``; the same matrix recovers
velocities from ``q'``.

The model file is one NumPy ``.npz`` archive (float64 arrays stored bit for bit) with a JSON header
``meta`` holding the format name and version, labels, units and provenance.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ident.foundation.atomic import atomic_write_bytes
from ident.foundation.errors import InputError
from ident.foundation.statespace import StateSpace, from_second_order
from ident.foundation.validation import as_float_array, check_choice, check_labels, check_symmetric

__all__ = [
    "MODEL_FORMAT",
    "MODEL_FORMAT_VERSION",
    "ModelFileError",
    "StructuralModel",
    "freeze_mapping",
    "thaw_mapping",
]

MODEL_FORMAT = "piezo-structural-model"
MODEL_FORMAT_VERSION = 1

_ARRAYS = ("M", "C", "K", "K_s", "K_D", "recovery")


class ModelFileError(InputError):
    """A model file cannot be read: not a model file, wrong version, or inconsistent content."""


def freeze_mapping(value: Any) -> Any:
    """A read-only copy of nested mappings and lists (MappingProxyType, tuples)."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: freeze_mapping(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(freeze_mapping(v) for v in value)
    return value


def thaw_mapping(value: Any) -> Any:
    """Plain dicts and lists (JSON-serializable) from :func:`freeze_mapping`'s output."""
    if isinstance(value, Mapping):
        return {k: thaw_mapping(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw_mapping(v) for v in value]
    return value


@dataclass(frozen=True, eq=False)
class StructuralModel:
    """A second-order structural model with rate sensors and moment actuators.

    Parameters
    ----------
    M, C, K : (n, n) array_like
        Mass, damping and stiffness matrices in the generalized coordinates ``q`` (symmetric;
        SI units consistent with ``q``: for rotations, kg m^2, N m s/rad and N m/rad).
    K_s : (r, n) array_like
        Sensor location matrix, ``y = K_s q'`` (Eqs. 42-43), V per unit of ``q'``.
    K_D : (n, m) array_like
        Actuator location matrix (Eqs. 44, 46): generalized force ``-K_D u`` for actuator voltages
        ``u``, N m per V.
    recovery : (p, n) array_like, optional
        Recovery matrix ``T``: physical DOFs ``z = T q`` (and ``z' = T q'``). Defaults to identity.
    dof_labels : sequence of str, length n, optional
    recovery_labels : sequence of str, length p, optional
    sensor_labels : sequence of str, length r, optional
    actuator_labels : sequence of str, length m, optional
    units : mapping, optional
        Units of the quantities, e.g. ``{"q": "rad", "y": "V", "u": "V", "z": "m"}``.
    provenance : mapping, optional
        JSON-serializable record of how the model was made (producer, version, inputs' SHA-256).

    Notes
    -----
    Instances are immutable: arrays are copied on construction and made read-only.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    K_s: np.ndarray
    K_D: np.ndarray
    # The constructor takes None for these (identity recovery, default labels); the stored
    # attributes are always filled in by __post_init__, so they are typed as stored.
    recovery: np.ndarray = None  # type: ignore[assignment]
    dof_labels: tuple[str, ...] = None  # type: ignore[assignment]
    recovery_labels: tuple[str, ...] = None  # type: ignore[assignment]
    sensor_labels: tuple[str, ...] = None  # type: ignore[assignment]
    actuator_labels: tuple[str, ...] = None  # type: ignore[assignment]
    units: Mapping[str, str] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        M = as_float_array(self.M, "M", ndim=2)
        n = M.shape[0]
        M = check_symmetric(as_float_array(M, "M", shape=(n, n)), "M")
        C = check_symmetric(as_float_array(self.C, "C", shape=(n, n)), "C")
        K = check_symmetric(as_float_array(self.K, "K", shape=(n, n)), "K")
        K_s = as_float_array(self.K_s, "K_s", shape=(None, n))
        K_D = as_float_array(self.K_D, "K_D", shape=(n, None))
        T = np.eye(n) if self.recovery is None else as_float_array(
            self.recovery, "recovery", shape=(None, n)
        )
        values = {"M": M, "C": C, "K": K, "K_s": K_s, "K_D": K_D, "recovery": T}
        for key, arr in values.items():
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        object.__setattr__(self, "dof_labels", check_labels(self.dof_labels, "dof_labels", n, "q"))
        object.__setattr__(
            self,
            "recovery_labels",
            check_labels(self.recovery_labels, "recovery_labels", T.shape[0], "z"),
        )
        sensors = check_labels(self.sensor_labels, "sensor_labels", K_s.shape[0], "s")
        object.__setattr__(self, "sensor_labels", sensors)
        object.__setattr__(
            self,
            "actuator_labels",
            check_labels(self.actuator_labels, "actuator_labels", K_D.shape[1], "a"),
        )
        units = {str(k): str(v) for k, v in dict(self.units).items()}
        object.__setattr__(self, "units", MappingProxyType(units))
        try:
            json.dumps(thaw_mapping(self.provenance))
        except TypeError as exc:
            raise InputError(f"provenance must be JSON-serializable: {exc}") from exc
        object.__setattr__(self, "provenance", freeze_mapping(dict(self.provenance)))

    # ------------------------------------------------------------------ sizes
    @property
    def n_dof(self) -> int:
        """Number of generalized coordinates ``n``."""
        return self.M.shape[0]

    @property
    def n_sensors(self) -> int:
        """Number of sensors ``r``."""
        return self.K_s.shape[0]

    @property
    def n_actuators(self) -> int:
        """Number of actuators ``m``."""
        return self.K_D.shape[1]

    def state_space(self) -> StateSpace:
        """First-order form with state ``x = (q, q')`` (Eqs. 47-52).

        Returns
        -------
        StateSpace
            Continuous, ``D = 0``: ``A (2n, 2n) = [[0, I], [-M^-1 K, -M^-1 C]]`` (Eq. 50),
            ``B (2n, m) = [[0], [-M^-1 K_D]]`` (Eq. 51; data/paper/ERRATA.md: "K_D r" is K_D),
            ``C (r, 2n) = [0, K_s]`` (Eq. 52). States are named by ``dof_labels`` (rates with a
            prime), inputs by ``actuator_labels``, outputs by ``sensor_labels``; units from
            ``units["q"]``, ``units["u"]`` and ``units["y"]``
            (:func:`ident.foundation.statespace.from_second_order`).
        """
        return from_second_order(
            self.M, self.C, self.K, self.K_D, self.K_s, dof_labels=self.dof_labels,
            input_labels=self.actuator_labels, output_labels=self.sensor_labels,
            dof_unit=self.units.get("q", ""), input_unit=self.units.get("u", ""),
            output_unit=self.units.get("y", ""),
        )

    def recovery_outputs(self, *, quantity: str = "velocity") -> np.ndarray:
        """Output matrix ``(p, 2n)`` giving the recovered physical DOFs from the state ``(q, q')``.

        Parameters
        ----------
        quantity : {"displacement", "velocity"}, keyword-only
            ``[T, 0]`` for displacements ``z = T q``, ``[0, T]`` for velocities ``z' = T q'``.
        """
        check_choice(quantity, "quantity", ("displacement", "velocity"))
        Z = np.zeros_like(self.recovery)
        if quantity == "displacement":
            return np.hstack([self.recovery, Z])
        return np.hstack([Z, self.recovery])

    def provenance_dict(self) -> dict:
        """The provenance as plain (mutable, JSON-serializable) dicts and lists."""
        return thaw_mapping(self.provenance)

    def replace(self, **changes: Any) -> StructuralModel:
        """A copy with the given fields replaced (validated again)."""
        fields = {
            "M": self.M, "C": self.C, "K": self.K, "K_s": self.K_s, "K_D": self.K_D,
            "recovery": self.recovery, "dof_labels": self.dof_labels,
            "recovery_labels": self.recovery_labels, "sensor_labels": self.sensor_labels,
            "actuator_labels": self.actuator_labels, "units": dict(self.units),
            "provenance": thaw_mapping(self.provenance),
        }
        unknown = set(changes) - set(fields)
        if unknown:
            raise TypeError(f"unknown StructuralModel fields: {sorted(unknown)}")
        fields.update(changes)
        return StructuralModel(**fields)

    def equals(self, other: StructuralModel) -> bool:
        """Bit-exact equality of arrays, labels, units and provenance."""
        if not isinstance(other, StructuralModel):
            return False
        return (
            all(
                getattr(self, k).shape == getattr(other, k).shape
                and getattr(self, k).tobytes() == getattr(other, k).tobytes()
                for k in _ARRAYS
            )
            and self._meta() == other._meta()
        )

    # ------------------------------------------------------------------ file
    def _meta(self) -> dict:
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_FORMAT_VERSION,
            "dof_labels": list(self.dof_labels),
            "recovery_labels": list(self.recovery_labels),
            "sensor_labels": list(self.sensor_labels),
            "actuator_labels": list(self.actuator_labels),
            "units": dict(self.units),
            "provenance": thaw_mapping(self.provenance),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model to ``path`` (``.npz``), atomically; float64 arrays bit for bit.

        Returns
        -------
        pathlib.Path
            The path written.
        """
        atomic_write_bytes(path, self.to_bytes())
        return Path(path)

    def to_bytes(self) -> bytes:
        """The model file's content (what :meth:`save` writes)."""
        buf = io.BytesIO()
        meta = np.array(json.dumps(self._meta(), sort_keys=True))
        np.savez(buf, meta=meta, **{k: getattr(self, k) for k in _ARRAYS})
        return buf.getvalue()

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> StructuralModel:
        """Read a model file written by :meth:`save`.

        Raises
        ------
        ModelFileError
            The file is missing, not a model file, of an unknown version, or inconsistent.
        """
        p = Path(path)
        if not p.is_file():
            raise ModelFileError(f"model file {p} does not exist")
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: np.array(z[k]) for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            # numpy's own text may advise allow_pickle for an .npz of objects: wrong (a model
            # file holds plain arrays) and unsafe (unpickling runs code), so it is not shown
            reason = ("not an .npz archive of plain arrays" if "pickle" in str(exc)
                      else str(exc))
            raise ModelFileError(
                f"{p} is not a model file ({reason}; a model file is what 'piezo beam -o' or "
                "'piezo identify -o' writes)"
            ) from exc
        try:
            meta = json.loads(str(arrays.pop("meta")))
        except (KeyError, json.JSONDecodeError) as exc:
            raise ModelFileError(f"{p} has no readable 'meta' header") from exc
        if meta.get("format") != MODEL_FORMAT:
            raise ModelFileError(f"{p} is not a {MODEL_FORMAT} file")
        if meta.get("version") != MODEL_FORMAT_VERSION:
            raise ModelFileError(
                f"{p} has model format version {meta.get('version')}, "
                f"this program reads version {MODEL_FORMAT_VERSION}"
            )
        missing = [k for k in _ARRAYS if k not in arrays]
        if missing:
            raise ModelFileError(f"{p} lacks arrays {missing}")
        try:
            return cls(
                **{k: arrays[k] for k in _ARRAYS},
                dof_labels=meta["dof_labels"],
                recovery_labels=meta["recovery_labels"],
                sensor_labels=meta["sensor_labels"],
                actuator_labels=meta["actuator_labels"],
                units=meta.get("units", {}),
                provenance=meta.get("provenance", {}),
            )
        except (KeyError, ValueError) as exc:
            raise ModelFileError(f"{p}: inconsistent model file: {exc}") from exc
