//! Modeling error in both directions between a shape and a cloud (seed 001, §4): the model is
//! sampled, each sample is matched with its nearest cloud point, and the largest matched
//! distance is the modeling error; the other direction is the exact point-to-surface distance.
//!
//! Samples are placed by area on the faces' exact surfaces, stratified on each face's
//! parameters and kept inside its trim loops (`modeling/samples.rs`; a raster of each trim
//! region answers most inside tests, `modeling/raster.rs`), no denser than the scan: at its
//! median point spacing, or wider so that there are no more samples than scan points. Faces or
//! parts the scan did not see (no cloud point within `max_distance` of a sample) are counted in
//! [`ModelingError::coverage`] but left out of the model → scan figures.
//!
//! [`modeling_error`] measures any tessellated design with the deviation engine.
//! [`modeling_error_from_feet`] measures an as-built model fitted on the design's own parameters
//! from the points' closest points on the design (the segmentation's): one Newton per point,
//! more near the model's edges (`modeling/seeded.rs`); no tessellation of the model and no
//! second closest-point engine. Before it, the as-built model was tessellated by OCCT at
//! 0.05 mm for both directions: 47-52 s of a 61 s rebuild of the validation nozzle, 2.4 GB.
//!
//! Working memory: a kd-tree holding the points once in leaf order with their u32 indices
//! (`modeling/index.rs`, 28.6 bytes per point), then one f32 per matched sample (8 while they
//! are gathered) or per measured point: at most about 1.45 times the 24 bytes of the raw
//! points, reported in [`ModelingError::bytes`].
use std::collections::BTreeMap;
use std::time::Instant;

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::model::{ClosestPoint, DeviationModel};
use super::params::DeviationParams;
use super::trim::TrimRegion;
use crate::design::Design;
use crate::{Error, Progress, Result};

mod index;
mod raster;
mod samples;
mod seeded;

use index::PointIndex;
use raster::TrimRaster;
use samples::{splitmix, FaceGrid, FaceProbe};
use seeded::SeededModel;

/// Distances of one direction (mm, unsigned).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DistanceSummary {
    /// Matched pairs.
    pub count: usize,
    /// Largest distance: the modeling error of this direction.
    pub max: f64,
    /// Mean distance.
    pub mean: f64,
    /// Root mean square.
    pub rms: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl DistanceSummary {
    /// Sorts `d` (distances rounded to f32) and summarises it, sums in f64; `max` is the exact
    /// largest distance (f64) the f32 values were rounded from.
    fn of(d: &mut [f32], max: f64) -> DistanceSummary {
        if d.is_empty() {
            return DistanceSummary { count: 0, max: f64::NAN, mean: f64::NAN, rms: f64::NAN, p95: f64::NAN };
        }
        d.sort_unstable_by(f32::total_cmp);
        let n = d.len() as f64;
        let k = ((d.len() - 1) as f64 * 0.95).round() as usize;
        DistanceSummary {
            count: d.len(),
            max,
            mean: d.iter().map(|&x| x as f64).sum::<f64>() / n,
            rms: (d.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>() / n).sqrt(),
            p95: d[k] as f64,
        }
    }
}

/// Model → scan figures of one face.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaceModelingError {
    /// Face id (MapShapes index).
    pub face: usize,
    /// Samples on the face (its area is about `samples` × [`ModelingError::sample_spacing`]²).
    pub samples: usize,
    /// Samples with a cloud point within `max_distance`.
    pub matched: usize,
    /// Their distances.
    pub summary: DistanceSummary,
}

/// Modeling error both ways.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelingError {
    /// Model samples → nearest cloud point, over the samples with one within `max_distance`
    /// (seed 001's modeling error is `model_to_scan.max`).
    pub model_to_scan: DistanceSummary,
    /// Cloud points → exact surfaces (unsigned), points within `max_distance`.
    pub scan_to_model: DistanceSummary,
    /// Per face, model → scan.
    pub faces: Vec<FaceModelingError>,
    /// Model samples, all faces (never more than the scan's points).
    pub samples: usize,
    /// Spacing of the samples (mm): the scan's median point spacing, or wider where the model
    /// is larger than the scan covers (no more samples than points).
    pub sample_spacing: f64,
    /// Share of the samples with a cloud point within `max_distance`: the share of the model's
    /// area the scan covers.
    pub coverage: f64,
    /// Bytes of the largest buffers held at once (point index, distances): the working memory,
    /// the points themselves not counted.
    pub bytes: usize,
    /// Wall time of each step (s): `trims` (the faces' trim regions; with the deviation engine
    /// in [`modeling_error`]), `index` (the points' kd-tree, and their spacing when it was not
    /// given; built while the trims are, in [`modeling_error_from_feet`]), `model to scan`
    /// (samples and their nearest points), `scan to model`; a
    /// rebuild adds `model data` (the built shape's faces) and `tessellation` (the design's
    /// carried onto the model for a later inspection).
    pub seconds: BTreeMap<String, f64>,
}

/// Parameters of [`modeling_error_from_feet`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelingParams {
    /// Pairs farther than this are not matched, both ways (mm). Default 10.
    pub max_distance: f64,
    /// Spacing of the model samples (mm), the scan's point spacing; 0: measured (the median
    /// distance from a point to its nearest neighbour). Default 0.
    pub sample_spacing: f64,
}

impl Default for ModelingParams {
    fn default() -> Self {
        ModelingParams { max_distance: 10.0, sample_spacing: 0.0 }
    }
}

impl ModelingParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `max_distance` (> 0, not NaN) or `sample_spacing`
    /// (finite, >= 0).
    pub fn validate(&self) -> Result<()> {
        if !(self.max_distance > 0.0) {
            return Err(Error::param("max_distance", self.max_distance, "> 0 mm"));
        }
        if !(self.sample_spacing.is_finite() && self.sample_spacing >= 0.0) {
            return Err(Error::param("sample_spacing", self.sample_spacing, "a spacing >= 0 mm (0: measured)"));
        }
        Ok(())
    }
}

/// Modeling error of `design` against `points` (mm, design frame): scan → model by the
/// deviation engine on `design`'s tessellation, model → scan from samples by area at the
/// scan's median point spacing. `params.max_distance` bounds both directions.
///
/// # Errors
/// [`Error::InvalidParam`] from the parameters; [`Error::InvalidInput`] for non-finite
/// points or a design without tessellation; [`Error::TooFewPoints`] for an empty cloud;
/// [`Error::Cancelled`].
pub fn modeling_error(
    design: &Design,
    points: &[Point3<f64>],
    params: &DeviationParams,
    progress: &Progress,
) -> Result<ModelingError> {
    params.validate()?;
    let t = Instant::now();
    let engine = DeviationModel::new(design, &params.engine)?;
    let built = t.elapsed().as_secs_f64();
    let mut m = modeling_error_on(&engine, points, params, progress)?;
    // The engine's build counted with the trims, as before there was a job to hold it.
    *m.seconds.entry("trims".to_string()).or_insert(0.0) += built;
    Ok(m)
}

/// [`modeling_error`] on the closest-point model `engine` already built for its design (a
/// job's), which then is not built again. `params.engine` is not used.
///
/// # Errors
/// As [`modeling_error`].
pub fn modeling_error_on(
    engine: &DeviationModel<'_>,
    points: &[Point3<f64>],
    params: &DeviationParams,
    progress: &Progress,
) -> Result<ModelingError> {
    params.validate()?;
    check_points(points)?;
    let design = engine.design();
    if design.faces.iter().all(|f| f.mesh.is_none()) {
        return Err(Error::input("design", "no face is tessellated: export it with a mesh deflection"));
    }
    let mut seconds = BTreeMap::new();
    let t = Instant::now();
    let trims = trims_of(design);
    let rasters = rasters_of(design, &trims);
    seconds.insert("trims".to_string(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let index = PointIndex::new(points);
    let spacing = median_spacing(&index, points);
    seconds.insert("index".to_string(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let m2s =
        model_to_scan(design, &trims, &rasters, &index, points.len(), spacing, params.max_distance, None, progress)?;
    seconds.insert("model to scan".to_string(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let scan_to_model =
        scan_to_model(points, progress, |_, p| engine.closest_point(p, params.max_distance).map(|c| c.distance.abs()))?;
    seconds.insert("scan to model".to_string(), t.elapsed().as_secs_f64());
    let bytes = index.bytes() + m2s.bytes.max(4 * points.len());
    Ok(m2s.finish(scan_to_model, bytes, seconds))
}

/// Modeling error of `model`, an as-built model whose faces are fitted on the parameters of
/// design faces, against `points` (mm, design frame), from each point's closest point on the
/// design: `feet[i]` where given (the segmentation's), else `design`'s engine. Model face
/// `face_of[f]` shares the parameters of design face `f` (None: not in the model). `model`
/// needs no tessellation.
///
/// Scan → model: per point, Newton on its design face's model face from the design foot's
/// (u, v), and near the model's edges (within twice the distance found) on those edges and on
/// the faces that use them. That is the deviation engine's answer on the model wherever the
/// nearest model face is the point's design face or meets it at an edge near the point (point
/// for point on the generated nozzle and machined part, the validation nozzle and the pawn);
/// a face that comes closer without such an edge (a wall thinner than twice the search
/// distance, from its other side) is not looked for. Model → scan: samples by area at
/// `params.sample_spacing`.
///
/// # Errors
/// [`Error::InvalidParam`] from the parameters; [`Error::InvalidInput`] for non-finite points
/// or when `feet` or `face_of` do not match `points` and the design; [`Error::TooFewPoints`]
/// for an empty cloud; [`Error::Cancelled`].
pub fn modeling_error_from_feet(
    model: &Design,
    design: &DeviationModel<'_>,
    face_of: &[Option<usize>],
    feet: &[Option<ClosestPoint>],
    points: &[Point3<f64>],
    params: &ModelingParams,
    progress: &Progress,
) -> Result<ModelingError> {
    params.validate()?;
    check_points(points)?;
    let dfaces = &design.design().faces;
    if feet.len() != points.len() {
        return Err(Error::input("feet", format!("{} feet for {} points", feet.len(), points.len())));
    }
    if face_of.len() != dfaces.len() || face_of.iter().flatten().any(|&m| m >= model.faces.len()) {
        return Err(Error::input(
            "face_of",
            format!(
                "expected one entry per design face ({}), each a model face below {}",
                dfaces.len(),
                model.faces.len()
            ),
        ));
    }
    let mut design_of = vec![None; model.faces.len()];
    for (f, m) in face_of.iter().enumerate() {
        if let Some(m) = m {
            design_of[*m] = Some(f);
        }
    }
    let mut seconds = BTreeMap::new();
    // Both sit idle on one thread at times (the largest face's loops, the first median split).
    let ((trims, trim_seconds), (index, index_seconds)) = rayon::join(
        || {
            let t = Instant::now();
            (trims_of(model), t.elapsed().as_secs_f64())
        },
        || {
            let t = Instant::now();
            (PointIndex::new(points), t.elapsed().as_secs_f64())
        },
    );
    let t = Instant::now();
    let rasters = rasters_of(model, &trims);
    seconds.insert("trims".to_string(), trim_seconds + t.elapsed().as_secs_f64());
    let t = Instant::now();
    let spacing = if params.sample_spacing > 0.0 { params.sample_spacing } else { median_spacing(&index, points) };
    seconds.insert("index".to_string(), index_seconds + t.elapsed().as_secs_f64());
    // How far the model strays from the design at its samples (same parameters): a point
    // within max_distance of the model is within max_distance + that of the design.
    let offset = |m: usize, uv: [f64; 2], q: &Point3<f64>| -> f64 {
        design_of[m].map_or(0.0, |f| (dfaces[f].surface.point(uv[0], uv[1]) - q).norm())
    };
    let t = Instant::now();
    let m2s = model_to_scan(
        model,
        &trims,
        &rasters,
        &index,
        points.len(),
        spacing,
        params.max_distance,
        Some(&offset),
        progress,
    )?;
    seconds.insert("model to scan".to_string(), t.elapsed().as_secs_f64());
    let index_bytes = index.bytes();
    drop(index);
    let t = Instant::now();
    let reach = params.max_distance + 1.25 * m2s.max_offset + 1e-3;
    let sm = SeededModel::new(model, &rasters, m2s.spacing)?;
    let scan_to_model = scan_to_model(points, progress, |i, p| {
        let c = feet[i].or_else(|| design.closest_point(p, reach))?;
        let seed = face_of.get(c.face as usize).copied().flatten().map(|m| (m, c.uv));
        sm.distance(p, seed, params.max_distance)
    })?;
    seconds.insert("scan to model".to_string(), t.elapsed().as_secs_f64());
    let bytes = (index_bytes + m2s.bytes).max(4 * points.len() + sm.bytes());
    Ok(m2s.finish(scan_to_model, bytes, seconds))
}

/// Refuses an empty cloud and non-finite points.
fn check_points(points: &[Point3<f64>]) -> Result<()> {
    if points.is_empty() {
        return Err(Error::TooFewPoints { stage: "modeling error", need: 1, got: 0 });
    }
    crate::local::check_points(points)
}

/// The trim regions of `design`'s faces.
fn trims_of(design: &Design) -> Vec<TrimRegion> {
    let ranges: Vec<[f64; 2]> = design.edges.iter().map(|e| e.range).collect();
    design.faces.par_iter().map(|f| TrimRegion::new(f, &ranges)).collect()
}

/// The point-in-face rasters of `design`'s faces.
fn rasters_of<'a>(design: &'a Design, trims: &'a [TrimRegion]) -> Vec<TrimRaster<'a>> {
    design.faces.par_iter().zip(trims).map(|(f, t)| TrimRaster::new(f, t)).collect()
}

/// Per-sample offset of [`modeling_error_from_feet`]: (model face, uv, sample) → distance to
/// the design at the same parameters (mm).
type OffsetFn<'f> = &'f (dyn Fn(usize, [f64; 2], &Point3<f64>) -> f64 + Sync);

/// The model → scan direction as measured.
struct ModelToScan {
    faces: Vec<FaceModelingError>,
    summary: DistanceSummary,
    samples: usize,
    spacing: f64,
    /// Largest offset at a sample (0 without an offset function).
    max_offset: f64,
    /// Its buffers (the distances of each face and of all).
    bytes: usize,
}

impl ModelToScan {
    /// With the other direction: the whole figure; `bytes`: the working memory of both.
    fn finish(self, scan_to_model: DistanceSummary, bytes: usize, seconds: BTreeMap<String, f64>) -> ModelingError {
        ModelingError {
            coverage: if self.samples > 0 { self.summary.count as f64 / self.samples as f64 } else { 0.0 },
            model_to_scan: self.summary,
            scan_to_model,
            faces: self.faces,
            samples: self.samples,
            sample_spacing: self.spacing,
            bytes,
            seconds,
        }
    }
}

/// Unsigned distance of each point by `distance(i, point)` (None: farther than the search
/// distance), in parallel with fixed chunks, summarised.
fn scan_to_model(
    points: &[Point3<f64>],
    progress: &Progress,
    distance: impl Fn(usize, &Point3<f64>) -> Option<f64> + Sync,
) -> Result<DistanceSummary> {
    const CHUNK: usize = 4096;
    let mut d = vec![f32::NAN; points.len()];
    let max = d
        .par_chunks_mut(CHUNK)
        .zip(points.par_chunks(CHUNK))
        .enumerate()
        .map(|(c, (d, pts))| {
            progress.check()?;
            let mut max = f64::NEG_INFINITY;
            for (k, (d, p)) in d.iter_mut().zip(pts).enumerate() {
                if let Some(x) = distance(c * CHUNK + k, p) {
                    *d = x as f32;
                    max = max.max(x);
                }
            }
            Ok::<f64, Error>(max)
        })
        .try_reduce(|| f64::NEG_INFINITY, |a, b| Ok(a.max(b)))?;
    d.retain(|x| x.is_finite());
    Ok(DistanceSummary::of(&mut d, max))
}

/// Model → scan: samples of every face by area at `spacing` or wider (no more samples than
/// `points`), each matched with its nearest point within `max_distance`.
#[allow(clippy::too_many_arguments)]
fn model_to_scan(
    model: &Design,
    trims: &[TrimRegion],
    rasters: &[TrimRaster],
    index: &PointIndex,
    points: usize,
    spacing: f64,
    max_distance: f64,
    offset: Option<OffsetFn<'_>>,
    progress: &Progress,
) -> Result<ModelToScan> {
    let probes: Vec<FaceProbe> =
        model.faces.par_iter().zip(trims).zip(rasters).map(|((f, tr), r)| FaceProbe::new(f, tr, r)).collect();
    let area: f64 = probes.iter().map(|p| p.area).sum();
    // 0.9: the area is an estimate; a count still above the points' narrows the spacing again.
    let mut s = spacing.max((area / (0.9 * points as f64)).sqrt());
    if !(s.is_finite() && s > 0.0) {
        s = 1.0;
    }
    loop {
        let grids: Vec<FaceGrid> = probes.iter().map(|p| p.grid(s)).collect();
        let mut m = sample_faces(model, rasters, &grids, index, max_distance, offset, progress)?;
        if m.samples <= points {
            m.spacing = s;
            return Ok(m);
        }
        s *= (m.samples as f64 / (0.9 * points as f64)).sqrt();
    }
}

/// Median distance from a point to its nearest neighbour, over an even stride of at most
/// 20 000 points (0 when all coincide).
fn median_spacing(index: &PointIndex, points: &[Point3<f64>]) -> f64 {
    let stride = points.len().div_ceil(20_000).max(1);
    let mut d: Vec<f64> = (0..points.len())
        .into_par_iter()
        .step_by(stride)
        .filter_map(|i| index.nearest_within(&points[i], f64::INFINITY, i as u32))
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    let m = d.len() / 2;
    *d.select_nth_unstable_by(m, f64::total_cmp).1
}

/// The samples of each face's grid and their nearest points within `max_distance`.
fn sample_faces(
    model: &Design,
    rasters: &[TrimRaster],
    grids: &[FaceGrid],
    index: &PointIndex,
    max_distance: f64,
    offset: Option<OffsetFn<'_>>,
    progress: &Progress,
) -> Result<ModelToScan> {
    // Work units of about 4096 grid cells: rows of one face.
    let mut units: Vec<(usize, std::ops::Range<usize>)> = Vec::new();
    for (fi, g) in grids.iter().enumerate() {
        let (mut start, mut cells) = (0, 0);
        for j in 0..g.row_count() {
            cells += g.cells(j..j + 1);
            if cells >= 4096 || j + 1 == g.row_count() {
                units.push((fi, start..j + 1));
                (start, cells) = (j + 1, 0);
            }
        }
    }
    let done: Vec<(usize, Vec<f32>, usize, f64, f64)> = units
        .into_par_iter()
        .map(|(fi, rows)| -> Result<(usize, Vec<f32>, usize, f64, f64)> {
            progress.check()?;
            let (mut d, mut count, mut off, mut max) = (Vec::new(), 0usize, 0.0f64, f64::NEG_INFINITY);
            // Samples come along rows: the last one's nearest point starts the next search.
            let mut hint = None;
            grids[fi].for_each(&model.faces[fi], &rasters[fi], splitmix(fi as u64), rows, |q, uv| {
                count += 1;
                match index.nearest_from(&q, max_distance, u32::MAX, hint) {
                    Some((x, p)) => {
                        d.push(x as f32);
                        max = max.max(x);
                        hint = Some(p);
                    }
                    None => hint = None,
                }
                // The offset varies with the deformation, over many samples: every 8th bounds it.
                if let (Some(o), 0) = (offset, count % 8) {
                    off = off.max(o(fi, uv, &q));
                }
            });
            Ok((fi, d, count, off, max))
        })
        .collect::<Result<_>>()?;
    // One buffer, faces in order (the units are), 4 bytes per matched sample.
    let mut all: Vec<f32> = Vec::with_capacity(done.iter().map(|u| u.1.len()).sum());
    let mut per_face: Vec<(std::ops::Range<usize>, usize, f64)> = vec![(0..0, 0, f64::NEG_INFINITY); model.faces.len()];
    let mut max_offset = 0.0f64;
    for (fi, d, count, off, max) in done {
        let f = &mut per_face[fi];
        let start = if f.0.is_empty() { all.len() } else { f.0.start };
        all.extend_from_slice(&d);
        *f = (start..all.len(), f.1 + count, f.2.max(max));
        max_offset = max_offset.max(off);
    }
    let samples = per_face.iter().map(|f| f.1).sum();
    let max = per_face.iter().map(|f| f.2).fold(f64::NEG_INFINITY, f64::max);
    // While it was filled, the units' buffers still held the rest.
    let bytes = 8 * all.capacity();
    let faces = per_face
        .into_iter()
        .enumerate()
        .map(|(i, (range, count, max))| FaceModelingError {
            face: i,
            samples: count,
            matched: range.len(),
            summary: DistanceSummary::of(&mut all[range], max),
        })
        .collect();
    Ok(ModelToScan { faces, summary: DistanceSummary::of(&mut all, max), samples, spacing: 0.0, max_offset, bytes })
}
