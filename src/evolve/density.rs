//! Density control (paper section 3.6): where points come closer than `d_min` the cloud is thinned
//! so that no two are closer, and a point is inserted at the parameter midpoint
//! `S((u_i + u_j) / 2, ...)` between a point and its nearest core neighbour farther than `d_max`.
//! After either, the points are spread evenly along the surface (redistribute.rs) and the patches
//! are rebuilt (counted in `stats.repatches`).

use rayon::prelude::*;

use super::fields::transfer_fields;
use super::init::build_patches;
use super::redistribute::{centroid, keep_centroid, relax, thin_scaled, RELAX_SWEEPS};
pub use super::reference::nearest_in_patches;
use super::stage::patch_geometry;
use super::state::Evolver;
use crate::error::LbResult;
use crate::geometry::Vec3;
use crate::patch::closest_point_uv;

/// Radius of the removal's Poisson-disk thinning as a multiple of `d_min`: the margin above the
/// bound that spaces density events out (thinning to the midpoint of `d_min` and the initial
/// spacing left the shrinking sphere too coarse for its patches, which tore; figures:
/// BENCHMARKS.md, "Rust core comments").
const THINNING: f64 = 1.1;

/// The reference scales for the arithmetic of density control: `None` when every point's is 1
/// (an even start), which takes the plain global-spacing path.
fn scales(ev: &Evolver) -> Option<&[f64]> {
    let s = &ev.reference_scale;
    (s.len() == ev.points.len() && s.iter().any(|&x| x != 1.0)).then_some(s.as_slice())
}

/// On an uneven start, the scales that removal and insertion take (`reference::start_spacing`):
/// the smaller and the larger of each point's reference scale and its own start spacing.
fn event_scales(ev: &Evolver) -> Option<(Vec<f64>, Vec<f64>)> {
    let s = scales(ev)?;
    let r = &ev.start_spacing;
    if r.len() != s.len() {
        return Some((s.to_vec(), s.to_vec()));
    }
    Some(s.iter().zip(r).map(|(&a, &b)| (a.min(b), a.max(b))).unzip())
}

/// Apply removal and insertion (section 3.6), even out the sampling and rebuild the patches.
pub fn control(ev: &mut Evolver) -> LbResult<()> {
    control_with(ev, None)
}

/// [`control`] with the per-core nearest neighbours when the step's last restoration already
/// measured them at the current positions (the same values as [`nearest_in_patches`]).
pub fn control_with(ev: &mut Evolver, near: Option<Vec<(f64, u32)>>) -> LbResult<()> {
    if ev.options.density.is_none() && ev.options.stability <= 0.0 {
        return Ok(());
    }
    let near = near.unwrap_or_else(|| nearest_in_patches(ev));
    ev.current_spacing = near.iter().map(|&(d, _)| d).sum::<f64>() / near.len().max(1) as f64;
    let Some((lo, hi)) = ev.options.density else {
        return Ok(());
    };
    let (d_min, d_max) = (lo * ev.spacing, hi * ev.spacing);
    let n = ev.points.len();
    let scale = scales(ev);
    let s = |i: usize| scale.map_or(1.0, |s| s[i]);
    let bounds = event_scales(ev);
    let (s_rm, s_ins) = match &bounds {
        Some((lo, hi)) => (Some(lo.as_slice()), Some(hi.as_slice())),
        None => (None, None),
    };
    // Removal: where a point is closer than d_min to another, a Poisson-disk thinning at
    // `THINNING * d_min` (see redistribute.rs for why not pairwise; the margin spaces the events
    // out instead of re-patching every step as the cloud shrinks); both against each point's
    // removal scale (its reference spacing, or its own start spacing where that is smaller).
    let rm = |i: usize| s_rm.map_or(1.0, |s| s[i]);
    let removed = if near
        .iter()
        .enumerate()
        .any(|(i, &(d, _))| d < d_min * rm(i))
    {
        let normals = scale.map(|_| ev.normals()).transpose()?;
        thin_scaled(&ev.points, THINNING * d_min, s_rm, normals.as_deref())
    } else {
        vec![false; n]
    };
    let n_removed = removed.iter().filter(|&&r| r).count();
    // Insertion at parameter midpoints `S((u_i + u_j) / 2, ...)` between core neighbours that
    // are too far apart (for both of them: their insertion scales, the larger of the reference
    // and the start spacing); the new point takes the pair's mean reference scale.
    let ins = |i: usize| s_ins.map_or(1.0, |s| s[i]);
    let mut inserted: Vec<Inserted> = Vec::new();
    for i in 0..n {
        let (d, j) = near[i];
        if (i as u32) < j
            && d > d_max * ins(i).max(ins(j as usize))
            && !removed[i]
            && !removed[j as usize]
            && ev.core_of[i] == ev.core_of[j as usize]
        {
            let k = ev.core_of[i] as usize;
            let (a, b) = (ev.core_slot[i] as usize, ev.core_slot[j as usize] as usize);
            let uv = &ev.patches[k].uv;
            inserted.push((
                k,
                [(uv[a][0] + uv[b][0]) / 2.0, (uv[a][1] + uv[b][1]) / 2.0],
                0.5 * (s(i) + s(j as usize)),
            ));
        }
    }
    if n_removed == 0 {
        grow(ev, &near, &mut inserted);
    }
    if n_removed == 0 && inserted.is_empty() {
        return Ok(());
    }
    // (Against the cloud at the step's start where a step runs: the shorter steps that locate a
    // collapse and the retries after a thinning each take their own events.)
    let base = if ev.points_at_step > 0 {
        ev.points_at_step
    } else {
        n
    };
    if (n + inserted.len()) as f64 > (1.0 + INSERT_LIMIT) * base as f64 {
        return Err(crate::error::LbError::Numerical(format!(
            "density control at t = {:.6} would insert {} points into a cloud of {n} ({base} at \
             the step's start): that many neighbours lie farther apart than d_max only where the \
             points have flown apart (a torn cloud, or a thin part past its collapse), not where \
             a surface stretches. The state before the step is kept; try a smaller dt",
            ev.time,
            inserted.len()
        )));
    }
    // After a removal the relaxed cloud keeps the thinning radius too: relaxation evens the
    // spacing but lets some pairs drift back towards d_min, and a cloud left just above d_min
    // triggers the next event within a few steps as the surface shrinks (on the shrinking unit
    // sphere the margin kept cuts the number of events; figures: BENCHMARKS.md, "Rust core
    // comments").
    let spacing_after = if n_removed > 0 {
        THINNING * d_min
    } else {
        d_min
    };
    resample(ev, &removed, &inserted, d_min, spacing_after)?;
    ev.stats.points_inserted += inserted.len() as u64;
    ev.stats.points_removed += n_removed as u64;
    Ok(())
}

/// The closest two points may come under density control (`lo` times the initial spacing);
/// `None` where it is off.
pub fn d_min(ev: &Evolver) -> Option<f64> {
    ev.options.density.map(|(lo, _)| lo * ev.spacing)
}

/// The share of a cloud's points on thin parts (with a facing partner, collapse.rs) up to which
/// a part finer than the sampling that collapses is a detail, thinned away
/// ([`unresolved_crossings`]). Above it the surface as a whole is thin: the torus of tube 0.3
/// had shrunk to 550 points, 181 of them facing (33 %), when its tube pinched at t = 0.045, and
/// thinned there it flew apart (5290 points by t = 0.058); the dino's vertices have 8–17 % of
/// their points facing while their claws retract.
const THIN_SHARE: f64 = 0.25;

/// Parts finer than the sampling (docs/architecture.md, Singularities of the flow): a step was
/// refused because facing faces crossed (`ev.crossings`, taken; the state is back at the step's
/// start), and every crossing pair was nearer along its normal at the start than density control
/// lets two points come (`d_min`). Density control keeps such pairs only because they face away
/// from each other (the two sides of a thin part, `thin_scaled`); once their faces meet within a
/// step, the part is thinner than the resolution the cloud holds and is gone at it. Returns the
/// points to remove (both of every crossing pair), or `None` where density control is off, where
/// some crossing pair was at least `d_min` apart (a part the sampling resolves), or where more
/// than [`THIN_SHARE`] of the points lie on thin parts (`ev.facing`, the facing pairs at the
/// step's start: the surface as a whole is thin). Those collapses are singularities of the flow,
/// which the caller reports.
///
/// (The gap along the normal, against the global `d_min`: the dino's claws and teeth are finer
/// than its vertices' spacing, `|k| h` up to 82 at the start, but sampled about as densely as
/// they are thick, so their pairs' distances reach 1.1 spacings and their points' own spacings
/// are their partners' distance; gaps 0.04–0.48 spacings. They took no step before:
/// BENCHMARKS.md, "Parts finer than the sampling".)
pub fn unresolved_crossings(ev: &mut Evolver) -> Option<Vec<bool>> {
    let crossings = std::mem::take(&mut ev.crossings);
    let facing = std::mem::take(&mut ev.facing);
    let d_min = d_min(ev)?;
    let n = ev.points.len();
    if crossings.is_empty() {
        return None;
    }
    let mut thin = vec![false; n];
    for f in facing
        .iter()
        .filter(|f| (f.i as usize) < n && (f.j as usize) < n)
    {
        thin[f.i as usize] = true;
        thin[f.j as usize] = true;
    }
    let n_thin = thin.iter().filter(|&&t| t).count();
    if n_thin as f64 > THIN_SHARE * n as f64 {
        return None;
    }
    let mut removed = vec![false; n];
    for f in &crossings {
        let (i, j) = (f.i as usize, f.j as usize);
        if i >= n || j >= n || !(f.gap < d_min) {
            return None;
        }
        removed[i] = true;
        removed[j] = true;
    }
    Some(removed)
}

/// Remove the points `gone` of [`unresolved_crossings`] and resample the cloud (counted in
/// `stats.collapses_thinned`), so that the caller can take the step again. Returns whether it
/// did; where the resampling fails the state is left as it was.
pub fn thin_collapsing(ev: &mut Evolver, gone: &[bool]) -> bool {
    let Some(d_min) = d_min(ev) else {
        return false;
    };
    if gone.len() != ev.points.len() || resample(ev, gone, &[], d_min, THINNING * d_min).is_err() {
        return false;
    }
    ev.stats.points_removed += gone.iter().filter(|&&r| r).count() as u64;
    ev.stats.collapses_thinned += 1;
    true
}

/// The most a cloud may grow by insertions within one step, as a share of its points at the
/// step's start. A surface that stretches needs a few (growth to 3x the area at dt = 1e-2: one
/// event per few steps, each under a tenth of the points), and the growth rule inserts about
/// `GROWTH_INSERT_AT^2 - 1` = 0.21 of them at most; where neighbours fly apart the pairs beyond
/// `d_max` multiply from event to event (the camel's vertices, thinned at their parts finer than
/// the sampling, went from 8156 to 108375 points in 76 events of one step of 1e-3, each under 4 %).
const INSERT_LIMIT: f64 = 0.25;

/// Mean spacing, relative to the spacing after the last resampling (the initial one before any),
/// above which a growing cloud gets points: without it only pairs farther apart than `d_max` did,
/// so a sphere growing at unit speed kept its 1806 points until its area had grown fourfold, and
/// the long tumour run's resolution halved while its pattern formed. At 1.1 the mean spacing
/// stays within about 10 % of the initial one. (Against the initial spacing alone, a jittered
/// start, whose nearest neighbours are closer than an even sampling's, gained points while it
/// shrank: its first relaxation made it even.)
pub const GROWTH_INSERT_AT: f64 = 1.1;

/// Growth (no removal due): when the mean spacing exceeds `GROWTH_INSERT_AT` times the
/// resampled one, add to `inserted` the parameter midpoints of the widest pairs (a point and its nearest
/// member of its core patch, widest first, each point in one pair at most) until the count would
/// bring the spacing back (the density goes as `1 / h^2`). Widest relative to each point's
/// reference spacing.
fn grow(ev: &Evolver, near: &[(f64, u32)], inserted: &mut Vec<Inserted>) {
    let ratio = ev.current_spacing / ev.resampled_spacing;
    if !(ratio > GROWTH_INSERT_AT) {
        return;
    }
    let n = ev.points.len();
    let want = ((n as f64) * (ratio * ratio - 1.0)).round() as usize;
    let scale = scales(ev);
    let s = |i: usize| scale.map_or(1.0, |s| s[i]);
    let mut order: Vec<usize> = (0..n).filter(|&i| near[i].0.is_finite()).collect();
    order.sort_by(|&a, &b| {
        (near[b].0 / s(b))
            .total_cmp(&(near[a].0 / s(a)))
            .then(a.cmp(&b))
    });
    let mut used = vec![false; n];
    for &i in &order {
        if inserted.len() >= want {
            break;
        }
        let j = near[i].1 as usize;
        if used[i] || used[j] || j == i {
            continue;
        }
        let k = ev.core_of[i] as usize;
        let p = &ev.patches[k];
        let Some(b) = p.members.iter().position(|&m| m as usize == j) else {
            continue;
        };
        let a = ev.core_slot[i] as usize;
        inserted.push((
            k,
            [
                (p.uv[a][0] + p.uv[b][0]) / 2.0,
                (p.uv[a][1] + p.uv[b][1]) / 2.0,
            ],
            0.5 * (s(i) + s(j)),
        ));
        used[i] = true;
        used[j] = true;
    }
}

/// Reference spacings (multiples of each point's own) within which a point of an uneven cloud
/// moves in the relaxation after a density event: the sampling is evened around the removed and
/// inserted points only.
const EVENT_REACH: f64 = 3.0;

/// Which points of the new cloud `points` (the kept ones first, `n_kept` of them, then the
/// inserted) lie within `EVENT_REACH` reference spacings of a removed or an inserted point.
fn near_events(
    ev: &Evolver,
    removed: &[bool],
    points: &[Vec3],
    n_kept: usize,
    scale: &[f64],
) -> Vec<bool> {
    let mut events: Vec<Vec3> = (0..ev.points.len())
        .filter(|&i| removed[i])
        .map(|i| ev.points[i])
        .collect();
    events.extend_from_slice(&points[n_kept..]);
    if events.is_empty() {
        // `Evolver::redistribute`: the whole sampling is evened.
        return vec![true; points.len()];
    }
    let tree: crate::patch::patching::Tree =
        kiddo::immutable::float::kdtree::ImmutableKdTree::new_from_slice(&events);
    points
        .par_iter()
        .zip(scale)
        .with_min_len(256)
        .map(|(p, &s)| {
            let d2 = tree.nearest_one::<kiddo::SquaredEuclidean>(p).distance;
            let reach = EVENT_REACH * s * ev.spacing;
            d2 < reach * reach
        })
        .collect()
}

/// On an uneven start, each new point's position before the relaxation and whether it is near
/// an event (moved by it).
type Local = (Vec<Vec3>, Vec<bool>);

/// The per-point arrays that `drop_close` thins with the points: home patches, origins and, on
/// an uneven start, the [`Local`] arrays.
type Kept<'a> = (
    &'a mut Vec<(usize, [f64; 2])>,
    &'a mut Vec<u32>,
    Option<&'a mut Local>,
);

/// The origin of an inserted point in `resample` (kept points carry their index before it).
const INSERTED: u32 = u32::MAX;

/// A point to insert: its patch, its parameters there and its reference scale.
type Inserted = (usize, [f64; 2], f64);

/// Replace the cloud by its kept points plus the points at `inserted` (patch, parameters), spread
/// them evenly along the surface (no pair closer than `spacing_after` once relaxed, nor than
/// `d_min` at the end) and rebuild the patches.
fn resample(
    ev: &mut Evolver,
    removed: &[bool],
    inserted: &[Inserted],
    d_min: f64,
    spacing_after: f64,
) -> LbResult<()> {
    let scale_before = scales(ev);
    let n = ev.points.len();
    let n_new = n - removed.iter().filter(|&&r| r).count() + inserted.len();
    // New cloud with the normal of every point (for the relaxation and the orientation).
    let geometry = ev.geometry()?;
    let mut points = Vec::with_capacity(n_new);
    let mut normals = Vec::with_capacity(n_new);
    // The patch that carries each new point (its core patch) and its parameters there, and the
    // point it was (`INSERTED` for a new one).
    let mut home = Vec::with_capacity(n_new);
    let mut origin: Vec<u32> = Vec::with_capacity(n_new);
    // Reference scales and start spacings of the new cloud (only where the start was uneven;
    // an inserted point's start spacing is its reference scale).
    let mut scale: Option<Vec<f64>> = scale_before.map(|_| Vec::with_capacity(n_new));
    let mut start: Option<Vec<f64>> = scale_before.map(|_| Vec::with_capacity(n_new));
    let start_before = &ev.start_spacing;
    for i in (0..n).filter(|&i| !removed[i]) {
        points.push(ev.points[i]);
        normals.push(geometry[i].normal);
        let k = ev.core_of[i] as usize;
        home.push((k, ev.patches[k].uv[ev.core_slot[i] as usize]));
        origin.push(i as u32);
        if let (Some(s), Some(before)) = (scale.as_mut(), scale_before) {
            s.push(before[i]);
        }
        if let (Some(r), Some(before)) = (start.as_mut(), scale_before) {
            r.push(start_before.get(i).copied().unwrap_or(before[i]));
        }
    }
    for &(k, uv, si) in inserted {
        let (pos, g) = patch_geometry(&ev.patches[k], &[uv])?;
        points.push(pos[0]);
        normals.push(g[0].normal);
        home.push((k, uv));
        origin.push(INSERTED);
        if let Some(s) = scale.as_mut() {
            s.push(si);
        }
        if let Some(r) = start.as_mut() {
            r.push(si);
        }
    }
    // Each projection starts from the point's parameters of the previous one (warm start).
    let patches_now = &ev.patches;
    let project = |home: &mut (usize, [f64; 2]), x: &Vec3| {
        let (on, uv) = closest_point_uv(&patches_now[home.0], home.1, x);
        home.1 = uv;
        on
    };
    // On an uneven start only the points near an event move (see `relax`); their positions
    // before it are kept for the centroid below.
    let mut local = scale.as_ref().map(|s| {
        let active = near_events(ev, removed, &points, n_new - inserted.len(), s);
        (points.clone(), active)
    });
    relax(
        &mut points,
        &normals,
        RELAX_SWEEPS,
        &mut home,
        scale.as_deref().zip(local.as_ref().map(|l| l.1.as_slice())),
        project,
    );
    // Relaxation spreads points apart, but keep the bounds exact: drop any pair it left below
    // `spacing_after` before the centroid is restored, and below d_min after (removing one point
    // moves the centroid by ~r/N, so restore it again; the shifts are tiny, this ends at once in
    // practice).
    let mut n_close = drop_close(
        &mut points,
        &mut normals,
        (&mut home, &mut origin, local.as_mut()),
        (&mut scale, &mut start),
        spacing_after,
    );
    // The centroid goes back to that of the points before the event by a shift of all points
    // (an even start, or an event that moved nine in ten points), or, where the event moved
    // fewer, to that of the points before the relaxation by shifting only those it moved
    // (`keep_centroid`'s `only`): the relaxation's drift is undone, a removal's or an
    // insertion's own shift of the centroid kept. The shift of all points projects each onto
    // its patch, which moves it by the patch's fit error, up to a spacing on a real mesh's
    // coarse parts (the cow's vertices lost 160 points so in a density control with no motion);
    // spread over the few moved points, the shift to the centroid before the event carried
    // them off the surface (the camel's vertices: 319 points out of the box).
    if local
        .as_ref()
        .is_some_and(|l| 10 * l.1.iter().filter(|&&a| a).count() >= 9 * l.1.len())
    {
        local = None;
    }
    let before_event = centroid(&ev.points);
    for _ in 0..3 {
        let target = local.as_ref().map_or(before_event, |l| centroid(&l.0));
        keep_centroid(
            &mut points,
            &normals,
            &target,
            &mut home,
            local.as_ref().map(|l| l.1.as_slice()),
            project,
        );
        let dropped = drop_close(
            &mut points,
            &mut normals,
            (&mut home, &mut origin, local.as_mut()),
            (&mut scale, &mut start),
            d_min,
        );
        n_close += dropped;
        if dropped == 0 {
            break;
        }
    }
    // A resampled point far outside shows a patch that no longer holds the surface (a coarse or
    // thin part near its collapse): a kept point goes back to where it was, an inserted one is
    // dropped. Refusing the event instead stopped the cow's vertex cloud at its first step of
    // 6.25e-5 (a point of a tip relaxed off its patch), which steps of 1e-4 passed.
    let escaped = super::bounds::outside(
        &ev.points,
        &points,
        RESAMPLE_ESCAPE_SPACINGS * ev.current_spacing.min(ev.spacing),
    );
    if !escaped.is_empty() {
        let mut gone = vec![false; points.len()];
        for &(i, _) in &escaped {
            match origin[i] {
                INSERTED => gone[i] = true,
                o => {
                    let o = o as usize;
                    let k = ev.core_of[o] as usize;
                    points[i] = ev.points[o];
                    normals[i] = geometry[o].normal;
                    home[i] = (k, ev.patches[k].uv[ev.core_slot[o] as usize]);
                }
            }
        }
        n_close += discard(
            &mut points,
            &mut normals,
            (&mut home, &mut origin, None),
            (&mut scale, &mut start),
            &gone,
        );
        n_close += drop_close(
            &mut points,
            &mut normals,
            (&mut home, &mut origin, None),
            (&mut scale, &mut start),
            d_min,
        );
    }
    // Nothing should be left outside; a check all the same (going on without the resampling let
    // the hand's cloud drift out of its box with no error).
    stays_in_box(
        &ev.points,
        &points,
        ev.current_spacing.min(ev.spacing),
        ev.time,
    )?;
    // `home` holds every point's parameters on its patch from its last projection. A point that
    // did not move keeps its values exactly (on an uneven start most do): refitting them at every
    // event smoothed the fields, a little each time. Nothing of `ev` changes before the new
    // patches stand, so a failure leaves the state whole.
    let fields = if ev.fields.is_empty() {
        Vec::new()
    } else {
        let mut fields = transfer_fields(&ev.patches, &ev.fields, &home)?;
        for (new, &i) in origin.iter().enumerate() {
            if i != INSERTED && points[new] == ev.points[i as usize] {
                for (f, before) in fields.iter_mut().zip(&ev.fields) {
                    f[new] = before[i as usize];
                }
            }
        }
        fields
    };
    let (patches, _) = build_patches(&points, &normals, &ev.options.patch)?;
    // In a step of MCF the resampled state is held to the least area reached, like the motion's
    // (tearing.rs): a resampling of parts the patches no longer hold can double the area.
    let mut least = ev.stats.least_area;
    if ev.area_check && least > 0.0 {
        let shares = super::tearing::areas(&patches);
        super::tearing::check(
            &mut least,
            &patches,
            &points,
            &shares,
            ev.time,
            "density control's resampling",
            false,
        )?;
    }
    ev.stats.least_area = least;
    ev.fields = fields;
    ev.stats.points_removed += n_close as u64;
    ev.stats.repatches += 1;
    ev.reference_scale = scale.unwrap_or_else(|| vec![1.0; points.len()]);
    ev.start_spacing = start.unwrap_or_else(|| vec![1.0; points.len()]);
    ev.points = points;
    ev.patches = patches;
    ev.reindex();
    // Measured as every step measures it (nearest members of the core patch: with one-sheet
    // patches a thin part's nearest point across it is no member), or the next step would read
    // the difference of the two measures as growth (the hand gained points while it shrank).
    let near = nearest_in_patches(ev);
    ev.current_spacing = near.iter().map(|&(d, _)| d).sum::<f64>() / near.len().max(1) as f64;
    ev.resampled_spacing = ev.current_spacing;
    Ok(())
}

/// Spacings outside the bounding box of the cloud before resampling from which a resampled point
/// is refused: inserted and relaxed points lie on the patches, so one far outside shows a patch
/// that no longer holds the surface (the coarse hand's fingers sent points 1.6 diagonals out).
/// Half a spacing, not 3: each event measures against the box before it, so events in a row
/// ratcheted the box out. The dino's vertices, thinned at their claws 25 times by t = 4e-4
/// (`thin_collapsing`, 88 events), had 14 points up to 5 spacings out of the start's box by
/// then, and its diagonal had grown from 2 to 2.17 by t = 0.001 under a flow that shrinks it:
/// a relaxed point slid along a patch past a tip by up to a spacing per event. With half a
/// spacing the box held (diagonal 1.97 at 4e-4, 1.92 at 0.001).
const RESAMPLE_ESCAPE_SPACINGS: f64 = 0.5;

fn stays_in_box(before: &[Vec3], after: &[Vec3], spacing: f64, t: f64) -> LbResult<()> {
    let out = super::bounds::outside(before, after, RESAMPLE_ESCAPE_SPACINGS * spacing);
    if out.is_empty() {
        return Ok(());
    }
    Err(crate::error::LbError::Numerical(format!(
        "density control at t = {t:.6} put {} point(s) of the resampled cloud more than {} \
         spacings outside the cloud's bounding box: the patches there no longer hold the surface \
         (a coarse part, or a thin part near its collapse). The state before the step is kept; \
         try density=None, a smaller dt or a denser cloud",
        out.len(),
        RESAMPLE_ESCAPE_SPACINGS
    )))
}

impl Evolver {
    /// Density control on its own (when the steps defer it, see `defer_density`).
    pub fn control_density(&mut self) -> LbResult<()> {
        // After a deferred MCF step its resampling is measured as inside the step (tearing.rs).
        let out = control(self);
        self.area_check = false;
        out
    }

    /// Spread the points evenly along the current surface (tangential relaxation projected onto
    /// the patches, centroid kept; the shape is unchanged) and rebuild the patches. Irregular
    /// samplings give the curvature operator spurious growing modes (redistribute.rs); this
    /// evens them out without removing points (unless two end up closer than `d_min`).
    pub fn redistribute(&mut self) -> LbResult<()> {
        self.area_check = false;
        let removed = vec![false; self.points.len()];
        let d_min = self
            .options
            .density
            .map_or(0.0, |(lo, _)| lo * self.spacing);
        resample(self, &removed, &[], d_min, d_min)
    }
}

/// Keep the entries of `v` whose `drop` flag is false, in order.
fn keep_where<T: Copy>(v: &mut Vec<T>, drop: &[bool]) {
    *v = v
        .iter()
        .zip(drop)
        .filter(|(_, &d)| !d)
        .map(|(x, _)| *x)
        .collect();
}

/// Remove one point of every pair closer than `d_min` (Poisson-disk rule, against the points'
/// reference scales where there are some); returns how many.
fn drop_close(
    points: &mut Vec<Vec3>,
    normals: &mut Vec<Vec3>,
    (home, origin, local): Kept<'_>,
    (scale, start): (&mut Option<Vec<f64>>, &mut Option<Vec<f64>>),
    d_min: f64,
) -> usize {
    let sides = scale.as_ref().map(|_| normals.as_slice());
    // Against the removal scales, as removal itself (`event_scales`).
    let removal: Option<Vec<f64>> = match (scale.as_ref(), start.as_ref()) {
        (Some(s), Some(r)) => Some(s.iter().zip(r).map(|(a, b)| a.min(*b)).collect()),
        (s, _) => s.cloned(),
    };
    let close = thin_scaled(points, d_min, removal.as_deref(), sides);
    discard(
        points,
        normals,
        (home, origin, local),
        (scale, start),
        &close,
    )
}

/// Remove the points flagged in `gone` from the new cloud and every array kept with it; returns
/// how many.
fn discard(
    points: &mut Vec<Vec3>,
    normals: &mut Vec<Vec3>,
    (home, origin, local): Kept<'_>,
    (scale, start): (&mut Option<Vec<f64>>, &mut Option<Vec<f64>>),
    gone: &[bool],
) -> usize {
    let n = gone.iter().filter(|&&g| g).count();
    if n > 0 {
        keep_where(points, gone);
        keep_where(normals, gone);
        keep_where(home, gone);
        keep_where(origin, gone);
        if let Some((before, active)) = local {
            keep_where(before, gone);
            keep_where(active, gone);
        }
        for v in [scale.as_mut(), start.as_mut()].into_iter().flatten() {
            keep_where(v, gone);
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::super::neighbours::nearest;
    use super::super::state::Integrator;
    use super::super::tests::{fibonacci_sphere, options, radius_stats};
    use super::*;
    use crate::geometry::{cross, distance};

    /// Euler options with the Evolver's default patches (cores of 4, overlap 34, sigma 0.3).
    fn default_patches(dt: f64) -> super::super::state::EvolveOptions {
        let mut o = options(dt, Integrator::Euler);
        o.patch.core_size = 4;
        o.patch.overlap = 34;
        o.patch.weights = crate::patch::Weighting::Gaussian { sigma: 0.3 };
        o
    }

    /// The rule for parts finer than the sampling: crossing pairs nearer than `d_min` along
    /// their normals, on a cloud with few thin points, are removed (both points) and the cloud
    /// resampled; a pair at `d_min` or beyond, a cloud mostly thin, or density control off leave
    /// the state untouched for the caller's report.
    #[test]
    fn crossings_finer_than_the_sampling_are_thinned_and_others_left_to_report() {
        use super::super::collapse::Facing;
        let o = default_patches(1e-4);
        let fresh = || Evolver::new(fibonacci_sphere(1200, 1.0), o.clone()).unwrap();
        let d_min = o.density.unwrap().0 * fresh().spacing;
        let pair = |i: u32, j: u32, gap: f64| Facing { i, j, gap };
        let set = |ev: &mut Evolver, crossing: Vec<Facing>, facing: Vec<Facing>| {
            ev.crossings = crossing;
            ev.facing = facing;
        };
        // Two crossing pairs below d_min among 10 facing points: removed, both points of each.
        let mut ev = fresh();
        let facing: Vec<Facing> = (0..5)
            .map(|k| pair(2 * k, 2 * k + 1, 0.5 * d_min))
            .collect();
        set(
            &mut ev,
            vec![pair(0, 1, 0.3 * d_min), pair(4, 5, 0.99 * d_min)],
            facing.clone(),
        );
        let gone = unresolved_crossings(&mut ev).expect("finer than the sampling");
        assert!(ev.crossings.is_empty() && ev.facing.is_empty());
        let marked: Vec<usize> = (0..gone.len()).filter(|&i| gone[i]).collect();
        assert_eq!(marked, vec![0, 1, 4, 5]);
        let (n, removed) = (ev.points.len(), ev.stats.points_removed);
        assert!(thin_collapsing(&mut ev, &gone));
        assert_eq!(ev.stats.collapses_thinned, 1);
        assert!(ev.points.len() <= n - 4 && ev.stats.points_removed >= removed + 4);
        assert_eq!(
            ev.patches.iter().map(|p| p.n_core).sum::<usize>(),
            ev.points.len()
        );
        // One pair at d_min: a part the sampling resolves.
        let mut ev = fresh();
        set(
            &mut ev,
            vec![pair(0, 1, 0.3 * d_min), pair(4, 5, d_min)],
            facing.clone(),
        );
        assert!(unresolved_crossings(&mut ev).is_none());
        // More than a quarter of the points thin: the surface as a whole is.
        let mut ev = fresh();
        let many: Vec<Facing> = (0..160)
            .map(|k| pair(2 * k, 2 * k + 1, 0.5 * d_min))
            .collect();
        set(&mut ev, vec![pair(0, 1, 0.3 * d_min)], many);
        assert!(unresolved_crossings(&mut ev).is_none());
        // Without density control nothing is thinned.
        let mut off = o.clone();
        off.density = None;
        let mut ev = Evolver::new(fibonacci_sphere(1200, 1.0), off).unwrap();
        set(&mut ev, vec![pair(0, 1, 0.3 * d_min)], facing);
        assert!(unresolved_crossings(&mut ev).is_none());
        assert!(!thin_collapsing(&mut ev, &[true; 2]));
    }

    /// The per-patch nearest neighbours are the cloud's on an unevenly sampled ellipsoid, at
    /// construction and after mean curvature flow has moved it.
    #[test]
    fn nearest_in_patches_matches_the_global_search() {
        let mut o = default_patches(2e-4);
        o.deviation_tol = f64::INFINITY;
        let cloud = fibonacci_sphere(2500, 1.0)
            .into_iter()
            .map(|p| [2.0 * p[0], p[1], 1.5 * p[2]])
            .collect();
        let mut ev = Evolver::new(cloud, o).unwrap();
        let law = super::super::law::Law::MeanCurvature { scale: 1.0 };
        for round in 0..2 {
            let (global, local) = (nearest(&ev.points), nearest_in_patches(&ev));
            for (i, (a, b)) in global.iter().zip(&local).enumerate() {
                assert!(a.0 == b.0, "round {round}, point {i}: {a:?} vs {b:?}");
            }
            for _ in 0..20 {
                ev.step(&law, None).unwrap();
            }
        }
    }

    /// The nearest neighbours that a restoration measures on the way (cached projector, and the
    /// Gauss–Seidel path of refined nets) equal the separate per-patch search, bit for bit.
    #[test]
    fn restoration_measures_the_same_nearest_neighbours() {
        use super::super::refine::restore;
        use super::super::state::Solver;
        let cloud: Vec<Vec3> = fibonacci_sphere(1500, 1.0)
            .into_iter()
            .map(|p| [2.0 * p[0], p[1], 1.5 * p[2]])
            .collect();
        let law = super::super::law::Law::MeanCurvature { scale: 1.0 };
        for solver in [Solver::Direct, Solver::GaussSeidel] {
            let mut o = default_patches(2e-4);
            o.solver = solver;
            let mut ev = Evolver::new(cloud.clone(), o).unwrap();
            for _ in 0..3 {
                ev.step(&law, None).unwrap();
            }
            // Move the points off their nets, then restore with the measurement.
            ev.points.iter_mut().for_each(|p| p[0] *= 1.0 + 1e-4);
            let total = ev.patches.iter().map(|p| p.n_core).sum();
            let mut cores = vec![(f64::NAN, 0u32); total];
            let tol = ev.interp_tolerance();
            restore(
                &ev.points,
                &mut ev.patches,
                tol,
                solver,
                200,
                true,
                Some(&mut cores),
            );
            let measured = super::super::stage::gather_cores(&ev, &cores);
            let separate = nearest_in_patches(&ev);
            assert_eq!(measured.len(), ev.points.len());
            for (i, (a, b)) in measured.iter().zip(&separate).enumerate() {
                assert!(
                    a.0 == b.0 && a.1 == b.1,
                    "{solver:?}, point {i}: {a:?} vs {b:?}"
                );
            }
        }
    }

    /// Removal keeps its margin through the relaxation: after each event of a sphere shrinking
    /// in stages (as under mean curvature flow) no pair is left near `d_min`, so the next event
    /// waits until the cloud has shrunk by the margin (the centroid shift after the last drop
    /// still moves points, by a small fraction of the spacing; figures: BENCHMARKS.md, "Rust core
    /// comments").
    #[test]
    fn removal_keeps_the_thinning_margin() {
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let mut ev = Evolver::new(fibonacci_sphere(3000, 1.0), o).unwrap();
        let d_min = 0.7 * ev.spacing;
        let closest = |ev: &Evolver| {
            nearest(&ev.points)
                .iter()
                .map(|&(d, _)| d)
                .fold(f64::INFINITY, f64::min)
        };
        for round in 0..3 {
            // Shrink until the closest pair is 3% below d_min (a few points go).
            let factor = 0.97 * d_min / closest(&ev);
            let shrunk = ev.points.iter().map(|p| p.map(|x| factor * x)).collect();
            ev.set_positions(shrunk).unwrap();
            control(&mut ev).unwrap();
            assert_eq!(ev.stats.repatches, round + 1);
            let (after, margin) = (closest(&ev), THINNING * d_min);
            assert!(
                after >= 0.999 * margin,
                "round {round}: closest pair {after:.4e}, margin {margin:.4e}"
            );
        }
    }

    /// A sphere shrunk below `d_min` everywhere (the uniform-shrink case of mean curvature flow):
    /// thinning, relaxation and re-patching keep every point on the sphere and even the spacing.
    #[test]
    fn density_event_keeps_the_sphere() {
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let mut ev = Evolver::new(fibonacci_sphere(3000, 1.0), o).unwrap();
        let shrunk: Vec<Vec3> = ev
            .points
            .iter()
            .map(|p| [0.68 * p[0], 0.68 * p[1], 0.68 * p[2]])
            .collect();
        ev.set_positions(shrunk).unwrap();
        // Fields: a linear function of position and a constant.
        ev.fields = vec![
            ev.points.iter().map(|p| p[0] + 2.0 * p[1] - p[2]).collect(),
            vec![1.0; ev.points.len()],
        ];
        control(&mut ev).unwrap();
        assert!(ev.fields.iter().all(|f| f.len() == ev.points.len()));
        let field_error = ev
            .points
            .iter()
            .zip(&ev.fields[0])
            .map(|(p, f)| (f - (p[0] + 2.0 * p[1] - p[2])).abs())
            .fold(0.0, f64::max);
        assert!(field_error < 1e-5, "field error {field_error}");
        assert!(ev.fields[1].iter().all(|&c| (c - 1.0).abs() < 1e-8));
        assert!(ev.points.len() < 3000 && ev.stats.repatches == 1);
        let worst = ev
            .points
            .iter()
            .map(|p| (crate::geometry::norm(p) / 0.68 - 1.0).abs())
            .fold(0.0, f64::max);
        let (_, spread) = radius_stats(&ev.points);
        eprintln!(
            "{} points, largest radius error {worst:.2e}, spread {spread:.2e}",
            ev.points.len()
        );
        assert!(worst < 1e-5, "radius error {worst}");
        assert!(spread < 1e-5, "spread {spread}");
        let near = nearest(&ev.points);
        let margin = THINNING * 0.7 * ev.spacing;
        assert!(near.iter().all(|&(d, _)| d >= 0.999 * margin));
        // The per-patch search finds every point's nearest neighbour in the cloud.
        let local = nearest_in_patches(&ev);
        for (i, (a, b)) in near.iter().zip(&local).enumerate() {
            assert!(
                (a.0 - b.0).abs() <= 1e-15 * a.0,
                "point {i}: {a:?} vs {b:?}"
            );
        }
    }

    /// A sphere whose upper half is sampled twice as finely as its lower half (four times the
    /// density), as a mesh's vertices are denser where the shape is finer.
    fn two_density_sphere() -> Vec<Vec3> {
        sphere_of_two_densities(1500, 6000)
    }

    /// The unit sphere: below `z = 0` the points of a `lower`-point Fibonacci sphere, above it
    /// those of an `upper`-point one.
    fn sphere_of_two_densities(lower: usize, upper: usize) -> Vec<Vec3> {
        let mut cloud: Vec<Vec3> = fibonacci_sphere(lower, 1.0)
            .into_iter()
            .filter(|p| p[2] < 0.0)
            .collect();
        cloud.extend(
            fibonacci_sphere(upper, 1.0)
                .into_iter()
                .filter(|p| p[2] >= 0.0),
        );
        cloud
    }

    /// An even start keeps one global spacing (every reference scale 1, the global rule bit for
    /// bit); an uneven one is held to its own density: the start's event touches only the
    /// seam's close pairs (with the global spacing it thinned 8 % of the points), and a
    /// shrink thins both halves alike, so the upper half keeps about four times the lower's
    /// points.
    #[test]
    fn an_uneven_start_is_held_to_its_own_density() {
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let even = Evolver::new(fibonacci_sphere(3000, 1.0), o.clone()).unwrap();
        assert!(even.reference_scale.iter().all(|&s| s == 1.0));
        let mut ev = Evolver::new(two_density_sphere(), o).unwrap();
        let upper = |ev: &Evolver| ev.points.iter().filter(|p| p[2] >= 0.05).count();
        let lower = |ev: &Evolver| ev.points.iter().filter(|p| p[2] <= -0.05).count();
        let ratio0 = upper(&ev) as f64 / lower(&ev) as f64;
        let (s_up, s_low): (Vec<f64>, Vec<f64>) = (
            (0..ev.points.len())
                .filter(|&i| ev.points[i][2] > 0.3)
                .map(|i| ev.reference_scale[i])
                .collect(),
            (0..ev.points.len())
                .filter(|&i| ev.points[i][2] < -0.3)
                .map(|i| ev.reference_scale[i])
                .collect(),
        );
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        // Spacings 1 : 2 between the halves.
        let spacing_ratio = mean(&s_low) / mean(&s_up);
        assert!(
            (1.7..2.3).contains(&spacing_ratio),
            "reference spacings lower / upper {spacing_ratio}"
        );
        let n0 = ev.points.len();
        control(&mut ev).unwrap();
        let n1 = ev.points.len();
        assert!(
            n1 as f64 > 0.98 * n0 as f64,
            "{n0} -> {n1} points at the start"
        );
        let shrunk: Vec<Vec3> = ev.points.iter().map(|p| p.map(|x| 0.68 * x)).collect();
        ev.set_positions(shrunk).unwrap();
        let events = ev.stats.repatches;
        control(&mut ev).unwrap();
        assert_eq!(ev.stats.repatches, events + 1);
        assert!((ev.points.len() as f64) < 0.8 * n1 as f64);
        let ratio = upper(&ev) as f64 / lower(&ev) as f64;
        assert!(
            (ratio / ratio0 - 1.0).abs() < 0.2,
            "upper / lower points {ratio0:.2} before, {ratio:.2} after"
        );
        let worst = ev
            .points
            .iter()
            .map(|p| (crate::geometry::norm(p) / 0.68 - 1.0).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "radius error {worst}");
        // The kept and the relaxed points carry their scales.
        assert_eq!(ev.reference_scale.len(), ev.points.len());
    }

    /// The projections of a relaxation never end farther from their targets than they start: on a
    /// sphere sampled three times more finely on one half (the CI draw where one did, and put a
    /// relaxed point 0.16 off the sphere), every member of every patch is pushed tangentially by
    /// up to a spacing in eight directions and projected from its parameters, as `relax` does.
    #[test]
    fn a_projection_onto_a_patch_never_moves_away_from_its_target() {
        let cloud = sphere_of_two_densities(700, 6300);
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let ev = Evolver::new(cloud, o).unwrap();
        let coarse = (4.0 * std::f64::consts::PI / 700.0).sqrt();
        let (mut worst, mut tried, mut far) = (0.0f64, 0usize, 0.0f64);
        for p in &ev.patches {
            for (m, &i) in p.members.iter().enumerate() {
                let x0 = ev.points[i as usize];
                let unit = |v: Vec3| v.map(|c| c / crate::geometry::norm(&v));
                let n = unit(x0);
                // A tangent basis at the point.
                let a = if n[0].abs() < 0.9 {
                    [1.0, 0.0, 0.0]
                } else {
                    [0.0, 1.0, 0.0]
                };
                let t1 = unit(cross(&n, &a));
                let t2 = cross(&n, &t1);
                for k in 0..8 {
                    let th = k as f64 * std::f64::consts::FRAC_PI_4;
                    let step = coarse * (0.25 + 0.75 * (k % 2) as f64);
                    let x: Vec3 = std::array::from_fn(|d| {
                        x0[d] + step * (th.cos() * t1[d] + th.sin() * t2[d])
                    });
                    let start = p.surface.point_and_tangents(p.uv[m][0], p.uv[m][1])[0];
                    let (on, _) = closest_point_uv(p, p.uv[m], &x);
                    let (d_start, d_end) = (distance(&start, &x), distance(&on, &x));
                    worst = worst.max(d_end / d_start - 1.0);
                    far = far.max(d_end);
                    tried += 1;
                }
            }
        }
        assert!(tried > 100_000, "{tried} projections");
        assert!(
            worst <= 1e-5, // (a step may read up to `FARTHER` of the squared distance farther)
            "a projection ended {worst:.3e} of its start's distance farther from its target (the \
             farthest end {far:.3e}; spacing {coarse:.3e})"
        );
    }

    /// `n` points uniformly at random on the torus of radii `big`, `small` (by area: rejection on
    /// `(big + small cos phi) / (big + small)`), from a fixed seed.
    fn random_torus(n: usize, big: f64, small: f64) -> Vec<Vec3> {
        let mut uniform = crate::geometry::uniform_stream(0x9e37_79b9_7f4a_7c15_u64);
        let tau = std::f64::consts::TAU;
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let (theta, phi, keep) = (tau * uniform(), tau * uniform(), uniform());
            if keep * (big + small) <= big + small * phi.cos() {
                let ring = big + small * phi.cos();
                out.push([ring * theta.cos(), ring * theta.sin(), small * phi.sin()]);
            }
        }
        out
    }

    /// On an uneven start no density event happens before the flow moves the points where the
    /// sampling is coarse for the curvature: a randomly sampled thin torus (tube radius 0.05,
    /// about 3 nearest-neighbour spacings; every patch's normals turn past
    /// `reference::UNDER_RESOLVED_COS`) keeps
    /// its close and wide pairs, the start's own resolution (`reference::start_spacing`). With
    /// the patch's spacing alone its close pairs were thinned at once. (About one draw in ten
    /// counts as even, every patch's spacing within `EVEN_BAND`, and keeps the global rule.)
    #[test]
    fn an_under_resolved_uneven_start_has_no_density_event_before_it_moves() {
        let mut o = default_patches(1e-4);
        o.density = Some((0.7, 2.0));
        let mut ev = Evolver::new(random_torus(1500, 1.0, 0.05), o).unwrap();
        assert!(scales(&ev).is_some(), "a random sampling is uneven");
        let before = ev.points.clone();
        control(&mut ev).unwrap();
        assert_eq!(ev.stats.repatches, 0);
        assert_eq!(ev.stats.points_removed + ev.stats.points_inserted, 0);
        assert_eq!(ev.points, before);
    }

    /// The unit-sphere points with the cap `z < -0.85` pulled halfway towards its pole (a local
    /// crowding that a density event thins).
    fn squeeze_cap(points: &[Vec3]) -> Vec<Vec3> {
        points
            .iter()
            .map(|p| {
                if p[2] < -0.85 {
                    let (x, y) = (0.5 * p[0], 0.5 * p[1]);
                    [x, y, -(1.0 - x * x - y * y).sqrt()]
                } else {
                    *p
                }
            })
            .collect()
    }

    /// A density event on an uneven start moves only the points near it, and the points it does
    /// not move keep their fields' values bit for bit (a refit at every event smoothed them).
    #[test]
    fn an_event_keeps_the_fields_of_the_points_it_does_not_move() {
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let mut ev = Evolver::new(two_density_sphere(), o).unwrap();
        ev.fields = vec![ev
            .points
            .iter()
            .map(|p| (3.0 * p[0]).sin() + p[1] * p[2])
            .collect()];
        // Squeeze a cap of the coarse half towards its pole: a local removal.
        ev.set_positions(squeeze_cap(&ev.points)).unwrap();
        let (before, values) = (ev.points.clone(), ev.fields[0].clone());
        control(&mut ev).unwrap();
        assert_eq!(ev.stats.repatches, 1);
        assert!(ev.stats.points_removed > 0);
        let old: std::collections::HashMap<[u64; 3], usize> = before
            .iter()
            .enumerate()
            .map(|(i, p)| (p.map(f64::to_bits), i))
            .collect();
        let mut kept = 0;
        for (p, &v) in ev.points.iter().zip(&ev.fields[0]) {
            if let Some(&i) = old.get(&p.map(f64::to_bits)) {
                assert_eq!(v.to_bits(), values[i].to_bits(), "point {i}");
                kept += 1;
            }
        }
        assert!(
            kept > ev.points.len() / 2,
            "{kept} of {} unmoved",
            ev.points.len()
        );
    }

    /// A resampled point that a broken patch carries far outside the box goes back to where it
    /// was (an inserted one is dropped) instead of refusing the event: here the patches around
    /// a squeezed cap get nets blown up tenfold, so the relaxation's projections leave the box.
    #[test]
    fn an_escaped_resampled_point_goes_back_instead_of_failing_the_event() {
        let mut o = default_patches(1e-3);
        o.density = Some((0.7, 2.0));
        let mut ev = Evolver::new(two_density_sphere(), o).unwrap();
        ev.set_positions(squeeze_cap(&ev.points)).unwrap();
        for i in 0..ev.points.len() {
            if ev.points[i][2] < -0.7 {
                let k = ev.core_of[i] as usize;
                ev.patches[k].surface.c.iter_mut().for_each(|c| *c *= 10.0);
            }
        }
        let before = ev.points.clone();
        control(&mut ev).unwrap();
        assert!(ev.stats.points_removed > 0);
        let out = super::super::bounds::outside(
            &before,
            &ev.points,
            RESAMPLE_ESCAPE_SPACINGS * ev.spacing,
        );
        assert!(out.is_empty(), "{} points outside", out.len());
    }

    #[test]
    fn a_resampled_point_far_outside_the_box_is_refused_with_the_time() {
        let before: Vec<Vec3> = vec![[0.0; 3], [1.0, 1.0, 1.0]];
        // Half a spacing of slack (RESAMPLE_ESCAPE_SPACINGS): 0.4 spacings out pass, 0.7 do not.
        assert!(stays_in_box(&before, &[[1.04, 0.5, 0.5]], 0.1, 0.0).is_ok());
        let e = stays_in_box(&before, &[[0.5, 0.5, 1.07]], 0.1, 0.25).unwrap_err();
        assert!(e.to_string().contains("t = 0.25"), "{e}");
        assert!(stays_in_box(&before, &[[f64::NAN, 0.5, 0.5]], 0.1, 0.0).is_err());
    }
}
