"""Velocity laws for :class:`lbspline_rs.Evolver`.

Normal speeds follow docs/architecture.md, Conventions: ``V = s n`` with ``n`` outward, positive ``s``
moves outward.

- :class:`MeanCurvatureFlow` — ``V = -scale (k1 + k2) n = -2 scale H n``; ``scale = 1`` reproduces the
  sphere's exact ``r(t) = sqrt(r0^2 - 4t)``; ``scale = 0.5`` is the ``-H n`` convention under which the
  paper's ellipsoid figure (t up to 0.8) makes sense.
- :class:`CoupledFlow` — the paper's curvature + field law in the library's sign convention,
  ``V = (-epsilon (k1 + k2) + delta u) n``: the epsilon term alone shrinks a sphere, ``delta u > 0``
  grows it.
- :class:`RigidTranslation`, :class:`RigidRotation` — closed-form spatial fields (exact tests of the
  control-point update).
- any callable ``law(state) -> speeds (M,) or velocities (M, 3)``, called once per stage with whole
  arrays; ``state`` is a :class:`Stage`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Stage", "MeanCurvatureFlow", "CoupledFlow", "RigidTranslation", "RigidRotation", "VelocityLaw"]


@dataclass(frozen=True)
class Stage:
    """What a velocity law sees at one stage.

    The first ``n_points`` rows are the data points; the remaining rows are the surface points at the
    Greville abscissae of every patch's control points (their velocities move the control nets).

    Attributes
    ----------
    time : float
    positions : ndarray, shape (M, 3)
    normals : ndarray, shape (M, 3), outward unit normals
    mean_curvature : ndarray, shape (M,), ``H = (k1 + k2) / 2``
    gaussian_curvature : ndarray, shape (M,)
    n_points : int
    """

    time: float
    positions: NDArray[np.float64]
    normals: NDArray[np.float64]
    mean_curvature: NDArray[np.float64]
    gaussian_curvature: NDArray[np.float64]
    n_points: int


@dataclass(frozen=True)
class MeanCurvatureFlow:
    """``V = -scale (k1 + k2) n``."""

    scale: float = 1.0

    def rust_law(self) -> tuple[str, list[float]]:
        """The law's name and parameters as the Rust core takes them."""
        return "mcf", [float(self.scale)]


@dataclass(frozen=True)
class RigidTranslation:
    """``V = velocity`` everywhere."""

    velocity: tuple[float, float, float]

    def rust_law(self) -> tuple[str, list[float]]:
        """The law's name and parameters as the Rust core takes them."""
        return "translation", [float(v) for v in self.velocity]


@dataclass(frozen=True)
class RigidRotation:
    """``V = omega x (x - center)``."""

    omega: tuple[float, float, float]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def rust_law(self) -> tuple[str, list[float]]:
        """The law's name and parameters as the Rust core takes them."""
        return "rotation", [float(v) for v in (*self.omega, *self.center)]


@dataclass(frozen=True)
class CoupledFlow:
    """``V = (-epsilon (k1 + k2) + delta u) n`` with ``u(points, t) -> (M,)`` a callable field.

    Parameters
    ----------
    epsilon, delta : float
    u : callable ``u(points (M, 3), t) -> (M,)``
    """

    epsilon: float
    delta: float
    u: Callable[[NDArray[np.float64], float], Any]

    def __call__(self, stage: Stage) -> NDArray[np.float64]:
        field = np.asarray(self.u(stage.positions, stage.time), dtype=np.float64)
        if field.shape != (stage.positions.shape[0],):
            raise ValueError(f"u: must return shape ({stage.positions.shape[0]},), got {field.shape}")
        return -self.epsilon * 2.0 * stage.mean_curvature + self.delta * field


VelocityLaw = str | MeanCurvatureFlow | RigidTranslation | RigidRotation | CoupledFlow | Callable[[Stage], Any]
