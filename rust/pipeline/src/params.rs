//! The requests of the stages: each stage's core parameters with the pose and the design
//! tessellation it runs with (serde: the Python API and job files send them as JSON).
//!
//! `mesh_deflection` is the deflection of the design export a one-shot call makes
//! ([`crate::inspect`], [`crate::register_scan`], ...); a [`crate::Job`] exports its design once,
//! at [`crate::JobOptions::mesh_deflection`], and its stages use that export.
use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::deviation::{DeviationParams, StatsParams, Tolerance};
use asbuilt_core::rebuild::RebuildParams;
use asbuilt_core::register::{AlignParams, IcpParams};
use asbuilt_core::report::{ColorScale, ScaleKind};
use asbuilt_core::section::{SectionParams, SectionPlane};
use serde::{Deserialize, Serialize};

/// Parameters of [`crate::inspect`] / [`crate::inspect_files`].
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
    /// Planes to cut design and scan by (none by default); see [`crate::sections`].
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

/// Parameters of [`crate::segment_scan`].
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentRequest {
    /// Scan → design pose (row-major 4x4, mm, applied to the source coordinates); identity when None.
    pub pose: Option<[f64; 16]>,
    /// The segmentation stage.
    pub segment: asbuilt_core::segment::SegmentParams,
}

/// Parameters of [`crate::refine_pose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterParams {
    /// Initial scan → design transform (row-major 4x4, mm), applied to the scan's source
    /// coordinates; identity when None.
    pub pose: Option<[f64; 16]>,
    /// The ICP stage.
    pub icp: IcpParams,
    /// Deflection of the design tessellation the closest-point engine starts from (mm); the
    /// distances are exact whatever it is. Default 0.1.
    pub mesh_deflection: f64,
}

impl Default for RegisterParams {
    fn default() -> Self {
        RegisterParams { pose: None, icp: IcpParams::default(), mesh_deflection: 0.1 }
    }
}

/// Parameters of [`crate::register_scan`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignRequest {
    /// Initial scan → design transform (row-major 4x4, mm, applied to the scan's source
    /// coordinates): ICP from there, no coarse stage. None (default): coarse + ICP.
    pub pose: Option<[f64; 16]>,
    /// Coarse stage, ICP and verdict parameters.
    pub align: AlignParams,
    /// Deflection of the design tessellation (mm): where coarse samples come from and where the
    /// closest-point engine starts (distances are exact whatever it is). Default 0.1.
    pub mesh_deflection: f64,
}

impl Default for AlignRequest {
    fn default() -> Self {
        AlignRequest { pose: None, align: AlignParams::default(), mesh_deflection: 0.1 }
    }
}

/// Parameters of [`crate::rebuild_scan`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RebuildRequest {
    /// Scan → design pose (row-major 4x4, mm, applied to the source coordinates); identity when
    /// None (the scan is registered already).
    pub pose: Option<[f64; 16]>,
    /// The reverse-modeling stages.
    pub rebuild: RebuildParams,
    /// Deflection of the design tessellation the closest-point engine starts from (mm). The
    /// as-built model is not tessellated: its modeling error samples its exact faces at the
    /// scan's spacing. Default 0.05.
    pub mesh_deflection: f64,
    /// Sewing tolerance for what the shared edges leave open (mm). Default 0.01.
    pub sew_tolerance: f64,
    /// Also measure the modeling error both ways. Default true.
    pub modeling_error: bool,
}

impl Default for RebuildRequest {
    fn default() -> Self {
        RebuildRequest {
            pose: None,
            rebuild: RebuildParams::default(),
            mesh_deflection: 0.05,
            sew_tolerance: 0.01,
            modeling_error: true,
        }
    }
}

impl InspectParams {
    /// The job a one-shot inspection makes: the design tessellated at `mesh_deflection`, the
    /// closest-point model with `deviation.engine`.
    pub fn job_options(&self) -> crate::JobOptions {
        crate::JobOptions { mesh_deflection: self.mesh_deflection, engine: self.deviation.engine.clone() }
    }
}

impl RegisterParams {
    /// The job a one-shot [`crate::refine_pose`] makes.
    pub fn job_options(&self) -> crate::JobOptions {
        crate::JobOptions { mesh_deflection: self.mesh_deflection, ..Default::default() }
    }
}

impl AlignRequest {
    /// The job a one-shot [`crate::register_scan`] makes.
    pub fn job_options(&self) -> crate::JobOptions {
        crate::JobOptions { mesh_deflection: self.mesh_deflection, ..Default::default() }
    }
}

impl SegmentRequest {
    /// The job a one-shot [`crate::segment_scan`] makes (the default export).
    pub fn job_options(&self) -> crate::JobOptions {
        crate::JobOptions::default()
    }
}

impl RebuildRequest {
    /// The job a one-shot [`crate::rebuild_scan`] makes.
    pub fn job_options(&self) -> crate::JobOptions {
        crate::JobOptions { mesh_deflection: self.mesh_deflection, ..Default::default() }
    }
}
