# Hand-written stubs for the Rust extension; checked in CI with `python -m mypy.stubtest lbspline_rs._core`.
from collections.abc import Callable
from typing import Any, final

import numpy as np
from numpy.typing import NDArray

__version__: str
__all__ = [
    "defaults",
    "cloud_moments",
    "quality_flags",
    "row_keys",
    "last_pool_threads",
    "default_stability",
    "estimate_geometry",
    "reorient",
    "vote_signs",
    "blend_geometry",
    "check_signs",
    "winding_numbers",
    "neighbour_distances",
    "facet_geometry",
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
def open_uniform_knots(n: int, k: int, a: float, b: float) -> NDArray[np.float64]: ...
def periodic_knots(n: int, k: int, a: float, b: float) -> NDArray[np.float64]: ...
def validate_knots(t: NDArray[np.float64], k: int) -> None: ...
def find_span(t: NDArray[np.float64], k: int, x: NDArray[np.float64]) -> NDArray[np.int64]: ...
def basis(
    t: NDArray[np.float64], k: int, x: NDArray[np.float64], nu: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]: ...
def design_matrix(x: NDArray[np.float64], t: NDArray[np.float64], k: int, nu: int) -> NDArray[np.float64]: ...
def greville(t: NDArray[np.float64], k: int) -> NDArray[np.float64]: ...
def curve_evaluate(
    t: NDArray[np.float64], c: NDArray[np.float64], k: int, x: NDArray[np.float64], nu: int
) -> NDArray[np.float64]: ...
def insert_knot(
    t: NDArray[np.float64], c: NDArray[np.float64], k: int, x: float, m: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]: ...
def surface_evaluate(
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    c: NDArray[np.float64],
    p: int,
    q: int,
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    du: int,
    dv: int,
) -> NDArray[np.float64]: ...
def surface_derivatives(
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    c: NDArray[np.float64],
    p: int,
    q: int,
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    order: int,
) -> NDArray[np.float64]: ...
def surface_design_matrix(
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    p: int,
    q: int,
    du: int,
    dv: int,
) -> NDArray[np.float64]: ...
def surface_design_compact(
    u: NDArray[np.float64],
    v: NDArray[np.float64],
    tu: NDArray[np.float64],
    tv: NDArray[np.float64],
    p: int,
    q: int,
    du: int,
    dv: int,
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
        velocity_params: NDArray[np.float64] | None,
        integrator: str,
        core_size: int,
        overlap: int,
        degree: int,
        n_ctrl: int,
        sigma: float | None,
        interp_tol: float,
        deviation_tol: float,
        gs_max_iter: int,
        solver: str,
        density: tuple[float, float] | None,
        refit_always: bool,
        stability: float | None,
        n_threads: int | None = None,
        state: dict[str, NDArray[Any]] | None = None,
        normals: NDArray[np.float64] | None = None,
    ) -> Evolver: ...
    def step(self, n: int, law: Callable[[dict[str, Any]], Any] | None = None, dt: float | None = None) -> None: ...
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
    viewpoint: NDArray[np.float64] | None,
    reference: NDArray[np.float64] | None,
    sweep_above: float | None,
    sweep_steps: int,
    sigma_min_tol: float,
    kappa_max: float,
    refit_above: float | None,
    refit_residual: float,
    refit_overlap: int,
    refit_sigma: float,
    sign_check: tuple[int, float] | None,
    n_threads: int | None = None,
) -> dict[str, Any]: ...
def reorient(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    noise: NDArray[np.float64],
    substitute: NDArray[np.bool_],
    orient: str,
    n_threads: int | None,
    rays: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float64], NDArray[np.uint32]]: ...
def vote_signs(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    n_threads: int | None,
) -> NDArray[np.bool_]: ...
def blend_geometry(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    mean_curvature: NDArray[np.float64],
    gaussian_curvature: NDArray[np.float64],
    principal_curvatures: NDArray[np.float64],
    principal_directions: NDArray[np.float64],
    core: NDArray[np.uint32],
    n_threads: int | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
def facet_geometry(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    mean_curvature: NDArray[np.float64],
    gaussian_curvature: NDArray[np.float64],
    principal_curvatures: NDArray[np.float64],
    principal_directions: NDArray[np.float64],
    spacing: NDArray[np.float64],
    eligible: NDArray[np.bool_],
    straddling: NDArray[np.bool_],
    n_threads: int | None,
) -> (
    tuple[
        tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
        NDArray[np.uint32],
    ]
    | None
): ...
def check_signs(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    spacing: NDArray[np.float64],
    sample: int,
    n_threads: int | None,
) -> tuple[bool, float, int, int]: ...
def neighbour_distances(points: NDArray[np.float64], k: int, n_threads: int | None) -> NDArray[np.float64]: ...
def cloud_moments(
    points: NDArray[np.float64], n_threads: int | None = None, scatter: bool = True
) -> tuple[
    tuple[float, float, float],
    tuple[float, float, float],
    tuple[float, float, float],
    float | None,
    tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]] | None,
]: ...
def row_keys(points: NDArray[np.float64], n_threads: int | None = None) -> NDArray[np.float64]: ...
def quality_flags(
    principal_curvatures: NDArray[np.float64],
    spacing: NDArray[np.float64],
    noise: NDArray[np.float64],
    condition: NDArray[np.float64],
    ok: NDArray[np.bool_],
    crease: NDArray[np.bool_],
    one_sided: NDArray[np.bool_],
    wild: NDArray[np.bool_] | None,
    n_threads: int | None = None,
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]: ...
def winding_numbers(
    points: NDArray[np.float64],
    normals: NDArray[np.float64],
    area: NDArray[np.float64],
    queries: NDArray[np.float64],
    skip: NDArray[np.float64],
    n_threads: int | None,
) -> NDArray[np.float64]: ...

# Surface operators (src/python/operators.rs): CSR matrices as (data, indices, indptr) triples.
def surface_operators(
    points: NDArray[np.float64],
    core_size: int,
    overlap: int,
    degree: int,
    n_ctrl: int,
    sigma: float | None,
    evaluate: str,
    area_cells: int,
    stabilize: bool,
    n_threads: int | None = None,
    normals: NDArray[np.float64] | None = None,
) -> dict[str, Any]: ...
def evolver_surface_operators(
    evolver: Evolver,
    evaluate: str,
    sigma: float,
    area_cells: int,
    stabilize: bool,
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
    tol: float | None = None,
    max_iter: int | None = None,
) -> tuple[NDArray[np.float64], int, float]: ...

# Public defaults (src/python/defaults.rs), from the Rust option structs' Default impls.
def defaults() -> dict[str, dict[str, Any]]: ...
def default_stability(integrator: str, degree: int) -> float: ...
def last_pool_threads() -> int: ...
