//! Reverse modeling with the CAD prior (seed 001 §3.3–3.4): the registered scan segmented by the
//! design's faces, one B-spline surface fitted per face on the design's own parameters, and the
//! faces joined along as-built edges that follow the design topology.
//!
//! 1. **Segmentation** ([`crate::segment`]) and, per assigned point, its exact foot and signed
//!    distance on its face.
//! 2. **Grid-point offset** ([`grid`]): a grid of mesh size `mesh` on each face's parameters,
//!    each grid point moved along the design normal onto the scan by a robust local plane fit,
//!    taken where its points are centred (first on a grid of twice the mesh, which stands when
//!    it settles the field below).
//! 3. **Offset field** ([`field`]): per face, a bicubic B-spline d(u, v) fitted to the grid
//!    offsets with a fairing term; its spans are cut in two where the points' residuals still
//!    hold structure the noise cannot explain (only the spans under it: a narrow bump gets fine
//!    spans without the rest of the face paying for them), while the control points keep at
//!    least `points_per_control` scan points each (around a closed direction, at least 6 spans
//!    where the points allow).
//! 4. **Edges** ([`joint`], [`edges`]): the faces joined by tangent edges are fitted together,
//!    asked to agree along those edges; the edges then get a shared boundary, each face's say
//!    weighted by its precision there (faces refitted to it, G1); vertices and sharp edges come
//!    from intersecting the neighbouring offset surfaces.
//! 5. **Surfaces** ([`surface`]): each face's offset surface O = S + d n as a B-spline of degrees
//!    `degree` (bicubic by default) on the design's parameters, grown past the design's edges as far as the as-built edges
//!    reach; each edge's curve interpolates its samples and each pcurve the samples' feet on
//!    its face (the design's pcurves recomputed on the as-built surfaces).
//!
//! A face may have its own mesh size and degrees (`overrides`, [`FaceOverride`]); the edges
//! follow the run's mesh.
//!
//! The result is the as-built model as [`Design`] data (same faces, edges, vertices and wires, or
//! those of the faces selected by `faces`; new surfaces, edge curves, pcurves, vertex positions
//! and tolerances), which the OCCT bridge turns into a sewn shell or solid.
mod edges;
mod field;
mod grid;
mod joint;
mod offset;
mod surface;

use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::design::{Design, EdgeContinuity, SurfaceKind};
use crate::deviation::DeviationModel;
use crate::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation, SpatialIndex};
use crate::segment::{segment_with, SegmentParams, Segmentation};
use crate::{Error, Progress, Result};
use edges::{Constraint, FacePrecision};
use field::{Axis, FieldFit, SplineField};
use grid::{FacePoint, GridValue};
use offset::{BaseSurface, OffsetFace};

/// Parameters of [`rebuild`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RebuildParams {
    /// The segmentation by design faces.
    pub segment: SegmentParams,
    /// Grid mesh size (mm), kept as given; 0 = `mesh_spacings` × the scan's point spacing, but
    /// no finer on a face than an eighth of the finest span its field may take (its length /
    /// `max_spans`). Default 0.
    pub mesh: f64,
    /// Grid mesh size in point spacings when `mesh` is 0. Default 2.
    pub mesh_spacings: f64,
    /// Radius of a grid point's local fit, in point spacings (at least 0.75 mesh). Default 2.5.
    pub radius_spacings: f64,
    /// Fewest scan points a grid point's fit needs. Default 12.
    pub min_grid_points: usize,
    /// Fewest scan points per control value of a face's offset field in its first fit (the
    /// shared boundary of its tangent edges may refine it further). Default 25.
    pub points_per_control: f64,
    /// Most spans of an offset field per direction. Default 96: short waves (10-20 mm on a
    /// 100 mm face) met their tangent edges' shared boundary only past 48, and stayed at RMS
    /// 0.24 σ of the truth there.
    pub max_spans: usize,
    /// Fairing weight of the offset fields (relative). Default 1e-3.
    pub fairing: f64,
    /// Largest distance between a face's B-spline and its as-built offset surface (mm).
    /// Default 1e-4.
    pub surface_tolerance: f64,
    /// Most spans of a face's B-spline per direction. Default 128.
    pub max_surface_spans: usize,
    /// Degrees (u, v) of the faces' B-spline surfaces, 2 to 9 each. Default (3, 3).
    pub degree: [usize; 2],
    /// Ids of the design faces to rebuild; empty (the default) = all. The scan is still
    /// segmented by every face, so that the points of the faces left out stay out of the
    /// others' fits; the model then has only these faces (an open shell unless they close a
    /// solid), on the edges they use.
    pub faces: Vec<usize>,
    /// Faces whose mesh size or degrees differ from the run's, each face once.
    pub overrides: Vec<FaceOverride>,
}

/// The settings of one face that differ from the run's ([`RebuildParams::overrides`]): a finer
/// grid on a narrow face, a higher degree on one with more shape. `None` keeps the run's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceOverride {
    /// Design face id.
    pub face: usize,
    /// Grid mesh size of this face (mm), kept as given.
    #[serde(default)]
    pub mesh: Option<f64>,
    /// Grid mesh size of this face in point spacings (as [`RebuildParams::mesh_spacings`]),
    /// when `mesh` is not given.
    #[serde(default)]
    pub mesh_spacings: Option<f64>,
    /// Degrees (u, v) of this face's B-spline surface, 2 to 9 each.
    #[serde(default)]
    pub degree: Option<[usize; 2]>,
}

impl Default for RebuildParams {
    fn default() -> Self {
        RebuildParams {
            segment: SegmentParams::default(),
            mesh: 0.0,
            mesh_spacings: 2.0,
            radius_spacings: 2.5,
            min_grid_points: 12,
            points_per_control: 25.0,
            max_spans: 96,
            fairing: 1e-3,
            surface_tolerance: 1e-4,
            max_surface_spans: 128,
            degree: [3, 3],
            faces: Vec::new(),
            overrides: Vec::new(),
        }
    }
}

impl RebuildParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.segment.validate()?;
        if !(self.mesh.is_finite() && self.mesh >= 0.0) {
            return Err(Error::param("mesh", self.mesh, "a size >= 0 mm (0 = mesh_spacings × spacing)"));
        }
        Error::positive("mesh_spacings", self.mesh_spacings)?;
        Error::positive("radius_spacings", self.radius_spacings)?;
        Error::positive("points_per_control", self.points_per_control)?;
        Error::positive("surface_tolerance", self.surface_tolerance)?;
        if !(self.fairing.is_finite() && self.fairing >= 0.0) {
            return Err(Error::param("fairing", self.fairing, "a weight >= 0"));
        }
        if self.min_grid_points < 3 {
            return Err(Error::param("min_grid_points", self.min_grid_points, ">= 3"));
        }
        if !(4..=1000).contains(&self.max_spans) {
            return Err(Error::param("max_spans", self.max_spans, "4..=1000"));
        }
        if !(4..=1000).contains(&self.max_surface_spans) {
            return Err(Error::param("max_surface_spans", self.max_surface_spans, "4..=1000"));
        }
        if let Some(d) = self.degree.iter().find(|d| !(2..=9).contains(*d)) {
            return Err(Error::param("degree", d, "2..=9 in each direction"));
        }
        for (k, o) in self.overrides.iter().enumerate() {
            let bad = |what: String, expected: &str| {
                Err(Error::param("overrides", format!("face {}: {what}", o.face), expected))
            };
            if self.overrides[..k].iter().any(|p| p.face == o.face) {
                return bad("given twice".into(), "each face once");
            }
            if let Some(m) = o.mesh.filter(|m| !(m.is_finite() && *m > 0.0)) {
                return bad(format!("mesh = {m}"), "a size > 0 mm");
            }
            if let Some(m) = o.mesh_spacings.filter(|m| !(m.is_finite() && *m > 0.0)) {
                return bad(format!("mesh_spacings = {m}"), "a number > 0");
            }
            if let Some(d) = o.degree.iter().flatten().find(|d| !(2..=9).contains(*d)) {
                return bad(format!("degree = {d}"), "2..=9 in each direction");
            }
        }
        Ok(())
    }

    /// The override of design face `face`, if any.
    fn override_of(&self, face: usize) -> Option<&FaceOverride> {
        self.overrides.iter().find(|o| o.face == face)
    }
}

/// How one face was rebuilt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceFit {
    /// Face id.
    pub face: usize,
    /// Scan points fitted: assigned to it with their closest design point inside it, less the
    /// stray ones the fit dropped.
    pub points: usize,
    /// Share of its area with data (0–1); the rest follows the smooth offset field.
    pub covered: f64,
    /// Grid points with an offset.
    pub grid_points: usize,
    /// Grid mesh size of this face (mm): the run's, or its override's.
    pub mesh: f64,
    /// Spans of the offset field (u, v).
    pub spans: [usize; 2],
    /// Control values of the offset field (after the refit to tangent edges, if any).
    pub controls: usize,
    /// Scan points per control value (of the final field).
    pub points_per_control: f64,
    /// RMS / largest residual of the face's points to the as-built offset surface (mm, first
    /// order: signed distance to the design minus the field).
    pub residual_rms: f64,
    /// See `residual_rms`.
    pub residual_max: f64,
    /// Poles of the B-spline surface (u, v).
    pub poles: [usize; 2],
    /// Degrees of the B-spline surface (u, v).
    pub degree: [usize; 2],
    /// Largest distance between the B-spline and the offset surface it approximates (mm).
    pub surface_error: f64,
    /// Why the face is not a plain fit of its own data, when it is not: too little data, a
    /// large uncovered share that follows the extrapolated offset, or a group of tangent faces
    /// too large to fit jointly.
    pub flag: Option<String>,
}

/// How one edge was rebuilt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EdgeFit {
    /// Edge id.
    pub edge: usize,
    /// As in the design.
    pub continuity: EdgeContinuity,
    /// Largest distance between the edge curve and its faces' surfaces along their pcurves (mm).
    pub gap: f64,
    /// Largest angle between the two faces' normals along a tangent edge (degrees).
    pub normal_jump_deg: Option<f64>,
}

/// Result of [`rebuild`].
#[derive(Clone, Debug, Serialize)]
pub struct Rebuild {
    /// The as-built model as design data: the design's faces, or those of
    /// [`RebuildParams::faces`] renumbered from 0 (as [`Design::subset`]).
    pub design: Design,
    /// Per face of `design`, named by its id in the whole design.
    pub faces: Vec<FaceFit>,
    /// Per edge of `design`, named by its id in the whole design.
    pub edges: Vec<EdgeFit>,
    /// The segmentation used (by every face of the design).
    pub segmentation: Segmentation,
    /// Point spacing measured (mm).
    pub spacing: f64,
    /// Grid mesh size used (mm).
    pub mesh: f64,
    /// Radius of the grid points' local fits (mm).
    pub radius: f64,
    /// Wall time of each step (s).
    pub seconds: BTreeMap<String, f64>,
}

/// The finest grid mesh in point spacings: grid points closer than this only repeat their
/// neighbours' local fits (and a mesh of 1e-6 mm ran for minutes on a 13k-point scan).
const MIN_MESH_SPACINGS: f64 = 0.25;

/// Refuses a mesh size (global, or a face's own) finer than [`MIN_MESH_SPACINGS`] of the
/// scan's point spacing, naming the finest one that makes sense.
fn check_mesh_sizes(params: &RebuildParams, spacing: f64) -> Result<()> {
    let finest = MIN_MESH_SPACINGS * spacing;
    let spacings = (params.mesh == 0.0)
        .then_some(params.mesh_spacings)
        .into_iter()
        .chain(params.overrides.iter().filter_map(|o| o.mesh_spacings));
    let mms = std::iter::once(params.mesh).filter(|&m| m > 0.0).chain(params.overrides.iter().filter_map(|o| o.mesh));
    for mm in mms.chain(spacings.map(|k| k * spacing)) {
        if mm < finest {
            return Err(Error::param(
                "mesh",
                format!("{mm} mm"),
                format!(
                    "at least {finest:.4} mm, a quarter of the scan's point spacing ({spacing:.4} mm): finer grid points only repeat their neighbours"
                ),
            ));
        }
    }
    Ok(())
}

/// Per face, while it is being fitted.
struct FaceWork<'a> {
    base: BaseSurface<'a>,
    points: Vec<(FacePoint, [f64; 2])>,
    /// The offset field's rectangle [u0, u1, v0, v1] and metric lengths (mm) along u and v.
    rect: [f64; 4],
    lengths: [f64; 2],
    grid: Vec<GridValue>,
    /// The field's knots along u and v.
    axes: [Axis; 2],
    field: SplineField,
    /// Grid mesh size of this face (mm): the run's, or its override's.
    mesh: f64,
}

/// Fewest spans of a field around a closed direction, where the face's points allow them (4
/// where they are fewer). Uniform periodic cubics on 4 spans hold only one of cos 2θ and sin 2θ
/// (the other vanishes at their knots and midpoints), and a smooth deformation of a small bore or
/// cone has both; 5 would do, 6 keeps them alike.
const MIN_CLOSED_SPANS: usize = 6;

fn weighted_rms(grid: &[GridValue], f: &SplineField) -> f64 {
    // Fixed chunks summed in order: the same on any thread count.
    let parts: Vec<(f64, f64)> = grid
        .par_chunks(4096)
        .map(|c| {
            c.iter().fold((0.0, 0.0), |(s, w), g| {
                let r = g.offset - f.value(g.uv[0], g.uv[1]);
                (s + g.weight * r * r, w + g.weight)
            })
        })
        .collect();
    let (s, w) = parts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    if w > 0.0 {
        (s / w).sqrt()
    } else {
        0.0
    }
}

impl<'a> FaceWork<'a> {
    /// The field's spans along u and v.
    fn spans(&self) -> [usize; 2] {
        [self.axes[0].spans(), self.axes[1].spans()]
    }

    /// Uniform knots of `spans` spans along u and v over the rectangle.
    fn uniform(&self, spans: [usize; 2]) -> [Axis; 2] {
        [
            Axis::new(self.rect[0], self.rect[1], spans[0], self.base.closed[0]),
            Axis::new(self.rect[2], self.rect[3], spans[1], self.base.closed[1]),
        ]
    }

    /// The field's least squares on `axes` with the grid values' rows.
    fn grid_rows(&self, axes: &[Axis; 2]) -> FieldFit {
        let [u, v] = axes.clone();
        let mut fit = FieldFit::new(u, v);
        let grid = &self.grid;
        fit.add_values(grid.len(), |i| (grid[i].uv[0], grid[i].uv[1], grid[i].offset, grid[i].weight));
        fit
    }

    /// The grid rows at the current spans, for the joint fit (None without enough data).
    fn data_rows(&self) -> Option<FieldFit> {
        (self.grid.len() >= 6).then(|| self.grid_rows(&self.axes))
    }

    fn fit(&self, axes: &[Axis; 2], constraints: &[Constraint], fairing: f64, mesh: f64) -> Option<SplineField> {
        let mut fit = self.grid_rows(axes);
        // Far above the data so that both faces of a tangent edge take the shared boundary.
        let w = 1e4;
        for c in constraints {
            fit.add_value(c.uv[0], c.uv[1], c.value, w);
            if let Some((dir, s)) = c.slope {
                fit.add_slope(c.uv[0], c.uv[1], dir, s, w * mesh * mesh);
            }
        }
        fit.solve(fairing)
    }

    /// Spans per direction at refinement level `k`, proportional to the face's lengths, and at
    /// least `closed_min` around a closed direction.
    fn level(&self, k: u32, closed_min: usize) -> [usize; 2] {
        let big = self.lengths[0].max(self.lengths[1]).max(1e-9);
        let s = |len: f64, closed: bool| {
            let n = ((2f64.powi(k as i32) * len / big).round() as usize).max(1);
            if closed {
                n.max(closed_min)
            } else {
                n
            }
        };
        [s(self.lengths[0], self.base.closed[0]), s(self.lengths[1], self.base.closed[1])]
    }

    /// Most spans a grid of step `mesh` supports per direction (two grid steps per span).
    fn grid_cap(&self, params: &RebuildParams, mesh: f64) -> [usize; 2] {
        let min_spans = |closed: bool| if closed { MIN_CLOSED_SPANS } else { 1 };
        [
            ((self.lengths[0] / mesh) as usize / 2).clamp(min_spans(self.base.closed[0]), params.max_spans),
            ((self.lengths[1] / mesh) as usize / 2).clamp(min_spans(self.base.closed[1]), params.max_spans),
        ]
    }

    /// Pass 1: from the coarsest spans, one direction refined at a time while the points'
    /// residuals still hold structure ([`FaceWork::structure`]) and the control budget and the
    /// grid allow: the spans under the cells with structure are cut in two (every span when the
    /// structure is everywhere), in the direction whose cut lowers the grid residual most per
    /// added control. True when the data settled the spans so (not the budget or the grid).
    ///
    /// A test on the residual RMS would let the noise hide a bump over a tenth of a face (it
    /// barely moves the RMS); local residual means against σ/√n do not. Cutting only the spans
    /// under the structure spends the controls where the data ask for them: a narrow bump gets
    /// fine spans without the rest of the face paying for them.
    fn fit_adaptive(&mut self, params: &RebuildParams, mesh: f64) -> bool {
        // Each control value needs its share of scan points and of grid values.
        let budget = (self.points.len() as f64 / params.points_per_control).min(self.grid.len() as f64 / 4.0).max(4.0);
        let grid_cap = self.grid_cap(params, mesh);
        // Around a closed direction, MIN_CLOSED_SPANS from the start, even past the budget
        // (the second harmonics need them), while the points give at least 10 per control
        // value; else 4.
        let closed_min = {
            let [u, v] = self.uniform(self.level(0, MIN_CLOSED_SPANS));
            if ((u.count() * v.count()) as f64) * 10.0 <= self.points.len() as f64 {
                MIN_CLOSED_SPANS
            } else {
                4
            }
        };
        let first = self.level(0, closed_min);
        let mut axes = self.uniform([first[0].min(grid_cap[0]), first[1].min(grid_cap[1])]);
        let Some(mut field) = self.fit(&axes, &[], params.fairing, mesh) else { return false };
        let mut settled = false;
        let grid_weight: f64 = self.grid.iter().map(|g| g.weight).sum();
        let sum_sq = |f: &SplineField| weighted_rms(&self.grid, f).powi(2) * grid_weight;
        let controls = |a: &[Axis; 2]| (a[0].count() * a[1].count()) as f64;
        for _ in 0..MAX_REFINEMENTS {
            let cells = self.structure(&field);
            if cells.is_empty() {
                settled = true;
                break;
            }
            let now = sum_sq(&field);
            let mut best: Option<(SplineField, [Axis; 2], f64)> = None;
            for d in 0..2 {
                let room = ((budget - controls(&axes)) / axes[1 - d].count() as f64).floor();
                let Some(cut) = self.cut(&axes[d], d, &cells, grid_cap[d], mesh, room.max(0.0) as usize) else {
                    continue;
                };
                let mut next = axes.clone();
                next[d] = cut;
                let Some(f) = self.fit(&next, &[], params.fairing, mesh) else { continue };
                let gain = (now - sum_sq(&f)) / (controls(&next) - controls(&axes));
                if best.as_ref().is_none_or(|b| gain > b.2) {
                    best = Some((f, next, gain));
                }
            }
            let Some((f, next, _)) = best else { break };
            field = f;
            axes = next;
        }
        self.field = field;
        self.axes = axes;
        settled
    }

    /// `axis` (direction `d`) with the spans under `cells` cut in two, at most `room` more
    /// spans (the cells of most structure first) and none narrower than two grid steps of
    /// `mesh`, nor more than `cap` spans; every span doubled alike (up to `cap`) when the
    /// knots are uniform, the structure lies under three quarters of them or more and the room
    /// allows. None when
    /// no span can be cut.
    fn cut(&self, axis: &Axis, d: usize, cells: &[Cell], cap: usize, mesh: f64, room: usize) -> Option<Axis> {
        let n = axis.spans();
        let per_param = self.lengths[d] / axis.width().max(1e-300);
        let period = if axis.periodic { axis.width() } else { 0.0 };
        // Each span's strongest structure above it.
        let mut excess = vec![0.0f64; n];
        for c in cells {
            let [lo, hi] = c.range[d];
            for (s, w) in axis.knots.windows(2).enumerate() {
                let over = |shift: f64| w[0] < hi + shift && w[1] > lo + shift;
                if over(0.0) || (period > 0.0 && (over(period) || over(-period))) {
                    excess[s] = excess[s].max(c.excess);
                }
            }
        }
        let mut marked: Vec<usize> = (0..n).filter(|&s| excess[s] > 0.0).collect();
        // Structure under most of the spans is the whole face's (waves): uniform spans then.
        let spans = (2 * n).min(cap);
        if axis.refined_knots().is_empty() && 4 * marked.len() >= 3 * n && spans > n && room >= spans - n {
            return Some(Axis::new(axis.knots[0], axis.knots[n], spans, axis.periodic));
        }
        let wide_enough = |s: usize| (axis.knots[s + 1] - axis.knots[s]) * per_param >= 4.0 * mesh;
        marked.retain(|&s| wide_enough(s));
        marked.sort_by(|&a, &b| excess[b].total_cmp(&excess[a]));
        marked.truncate(room.min(cap.saturating_sub(n)));
        if marked.is_empty() {
            return None;
        }
        let mut which = vec![false; n];
        for s in marked {
            which[s] = true;
        }
        Some(axis.split(&which))
    }

    /// The cells where the residuals of the face's points to `field` hold structure the noise
    /// cannot explain: cells of a grid over the face's rectangle ([`CELL_POINTS`] points a cell
    /// on average, shaped like the face; aligned, or shifted by half a cell) whose mean
    /// residual is beyond `z σ/√n` (σ the residuals' robust scatter, z the two-sided Bonferroni
    /// bound over the cells at 1 % false alarms) and beyond a tenth of σ (a smaller bias is
    /// below anything a deviation map shows). Points beyond 4 σ are left out. The cells are
    /// finer than the spans: structure smaller than a span (waves, a narrow bump) averages out
    /// over a span.
    fn structure(&self, field: &SplineField) -> Vec<Cell> {
        let res: Vec<f64> = self.points.par_iter().map(|(p, uv)| p.distance - field.value(uv[0], uv[1])).collect();
        let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
        if abs.len() < 2 * MIN_CELL_POINTS {
            return Vec::new();
        }
        let m = abs.len() / 2;
        let sigma = 1.4826 * *abs.select_nth_unstable_by(m, f64::total_cmp).1;
        if !(sigma > 0.0) {
            return Vec::new();
        }
        let cells = (self.points.len() as f64 / CELL_POINTS as f64).max(1.0);
        let aspect = (self.lengths[0] / self.lengths[1].max(1e-12)).clamp(1e-6, 1e6);
        let counts =
            [(cells * aspect).sqrt().round().max(1.0) as usize, (cells / aspect).sqrt().round().max(1.0) as usize];
        let width = |k: usize| (self.rect[2 * k + 1] - self.rect[2 * k]).max(1e-300);
        let index = |k: usize, t: f64, shift: f64| -> usize {
            let x = ((t - self.rect[2 * k]) / width(k) * counts[k] as f64 + shift).floor() as i64;
            if self.base.closed[k] {
                x.rem_euclid(counts[k] as i64) as usize
            } else {
                x.clamp(0, counts[k] as i64) as usize
            }
        };
        // The parameter range of cell `i` along `k` (an end cell of an open direction also
        // holds the points past the rectangle, which lie over the end span).
        let range = |k: usize, i: usize, shift: f64| -> [f64; 2] {
            let at = |x: f64| self.rect[2 * k] + (x - shift) / counts[k] as f64 * width(k);
            [at(i as f64), at(i as f64 + 1.0)]
        };
        let nv = counts[1] + 1;
        let mut sums: Vec<(f64, usize, [[f64; 2]; 2])> = Vec::new();
        for shift in [0.0, 0.5] {
            let mut grid = vec![(0.0, 0usize); (counts[0] + 1) * nv];
            for ((_, uv), r) in self.points.iter().zip(&res) {
                if r.abs() <= 4.0 * sigma {
                    let c = &mut grid[index(0, uv[0], shift) * nv + index(1, uv[1], shift)];
                    c.0 += r;
                    c.1 += 1;
                }
            }
            sums.extend(
                grid.into_iter()
                    .enumerate()
                    .filter(|c| c.1 .1 >= MIN_CELL_POINTS)
                    .map(|(i, (s, n))| (s, n, [range(0, i / nv, shift), range(1, i % nv, shift)])),
            );
        }
        let z = bonferroni_z(sums.len(), 0.01);
        sums.iter()
            .filter_map(|&(s, n, range)| {
                let mean = (s / n as f64).abs();
                let bound = (0.1 * sigma).max(z * sigma / (n as f64).sqrt());
                (mean > bound).then_some(Cell { range, excess: mean / bound })
            })
            .collect()
    }
}

/// A cell of [`FaceWork::structure`]'s grid whose residuals hold structure.
struct Cell {
    /// Its parameter ranges along u and v.
    range: [[f64; 2]; 2],
    /// Its mean residual over the bound the noise allows (> 1).
    excess: f64,
}

/// Most refinement steps of [`FaceWork::fit_adaptive`].
const MAX_REFINEMENTS: usize = 40;

/// Points a cell of [`FaceWork::structure`]'s grid holds on average.
const CELL_POINTS: usize = 100;
/// Fewest points of a cell whose mean residual [`FaceWork::structure`] tests.
const MIN_CELL_POINTS: usize = 20;

/// The z beyond which |N(0, 1)| falls with probability `alpha / cells` (two-sided Bonferroni),
/// by bisection on the normal tail (erfc by Abramowitz & Stegun 7.1.26, error < 1.5e-7).
fn bonferroni_z(cells: usize, alpha: f64) -> f64 {
    let two_sided_tail = |z: f64| {
        let x = z / std::f64::consts::SQRT_2;
        let t = 1.0 / (1.0 + 0.3275911 * x);
        let poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
        poly * (-x * x).exp()
    };
    let p = alpha / cells.max(1) as f64;
    let (mut lo, mut hi) = (0.0, 40.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if two_sided_tail(mid) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

impl FaceWork<'_> {
    /// Grid offsets from the face's points, then the pass-1 fit.
    fn grid_and_fit(&mut self, us: &[f64], vs: &[f64], radius: f64, params: &RebuildParams, mesh: f64) -> Result<bool> {
        self.grid = if self.points.is_empty() {
            Vec::new()
        } else {
            let index = SpatialIndex::new(&self.points.iter().map(|p| p.0.foot).collect::<Vec<_>>())?;
            let plain: Vec<FacePoint> = self.points.iter().map(|p| p.0).collect();
            grid::grid_offsets(&self.base, us, vs, &plain, &index, radius, 3.0 * radius, params.min_grid_points)
        };
        Ok(self.grid.len() >= 6 && self.fit_adaptive(params, mesh))
    }

    /// What the face's say at a tangent edge is worth: the precision of a fit of its field (at
    /// the spans chosen) to the points themselves, which are independent, unlike the grid values
    /// whose neighbourhoods overlap; with the points' residual variance about the field.
    fn precision(&self, params: &RebuildParams) -> Option<FacePrecision> {
        if self.grid.len() < 6 || self.points.len() < 16 {
            return None;
        }
        let [u, v] = self.axes.clone();
        let mut fit = FieldFit::new(u, v);
        let pts = &self.points;
        fit.add_values(pts.len(), |i| (pts[i].1[0], pts[i].1[1], pts[i].0.distance, 1.0));
        let (_, precision) = fit.solve_with_precision(params.fairing)?;
        let variance = pts.iter().map(|(p, uv)| (p.distance - self.field.value(uv[0], uv[1])).powi(2)).sum::<f64>()
            / pts.len() as f64;
        Some(FacePrecision { precision, variance })
    }

    /// Drops points more than 4 robust σ (of the face's residuals to its field) off the field;
    /// returns how many went.
    fn drop_outliers(&mut self) -> usize {
        if self.grid.len() < 6 {
            return 0;
        }
        let res: Vec<f64> = self.points.iter().map(|(p, uv)| p.distance - self.field.value(uv[0], uv[1])).collect();
        let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
        abs.sort_by(f64::total_cmp);
        let limit = 4.0 * 1.4826 * abs[abs.len() / 2];
        let before = self.points.len();
        let mut k = 0;
        self.points.retain(|_| {
            k += 1;
            res[k - 1].abs() <= limit
        });
        before - self.points.len()
    }

    /// Pass 2: refits to the shared boundary of its tangent edges, doubling the spans (down to
    /// a quarter of the grid mesh per span, up to `max_spans`) until the field meets it within
    /// 1e-4 mm and 1e-4 in slope: the shared boundary carries the finer of the two faces' fits.
    /// Every span is cut, not only those along the edge: cut there alone (tried), the field
    /// met the boundary but followed the face's data worse (residual RMS up to 2 σ).
    fn fit_constrained(&mut self, constraints: &[Constraint], params: &RebuildParams) {
        if constraints.is_empty() {
            return;
        }
        let mesh = self.mesh;
        // At most four spans per grid mesh (the shared boundary comes from the neighbour's data
        // too), and params.max_spans: the banded solve grows as the cube of the spans.
        let spans = self.spans();
        let cap = |k: usize| ((4.0 * self.lengths[k] / mesh).ceil() as usize).min(params.max_spans).max(spans[k]);
        let finest = [cap(0), cap(1)];
        let mut axes = self.axes.clone();
        for _ in 0..6 {
            let Some(f) = self.fit(&axes, constraints, params.fairing, mesh) else { return };
            let misfit = constraints.iter().fold(0.0f64, |m, c| {
                let (v, g) = f.value_grad(c.uv[0], c.uv[1]);
                let slope = c.slope.map_or(0.0, |(dir, s)| (g[0] * dir[0] + g[1] * dir[1] - s).abs());
                m.max((v - c.value).abs()).max(slope)
            });
            self.field = f;
            self.axes = axes.clone();
            let next = [0, 1].map(|k| finer(&axes[k], finest[k]));
            if misfit <= 1e-4 || next == axes {
                return;
            }
            axes = next;
        }
    }
}

/// `axis` with its spans doubled, up to `cap` spans: uniform knots stay uniform (with `cap`
/// spans when doubling would pass it); refined knots have every span cut in two, or their
/// widest spans when that would pass `cap`.
fn finer(axis: &Axis, cap: usize) -> Axis {
    let n = axis.spans();
    if axis.refined_knots().is_empty() {
        return Axis::new(axis.knots[0], axis.knots[n], (2 * n).min(cap), axis.periodic);
    }
    let mut order: Vec<usize> = (0..n).collect();
    let width = |s: usize| axis.knots[s + 1] - axis.knots[s];
    order.sort_by(|&a, &b| width(b).total_cmp(&width(a)));
    let mut which = vec![false; n];
    for &s in order.iter().take(cap.saturating_sub(n)) {
        which[s] = true;
    }
    axis.split(&which)
}

/// Metric lengths of the face's parameter rectangle `b` along u and v (mm): the longest of three
/// iso-lines each.
fn lengths(base: &BaseSurface, b: [f64; 4]) -> [f64; 2] {
    let line = |f: &dyn Fn(f64) -> [f64; 2]| -> f64 {
        let pts: Vec<Point3<f64>> = (0..=32).filter_map(|i| base.local(f(i as f64 / 32.0)).map(|l| l.point)).collect();
        pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
    };
    let mut out = [0.0f64; 2];
    for s in [0.0, 0.5, 1.0] {
        let v = b[2] + (b[3] - b[2]) * s;
        let u = b[0] + (b[1] - b[0]) * s;
        out[0] = out[0].max(line(&|x| [b[0] + (b[1] - b[0]) * x, v]));
        out[1] = out[1].max(line(&|x| [u, b[2] + (b[3] - b[2]) * x]));
    }
    out
}

/// Rebuilds the as-built model of `model`'s design from `points` (design frame, registered);
/// `normals` (any sign) feed the segmentation's normal check. See the module doc.
///
/// # Errors
/// [`Error::InvalidParam`] for bad parameters; the segmentation's errors (too few points,
/// non-finite points, normals of another length); [`Error::InvalidInput`] when no point lies
/// near the design (an unregistered scan), or naming the face or edge whose geometry cannot be
/// evaluated; [`Error::Cancelled`].
pub fn rebuild(
    model: &DeviationModel,
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    params: &RebuildParams,
    progress: &Progress,
) -> Result<Rebuild> {
    params.validate()?;
    let whole = model.design();
    // The faces asked for, as a design of their own (and its closest-point model, for the trims).
    let subset = if params.faces.is_empty() { None } else { Some(whole.subset(&params.faces)?) };
    for o in &params.overrides {
        if o.face >= whole.faces.len() {
            return Err(Error::input(
                "overrides",
                format!("face {} is not in the design ({} faces)", o.face, whole.faces.len()),
            ));
        }
        if !params.faces.is_empty() && !params.faces.contains(&o.face) {
            return Err(Error::input(
                "overrides",
                format!("face {} is not among the faces rebuilt ({:?})", o.face, params.faces),
            ));
        }
    }
    let mut seconds = BTreeMap::new();
    let mut clock = Instant::now();
    let mut lap = |name: &str, seconds: &mut BTreeMap<String, f64>| {
        seconds.insert(name.to_string(), clock.elapsed().as_secs_f64());
        clock = Instant::now();
    };
    progress.start(6);
    // The segmentation's normal check keeps points of a neighbouring face (a chamfer's near
    // the top plane, say) out of a face's fit: unsigned PCA normals when none are given.
    // The same kNN lists serve both.
    let (estimated, nb) = match normals {
        None if points.len() > 20 => {
            let k = params.segment.k.max(20);
            let nb = Neighbourhoods::build(points, &NeighbourParams { k, radius: None }, &progress.child())?;
            let np = NormalParams { k: 20, orientation: Orientation::None, smoothing_passes: 0, ..Default::default() };
            (Some(estimate_normals(points, &nb, &np, &progress.child())?.normals), Some(nb))
        }
        _ => (None, None),
    };
    let normals = normals.or(estimated.as_deref());
    let seg = segment_with(model, points, normals, nb.as_ref(), &params.segment, &progress.child())?;
    drop(nb);
    let sub_model = match &subset {
        Some(s) => Some(DeviationModel::new(&s.design, model.params())?),
        None => None,
    };
    let (design, model) = match (&subset, &sub_model) {
        (Some(s), Some(m)) => (&s.design, m),
        _ => (whole, model),
    };
    let face_id = |f: usize| subset.as_ref().map_or(f, |s| s.faces[f]);
    let edge_id = |e: usize| subset.as_ref().map_or(e, |s| s.edges[e]);
    lap("segment", &mut seconds);
    progress.advance(1);
    progress.check()?;

    if seg.face.iter().all(|&f| f < 0) {
        return Err(Error::input(
            "scan",
            format!(
                "no point lies within {:.3} mm of a design face: is the scan registered to the design?",
                seg.band.max_distance()
            ),
        ));
    }
    let spacing = seg.spacing;
    check_mesh_sizes(params, spacing)?;
    let mesh = if params.mesh > 0.0 { params.mesh } else { params.mesh_spacings * spacing };
    let radius = (params.radius_spacings * spacing).max(0.75 * mesh);
    // How far each face's field reaches past its edges, for the neighbours' intersections.
    let margin = (3.0 * mesh).max(5.0 * spacing);

    // 1. Feet of the assigned points on their faces (the segmentation's closest points).
    let mut local = vec![None; whole.faces.len()];
    (0..design.faces.len()).for_each(|f| local[face_id(f)] = Some(f));
    let mut per_face: Vec<Vec<(FacePoint, [f64; 2])>> = vec![Vec::new(); design.faces.len()];
    for c in seg.feet.iter().flatten() {
        if let Some(f) = local[c.face as usize] {
            per_face[f].push((FacePoint { foot: c.foot, distance: c.distance }, c.uv));
        }
    }
    lap("feet", &mut seconds);
    progress.advance(1);
    progress.check()?;

    // 2–3. Grid offsets and the first fit of each face's offset field.
    let mut work: Vec<FaceWork> = design
        .faces
        .par_iter()
        .zip(per_face)
        .map(|(face, pts)| -> Result<FaceWork> {
            // The face's own mesh size, when it has one.
            let over = params.override_of(face_id(face.id));
            let (mesh, explicit) = match over.map(|o| (o.mesh, o.mesh_spacings)) {
                Some((Some(mm), _)) => (mm, true),
                Some((None, Some(k))) => (k * spacing, false),
                _ => (mesh, params.mesh > 0.0),
            };
            let radius = (params.radius_spacings * spacing).max(0.75 * mesh);
            let base = BaseSurface::new(face);
            let b = face.uv_bounds;
            let len = lengths(&base, b);
            let per_mm = |k: usize| (b[2 * k + 1] - b[2 * k]) / len[k].max(1e-9);
            let rect = base.grown(b, [margin * per_mm(0), margin * per_mm(1)]);
            let rect_len = [
                len[0] * (rect[1] - rect[0]) / (b[1] - b[0]).max(1e-300),
                len[1] * (rect[3] - rect[2]) / (b[3] - b[2]).max(1e-300),
            ];
            let steps = |k: usize, step: f64| -> Vec<f64> {
                let n = ((rect_len[k] / step).ceil() as usize).clamp(2, 2000);
                let (a, c) = (rect[2 * k], rect[2 * k + 1]);
                let last = if base.closed[k] { n - 1 } else { n };
                (0..=last).map(|i| a + (c - a) * i as f64 / n as f64).collect()
            };
            let mut w = FaceWork {
                base,
                points: pts,
                rect,
                lengths: rect_len,
                grid: Vec::new(),
                axes: [Axis::new(rect[0], rect[1], 1, false), Axis::new(rect[2], rect[3], 1, false)],
                field: SplineField::zero(Axis::new(rect[0], rect[1], 1, false), Axis::new(rect[2], rect[3], 1, false)),
                mesh,
            };
            w.axes = w.uniform(w.level(0, MIN_CLOSED_SPANS));
            let [au, av] = w.axes.clone();
            w.field = SplineField::zero(au, av);
            // Fit on a grid of twice the mesh, then drop the points far off the fit (another
            // face's points that its segmentation could not tell apart, such as the part of a
            // deformed wall that rises past the design's edge) and fit again.
            // A mesh derived from the spacing is no finer than a quarter of the finest span the
            // field may take (`max_spans` over the face): finer grid points only repeat what
            // their neighbours say. The local fits then reach as far as the grid step, so every
            // point still counts. An explicit `mesh` is kept as given.
            let step =
                if explicit { mesh } else { mesh.max(rect_len[0].max(rect_len[1]) / (4.0 * params.max_spans as f64)) };
            // A second coarse round only when the first dropped enough to change the fit
            // (the final fit below is without those points anyway). The coarse grid's fits
            // reach as far as its step, so that every point counts there too.
            let coarse = (steps(0, 2.0 * step), steps(1, 2.0 * step));
            let coarse_radius = radius.max(1.5 * step);
            let (mut settled, mut dropped) = (false, 0);
            for _ in 0..2 {
                settled = w.grid_and_fit(&coarse.0, &coarse.1, coarse_radius, params, 2.0 * step)?;
                dropped = w.drop_outliers();
                if dropped * 500 <= w.points.len() {
                    break;
                }
            }
            // Then the grid at the mesh size, unless the data settled the field's spans at a
            // quarter of what the coarse grid supports or fewer: the finer grid would only
            // repeat it (the coarse one is refitted without the points just dropped).
            let cap = w.grid_cap(params, 2.0 * step);
            let spans = w.spans();
            if !(settled && 4 * spans[0] <= cap[0] && 4 * spans[1] <= cap[1]) {
                w.grid_and_fit(&steps(0, step), &steps(1, step), radius.max(0.75 * step), params, step)?;
            } else if dropped > 0 {
                w.grid_and_fit(&coarse.0, &coarse.1, coarse_radius, params, 2.0 * step)?;
            }
            Ok(w)
        })
        .collect::<Result<_>>()?;
    lap("grid+fit", &mut seconds);
    progress.advance(1);
    progress.check()?;

    // 4. Tangent edges: the faces they join fitted together, then refitted to the shared
    // boundary exactly.
    let offset_faces: Vec<OffsetFace> =
        work.iter().map(|w| OffsetFace { base: w.base, offset: w.field.clone() }).collect();
    let mut tangent = edges::tangent_samples(design, model, &offset_faces, mesh, margin);
    drop(offset_faces);
    let fits: Vec<Option<FieldFit>> = work.iter().map(|w| w.data_rows()).collect();
    let (jointly, apart) =
        joint::fit_jointly(&fits, &work.iter().map(|w| &w.field).collect::<Vec<_>>(), &tangent, params.fairing, mesh);
    for (w, f) in work.iter_mut().zip(jointly) {
        if let Some(f) = f {
            w.field = f;
        }
    }
    drop(fits);
    edges::resample_offsets(&mut tangent, &work.iter().map(|w| &w.field).collect::<Vec<_>>());
    let on_tangent_edge = |f: usize| tangent.iter().any(|e| e.faces.contains(&f));
    let precision: Vec<Option<FacePrecision>> =
        work.par_iter().enumerate().map(|(f, w)| if on_tangent_edge(f) { w.precision(params) } else { None }).collect();
    let span_mm: Vec<f64> =
        work.iter().map(|w| (w.lengths[0] / w.spans()[0] as f64).max(w.lengths[1] / w.spans()[1] as f64)).collect();
    let constraints = edges::tangent_constraints(design, &tangent, work.len(), &precision, &span_mm);
    drop(precision);
    work.par_iter_mut().zip(&constraints).for_each(|(w, c)| w.fit_constrained(c, params));
    lap("tangent edges", &mut seconds);
    progress.advance(1);
    progress.check()?;

    // Vertices and edge samples.
    let faces: Vec<OffsetFace> = work.iter().map(|w| OffsetFace { base: w.base, offset: w.field.clone() }).collect();
    let vertex = edges::vertices(design, &faces);
    let samples = edges::edge_samples(design, &faces, &vertex, mesh);
    lap("edges", &mut seconds);
    progress.advance(1);
    progress.check()?;

    // 5. B-spline surfaces over the design's parameter box grown to the recomputed pcurves.
    let mut reach: Vec<[f64; 4]> = design.faces.iter().map(|f| f.uv_bounds).collect();
    for s in samples.iter().flatten() {
        for (f, _, t) in &s.targets {
            for w in t {
                let r = &mut reach[*f];
                r[0] = r[0].min(w[0]);
                r[1] = r[1].max(w[0]);
                r[2] = r[2].min(w[1]);
                r[3] = r[3].max(w[1]);
            }
        }
    }
    let fitted: Vec<(crate::nurbs::BSplineSurface, f64)> = faces
        .par_iter()
        .zip(&work)
        .zip(&reach)
        .map(|((face, w), r)| {
            let b = face.base.face.uv_bounds;
            let rect = face.base.grown(*r, [0.02 * (b[1] - b[0]), 0.02 * (b[3] - b[2])]);
            // The field's coarsest spans, plus its refined knots where it has them.
            let spans = w.axes.each_ref().map(|a| (a.width() / a.widest()).round() as usize);
            let start = [(spans[0] + 3).max(4), (spans[1] + 3).max(4)];
            let refined = w.axes.each_ref().map(|a| a.refined_knots());
            let id = face_id(face.base.face.id);
            let degree = params.override_of(id).and_then(|o| o.degree).unwrap_or(params.degree);
            let fit = surface::SurfaceFit {
                rect,
                spans: start,
                refined,
                degree,
                tolerance: params.surface_tolerance,
                max_spans: params.max_surface_spans,
            };
            surface::fit_surface(face, id, &fit)
        })
        .collect::<Result<_>>()?;
    let mut out = design.clone();
    for (f, (s, err)) in out.faces.iter_mut().zip(&fitted) {
        f.surface = s.clone();
        f.kind = SurfaceKind::BSpline;
        f.nurbs_tolerance = 0.0;
        f.mesh = None;
        f.tolerance = f.tolerance.max(*err);
    }
    // Edge curves through the samples; pcurves through the samples' feet on each face.
    let mut edge_fits = Vec::with_capacity(design.edges.len());
    for (e, s) in design.edges.iter().zip(&samples) {
        let mut fit = EdgeFit { edge: edge_id(e.id), continuity: e.continuity, gap: 0.0, normal_jump_deg: None };
        let named = |x: Error| Error::input(format!("Edge{}", edge_id(e.id) + 1), x.to_string());
        let mut new_pcurves: Vec<(usize, usize, crate::nurbs::BSplineCurve2)> = Vec::new();
        match s {
            Some(s) => {
                let curve = surface::interpolate_curve(&s.t, &s.points, 3).map_err(named)?;
                let dense = edges::edge_params(e.range, 2 * (s.t.len() - 1));
                for (f, k, t) in &s.targets {
                    let uv: Vec<nalgebra::Point2<f64>> = t.iter().map(|w| nalgebra::Point2::new(w[0], w[1])).collect();
                    let pc = surface::interpolate_curve(&s.t, &uv, 2).map_err(named)?;
                    for &x in &dense {
                        let q = pc.point(x);
                        fit.gap = fit.gap.max((out.faces[*f].surface.point(q.x, q.y) - curve.point(x)).norm());
                    }
                    new_pcurves.push((*f, *k, pc));
                }
                if e.continuity == EdgeContinuity::Tangent && e.faces.len() == 2 && e.faces[0] != e.faces[1] {
                    let pick = |f: usize| new_pcurves.iter().find(|p| p.0 == f).map(|p| &p.2);
                    let (fa, fb) = (e.faces[0], e.faces[1]);
                    if let (Some(pa), Some(pb)) = (pick(fa), pick(fb)) {
                        let mut worst = 0.0f64;
                        for &x in &dense {
                            let (a, b) = (pa.point(x), pb.point(x));
                            let na = out.faces[fa].surface.normal(a.x, a.y);
                            let nb = out.faces[fb].surface.normal(b.x, b.y);
                            if let (Some(na), Some(nb)) = (na, nb) {
                                let sa = if out.faces[fa].reversed { -1.0 } else { 1.0 };
                                let sb = if out.faces[fb].reversed { -1.0 } else { 1.0 };
                                worst = worst.max((sa * sb * na.dot(&nb)).clamp(-1.0, 1.0).acos().to_degrees());
                            }
                        }
                        fit.normal_jump_deg = Some(worst);
                    }
                }
                out.edges[e.id].curve = Some(curve);
            }
            None => {
                // Degenerate: every face using it must collapse onto the vertex.
                let v = vertex[e.vertices[0]];
                for &f in &e.faces {
                    for pc in edges::pcurves(design, f, e.id) {
                        for t in edges::edge_params(e.range, 16) {
                            let uv = pc.point(t);
                            fit.gap = fit.gap.max((out.faces[f].surface.point(uv.x, uv.y) - v).norm());
                        }
                    }
                }
            }
        }
        out.edges[e.id].tolerance = (1.5 * fit.gap).max(1e-6);
        for (fi, f) in out.faces.iter_mut().enumerate() {
            for (k, u) in f.wires.iter_mut().flat_map(|w| w.edges.iter_mut()).filter(|u| u.edge == e.id).enumerate() {
                if let Some(p) = new_pcurves.iter().find(|p| p.0 == fi && p.1 == k) {
                    u.pcurve = p.2.clone();
                }
                u.pcurve_error = fit.gap;
                u.recomputed = true;
                u.source_gap = 0.0;
                u.pcurve_deviation = 0.0;
            }
        }
        edge_fits.push(fit);
    }
    for (i, v) in out.vertices.iter_mut().enumerate() {
        v.point = vertex[i];
        v.tolerance = design
            .edges
            .iter()
            .filter(|e| e.vertices.contains(&i))
            .map(|e| out.edges[e.id].tolerance)
            .fold(1e-6, f64::max);
    }
    for f in out.faces.iter_mut() {
        let [mut u0, mut u1, mut v0, mut v1] = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
        for u in f.wires.iter().flat_map(|w| &w.edges) {
            for p in &u.pcurve.poles {
                u0 = u0.min(p.x);
                u1 = u1.max(p.x);
                v0 = v0.min(p.y);
                v1 = v1.max(p.y);
            }
        }
        if u0.is_finite() {
            let [a, b, c, d] = f.surface.domain();
            f.uv_bounds = [u0.max(a), u1.min(b), v0.max(c), v1.min(d)];
        }
    }
    lap("surfaces", &mut seconds);
    progress.advance(1);

    let face_fits = work
        .iter()
        .zip(&fitted)
        .zip(&apart)
        .map(|((w, (s, err)), &apart)| {
            let cov = &seg.faces[face_id(w.base.face.id)];
            let res: Vec<f64> = w.points.iter().map(|(p, uv)| p.distance - w.field.value(uv[0], uv[1])).collect();
            let rms =
                if res.is_empty() { 0.0 } else { (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt() };
            let max = res.iter().fold(0.0f64, |m, r| m.max(r.abs()));
            let controls = w.axes[0].count() * w.axes[1].count();
            let flag = if w.grid.len() < 6 || cov.flagged {
                Some(format!(
                    "too little data ({} points): the design surface, offset smoothly to meet its neighbours",
                    w.points.len()
                ))
            } else if cov.covered < 0.95 {
                Some(format!(
                    "{:.0} % of the face has no data: there the offset is extrapolated smoothly",
                    100.0 * (1.0 - cov.covered)
                ))
            } else {
                None
            };
            // A group of tangent faces too large for one system: each face's field reaches its
            // tangent edges by its own data alone before the shared boundary joins them.
            let apart = apart.then(|| {
                "its tangent edges' group was too large to fit jointly: fitted alone, then joined on the shared boundary"
                    .to_string()
            });
            let notes: Vec<String> = flag.into_iter().chain(apart).collect();
            let flag = (!notes.is_empty()).then(|| notes.join("; "));
            FaceFit {
                face: face_id(w.base.face.id),
                points: w.points.len(),
                covered: cov.covered,
                grid_points: w.grid.len(),
                mesh: w.mesh,
                spans: w.spans(),
                controls,
                points_per_control: w.points.len() as f64 / controls as f64,
                residual_rms: rms,
                residual_max: max,
                poles: [s.nu(), s.nv()],
                degree: [s.degree_u, s.degree_v],
                surface_error: *err,
                flag,
            }
        })
        .collect();
    Ok(Rebuild { design: out, faces: face_fits, edges: edge_fits, segmentation: seg, spacing, mesh, radius, seconds })
}

#[cfg(test)]
mod tests {
    use super::bonferroni_z;

    #[test]
    fn bonferroni_bound_is_the_normal_tail() {
        // Two-sided 1 %: 2.576; over 1000 cells: 1e-5 per cell, 4.417.
        assert!((bonferroni_z(1, 0.01) - 2.576).abs() < 0.02, "{}", bonferroni_z(1, 0.01));
        assert!((bonferroni_z(1000, 0.01) - 4.417).abs() < 0.02, "{}", bonferroni_z(1000, 0.01));
    }
}
