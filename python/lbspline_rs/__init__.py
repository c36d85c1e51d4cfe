"""lbspline_rs — localized B-spline patches for the geometry and Lagrangian evolution of 3-D point clouds.

The numerical core is Rust (``lbspline_rs._core``); this package re-exports its public names.
See ``README.md`` for the conventions (mean curvature ``H = (k1 + k2) / 2``, outward normals).
"""

from . import analysis, bspline, fields, flows, selfcheck, shapes
from ._checkpoint import CheckpointError
from ._core import NumericalError, __version__
from .evolver import Evolver
from .geometry import Geometry, estimate_geometry
from .operators import SurfaceOperators, surface_operators

__all__ = [
    "analysis",
    "bspline",
    "fields",
    "flows",
    "selfcheck",
    "shapes",
    "estimate_geometry",
    "Geometry",
    "surface_operators",
    "SurfaceOperators",
    "Evolver",
    "NumericalError",
    "CheckpointError",
    "__version__",
]

_LAZY_SUBMODULES = ("io", "plotting")  # optional dependencies (plyfile, matplotlib): imported on first use


def __getattr__(name: str) -> object:
    """Import ``lbspline_rs.io`` and ``lbspline_rs.plotting`` on first attribute access."""
    if name in _LAZY_SUBMODULES:
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
