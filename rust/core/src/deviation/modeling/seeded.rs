//! Closest points on a model whose faces share their parameters with the design's (an as-built
//! model fitted on the design's own parameters), started from each point's closest point on the
//! design: Newton on the face from the design foot's (u, v), and, where an edge of the model is
//! near, on that edge's curve and on the faces that use it (from its pcurves). No tessellation
//! and no search over all faces: one Newton per point far from the edges.
use nalgebra::Point3;

use super::raster::TrimRaster;
use crate::design::Design;
use crate::deviation::project::{project_curve, project_surface};
use crate::local::SpatialIndex;
use crate::Result;

/// Newton stops once the 3-D step is below this (mm): converging quadratically, the foot is
/// then good to about 1e-14 mm and the distance to far better than the f32 it is kept in.
const NEWTON_TOL: f64 = 1e-7;
/// [`foot_near`] stops once its next step `s` would change the distance `d` by less than this
/// (mm; the change is about s² / 2d, and at most s): far below the f32 the distances are kept
/// in (6e-8 mm at 1 mm).
const NEAR_TOL: f64 = 1e-8;
/// [`foot_near`]'s last step, taken without derivatives, is shorter than this (mm).
const LAST_STEP: f64 = 1e-3;

/// The model's faces with their trim regions and an index of its edges.
pub(crate) struct SeededModel<'a> {
    model: &'a Design,
    trims: &'a [TrimRaster<'a>],
    /// Samples of the edges that bound faces (seams and degenerate edges left out).
    samples: Vec<(u32, f64)>,
    index: Option<SpatialIndex>,
    /// Per edge: (face, wire, use) of each of its non-seam uses.
    uses: Vec<Vec<(u32, u32, u32)>>,
    /// Per edge: its curve closes on itself (a circle), so a foot held at one end of the range
    /// may lie just past the other.
    closed: Vec<bool>,
    /// Largest gap between the edge samples along their curve (mm).
    step: f64,
    /// Cells near an edge sample.
    near: NearGrid,
}

/// A bit per cell of a grid over the edge samples' box: set on every cell within one cell of
/// a sample's, so a point in a clear cell is farther than one cell size from every sample.
struct NearGrid {
    origin: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    bits: Vec<u64>,
}

impl NearGrid {
    /// Cells of `cell` (mm) or larger, at most 2^26 of them.
    fn new(points: &[Point3<f64>], cell: f64) -> NearGrid {
        let empty = NearGrid { origin: Point3::origin(), cell: f64::INFINITY, dims: [0; 3], bits: Vec::new() };
        if points.is_empty() || !(cell > 0.0 && cell.is_finite()) {
            return empty;
        }
        let (mut lo, mut hi) = (points[0], points[0]);
        for p in points {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let mut cell = cell;
        let ext = hi - lo;
        let count = |c: f64| ext.iter().map(|e| (e / c).floor() as usize + 3).product::<usize>();
        while count(cell) > 1 << 26 {
            cell *= 1.5;
        }
        let origin = lo - nalgebra::Vector3::repeat(cell);
        let dims = [0, 1, 2].map(|k| (ext[k] / cell).floor() as usize + 3);
        let mut g = NearGrid { origin, cell, dims, bits: vec![0; (dims[0] * dims[1] * dims[2]).div_ceil(64)] };
        for p in points {
            // A sample's cell is never on the border (the box is padded by a cell).
            let c = g.cell_of(p).unwrap_or([1, 1, 1]).map(|x| x.max(1));
            let c = [0, 1, 2].map(|k| c[k].min(g.dims[k] - 2));
            for dz in 0..3 {
                for dy in 0..3 {
                    for dx in 0..3 {
                        let k = (c[0] + dx - 1) + g.dims[0] * ((c[1] + dy - 1) + g.dims[1] * (c[2] + dz - 1));
                        g.bits[k / 64] |= 1 << (k % 64);
                    }
                }
            }
        }
        g
    }

    fn cell_of(&self, p: &Point3<f64>) -> Option<[usize; 3]> {
        let q = (p - self.origin) / self.cell;
        let c = [q.x, q.y, q.z];
        (0..3).all(|k| c[k] >= 0.0 && c[k] < self.dims[k] as f64).then(|| c.map(|x| x as usize))
    }

    /// True when no edge sample is within one cell size of `p`.
    fn clear(&self, p: &Point3<f64>) -> bool {
        match self.cell_of(p) {
            None => true,
            Some(c) => {
                let k = c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2]);
                self.bits[k / 64] & (1 << (k % 64)) == 0
            }
        }
    }
}

impl<'a> SeededModel<'a> {
    /// Samples the model's boundary edges at most `step` apart (mm).
    ///
    /// # Errors
    /// [`crate::Error::InvalidInput`] for a non-finite edge curve.
    pub(crate) fn new(model: &'a Design, trims: &'a [TrimRaster<'a>], step: f64) -> Result<Self> {
        let mut uses = vec![Vec::new(); model.edges.len()];
        let mut seam = vec![false; model.edges.len()];
        for (fi, f) in model.faces.iter().enumerate() {
            for (wi, w) in f.wires.iter().enumerate() {
                for (ui, u) in w.edges.iter().enumerate() {
                    let Some(e) = uses.get_mut(u.edge) else { continue };
                    if u.seam {
                        seam[u.edge] = true;
                    } else {
                        e.push((fi as u32, wi as u32, ui as u32));
                    }
                }
            }
        }
        let mut samples = Vec::new();
        let mut points = Vec::new();
        let mut gap: f64 = 0.0;
        let mut closed = vec![false; model.edges.len()];
        for (ei, e) in model.edges.iter().enumerate() {
            let Some(c) = e.curve.as_ref().filter(|_| !seam[ei] && !e.degenerate) else { continue };
            let [a, b] = e.range;
            // The count from the longest of 64 chords, so that no stretch is sparser than `step`.
            let probe: Vec<Point3<f64>> = (0..=64).map(|k| c.point(a + (b - a) * k as f64 / 64.0)).collect();
            let longest = probe.windows(2).map(|w| (w[1] - w[0]).norm()).fold(0.0, f64::max);
            closed[ei] = (probe[0] - probe[64]).norm() <= 1e-9 * (1.0 + 64.0 * longest);
            let n = ((64.0 * longest / step).ceil() as usize).clamp(1, 1 << 22);
            let mut prev: Option<Point3<f64>> = None;
            for k in 0..=n {
                let t = a + (b - a) * k as f64 / n as f64;
                let q = c.point(t);
                if let Some(p) = prev {
                    gap = gap.max((q - p).norm());
                }
                prev = Some(q);
                samples.push((ei as u32, t));
                points.push(q);
            }
        }
        let index = if points.is_empty() { None } else { Some(SpatialIndex::new(&points)?) };
        let step = gap.max(1e-9);
        // The reach 2 d + step is below two steps for d up to half a step (a few noise σ).
        let near = NearGrid::new(&points, 2.0 * step);
        Ok(SeededModel { model, trims, samples, index, uses, closed, step, near })
    }

    /// Bytes held by the edge index.
    pub(crate) fn bytes(&self) -> usize {
        self.samples.capacity() * 16 + self.index.as_ref().map_or(0, |i| i.len() * 40) + self.near.bits.capacity() * 8
    }

    /// Distance from `p` to the model (mm) when within `max_distance`, starting on model face
    /// `seed.0` at `seed.1` (the design foot's parameters); None for a point with no seed
    /// searches the edges within `max_distance` only.
    ///
    /// The nearest of: the seed face's foot (when inside its trim), and for every edge within
    /// 2 d + step of `p` (d: the seed face's distance, or the best so far), the edge's own foot
    /// and the feet on the faces using it. An adjacent face closer than the seed face meets it
    /// at an edge within that reach wherever the faces meet at 60° or more.
    pub(crate) fn distance(&self, p: &Point3<f64>, seed: Option<(usize, [f64; 2])>, max_distance: f64) -> Option<f64> {
        let faces = &self.model.faces;
        let mut best = f64::INFINITY;
        let mut reach = max_distance;
        if let Some((f, uv)) = seed {
            let (d, uv, stationary) = match foot_near(&faces[f].surface, p, uv) {
                Some((d, uv)) => (d, uv, true),
                None => {
                    let foot = project_surface(&faces[f].surface, p, uv, NEWTON_TOL);
                    (foot.dist2.sqrt(), foot.uv, foot.stationary)
                }
            };
            if stationary && self.trims[f].contains(uv) {
                best = d;
            }
            reach = d;
        }
        let cap = max_distance + self.step;
        let mut r = (2.0 * reach + self.step).min(cap);
        let mut seeded: Vec<u32> = Vec::new();
        while let Some(index) = &self.index {
            // Most points are far from every edge: a bit, or one bounded nearest query, tells.
            if (r <= self.near.cell && self.near.clear(p)) || index.nearest_within(p, r).is_none() {
                if best.is_finite() || r >= cap {
                    break;
                }
                r = cap;
                continue;
            }
            let mut done_edge: Vec<u32> = Vec::new();
            for (k, _) in index.within(p, r) {
                let (e, t) = self.samples[k as usize];
                if done_edge.contains(&e) {
                    continue;
                }
                done_edge.push(e);
                let edge = &self.model.edges[e as usize];
                if let Some(c) = &edge.curve {
                    let [a, b] = edge.range;
                    let foot = project_curve(c, p, t, edge.range, NEWTON_TOL);
                    best = best.min(foot.dist2.sqrt());
                    if self.closed[e as usize] && (foot.t <= a || foot.t >= b) {
                        let other = if foot.t <= a { b } else { a };
                        best = best.min(project_curve(c, p, other, edge.range, NEWTON_TOL).dist2.sqrt());
                    }
                }
                for &(g, w, u) in &self.uses[e as usize] {
                    // One start per face and point: the nearest edge sample's.
                    if seeded.contains(&g) {
                        continue;
                    }
                    seeded.push(g);
                    let face = &faces[g as usize];
                    let pc = &face.wires[w as usize].edges[u as usize].pcurve;
                    let s = pc.point(t);
                    let foot = project_surface(&face.surface, p, [s.x, s.y], NEWTON_TOL);
                    if foot.stationary && self.trims[g as usize].contains(foot.uv) {
                        best = best.min(foot.dist2.sqrt());
                    }
                }
            }
            // Wider when the nearest so far could be beaten by an edge beyond the reach.
            let want = if best.is_finite() { (2.0 * best + self.step).min(cap) } else { cap };
            if want <= r {
                break;
            }
            r = want;
        }
        (best <= max_distance).then_some(best)
    }
}

/// Newton for the foot of `p` on `s` from a start close to it (the design foot's parameters
/// on a model fitted on them): full Hessian steps, no line search. It stops once the next step
/// would change the distance by less than [`NEAR_TOL`], without taking it; a step shorter than
/// [`LAST_STEP`] is the last, taken with a point evaluation only (quadratic convergence leaves
/// the foot off by about κ · step², 1e-6 mm at a curvature of 1/mm, and the distance, always
/// from a point of the surface, long by far less). Usually two derivative evaluations and one
/// point. None when a step does not descend, leaves a non-periodic domain, or the Hessian is
/// not positive definite: then [`project_surface`] decides.
fn foot_near(s: &crate::nurbs::BSplineSurface, p: &Point3<f64>, uv0: [f64; 2]) -> Option<(f64, [f64; 2])> {
    let [u0, u1, v0, v1] = s.domain();
    let (mut u, mut v) = s.normalize_params(uv0[0], uv0[1]);
    let mut d = s.derivatives(u, v);
    let mut f = (d.point - p).norm_squared();
    for _ in 0..8 {
        let r = d.point - p;
        let (gu, gv) = (r.dot(&d.du), r.dot(&d.dv));
        let a = d.du.dot(&d.du) + r.dot(&d.duu);
        let b = d.du.dot(&d.dv) + r.dot(&d.duv);
        let c = d.dv.dot(&d.dv) + r.dot(&d.dvv);
        let det = a * c - b * b;
        if !(a > 0.0 && det > 1e-12 * a * c) {
            return None;
        }
        let (du, dv) = ((-gu * c + gv * b) / det, (gu * b - gv * a) / det);
        let step2 = (d.du * du + d.dv * dv).norm_squared();
        if step2 <= 2.0 * NEAR_TOL * f.sqrt() || step2 <= NEAR_TOL * NEAR_TOL {
            return Some((f.sqrt(), [u, v]));
        }
        let (nu, nv) = (u + du, v + dv);
        if (!s.periodic_u && !(u0..=u1).contains(&nu)) || (!s.periodic_v && !(v0..=v1).contains(&nv)) {
            return None;
        }
        let (nu, nv) = s.normalize_params(nu, nv);
        if step2 <= LAST_STEP * LAST_STEP {
            let nf = (s.point(nu, nv) - p).norm_squared();
            return (nf <= f * (1.0 + 1e-12) + 1e-24).then(|| (nf.sqrt(), [nu, nv]));
        }
        let nd = s.derivatives(nu, nv);
        let nf = (nd.point - p).norm_squared();
        if !(nf <= f * (1.0 + 1e-12) + 1e-24) {
            return None;
        }
        (u, v, d, f) = (nu, nv, nd, nf);
    }
    None
}
