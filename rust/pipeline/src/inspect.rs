//! Inspection: the scan in the design frame (unit, shift, pose) against the job's design, the
//! exact signed deviations, their statistics, the colour scale and the sections.
use std::path::Path;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::design::Design;
use asbuilt_core::deviation::{self, DeviationModel, DeviationParams, DeviationStats, ModelingError, PointDeviations};
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::report::ColorScale;
use asbuilt_core::section::SectionProfile;
use asbuilt_core::segment::DistanceBand;
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use nalgebra::Point3;

use crate::frame::pose_of;
use crate::sections::{sections, SECTION_DEFLECTION};
use crate::{InspectParams, Job, Result};

/// What an inspection measured.
#[derive(Clone, Debug)]
pub struct Inspection {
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
    pub band: Option<DistanceBand>,
}

impl InspectParams {
    /// Checks the parameters (before any long work): engine, statistics, scale and pose.
    ///
    /// # Errors
    /// [`asbuilt_core::Error::InvalidParam`] naming the parameter.
    pub fn validate(&self) -> Result<(), asbuilt_core::Error> {
        self.deviation.validate()?;
        self.stats.validate()?;
        self.scale.resolve(&[], self.stats.tolerance)?;
        pose_of(self.pose.as_ref())?;
        Ok(())
    }
}

impl Job<'_> {
    /// Inspects the job's scan under `params.pose` against the design.
    /// `params.mesh_deflection` is not used (the job's export is); a `deviation.engine` other
    /// than the job's builds a model for this call.
    ///
    /// # Errors
    /// [`crate::Error::Core`] for an invalid pose or parameter, no scan, or a cancelled run;
    /// [`crate::Error::Occt`] when OCCT cannot cut a section.
    pub fn inspect(&mut self, params: &InspectParams, progress: &Progress) -> Result<Inspection> {
        params.validate()?;
        self.frame(params.pose.as_ref())?;
        let own_model;
        let model = if params.deviation.engine == self.options().engine {
            self.model()
        } else {
            own_model = DeviationModel::new(self.design(), &params.deviation.engine)?;
            &own_model
        };
        let points = self.framed().points;
        let (deviations, band) = measure_deviations(model, points, params, progress)?;
        let stats = deviation::statistics(&deviations, self.design().faces.len(), &params.stats)?;
        let scale = params.scale.resolve(&deviations.distance, params.stats.tolerance)?;
        let sections = sections(self.shape(), points, &params.sections, &params.section, SECTION_DEFLECTION)?;
        let warnings = self.scan_ref()?.warnings.clone();
        Ok(Inspection { points: points.to_vec(), deviations, stats, scale, sections, warnings, band })
    }

    /// Modeling error both ways (see [`asbuilt_core::deviation::modeling_error`]) of the design
    /// against the job's scan under `params.pose`, with `params`' search distance (the model →
    /// scan samples follow the scan's spacing).
    ///
    /// # Errors
    /// As [`Job::inspect`].
    pub fn modeling_error(&mut self, params: &InspectParams, progress: &Progress) -> Result<ModelingError> {
        self.frame(params.pose.as_ref())?;
        let points = self.framed().points;
        if params.deviation.engine == self.options().engine {
            return Ok(deviation::modeling_error_on(self.model(), points, &params.deviation, progress)?);
        }
        Ok(deviation::modeling_error(self.design(), points, &params.deviation, progress)?)
    }
}

/// The deviations of `points` (design frame) on `model`, with the search distance measured
/// from the data when `params.max_distance_from_data` asks for it.
fn measure_deviations(
    model: &DeviationModel<'_>,
    points: &[Point3<f64>],
    params: &InspectParams,
    progress: &Progress,
) -> Result<(PointDeviations, Option<DistanceBand>)> {
    let mut dp: DeviationParams = params.deviation.clone();
    let band = if params.max_distance_from_data {
        let b = asbuilt_core::segment::measure_band(model, points, None, &Default::default(), progress)?;
        dp.max_distance = b.max_distance();
        Some(b)
    } else {
        None
    };
    Ok((deviation::measure(model, points, &dp, progress)?, band))
}

/// A one-stage job on `shape` with `cloud` as its scan, for the one-shot calls.
pub(crate) fn job_with_scan<'s>(shape: &'s Shape, cloud: &PointCloud, options: &crate::JobOptions) -> Result<Job<'s>> {
    let mut job = Job::new(shape, options)?;
    job.set_scan(cloud.clone(), Vec::new());
    Ok(job)
}

/// Inspects `shape` against `cloud` (mm, shifted as loaded): a job for one inspection.
///
/// # Errors
/// As [`Job::new`] and [`Job::inspect`]; bad parameters fail before the export.
pub fn inspect(shape: &Shape, cloud: &PointCloud, params: &InspectParams, progress: &Progress) -> Result<Inspection> {
    params.validate()?;
    job_with_scan(shape, cloud, &params.job_options())?.inspect(params, progress)
}

/// [`inspect`] with `shape` already exported as `design` (e.g. [`crate::AsBuilt::inspection_model`]):
/// the export is the slow part of a small inspection. `params.mesh_deflection` is not used.
///
/// # Errors
/// As [`inspect`].
pub fn inspect_exported(
    shape: &Shape,
    design: Design,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<Inspection> {
    params.validate()?;
    let mut job = Job::with_design(shape, design, &params.job_options(), 0.0)?;
    job.set_scan(cloud.clone(), Vec::new());
    job.inspect(params, progress)
}

/// Modeling error both ways of `shape` against `cloud`: a job for one measurement.
///
/// # Errors
/// As [`inspect`].
pub fn modeling_error(
    shape: &Shape,
    cloud: &PointCloud,
    params: &InspectParams,
    progress: &Progress,
) -> Result<ModelingError> {
    pose_of(params.pose.as_ref())?;
    job_with_scan(shape, cloud, &params.job_options())?.modeling_error(params, progress)
}

/// Reads the design (STEP/IGES/BREP) and the scan (any cloud format) into a job: the scan in
/// `params.units` when its file states none.
///
/// # Errors
/// The readers' errors (naming the file), as [`Job::new`].
pub fn read_job<'s>(shape: &'s Shape, scan: &Path, params: &InspectParams) -> Result<Job<'s>> {
    params.validate()?;
    let loaded = read_cloud(scan, &ReadParams { units: params.units, ..Default::default() })?;
    let mut job = Job::new(shape, &params.job_options())?;
    job.set_scan(loaded.cloud, loaded.warnings);
    Ok(job)
}

/// Reads the design and the scan and inspects them.
///
/// # Errors
/// As [`inspect`], plus the readers' errors (naming the file).
pub fn inspect_files(design: &Path, scan: &Path, params: &InspectParams, progress: &Progress) -> Result<Inspection> {
    let shape = Shape::read(design)?;
    read_job(&shape, scan, params)?.inspect(params, progress)
}
