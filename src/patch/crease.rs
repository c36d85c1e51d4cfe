//! One-sided fits at sharp edges (issue 18, item 4; docs/architecture.md, Sharp edges). A patch
//! whose members lie on both faces of a crease (a CAD part's edge, a cube's) fits one smooth
//! height across it: the normals of its core points turn towards the other face by up to half the
//! crease angle (5° at two spacings from a cube's edge, 2° on the flat caps of a cylinder), and
//! its curvatures read the crease as a large number. Such a patch leaves a residual of a tenth of
//! the spacing or more, while a patch on one face of an exact sample leaves almost none. Its core
//! points look among the neighbouring patches for one that lies on one face (its residual is
//! almost nothing), fits much better and passes through the point: that patch's geometry, evaluated at
//! the point, is the point's one-sided geometry. Where none does (a face narrower than a patch:
//! a gear's teeth, a bar a few spacings thick), the PCA plane of the point's nearest points may
//! ([`Crease::small`]). A point on the crease itself, which no one-sided fit passes through,
//! keeps its smoothed normal and has its curvatures flagged.
//!
//! On smooth clouds the rule does nothing: exact samples leave residuals of 1e-4 of the spacing
//! and less, far below [`Crease::straddle`]; under noise the neighbouring patches' residuals are
//! all the noise's, and none fits [`Crease::ratio`] times better. Under noise well above a
//! fiftieth of the spacing no patch lies on one face by this rule, and the rule stays off.

use crate::geometry::PointGeometry;

/// When a patch straddles a crease and which neighbouring patch may stand in for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crease {
    /// A patch whose RMS residual exceeds this many spacings (the mean nearest-neighbour distance
    /// of its core) may straddle a crease. Measured with the fine default patches: 0.04-0.29 on
    /// the patches within 4 spacings of a cube's and a capped cylinder's edges, 0 on their faces,
    /// 2e-4 on the torus (1, 0.3) at 4890 points (BENCHMARKS.md, "Real clouds (issue 18)",
    /// "Sharp edges"). (0.002 took the donors of neighbouring patches onto a random sampling of
    /// an ellipsoid; the patches below it that bend near an edge take exact planes instead:
    /// `exact_faces` in `src/patch/mod.rs`.)
    pub straddle: f64,
    /// A neighbouring patch stands in where its residual is below the patch's over this ...
    pub ratio: f64,
    /// ... and it lies on one face: its residual is at most this many spacings (a patch that
    /// still takes a few points of the other face with small weights leaves about a hundredth of
    /// the spacing and bends at its border, 9° on a cube's edge).
    pub face: f64,
    /// ... and where the point lies on its surface: its height over that patch's fit is at most
    /// this many times the patch's residual, or [`Crease::floor`] spacings.
    pub height: f64,
    /// See [`Crease::height`].
    pub floor: f64,
    /// ... and where its normal at the point lies within this angle (radians) of the straddling
    /// fit's, which averages the two faces' (45° from each on a right-angled edge).
    pub turn: f64,
    /// The PCA plane of the point's nearest points stands in where it is exact ([`Crease::exact`]):
    /// the largest of these counts, before any neighbouring patch, and where none serves (a face
    /// narrower than a patch: a gear's teeth, a bar). Exact only: a smooth surface is flat to a
    /// few thousandths of the spacing where its points cluster.
    pub small: [usize; 5],
    /// A small plane whose RMS residual is at most this many spacings is exact (rounding
    /// alone).
    pub exact: f64,
    /// An exact patch lies on an exactly sampled plane (a CAD mesh's face) when it also bends by
    /// rounding alone: `max(|k1|, |k2|) h` at most this at every core point (`h`: the patch's
    /// spacing). A dense sample of a smooth surface fits exactly too: at 10^5 points of the
    /// ellipsoid (2, 1, 1.5) 304 points' patches left under 1e-9 spacings, at 10^6 the median
    /// patch 6e-10, but they bend by `h / R` (7e-3).
    pub flat: f64,
}

impl Default for Crease {
    fn default() -> Self {
        Crease {
            straddle: 0.02,
            ratio: 4.0,
            face: 0.002,
            height: 3.0,
            floor: 0.02,
            turn: std::f64::consts::FRAC_PI_3,
            // 12 nearest points reach about two spacings, 6 about one and a half: a point two
            // spacings from an edge finds them on its own face (with 24, 16 and 12 alone the
            // pinion's flat faces kept a p95 of 3.9°, with 8 and 6 1.97°; BENCHMARKS.md, "Sharp
            // edges: faces narrower than a patch"). Five points or more: any three are coplanar.
            small: [24, 16, 12, 8, 6],
            // Rounding leaves 1e-16 of the size on an exact plane; a curved face leaves h^2 / R
            // and more over 12-24 points.
            exact: 1e-9,
            // Exact faces of the pinion's, the anchor's and the couplingdown's resamplings and
            // of a cube bend by at most 9e-13 (BENCHMARKS.md, "The clean speed row: exact faces").
            flat: 1e-9,
        }
    }
}

impl Crease {
    /// Does a patch with RMS residual `residual` and mean core spacing `spacing` straddle a crease?
    pub fn straddles(&self, residual: f64, spacing: f64) -> bool {
        spacing > 0.0 && residual > self.straddle * spacing
    }

    /// May a neighbouring patch of residual `donor` and mean core spacing `spacing` stand in for a
    /// patch of residual `own`?
    pub fn better(&self, donor: f64, spacing: f64, own: f64) -> bool {
        donor.is_finite() && donor * self.ratio < own && donor <= self.face * spacing
    }

    /// Is a fit of RMS residual `rms` exact to rounding ([`Crease::exact`]) at spacing `spacing`?
    pub fn is_exact(&self, rms: f64, spacing: f64) -> bool {
        rms <= self.exact * spacing
    }

    /// Does a patch of RMS residual `residual`, mean core spacing `spacing` and core geometry
    /// `geos` lie on an exactly sampled plane: exact ([`Crease::exact`]) and flat
    /// ([`Crease::flat`]) at every core point?
    pub fn exact_face(&self, residual: f64, spacing: f64, geos: &[PointGeometry]) -> bool {
        self.is_exact(residual, spacing)
            && geos
                .iter()
                .all(|g| g.k1.abs() * spacing <= self.flat && g.k2.abs() * spacing <= self.flat)
    }

    /// Does a point at height `dz` over a neighbouring patch's fit (of residual `donor`) lie on
    /// that patch's surface?
    pub fn on_surface(&self, dz: f64, donor: f64, spacing: f64) -> bool {
        dz.abs() <= (self.height * donor).max(self.floor * spacing)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rule_reads_as_documented() {
        let c = Crease::default();
        let h = 0.1;
        assert!(c.straddles(0.05 * h, h) && !c.straddles(0.01 * h, h) && !c.straddles(1.0, 0.0));
        assert!(c.better(0.0, h, 0.05) && !c.better(0.02, h, 0.05));
        assert!(!c.better(f64::NAN, h, 1.0) && !c.better(0.005 * h, h, 1.0));
        assert!(c.on_surface(0.015 * h, 0.0, h) && !c.on_surface(0.03 * h, 0.0, h));
        assert!(c.on_surface(0.25, 0.1, h) && !c.on_surface(0.35, 0.1, h));
    }

    #[test]
    fn a_dense_exact_fit_of_a_curved_surface_is_no_exact_face() {
        // 10^6 points of the ellipsoid (2, 1, 1.5): spacing ~ 6e-3, patches fitted to 6e-10
        // spacings, curvatures ~ 1: not a face, so `exact_faces` has nothing to do there.
        let c = Crease::default();
        let h = 6e-3;
        let at = |k1: f64, k2: f64| PointGeometry {
            k1,
            k2,
            ..PointGeometry::NAN
        };
        let curved = vec![at(1.2, 0.6); 4];
        assert!(!c.exact_face(6e-10 * h, h, &curved));
        // A CAD face: rounding-level curvature, at every core point.
        let flat = vec![at(2e-14, -1e-14); 4];
        assert!(c.exact_face(1e-12 * h, h, &flat));
        let mut one_bent = flat.clone();
        one_bent[2] = at(0.5, 0.0);
        assert!(!c.exact_face(1e-12 * h, h, &one_bent));
        assert!(!c.exact_face(1e-6 * h, h, &flat)); // not exact
        assert!(!c.exact_face(0.0, h, &[at(f64::NAN, 0.0)]));
    }
}
