//! Velocity laws. Normal speeds are written `V . n` with `n` outward (DESIGN.md): positive moves
//! outward. Data points take their velocity from their core patch; control points from the same
//! patch at their Greville abscissae (eq. moving_controlpoints), except for spatial fields given in
//! closed form (rigid motions), which are evaluated at the control points themselves: for affine
//! fields that moves the surface exactly as its points.

use crate::error::LbResult;
use crate::geometry::{cross, PointGeometry, Vec3};

/// Geometry of one stage, handed to external (Python) laws: first the data points (in global
/// order), then the Greville points `S(u_i^G, v_j^G)` of every patch (patch by patch, row-major).
#[derive(Debug, Clone, Default)]
pub struct StageGeometry {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub mean: Vec<f64>,
    pub gaussian: Vec<f64>,
    /// Number of data points at the front of the arrays.
    pub n_points: usize,
}

/// Velocities for the entries of a [`StageGeometry`] (same order and length).
#[derive(Debug, Clone)]
pub enum Velocities {
    NormalSpeed(Vec<f64>),
    Vector(Vec<Vec3>),
}

pub type ExternalLaw<'a> = dyn FnMut(f64, &StageGeometry) -> LbResult<Velocities> + Send + 'a;

#[derive(Debug, Clone, PartialEq)]
pub enum Law {
    /// Mean curvature flow `V = -scale (k1 + k2) n`; `scale = 1` gives the sphere's exact
    /// `r(t) = sqrt(r0^2 - 4t)`.
    MeanCurvature { scale: f64 },
    /// Rigid translation with constant velocity.
    Translation(Vec3),
    /// Rigid rotation `V = omega x (x - center)`.
    Rotation { omega: Vec3, center: Vec3 },
    /// Velocities computed by a callback from the stage geometry.
    External,
}

impl Law {
    /// Velocity at a surface point with geometry `g` (for geometric and closed-form laws).
    pub fn velocity(&self, x: &Vec3, g: &PointGeometry) -> Vec3 {
        match self {
            Law::MeanCurvature { scale } => {
                let s = -scale * (g.k1 + g.k2);
                [s * g.normal[0], s * g.normal[1], s * g.normal[2]]
            }
            Law::Translation(v) => *v,
            Law::Rotation { omega, center } => cross(
                omega,
                &[x[0] - center[0], x[1] - center[1], x[2] - center[2]],
            ),
            Law::External => [0.0; 3],
        }
    }

    /// Closed-form spatial fields move control points by the field at the control point.
    pub fn is_spatial(&self) -> bool {
        matches!(self, Law::Translation(_) | Law::Rotation { .. })
    }
}
