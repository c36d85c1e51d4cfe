//! Scalar fields carried by the points through density control: the values at moved and
//! inserted points from the patch fit of each field (paper eq. least_squares_min, one scalar per
//! point).

use rayon::prelude::*;

use super::state::EvolvingPatch;
use crate::bspline::{apply_design, weighted_transpose_apply, SurfaceDesign};
use crate::error::LbResult;

/// Values of the fields at new points `(patch, uv)`: each field is fitted on the patch's members
/// with the patch's weights and cached factor (the same weighted least squares as the nets, eq.
/// least_squares_min, one scalar per point) and the fit is evaluated at `uv`.
pub fn transfer_fields(
    patches: &[EvolvingPatch],
    fields: &[Vec<f64>],
    home: &[(usize, [f64; 2])],
) -> LbResult<Vec<Vec<f64>>> {
    if fields.is_empty() {
        return Ok(Vec::new());
    }
    let mut used = vec![false; patches.len()];
    for &(k, _) in home {
        used[k] = true;
    }
    // Per used patch, the coefficients of every field.
    let coefficients: Vec<Option<Vec<Vec<f64>>>> = patches
        .par_iter()
        .zip(used.par_iter())
        .map(|(p, &u)| {
            if !u {
                return None;
            }
            let (l, _) = p.factor.as_ref()?;
            Some(
                fields
                    .iter()
                    .map(|f| {
                        let values: Vec<f64> = p.members.iter().map(|&m| f[m as usize]).collect();
                        let mut c = weighted_transpose_apply(&p.design, &p.weights, &values);
                        crate::linalg::cholesky::solve(l, p.normal.n, &mut c);
                        c
                    })
                    .collect(),
            )
        })
        .collect();
    let mut out = vec![Vec::with_capacity(home.len()); fields.len()];
    for &(k, uv) in home {
        let p = &patches[k];
        let design = SurfaceDesign::new(&p.surface.tu, &p.surface.tv, &[uv[0]], &[uv[1]], 0, 0)?;
        let Some(coef) = coefficients[k].as_ref() else {
            return Err(crate::error::LbError::Numerical(format!(
                "patch {k} has no factor to carry the fields"
            )));
        };
        for (o, c) in out.iter_mut().zip(coef) {
            o.push(apply_design(&design, c, 1)[0]);
        }
    }
    Ok(out)
}
