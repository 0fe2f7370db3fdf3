"""Convex fingertip surfaces, expressed in the fingertip sensor frame S."""

from __future__ import annotations

import dataclasses

import numpy as np


def _as_point(value, name: str) -> np.ndarray:
    p = np.asarray(value, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be a finite 3-vector, got {value!r}")
    return p


@dataclasses.dataclass(frozen=True)
class Sphere:
    """A spherical fingertip of ``radius`` (m) centred at ``center`` (in S)."""

    radius: float
    center: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(
                f"Sphere radius must be positive, got {self.radius!r}")
        object.__setattr__(self, "center",
                           tuple(map(float, _as_point(self.center, "Sphere center"))))


@dataclasses.dataclass(frozen=True)
class Ellipsoid:
    """An ellipsoidal fingertip with ``semi_axes`` (a, b, c) along the axes
    of S, centred at ``center`` (in S)."""

    semi_axes: tuple
    center: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        axes = _as_point(self.semi_axes, "Ellipsoid semi_axes")
        if np.any(axes <= 0):
            raise ValueError(
                f"Ellipsoid semi_axes must be positive, got {self.semi_axes!r}")
        object.__setattr__(self, "semi_axes", tuple(map(float, axes)))
        object.__setattr__(self, "center",
                           tuple(map(float, _as_point(self.center, "Ellipsoid center"))))
