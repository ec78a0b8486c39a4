//! The stage entry: closest points of a whole cloud, in parallel with fixed chunking.
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::model::{DeviationModel, Location};
use super::params::{DeviationMode, DeviationParams};
use crate::design::Design;
use crate::{Progress, Result};

/// Face id of a point without data.
pub const NO_FACE: u32 = u32::MAX;

/// Per-point results, structure of arrays in input order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PointDeviations {
    /// Signed deviation (mm, + outside the material) as [`DeviationParams::mode`] asks
    /// (default the shortest distance); NaN for no data.
    pub distance: Vec<f64>,
    /// Nearest face (MapShapes index), [`NO_FACE`] for no data.
    pub face: Vec<u32>,
    /// Foot point on the design (NaN for no data).
    pub foot: Vec<Point3<f64>>,
    /// (u, v) of the foot on the face's NURBS (NaN for no data).
    pub uv: Vec<[f64; 2]>,
    /// Interior / edge / vertex; None for no data (farther than `max_distance`, or a
    /// non-finite input point).
    pub location: Vec<Option<Location>>,
}

impl PointDeviations {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.distance.len()
    }
    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.distance.is_empty()
    }
    /// True when point `i` was measured.
    pub fn has_data(&self, i: usize) -> bool {
        self.face[i] != NO_FACE
    }
}

/// Signed distance of every point to the exact trimmed faces of `design`.
///
/// Builds a [`DeviationModel`] and runs [`measure`]. Points in the design frame (mm).
///
/// # Errors
/// [`crate::Error::InvalidParam`] from [`DeviationParams::validate`]; the errors of
/// [`DeviationModel::new`]; [`crate::Error::Cancelled`].
///
/// ```
/// # use asbuilt_core::deviation::{deviation, DeviationParams};
/// # use asbuilt_core::design::*;
/// # use asbuilt_core::nurbs::BSplineSurface;
/// # use nalgebra::{Point2, Point3};
/// // A 10 x 10 mm square plane face z = 0 (no trim loops: the whole patch), meshed by 2 triangles.
/// let s = BSplineSurface::new(1, 1, vec![0.0, 10.0], vec![2, 2], vec![0.0, 10.0], vec![2, 2],
///     vec![Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 10.0, 0.0),
///          Point3::new(10.0, 0.0, 0.0), Point3::new(10.0, 10.0, 0.0)], vec![]).unwrap();
/// let mesh = Tessellation {
///     vertices: s.poles.clone(),
///     uv: vec![Point2::new(0.0, 0.0), Point2::new(0.0, 10.0), Point2::new(10.0, 0.0), Point2::new(10.0, 10.0)],
///     triangles: vec![[0, 2, 3], [0, 3, 1]],
/// };
/// let face = DesignFace { id: 0, kind: SurfaceKind::BSpline, reversed: false, surface: s,
///     nurbs_tolerance: 0.0, uv_bounds: [0.0, 10.0, 0.0, 10.0], wires: vec![], solid: None,
///     tolerance: 1e-7, mesh: Some(mesh) };
/// let design = Design { faces: vec![face], ..Default::default() };
/// let pts = [Point3::new(3.0, 4.0, 0.25), Point3::new(5.0, 5.0, -0.5), Point3::new(3.0, 3.0, 50.0)];
/// let r = deviation(&design, &pts, &DeviationParams::default(), &Default::default()).unwrap();
/// assert!((r.distance[0] - 0.25).abs() < 1e-12);
/// assert!((r.distance[1] + 0.5).abs() < 1e-12);
/// assert!(!r.has_data(2)); // beyond max_distance = 10 mm
/// ```
pub fn deviation(
    design: &Design,
    points: &[Point3<f64>],
    params: &DeviationParams,
    progress: &Progress,
) -> Result<PointDeviations> {
    params.validate()?;
    let model = DeviationModel::new(design, &params.engine)?;
    measure(&model, points, params, progress)
}

/// Closest points of `points` on an existing model (reuse it across ICP iterations).
///
/// Chunks of `params.chunk_size` points run in parallel; each point's result depends only on
/// the point, so any thread count gives the same bits. Progress advances per chunk.
///
/// # Errors
/// [`crate::Error::InvalidParam`] from [`DeviationParams::validate`];
/// [`crate::Error::Cancelled`] once `progress` is cancelled.
pub fn measure(
    model: &DeviationModel<'_>,
    points: &[Point3<f64>],
    params: &DeviationParams,
    progress: &Progress,
) -> Result<PointDeviations> {
    params.validate()?;
    let n = points.len();
    progress.start(n as u64);
    let nan3 = Point3::new(f64::NAN, f64::NAN, f64::NAN);
    let mut out = PointDeviations {
        distance: vec![f64::NAN; n],
        face: vec![NO_FACE; n],
        foot: vec![nan3; n],
        uv: vec![[f64::NAN; 2]; n],
        location: vec![None; n],
    };
    let cs = params.chunk_size;
    let design = model.design();
    let axis = match params.mode {
        DeviationMode::Axis { axis } => Some(Vector3::from(axis).normalize()),
        _ => None,
    };
    out.distance
        .par_chunks_mut(cs)
        .zip(out.face.par_chunks_mut(cs))
        .zip(out.foot.par_chunks_mut(cs))
        .zip(out.uv.par_chunks_mut(cs))
        .zip(out.location.par_chunks_mut(cs))
        .zip(points.par_chunks(cs))
        .try_for_each(|(((((dist, face), foot), uv), loc), pts)| {
            progress.check()?;
            for (k, p) in pts.iter().enumerate() {
                if let Some(c) = model.closest_point(p, params.max_distance) {
                    dist[k] = match (params.mode, axis) {
                        (DeviationMode::Normal, _) => {
                            let f = &design.faces[c.face as usize];
                            match f.surface.normal(c.uv[0], c.uv[1]) {
                                Some(n) => (p - c.foot).dot(&n) * if f.reversed { -1.0 } else { 1.0 },
                                None => c.distance,
                            }
                        }
                        (_, Some(a)) => (p - c.foot).dot(&a),
                        _ => c.distance,
                    };
                    face[k] = c.face;
                    foot[k] = c.foot;
                    uv[k] = c.uv;
                    loc[k] = Some(c.location);
                }
            }
            progress.advance(pts.len() as u64);
            Ok(())
        })?;
    Ok(out)
}
