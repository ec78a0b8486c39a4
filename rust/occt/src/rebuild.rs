//! The as-built model of a registered scan ([`asbuilt_core::rebuild`]) as an OCCT shape: the
//! rebuilt faces joined on the design's own edges and sewn, checked with `BRepCheck_Analyzer`,
//! and its modeling error both ways (seed 001 §4).
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::design::Design;
use asbuilt_core::deviation::{modeling_error, DeviationModel, DeviationParams, EngineParams, ModelingError};
use asbuilt_core::rebuild::{rebuild, EdgeFit, FaceFit, RebuildParams};
use asbuilt_core::Progress;
use serde::{Deserialize, Serialize};

use crate::inspect::{check_deflection, design_frame_points, pose_of, InspectError};
use crate::{build_shape, export_design, BuildParams, CheckReport, ExportOptions, Shape, ShapeInfo};

/// Parameters of [`rebuild_scan`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RebuildRequest {
    /// Scan → design pose (row-major 4x4, mm, applied to the source coordinates); identity when
    /// None (the scan is registered already).
    pub pose: Option<[f64; 16]>,
    /// The reverse-modeling stages.
    pub rebuild: RebuildParams,
    /// Deflection of the design tessellation the closest-point engine starts from, and of the
    /// as-built model's tessellation for its modeling error (mm). Default 0.05.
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

/// What [`rebuild_scan`] made and measured.
#[derive(Clone, Debug, Serialize)]
pub struct RebuildReport {
    /// Sub-shapes of the design.
    pub design: ShapeInfo,
    /// Sub-shapes of the as-built model.
    pub output: ShapeInfo,
    /// `BRepCheck_Analyzer` on the as-built model.
    pub check: CheckReport,
    /// True when the model is valid, has the design's face and edge counts (those of the faces
    /// selected, with the edges they use, when `RebuildParams::faces` selects some), and is
    /// closed where the design is.
    pub faithful: bool,
    /// Faces the bridge could not build ("Face12: reason").
    pub failures: Vec<String>,
    /// Per face: points, coverage, spans, residuals, flags.
    pub faces: Vec<FaceFit>,
    /// Per edge: gap and, on tangent edges, the normal jump.
    pub edges: Vec<EdgeFit>,
    /// Largest gap between adjacent faces along their edges (mm).
    pub max_gap: f64,
    /// Largest normal jump across a design-tangent edge (degrees).
    pub max_tangent_jump_deg: f64,
    /// Point spacing (mm), grid mesh (mm) and local-fit radius (mm).
    pub spacing: f64,
    /// See `spacing`.
    pub mesh: f64,
    /// See `spacing`.
    pub radius: f64,
    /// Points assigned to a face.
    pub assigned: usize,
    /// The signed distances to the design points were taken from: measured from the data
    /// (default) or `±max_distance`, with the coherent surface it left out.
    pub band: asbuilt_core::segment::DistanceBand,
    /// Points in the scan.
    pub points: usize,
    /// Model → scan and scan → model distances (None when not asked).
    pub modeling_error: Option<ModelingError>,
    /// Wall time of each step (s).
    pub seconds: std::collections::BTreeMap<String, f64>,
}

/// The as-built model and its report.
pub struct AsBuilt {
    /// The sewn shell or solid.
    pub shape: Shape,
    /// What was made and measured.
    pub report: RebuildReport,
    /// Per scan point: its design face, or -1.
    pub face: Vec<i32>,
    /// The model exported (NURBS faces and a tessellation at `mesh_deflection`) for its
    /// modeling error, kept for an inspection of the scan against it
    /// ([`crate::inspect_exported`]); None when the modeling error was not asked.
    pub model: Option<Design>,
}

/// Rebuilds the as-built model of `shape` from the registered `cloud` (see
/// [`asbuilt_core::rebuild`]), builds it with the design's topology and checks it.
///
/// # Errors
/// [`InspectError::Core`] for bad parameters or a failing stage; [`InspectError::Occt`] when the
/// design cannot be exported or the model not built.
pub fn rebuild_scan(
    shape: &Shape,
    cloud: &PointCloud,
    params: &RebuildRequest,
    progress: &Progress,
) -> Result<AsBuilt, InspectError> {
    let pose = pose_of(params.pose.as_ref())?;
    check_deflection(params.mesh_deflection)?;
    if !(params.sew_tolerance.is_finite() && params.sew_tolerance > 0.0) {
        return Err(asbuilt_core::Error::param("sew_tolerance", params.sew_tolerance, "a tolerance > 0 mm").into());
    }
    let mut seconds = std::collections::BTreeMap::new();
    let t0 = std::time::Instant::now();
    let design = export_design(shape, &ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() })?;
    seconds.insert("export".to_string(), t0.elapsed().as_secs_f64());
    let model = DeviationModel::new(&design, &EngineParams::default())?;
    let points = design_frame_points(cloud, pose.as_ref());
    let normals: Option<Vec<_>> = cloud.normals.as_ref().map(|n| match &pose {
        Some(p) => n.iter().map(|v| p.rotation * v).collect(),
        None => n.clone(),
    });
    let r = rebuild(&model, &points, normals.as_deref(), &params.rebuild, progress)?;
    seconds.extend(r.seconds.iter().map(|(k, v)| (k.clone(), *v)));
    let t1 = std::time::Instant::now();
    let (built, build) =
        build_shape(&r.design, &BuildParams { sew_tolerance: params.sew_tolerance, share_edges: true })?;
    let check = built.check()?;
    seconds.insert("build".to_string(), t1.elapsed().as_secs_f64());
    let (design_info, output) = (shape.info()?, built.info()?);
    // Against the design, or the faces selected with the edges they use.
    let want = if params.rebuild.faces.is_empty() {
        (design_info.faces, design_info.edges, design_info.solids)
    } else {
        (r.design.faces.len() as u32, r.design.edges.len() as u32, r.design.solid_count as u32)
    };
    let faithful = check.valid && build.failures.is_empty() && (output.faces, output.edges, output.solids) == want;
    let (modeling, model) = if params.modeling_error {
        let t2 = std::time::Instant::now();
        let model_data =
            export_design(&built, &ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() })?;
        let dp = DeviationParams { max_distance: r.segmentation.band.max_distance(), ..Default::default() };
        let mut m = modeling_error(&model_data, &points, &dp, &Progress::new())?;
        // The model's faces are the design's (or the selected ones) in order: name them by
        // their design ids, as the rest of the report does.
        for f in &mut m.faces {
            if let Some(fit) = r.faces.get(f.face) {
                f.face = fit.face;
            }
        }
        seconds.insert("modeling error".to_string(), t2.elapsed().as_secs_f64());
        (Some(m), Some(model_data))
    } else {
        (None, None)
    };
    let report = RebuildReport {
        design: design_info,
        output,
        check,
        faithful,
        failures: build.failures.iter().map(|f| f.reason.clone()).collect(),
        max_gap: r.edges.iter().map(|e| e.gap).fold(0.0, f64::max),
        max_tangent_jump_deg: r.edges.iter().filter_map(|e| e.normal_jump_deg).fold(0.0, f64::max),
        faces: r.faces,
        edges: r.edges,
        spacing: r.spacing,
        mesh: r.mesh,
        radius: r.radius,
        assigned: r.segmentation.face.iter().filter(|f| **f >= 0).count(),
        band: r.segmentation.band.clone(),
        points: points.len(),
        modeling_error: modeling,
        seconds,
    };
    Ok(AsBuilt { shape: built, report, face: r.segmentation.face, model })
}
