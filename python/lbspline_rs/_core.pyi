# Hand-written stubs for the Rust extension; checked in CI with `python -m mypy.stubtest lbspline_rs._core`.
from collections.abc import Callable
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

__version__: str
__all__ = [
    "estimate_geometry",
    "evolver_semi_implicit_step",
    "shifted_solve",
    "evolver_surface_operators",
    "surface_operators",
    "Evolver",
    "NumericalError",
    "__version__",
    "basis",
    "curve_evaluate",
    "design_matrix",
    "find_span",
    "greville",
    "insert_knot",
    "open_uniform_knots",
    "periodic_knots",
    "surface_derivatives",
    "surface_design_compact",
    "surface_design_matrix",
    "surface_evaluate",
    "surface_insert_knot",
    "validate_knots",
]

class NumericalError(RuntimeError): ...

# --- B-spline layer (src/python/bspline.rs) ---
def open_uniform_knots(n: int, k: int, a: float = 0.0, b: float = 1.0) -> NDArray[np.float64]: ...
def periodic_knots(n: int, k: int, a: float = 0.0, b: float = 1.0) -> NDArray[np.float64]: ...
def validate_knots(t: NDArray[np.float64], k: int) -> None: ...
def find_span(t: NDArray[np.float64], k: int, x: NDArray[np.float64]) -> NDArray[np.int64]: ...
def basis(
    t: NDArray[np.float64], k: int, x: NDArray[np.float64], nu: int = 0
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def design_matrix(x: NDArray[np.float64], t: NDArray[np.float64], k: int, nu: int = 0) -> NDArray[np.float64]: ...
def greville(t: NDArray[np.float64], k: int) -> NDArray[np.float64]: ...
def curve_evaluate(
    t: NDArray[np.float64], c: NDArray[np.float64], k: int, x: NDArray[np.float64], nu: int = 0
) -> NDArray[np.float64]: ...
def insert_knot(
    t: NDArray[np.float64], c: NDArray[np.float64], k: int, x: float, m: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def surface_evaluate(
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    c: NDArray[np.float64],
    p: int,
    q: int,
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    du: int = 0,
    dv: int = 0,
) -> NDArray[np.float64]: ...
def surface_derivatives(
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    c: NDArray[np.float64],
    p: int,
    q: int,
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    order: int = 2,
) -> NDArray[np.float64]: ...
def surface_design_matrix(
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    p: int,
    q: int,
    du: int = 0,
    dv: int = 0,
) -> NDArray[np.float64]: ...
def surface_design_compact(
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    p: int,
    q: int,
    du: int = 0,
    dv: int = 0,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def surface_insert_knot(
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    c: NDArray[np.float64],
    p: int,
    q: int,
    u: float | None = None,
    v: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...

# --- Evolver (src/python/evolver.rs) ---
@final
class Evolver:
    def __new__(
        cls,
        points: NDArray[np.float64],
        dt: float,
        velocity: str,
        velocity_params: NDArray[np.float64] | None = None,
        integrator: str = "euler",
        core_size: int = 6,
        overlap: int = 30,
        degree: int = 4,
        n_ctrl: int = 5,
        sigma: float | None = ...,
        interp_tol: float = 1e-06,
        deviation_tol: float = 0.25,
        gs_max_iter: int = 200,
        solver: str = "direct",
        density: tuple[float, float] | None = None,
        refit_always: bool = False,
        stability: float = 0.0,
        n_threads: int | None = None,
        state: dict[str, NDArray[Any]] | None = None,
    ) -> Evolver: ...
    def step(self, n: int = 1, law: Callable[[dict[str, Any]], Any] | None = None) -> None: ...
    def set_points(self, points: NDArray[np.float64]) -> None: ...
    def redistribute(self) -> None: ...
    def set_fields(self, fields: list[NDArray[np.float64]]) -> None: ...
    def take_fields(self) -> list[NDArray[np.float64]]: ...
    def control_density(self) -> None: ...
    @property
    def defer_density(self) -> bool: ...
    @defer_density.setter
    def defer_density(self, value: bool) -> None: ...
    @property
    def time(self) -> float: ...
    @property
    def step_count(self) -> int: ...
    @property
    def n_points(self) -> int: ...
    @property
    def n_patches(self) -> int: ...
    @property
    def points(self) -> NDArray[np.float64]: ...
    @property
    def patch_index(self) -> NDArray[np.int64]: ...
    @property
    def stats(self) -> dict[str, float]: ...
    def geometry(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
    def get_state(self) -> dict[str, NDArray[Any]]: ...

# --- Static geometry (src/python/geometry.rs) ---
def estimate_geometry(
    points: NDArray[np.float64],
    core_size: int,
    overlap: int,
    degree: int,
    n_ctrl: int,
    mode: str,
    weights: str,
    sigma: float,
    evaluate: str,
    refine_tol: float,
    max_refine: int,
    orient: str,
    viewpoint: NDArray[np.float64] | None = None,
    reference: NDArray[np.float64] | None = None,
    sweep_above: float = 1e8,
    sweep_steps: int = 12,
    sigma_min_tol: float = 1e-8,
    kappa_max: float = 1e4,
    refit_above: float | None = None,
    refit_residual: float = 75.0,
    refit_overlap: int = 40,
    refit_sigma: float = 0.2,
    n_threads: int | None = None,
) -> dict[str, Any]: ...

# Surface operators (src/python/operators.rs): CSR matrices as (data, indices, indptr) triples.
def surface_operators(
    points: NDArray[np.float64],
    core_size: int,
    overlap: int,
    degree: int,
    n_ctrl: int,
    sigma: float | None,
    evaluate: str = "patch",
    area_cells: int = 4,
    n_threads: int | None = None,
) -> dict[str, Any]: ...
def evolver_surface_operators(
    evolver: Evolver,
    evaluate: str = "patch",
    sigma: float = 0.3,
    area_cells: int = 4,
) -> dict[str, Any]: ...
def shifted_solve(
    data: NDArray[np.float64],
    indices: NDArray[np.int64],
    indptr: NDArray[np.int64],
    alpha: float,
    coefs: list[float],
    rhs: NDArray[np.float64],
    rank_one: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    x0: NDArray[np.float64] | None = None,
    tol: float = 1e-13,
    max_iter: int = 5000,
) -> tuple[NDArray[np.float64], int, float]: ...
def evolver_semi_implicit_step(
    evolver: Evolver,
    scale: float,
    order: int = 2,
    tol: float = 1e-10,
) -> tuple[int, float]: ...
