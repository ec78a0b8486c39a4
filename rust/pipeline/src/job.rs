//! The [`Job`]: one design read and exported once, its closest-point model built once, and
//! the scan it works on, kept in the design frame of the last pose asked for.
use std::time::Instant;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::design::Design;
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_occt::{export_design, ExportOptions, Shape};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::frame::{check_deflection, design_frame_normals, design_frame_points, pose_of};
use crate::Result;

/// How a job exports its design and builds its closest-point model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobOptions {
    /// Deflection of the design tessellation (mm): where registration's coarse samples come
    /// from and where the closest-point engine starts (distances are exact whatever it is).
    /// Default 0.1.
    pub mesh_deflection: f64,
    /// The closest-point engine.
    pub engine: EngineParams,
}

impl Default for JobOptions {
    fn default() -> Self {
        JobOptions { mesh_deflection: 0.1, engine: EngineParams::default() }
    }
}

self_cell::self_cell!(
    /// A design and its closest-point model, which borrows it.
    struct Engine {
        owner: Design,
        #[covariant]
        dependent: DeviationModel,
    }
);

/// The scan a job works on: the cloud as loaded (mm, shifted) and, once a stage asked for a
/// pose, its points and normals in the design frame under that pose.
pub struct Scan {
    /// The cloud, source frame less its global shift.
    pub cloud: PointCloud,
    /// What the reader reported about it.
    pub warnings: Vec<String>,
    framed: Option<Framed>,
}

/// The scan in the design frame under one pose.
struct Framed {
    /// The pose as given (None: identity), the key the points were made for.
    key: Option<[f64; 16]>,
    points: Vec<Point3<f64>>,
    normals: Option<Vec<Vector3<f64>>>,
}

/// The scan's points and normals in the design frame, borrowed from a job.
pub(crate) struct Frame<'j> {
    pub points: &'j [Point3<f64>],
    pub normals: Option<&'j [Vector3<f64>]>,
}

/// One design, exported once, with its closest-point model, and the scan the stages run on.
///
/// The stages are methods ([`Job::clean`], [`Job::register`], [`Job::inspect`],
/// [`Job::sections`], [`Job::segment`], [`Job::rebuild`], ...), each in the file of its stage.
/// They reuse the job's export and model; the scan's design-frame points are made once per pose.
pub struct Job<'s> {
    shape: &'s Shape,
    options: JobOptions,
    engine: Engine,
    export_seconds: f64,
    scan: Option<Scan>,
}

impl<'s> Job<'s> {
    /// Exports `shape` (tessellated at `options.mesh_deflection`) and builds its closest-point
    /// model.
    ///
    /// # Errors
    /// [`crate::Error::Core`] for a bad deflection or engine parameter, or a design without a
    /// tessellated face; [`crate::Error::Occt`] when the design cannot be exported.
    pub fn new(shape: &'s Shape, options: &JobOptions) -> Result<Self> {
        check_deflection(options.mesh_deflection)?;
        options.engine.validate()?;
        let t = Instant::now();
        let design =
            export_design(shape, &ExportOptions { mesh_deflection: options.mesh_deflection, ..Default::default() })?;
        let export_seconds = t.elapsed().as_secs_f64();
        Self::with_design(shape, design, options, export_seconds)
    }

    /// A job on `shape` already exported as `design` (e.g. [`crate::AsBuilt::inspection_model`]);
    /// `export_seconds` is what that export took. `options.mesh_deflection` is not used.
    ///
    /// # Errors
    /// As [`DeviationModel::new`].
    pub fn with_design(shape: &'s Shape, design: Design, options: &JobOptions, export_seconds: f64) -> Result<Self> {
        let engine = Engine::try_new(design, |d| DeviationModel::new(d, &options.engine))?;
        Ok(Job { shape, options: options.clone(), engine, export_seconds, scan: None })
    }

    /// The design shape.
    pub fn shape(&self) -> &'s Shape {
        self.shape
    }

    /// The design as plain data (faces by MapShapes index).
    pub fn design(&self) -> &Design {
        self.engine.borrow_owner()
    }

    /// The closest-point model of [`Self::design`].
    pub fn model(&self) -> &DeviationModel<'_> {
        self.engine.borrow_dependent()
    }

    /// How the design was exported and the model built.
    pub fn options(&self) -> &JobOptions {
        &self.options
    }

    /// Seconds the design export took.
    pub fn export_seconds(&self) -> f64 {
        self.export_seconds
    }

    /// Sets the scan the stages run on (mm, shifted as loaded), with what its reader reported.
    pub fn set_scan(&mut self, cloud: PointCloud, warnings: Vec<String>) {
        self.scan = Some(Scan { cloud, warnings, framed: None });
    }

    /// The scan, when one is set.
    pub fn scan(&self) -> Option<&Scan> {
        self.scan.as_ref()
    }

    /// Takes the scan out of the job.
    pub fn take_scan(&mut self) -> Option<Scan> {
        self.scan.take()
    }

    /// The scan, or an error naming the missing input.
    pub(crate) fn scan_ref(&self) -> Result<&Scan> {
        self.scan.as_ref().ok_or_else(|| asbuilt_core::Error::input("scan", "the job has no scan (Job::set_scan)").into())
    }

    /// Replaces the scan's cloud (a filter's kept points, smoothed points), dropping its frame.
    pub(crate) fn replace_cloud(&mut self, cloud: PointCloud) -> Result<()> {
        let scan = self.scan.as_mut().ok_or_else(|| asbuilt_core::Error::input("scan", "the job has no scan (Job::set_scan)"))?;
        scan.cloud = cloud;
        scan.framed = None;
        Ok(())
    }

    /// Brings the scan into the design frame under `pose` (row-major 4x4; None: identity),
    /// unless it is there already; [`Self::framed`] then returns it.
    ///
    /// # Errors
    /// A bad pose; no scan.
    pub(crate) fn frame(&mut self, pose: Option<&[f64; 16]>) -> Result<()> {
        let scan = self.scan.as_mut().ok_or_else(|| asbuilt_core::Error::input("scan", "the job has no scan (Job::set_scan)"))?;
        if scan.framed.as_ref().is_none_or(|f| f.key.as_ref() != pose) {
            let iso = pose_of(pose)?;
            scan.framed = Some(Framed {
                key: pose.copied(),
                points: design_frame_points(&scan.cloud, iso.as_ref()),
                normals: design_frame_normals(&scan.cloud, iso.as_ref()),
            });
        }
        Ok(())
    }

    /// The scan in the frame [`Self::frame`] made last (empty before).
    pub(crate) fn framed(&self) -> Frame<'_> {
        let f = self.scan.as_ref().and_then(|s| s.framed.as_ref());
        Frame {
            points: f.map_or(&[], |f| f.points.as_slice()),
            normals: f.and_then(|f| f.normals.as_deref()),
        }
    }
}
