//! The surface operators of an evolving state (docs/architecture.md, "Layers"): the Evolver's
//! patches handed to `crate::operators`, with a panic turned into an error.

use super::state::Evolver;
use crate::error::LbResult;
use crate::linalg::CsrMatrix;
use crate::operators::{
    from_patches, guarded, laplacian_reusing, FitCache, OperatorOptions, SurfaceOperators,
};

impl Evolver {
    /// Operators of the current state, from the evolving patches and their current nets.
    pub fn surface_operators(&self, o: &OperatorOptions) -> LbResult<SurfaceOperators> {
        guarded(|| from_patches(&self.points, &self.patches, o))
    }

    /// The Laplace–Beltrami matrix of the current state (the rows of `from_patches`, without the
    /// gradient and area weights).
    pub fn laplacian(&self, o: &OperatorOptions) -> LbResult<CsrMatrix> {
        self.laplacian_reusing(o, None)
    }

    /// [`Evolver::laplacian`] with a cache of the per-point fits (`crate::operators::FitCache`),
    /// if given: filled when empty, used when full (the same patches, the nets moved).
    pub fn laplacian_reusing(
        &self,
        o: &OperatorOptions,
        cache: Option<&mut Option<FitCache>>,
    ) -> LbResult<CsrMatrix> {
        guarded(|| laplacian_reusing(&self.points, &self.patches, o, cache))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{fibonacci_sphere, mean_radius, relative_l2};
    use crate::operators::for_cloud;
    use crate::patch::Options as PatchOptions;

    fn evolver(n: usize, dt: f64) -> Evolver {
        let o = super::super::EvolveOptions {
            dt,
            integrator: super::super::Integrator::Euler,
            patch: PatchOptions::flow(),
            interp_tol: 1e-6,
            deviation_tol: 0.05,
            gs_max_iter: 200,
            solver: super::super::Solver::Direct,
            density: None,
            refit_always: false,
            repatch_below: 1.2,
            stability: 0.0,
        };
        Evolver::new(fibonacci_sphere(n, 1.0), o).unwrap()
    }

    #[test]
    fn evolver_state_operators_match_the_cloud_operators() {
        let ev = evolver(1200, 1e-3);
        let a = ev.surface_operators(&OperatorOptions::default()).unwrap();
        let b = for_cloud(
            &ev.points,
            None,
            &PatchOptions::flow(),
            &OperatorOptions::default(),
        )
        .unwrap();
        let f: Vec<f64> = ev.points.iter().map(|p| p[0] * p[1]).collect();
        let (la, lb) = (a.laplacian.matvec(&f), b.laplacian.matvec(&f));
        // Same patches, same fits: identical up to rounding.
        assert!(relative_l2(&la, &lb) < 1e-9, "{}", relative_l2(&la, &lb));
    }

    #[test]
    fn semi_implicit_step_follows_the_backward_euler_recursion() {
        let mut ev = evolver(1200, 1e-2);
        let mut r_be = 1.0f64;
        for _ in 0..10 {
            let rep = ev.step_semi_implicit(1.0, 1e-10, 1).unwrap();
            assert!(rep.max_relative_residual <= 1e-10);
            r_be /= 1.0 + 2.0 * 1e-2 / (r_be * r_be);
        }
        let r = mean_radius(&ev.points);
        assert!((r / r_be - 1.0).abs() < 1e-4, "r {r} vs {r_be}");
        assert!((ev.time - 0.1).abs() < 1e-12 && ev.step_count == 10);
        assert!(ev.step_semi_implicit(-1.0, 1e-10, 1).is_err());
        assert!(ev.step_semi_implicit(1.0, 1e-10, 3).is_err());
        assert!(ev.step_count == 10);
    }

    #[test]
    fn second_order_semi_implicit_step_follows_its_recursion() {
        use super::super::implicit::sphere_recursion;
        let mut ev = evolver(1200, 1e-2);
        let mut r_rec = 1.0f64;
        for _ in 0..10 {
            let rep = ev.step_semi_implicit(1.0, 1e-10, 2).unwrap();
            assert!(rep.max_relative_residual <= 1e-10);
            r_rec = sphere_recursion(r_rec, 1e-2, 1.0, 2);
        }
        let r = mean_radius(&ev.points);
        assert!((r / r_rec - 1.0).abs() < 1e-4, "r {r} vs {r_rec}");
        // Against the exact sqrt(1 - 4t): second order is far closer than backward Euler.
        let (exact, be) = ((0.6f64).sqrt(), {
            let mut r = 1.0f64;
            for _ in 0..10 {
                r = sphere_recursion(r, 1e-2, 1.0, 1);
            }
            r
        });
        assert!((r / exact - 1.0).abs() < 0.1 * (be / exact - 1.0).abs());
    }

    /// The half-step matrix takes the start's per-point fits (`FitCache`): at the same state that
    /// is the fresh build bit for bit; where the cloud only scaled, the weights are the same (they
    /// are relative to the patch radius) and so is the matrix up to rounding; a stretch changes
    /// the weights by O(stretch) and the matrix by less; a cache of other patches is refilled.
    #[test]
    fn a_laplacian_reusing_the_fits_matches_the_fresh_build() {
        let o = OperatorOptions::default();
        let mut ev = evolver(1200, 1e-3);
        let mut cache = None;
        let fresh = ev.laplacian(&o).unwrap();
        assert_eq!(ev.laplacian_reusing(&o, Some(&mut cache)).unwrap(), fresh);
        assert!(cache.is_some());
        assert_eq!(ev.laplacian_reusing(&o, Some(&mut cache)).unwrap(), fresh);
        let start = ev.points.clone();
        let f: Vec<f64> = start.iter().map(|p| p[0] * p[1] + p[2]).collect();
        let moved = |ev: &mut Evolver, s: [f64; 3]| {
            let pts = start
                .iter()
                .map(|p| [s[0] * p[0], s[1] * p[1], s[2] * p[2]])
                .collect();
            ev.set_positions(pts).unwrap();
        };
        moved(&mut ev, [0.9; 3]);
        let (a, b) = (
            ev.laplacian_reusing(&o, Some(&mut cache)).unwrap(),
            ev.laplacian(&o).unwrap(),
        );
        let scaled = relative_l2(&a.matvec(&f), &b.matvec(&f));
        assert!(scaled < 1e-9, "{scaled}");
        moved(&mut ev, [1.03, 1.0, 0.98]);
        let (a, b) = (
            ev.laplacian_reusing(&o, Some(&mut cache)).unwrap(),
            ev.laplacian(&o).unwrap(),
        );
        let stretched = relative_l2(&a.matvec(&f), &b.matvec(&f));
        assert!(stretched > scaled && stretched < 1e-3, "{stretched}");
        let row_sums = a.matvec(&vec![1.0; start.len()]);
        assert!(row_sums.iter().all(|v| v.abs() < 1e-8));
        let other = evolver(900, 1e-3);
        assert_eq!(
            other.laplacian_reusing(&o, Some(&mut cache)).unwrap(),
            other.laplacian(&o).unwrap()
        );
    }
}
