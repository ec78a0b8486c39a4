//! Inspection: a design shape against a scan, from files or from memory: the scan brought into
//! the design frame (unit, shift, pose), the exact signed deviations, their statistics and the
//! colour scale. The report folder is written by [`asbuilt_core::report`].
use std::path::Path;

use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::design::Design;
use asbuilt_core::deviation::{
    self, DeviationParams, DeviationStats, ModelingError, PointDeviations, StatsParams, Tolerance,
};
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::report::{ColorScale, ScaleKind};
use asbuilt_core::section::{section_profile, SectionParams, SectionPlane, SectionProfile};
use asbuilt_core::Progress;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::{export_design, ExportOptions, OcctError, Shape};

/// An inspection failure: from OCCT (reading the design) or from a core stage.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// Reading or exporting the design.
    #[error(transparent)]
    Occt(#[from] OcctError),
    /// Reading the scan, a parameter, or a stage.
    #[error(transparent)]
    Core(#[from] asbuilt_core::Error),
}

/// Parameters of [`inspect`] / [`inspect_files`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InspectParams {
    /// The distance engine and the search distance.
    pub deviation: DeviationParams,
    /// Tolerances and statistics.
    pub stats: StatsParams,
    /// Scan → design frame (mm), applied to the scan's source coordinates; identity when None.
    pub pose: Option<[f64; 16]>,
    /// Unit of a scan file that states none (ignored when the file says). Default unknown (mm).
    pub units: SourceUnits,
    /// Deflection of the design tessellation the engine searches (mm); the distances are exact
    /// whatever it is, only the speed changes. Default 0.1.
    pub mesh_deflection: f64,
    /// Colour scale of the map.
    pub scale: ScaleRequest,
    /// Planes to cut design and scan by (none by default); see [`sections`].
    pub sections: Vec<SectionPlane>,
    /// How the as-built section profiles are fitted.
    pub section: SectionParams,
    /// Take `deviation.max_distance` from the data: the largest distance either side of the
    /// band the scan's surface spans ([`asbuilt_core::segment::measure_band`]), so that a part
    /// deformed past a fixed number keeps its worst places measured. Default false.
    pub max_distance_from_data: bool,
}

/// The colour scale asked for: kind, range (automatic when None: [`ColorScale::auto`] for the
/// global tolerance) and bands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScaleRequest {
    /// Banded (default) or continuous.
    pub kind: ScaleKind,
    /// `[min, max]` (mm); None: automatic.
    pub range: Option<[f64; 2]>,
    /// Bands on each side of the tolerance (banded). Default 5.
    pub bands: usize,
}

impl Default for ScaleRequest {
    fn default() -> Self {
        ScaleRequest { kind: ScaleKind::Banded, range: None, bands: 5 }
    }
}

impl ScaleRequest {
    /// The scale for these deviations and the global tolerance.
    ///
    /// # Errors
    /// [`asbuilt_core::Error::InvalidParam`] from [`ColorScale::validate`].
    pub fn resolve(&self, distances: &[f64], tolerance: Tolerance) -> asbuilt_core::Result<ColorScale> {
        let auto = ColorScale::auto(distances, tolerance);
        let (min, max) = self.range.map_or((auto.min, auto.max), |[a, b]| (a, b));
        let s = ColorScale { kind: self.kind, min, max, tolerance, bands: self.bands };
        s.validate()?;
        Ok(s)
    }
}

impl Default for InspectParams {
    fn default() -> Self {
        InspectParams {
            deviation: DeviationParams::default(),
            stats: StatsParams::default(),
            pose: None,
            units: SourceUnits::Unknown,
            mesh_deflection: 0.1,
            scale: ScaleRequest::default(),
            sections: Vec::new(),
            section: SectionParams::default(),
            max_distance_from_data: false,
        }
    }
}

/// What an inspection measured.
#[derive(Clone, Debug)]
pub struct Inspection {
    /// The design as plain data (faces by MapShapes index).
    pub design: Design,
    /// The scan points in the design frame (mm), input order.
    pub points: Vec<Point3<f64>>,
    /// Per-point deviations.
    pub deviations: PointDeviations,
    /// Statistics and verdict.
    pub stats: DeviationStats,
    /// The colour scale used.
    pub scale: ColorScale,
    /// The sections asked for by [`InspectParams::sections`].
    pub sections: Vec<SectionProfile>,
    /// What the scan reader reported.
    pub warnings: Vec<String>,
    /// The band measured when [`InspectParams::max_distance_from_data`] asked for it.
    pub band: Option<asbuilt_core::segment::DistanceBand>,
}

/// The cloud's points in the design frame: source coordinates (shift added back) through `pose`.
pub fn design_frame_points(cloud: &PointCloud, pose: Option<&Isometry3<f64>>) -> Vec<Point3<f64>> {
    let s = cloud.global_shift;
    cloud
        .points
        .iter()
        .map(|p| {
            let src = p + s;
            pose.map_or(src, |t| t * src)
        })
        .collect()
}

/// The rigid pose of a row-major 4x4 parameter (None: identity is meant).
pub(crate) fn pose_of(m: Option<&[f64; 16]>) -> Result<Option<Isometry3<f64>>, asbuilt_core::Error> {
    m.map(asbuilt_core::transform::from_row_major)
        .transpose()
        .map_err(|e| asbuilt_core::Error::param("pose", "the 4x4 given", e.to_string()))
}

/// A tessellation deflection must be finite and > 0.
pub(crate) fn check_deflection(d: f64) -> Result<(), asbuilt_core::Error> {
    if d > 0.0 && d.is_finite() {
        Ok(())
    } else {
        Err(asbuilt_core::Error::param("mesh_deflection", d, "finite and > 0 (mm)"))
    }
}

/// Inspects `shape` against `cloud` (mm, shifted as loaded).
///
/// # Errors
/// [`InspectError::Core`] for an invalid pose or parameter, or a cancelled run;
/// [`InspectError::Occt`] when the design cannot be exported.
pub fn inspect(
    shape: &Shape,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<Inspection, InspectError> {
    // Bad parameters fail before the (long) export and measurement.
    let pose = checked_pose(params)?;
    let options = ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() };
    check_deflection(params.mesh_deflection)?;
    let design = export_design(shape, &options)?;
    measure(shape, design, pose, cloud, params, progress)
}

/// [`inspect`] with `shape` already exported as `design` (e.g. by [`crate::rebuild_scan`],
/// which keeps its export of the as-built model): the export is the slow part of a small
/// inspection. `params.mesh_deflection` is not used.
///
/// # Errors
/// As [`inspect`].
pub fn inspect_exported(
    shape: &Shape,
    design: Design,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<Inspection, InspectError> {
    let pose = checked_pose(params)?;
    measure(shape, design, pose, cloud, params, progress)
}

/// Checks `params` and returns its pose.
fn checked_pose(params: &InspectParams) -> Result<Option<Isometry3<f64>>, InspectError> {
    params.deviation.validate()?;
    params.stats.validate()?;
    params.scale.resolve(&[], params.stats.tolerance)?;
    Ok(pose_of(params.pose.as_ref())?)
}

/// The inspection proper, on checked parameters.
fn measure(
    shape: &Shape,
    design: Design,
    pose: Option<Isometry3<f64>>,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<Inspection, InspectError> {
    let points = design_frame_points(cloud, pose.as_ref());
    let model = deviation::DeviationModel::new(&design, &params.deviation.engine)?;
    let mut dp = params.deviation.clone();
    let band = if params.max_distance_from_data {
        let b = asbuilt_core::segment::measure_band(&model, &points, None, &Default::default(), progress)?;
        dp.max_distance = b.max_distance();
        Some(b)
    } else {
        None
    };
    let deviations = deviation::measure(&model, &points, &dp, progress)?;
    drop(model);
    let stats = deviation::statistics(&deviations, design.faces.len(), &params.stats)?;
    let scale = params.scale.resolve(&deviations.distance, params.stats.tolerance)?;
    let sections = sections(shape, &points, &params.sections, &params.section, SECTION_DEFLECTION)?;
    Ok(Inspection { design, points, deviations, stats, scale, sections, warnings: Vec::new(), band })
}

/// Modeling error both ways (see [`asbuilt_core::deviation::modeling_error`]) of `shape` against
/// `cloud`, with `params`' pose, search distance and mesh deflection (of the tessellation the
/// closest-point engine starts from; the model → scan samples follow the scan's spacing).
///
/// # Errors
/// As [`inspect`].
pub fn modeling_error(
    shape: &Shape,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<ModelingError, InspectError> {
    let pose = pose_of(params.pose.as_ref())?;
    check_deflection(params.mesh_deflection)?;
    let design =
        export_design(shape, &ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() })?;
    let points = design_frame_points(cloud, pose.as_ref());
    Ok(deviation::modeling_error(&design, &points, &params.deviation, progress)?)
}

/// Deflection of the design section polylines (mm): the chord error of the areas is about
/// ⅔ · deflection · perimeter (4e-4 mm² on a Ø 20 mm circle), far below any scan's noise.
pub const SECTION_DEFLECTION: f64 = 1e-5;

/// Sections of `shape` and of the scan `points` (mm, design frame) by `planes`: the design
/// profile from the exact B-rep (polylines within `deflection`), the fitted as-built profile,
/// the deviation along it, and both areas and centroids.
///
/// # Errors
/// [`InspectError::Occt`] when OCCT cannot cut the shape; [`InspectError::Core`] for bad
/// parameters.
pub fn sections(
    shape: &Shape,
    points: &[Point3<f64>],
    planes: &[SectionPlane],
    params: &SectionParams,
    deflection: f64,
) -> Result<Vec<SectionProfile>, InspectError> {
    if planes.len() > asbuilt_core::section::MAX_SECTIONS {
        return Err(asbuilt_core::Error::param(
            "sections",
            planes.len(),
            format!("at most {} planes", asbuilt_core::section::MAX_SECTIONS),
        )
        .into());
    }
    planes
        .iter()
        .map(|pl| {
            let design = shape.section(pl.origin, pl.normal, deflection)?;
            Ok(section_profile(pl, design, points, params)?)
        })
        .collect()
}

/// Reads the design (STEP/IGES/BREP) and the scan (any cloud format) and inspects them.
///
/// # Errors
/// As [`inspect`], plus the readers' errors (naming the file).
pub fn inspect_files(
    design: &Path,
    scan: &Path,
    params: &InspectParams,
    progress: &Progress,
) -> Result<Inspection, InspectError> {
    let shape = Shape::read(design)?;
    let loaded = read_cloud(scan, &ReadParams { units: params.units, ..Default::default() })?;
    let mut r = inspect(&shape, &loaded.cloud, params, progress)?;
    r.warnings = loaded.warnings;
    Ok(r)
}

/// Parameters of [`segment_scan`].
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentRequest {
    /// Scan → design pose (row-major 4x4, mm, applied to the source coordinates); identity when None.
    pub pose: Option<[f64; 16]>,
    /// The segmentation stage.
    pub segment: asbuilt_core::segment::SegmentParams,
}

/// Segments the registered `cloud` by the faces of `shape` ([`asbuilt_core::segment::segment`]),
/// using the cloud's normals when it has them (turned by the pose).
///
/// # Errors
/// As [`inspect`].
pub fn segment_scan(
    shape: &Shape,
    cloud: &PointCloud,
    params: &SegmentRequest,
    progress: &Progress,
) -> Result<asbuilt_core::segment::Segmentation, InspectError> {
    let pose = pose_of(params.pose.as_ref())?;
    let design = export_design(shape, &ExportOptions::default())?;
    let model =
        asbuilt_core::deviation::DeviationModel::new(&design, &asbuilt_core::deviation::EngineParams::default())?;
    let points = design_frame_points(cloud, pose.as_ref());
    let normals: Option<Vec<_>> = cloud.normals.as_ref().map(|n| match &pose {
        Some(p) => n.iter().map(|v| p.rotation * v).collect(),
        None => n.clone(),
    });
    Ok(asbuilt_core::segment::segment(&model, &points, normals.as_deref(), &params.segment, progress)?)
}
