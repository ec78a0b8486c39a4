//! Segmentation of a registered scan by the design's faces (seed 001 §3.3.1, with the seeds
//! chosen automatically).
//!
//! 1. **Seeds**: each point's closest point on the exact trimmed faces (the deviation engine):
//!    a point within the distance band (measured from the data, [`band`], unless
//!    [`SegmentParams::max_distance`] is given) whose foot lies inside a face (not on its
//!    boundary) and, when normals are given, whose normal is within
//!    [`SegmentParams::max_angle_deg`] of the face's, belongs to that face.
//! 2. **Edge band**: points whose foot lies within [`SegmentParams::edge_band`] of a design edge
//!    (seams excluded) are ambiguous between the faces meeting there and stay unassigned.
//! 3. **Regions**: the assigned points of each face are grown into regions over the kNN graph
//!    (neighbours assigned to the same face); regions of a face smaller than
//!    [`SegmentParams::min_region`] points, such as a few points the deformation carried across
//!    an edge, are unassigned.
//! 4. **Coverage**: per face, the share of its area (samples spread by area on the exact
//!    surface) with an assigned point of the face within 3 spacings; faces under
//!    [`SegmentParams::min_points`] points are flagged.
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::deviation::{ClosestPoint, DeviationModel, Location};
use crate::local::{median_spacing, NeighbourParams, Neighbourhoods, SpatialIndex};
use crate::{Error, Progress, Result};

mod band;
pub use band::{DistanceBand, LeftOut};

/// Parameters of [`segment`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentParams {
    /// Points farther than this from the design are left out (mm). Default `None`: the band
    /// of signed distances the scan's surface spans, measured from the data (see [`band`]).
    pub max_distance: Option<f64>,
    /// Largest angle between a point's normal (either sign) and its face's (degrees). Default 30.
    pub max_angle_deg: f64,
    /// Half width of the ambiguous band around design edges (mm); 0 = 2 point spacings.
    /// Default 0.
    pub edge_band: f64,
    /// Neighbours of the spacing estimate and of the region graph. Default 10.
    pub k: usize,
    /// Regions of a face with fewer points are dropped. Default 20.
    pub min_region: usize,
    /// Faces with fewer assigned points are flagged. Default 50.
    pub min_points: usize,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams { max_distance: None, max_angle_deg: 30.0, edge_band: 0.0, k: 10, min_region: 20, min_points: 50 }
    }
}

impl SegmentParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        if let Some(m) = self.max_distance {
            Error::positive("max_distance", m)?;
        }
        if !(self.max_angle_deg > 0.0 && self.max_angle_deg <= 90.0) {
            return Err(Error::param("max_angle_deg", self.max_angle_deg, "an angle in (0, 90]"));
        }
        if !(self.edge_band.is_finite() && self.edge_band >= 0.0) {
            return Err(Error::param("edge_band", self.edge_band, "a width >= 0 mm (0 = 2 spacings)"));
        }
        if self.k < 2 {
            return Err(Error::param("k", self.k, ">= 2"));
        }
        Ok(())
    }
}

/// Why a point has no face.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Unassigned {
    /// It has a face.
    No = 0,
    /// Farther than `max_distance` from the design, or its foot is off every face.
    OffDesign = 1,
    /// In the band around a design edge.
    EdgeBand = 2,
    /// Its normal disagrees with the face's.
    Normal = 3,
    /// In a region of its face too small to trust.
    SmallRegion = 4,
    /// Its foot is inside a face but its distance lies outside the band measured from the data.
    BeyondBand = 5,
}

/// Coverage of one face.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceCoverage {
    /// Face id.
    pub face: usize,
    /// Points assigned to it.
    pub points: usize,
    /// Share of its area with data (0–1).
    pub covered: f64,
    /// Fewer than `min_points` points: too little data to fit.
    pub flagged: bool,
}

/// Result of [`segment`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segmentation {
    /// Per point: its face, or -1.
    pub face: Vec<i32>,
    /// Per point: why it has none ([`Unassigned::No`] when it has one).
    pub unassigned: Vec<Unassigned>,
    /// Per design face.
    pub faces: Vec<FaceCoverage>,
    /// Median point spacing measured (mm).
    pub spacing: f64,
    /// Edge band used (mm).
    pub edge_band: f64,
    /// The signed distances points were taken from (measured, or `±max_distance`).
    pub band: DistanceBand,
    /// Per point: its exact closest point on its face, for the assigned points (kept for the
    /// stages that fit the faces; not serialised).
    #[serde(skip)]
    pub feet: Vec<Option<ClosestPoint>>,
}

/// Samples of the design's edges (seams left out), at most `step` apart.
fn edge_samples(model: &DeviationModel, step: f64) -> Vec<Point3<f64>> {
    let design = model.design();
    let mut seam = vec![false; design.edges.len()];
    for f in &design.faces {
        for u in f.wires.iter().flat_map(|w| &w.edges) {
            if u.seam {
                seam[u.edge] = true;
            }
        }
    }
    let mut out = Vec::new();
    for (e, s) in design.edges.iter().zip(&seam) {
        let Some(c) = e.curve.as_ref().filter(|_| !*s && !e.degenerate) else { continue };
        let [a, b] = e.range;
        // Length from a coarse polyline, then even samples.
        let coarse: Vec<Point3<f64>> = (0..=16).map(|i| c.point(a + (b - a) * i as f64 / 16.0)).collect();
        let len: f64 = coarse.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let n = ((len / step).ceil() as usize).clamp(1, 1_000_000);
        out.extend((0..=n).map(|i| c.point(a + (b - a) * i as f64 / n as f64)));
    }
    out
}

/// The band of signed distances to `model`'s design that the surface of `points` (design frame,
/// registered) spans, measured from the data as the segmentation measures it (see [`band`]):
/// for an inspection whose "no data" distance should follow the part rather than a fixed
/// number. `normals` (any sign) enable the normal check; `params.k` and `params.max_angle_deg`
/// are used.
///
/// # Errors
/// As [`segment`].
pub fn measure_band(
    model: &DeviationModel,
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    params: &SegmentParams,
    progress: &Progress,
) -> Result<DistanceBand> {
    let auto = SegmentParams { max_distance: None, ..params.clone() };
    auto.validate()?;
    if points.len() <= auto.k {
        return Err(Error::TooFewPoints { stage: "distance band", need: auto.k + 1, got: points.len() });
    }
    let nb = Neighbourhoods::build(points, &NeighbourParams { k: auto.k, radius: None }, progress)?;
    let spacing = median_spacing(points, &nb);
    if !(spacing > 0.0) {
        return Err(Error::input("scan", "its median point spacing is 0: remove the duplicates first (asbuilt clean)"));
    }
    let reach = band::search_reach(points, spacing);
    let found: Vec<Option<ClosestPoint>> = points.par_iter().map(|p| model.closest_point(p, reach)).collect();
    progress.check()?;
    let eligible = eligible_feet(model, &found, normals, auto.max_angle_deg);
    Ok(band::measure(points, &found, &eligible, &nb, auto.k, spacing, reach, auto.min_region))
}

/// Per point: its foot lies inside a face and, with normals, its normal is within `max_angle_deg`
/// of the face's.
fn eligible_feet(
    model: &DeviationModel,
    found: &[Option<ClosestPoint>],
    normals: Option<&[Vector3<f64>]>,
    max_angle_deg: f64,
) -> Vec<bool> {
    let cos_max = max_angle_deg.to_radians().cos();
    let design = model.design();
    (0..found.len())
        .into_par_iter()
        .map(|i| {
            found[i].as_ref().is_some_and(|c| {
                c.location == Location::Face
                    && normals.is_none_or(|n| {
                        let f = &design.faces[c.face as usize];
                        f.surface.normal(c.uv[0], c.uv[1]).is_some_and(|m| m.dot(&n[i]).abs() >= cos_max)
                    })
            })
        })
        .collect()
}

/// Segments `points` (design frame, registered) by the faces of `model`'s design; see the module
/// doc. `normals` (any sign) enable the normal check.
///
/// # Errors
/// [`Error::InvalidParam`] for bad parameters or normals of another length;
/// [`Error::TooFewPoints`] below `k` + 1 points; [`Error::InvalidInput`] for non-finite points;
/// [`Error::Cancelled`].
pub fn segment(
    model: &DeviationModel,
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    params: &SegmentParams,
    progress: &Progress,
) -> Result<Segmentation> {
    segment_with(model, points, normals, None, params, progress)
}

/// As [`segment`], on kNN lists built already (`nb`, over `points`, with at least `params.k`
/// neighbours each; their first `params.k` are used), when the caller has them.
///
/// # Errors
/// As [`segment`]; [`Error::InvalidInput`] / [`Error::InvalidParam`] when `nb` was built over
/// other points or holds fewer than `params.k` neighbours.
pub fn segment_with(
    model: &DeviationModel,
    points: &[Point3<f64>],
    normals: Option<&[Vector3<f64>]>,
    nb: Option<&Neighbourhoods>,
    params: &SegmentParams,
    progress: &Progress,
) -> Result<Segmentation> {
    params.validate()?;
    if let Some(n) = normals {
        if n.len() != points.len() {
            return Err(Error::param("normals", n.len(), format!("{} normals, one per point", points.len())));
        }
    }
    if points.len() <= params.k {
        return Err(Error::TooFewPoints { stage: "segmentation", need: params.k + 1, got: points.len() });
    }
    let design = model.design();
    let built;
    let nb = match nb {
        Some(nb) => {
            nb.require(points.len(), params.k)?;
            nb
        }
        None => {
            built = Neighbourhoods::build(points, &NeighbourParams { k: params.k, radius: None }, progress)?;
            &built
        }
    };
    let spacing = median_spacing(points, nb);
    if !(spacing > 0.0) {
        // Every size below is a multiple of the spacing: at 0 the edge samples alone filled
        // 3.6 GB (1000 identical points).
        return Err(Error::input(
            "scan",
            format!(
                "its median point spacing is 0: at least half of its {} points coincide with another; remove the duplicates first (asbuilt clean)",
                points.len()
            ),
        ));
    }
    let band = if params.edge_band > 0.0 { params.edge_band } else { 2.0 * spacing };
    let edges = edge_samples(model, 0.25 * band);
    let edge_index = if edges.is_empty() { None } else { Some(SpatialIndex::new(&edges)?) };
    let cos_max = params.max_angle_deg.to_radians().cos();
    progress.check()?;
    // 1: every point's foot, as far as the band can reach.
    let reach = params.max_distance.unwrap_or_else(|| band::search_reach(points, spacing));
    let found: Vec<Option<ClosestPoint>> = points.par_iter().map(|p| model.closest_point(p, reach)).collect();
    progress.check()?;
    let normal_ok = |i: usize, c: &ClosestPoint| {
        normals.is_none_or(|n| {
            let f = &design.faces[c.face as usize];
            f.surface.normal(c.uv[0], c.uv[1]).is_some_and(|m| m.dot(&n[i]).abs() >= cos_max)
        })
    };
    let inside = |c: &Option<ClosestPoint>| c.as_ref().is_some_and(|c| c.location == Location::Face);
    let band_of = match params.max_distance {
        Some(m) => DistanceBand::fixed(m),
        None => {
            let eligible = eligible_feet(model, &found, normals, params.max_angle_deg);
            band::measure(points, &found, &eligible, nb, params.k, spacing, reach, params.min_region)
        }
    };
    progress.check()?;
    // 1–2: seeds inside the band, off the edge band, with the normal check.
    let near_edge = |q: &Point3<f64>| {
        edge_index.as_ref().is_some_and(|x| x.nearest_within(q, band).is_some_and(|(_, d2)| d2 < band * band))
    };
    let seed = |i: usize| -> ((i32, Unassigned), Option<ClosestPoint>) {
        let Some(c) = found[i].filter(|_| inside(&found[i])) else { return ((-1, Unassigned::OffDesign), None) };
        if !band_of.contains(c.distance) {
            let why = if band_of.from_data { Unassigned::BeyondBand } else { Unassigned::OffDesign };
            return ((-1, why), None);
        }
        if near_edge(&c.foot) {
            return ((-1, Unassigned::EdgeBand), None);
        }
        if !normal_ok(i, &c) {
            return ((-1, Unassigned::Normal), None);
        }
        ((c.face as i32, Unassigned::No), Some(c))
    };
    let (mut label, feet): (Vec<(i32, Unassigned)>, Vec<Option<ClosestPoint>>) =
        (0..points.len()).into_par_iter().map(seed).unzip();
    progress.check()?;
    // 3: regions of each face over the kNN graph; small ones are dropped.
    let mut region = vec![u32::MAX; points.len()];
    let mut sizes: Vec<usize> = Vec::new();
    for s in 0..points.len() {
        if label[s].0 < 0 || region[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let (mut stack, mut size) = (vec![s], 0usize);
        region[s] = id;
        while let Some(i) = stack.pop() {
            size += 1;
            for &j in nb.knn_first(i, params.k) {
                let j = j as usize;
                if region[j] == u32::MAX && label[j].0 == label[i].0 {
                    region[j] = id;
                    stack.push(j);
                }
            }
        }
        sizes.push(size);
    }
    for (l, &r) in label.iter_mut().zip(&region) {
        if l.0 >= 0 && sizes[r as usize] < params.min_region {
            *l = (-1, Unassigned::SmallRegion);
        }
    }
    // 4: coverage by samples of each face near an assigned point of the face.
    // By the points' feet: a part deformed by more than a few spacings lies that far off its
    // design face, and would leave it "uncovered" where the scan saw all of it.
    let mut by_face: Vec<Vec<Point3<f64>>> = vec![Vec::new(); design.faces.len()];
    for (l, c) in label.iter().zip(&feet) {
        if let (true, Some(c)) = (l.0 >= 0, c) {
            by_face[l.0 as usize].push(c.foot);
        }
    }
    let counts: Vec<usize> = by_face.iter().map(Vec::len).collect();
    // A sample of the face is covered when an assigned point of the face lies within 3
    // spacings (areas seen by one station only are sparser than the median).
    let reach = 3.0 * spacing;
    let density = 1.0 / (reach * reach);
    let faces = design
        .faces
        .par_iter()
        .enumerate()
        .map(|(fi, f)| {
            // A face with no point has no coverage: no need to sample it.
            let samples = if counts[fi] > 0 { f.sample_uv_by_area(density, 5) } else { Vec::new() };
            let covered = match SpatialIndex::new(&by_face[fi]) {
                Ok(index) if !samples.is_empty() => {
                    let near = |uv: &&nalgebra::Point2<f64>| {
                        let q = f.surface.point(uv.x, uv.y);
                        index.nearest_within(&q, reach).is_some_and(|(_, d2)| d2 <= reach * reach)
                    };
                    samples.iter().filter(near).count() as f64 / samples.len() as f64
                }
                _ => 0.0,
            };
            FaceCoverage { face: fi, points: counts[fi], covered, flagged: counts[fi] < params.min_points }
        })
        .collect();
    Ok(Segmentation {
        face: label.iter().map(|l| l.0).collect(),
        unassigned: label.iter().map(|l| l.1).collect(),
        faces,
        spacing,
        edge_band: band,
        band: band_of,
        feet: feet.into_iter().zip(&label).map(|(c, l)| c.filter(|_| l.0 >= 0)).collect(),
    })
}
