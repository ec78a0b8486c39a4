//! The as-built model of a registered scan ([`asbuilt_core::rebuild`]) as an OCCT shape: the
//! rebuilt faces joined on the design's own edges and sewn, checked with `BRepCheck_Analyzer`,
//! and its modeling error both ways (seed 001 §4).
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::design::{Design, Tessellation};
use asbuilt_core::deviation::{modeling_error_from_feet, DeviationModel, EngineParams, ModelingError, ModelingParams};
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
    /// Per face of `shape` (MapShapes index): the tessellation of the design face it was fitted
    /// on and that face's orientation, for [`AsBuilt::inspection_model`].
    carried: Vec<Option<(Tessellation, bool)>>,
}

impl AsBuilt {
    /// The as-built model as design data for an inspection of the scan against it
    /// ([`crate::inspect_exported`]): `shape` exported (its own face, edge and vertex ids)
    /// with the design's tessellation carried onto its faces at the same parameters. That
    /// spares tessellating its fitted faces, which `BRepMesh` took 47-52 s to do on the
    /// validation nozzle's (0.05 mm); the deviation engine measures how far each triangle is
    /// from its face, so a mesh near the face serves as well. None when a face has no carried
    /// tessellation (then [`crate::inspect`] tessellates the shape itself).
    ///
    /// # Errors
    /// [`InspectError::Occt`] when the shape cannot be exported.
    pub fn inspection_model(&self) -> Result<Option<Design>, InspectError> {
        let mut model = export_design(&self.shape, &ExportOptions { mesh_deflection: 0.0, ..Default::default() })?;
        if model.faces.len() != self.carried.len() || self.carried.iter().any(Option::is_none) {
            return Ok(None);
        }
        for (mf, (dm, reversed)) in model.faces.iter_mut().zip(self.carried.iter().flatten()) {
            let mut mesh = dm.clone();
            for (v, uv) in mesh.vertices.iter_mut().zip(&dm.uv) {
                *v = mf.surface.point(uv.x, uv.y);
            }
            if mf.reversed != *reversed {
                mesh.triangles.iter_mut().for_each(|t| t.swap(1, 2));
            }
            mf.mesh = Some(mesh);
        }
        Ok(Some(model))
    }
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
    let modeling = if params.modeling_error {
        let t2 = std::time::Instant::now();
        let m = modeling_error_of(&built, &build.face_map, &design, &model, &r, &points, progress)?;
        seconds.insert("modeling error".to_string(), t2.elapsed().as_secs_f64());
        Some(m)
    } else {
        None
    };
    let mut carried = vec![None; output.faces as usize];
    for (k, fit) in r.faces.iter().enumerate() {
        if let (Some(Some(j)), Some(f)) = (build.face_map.get(k), design.faces.get(fit.face)) {
            if let (Some(slot), Some(mesh)) = (carried.get_mut(*j as usize), f.mesh.as_ref()) {
                *slot = Some((mesh.clone(), f.reversed));
            }
        }
    }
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
    Ok(AsBuilt { shape: built, report, face: r.segmentation.face, carried })
}

/// Modeling error both ways of `built`, the shape [`build_shape`] made of `r.design` (with its
/// `face_map`), against the scan `points` (mm, design frame) that `r` was rebuilt from on
/// `design` and its closest-point model `engine` ([`modeling_error_from_feet`]): the built
/// shape's faces (`r.design`'s when the bridge built all of them in order, else the shape
/// exported without a tessellation), sampled at the scan's spacing, and each point's foot on
/// the design from the segmentation, within the segmentation's band. Faces are named by their
/// design ids.
///
/// Not `BRepMesh` on the model: on the validation nozzle's fitted B-spline faces (79 x 67 to
/// 109 x 105 poles) it took 47-52 s of a 61 s rebuild at 0.05 mm, most of it in its Delaunay
/// cell filter, for 47k nodes.
///
/// # Errors
/// [`InspectError::Occt`] when the shape cannot be exported; [`InspectError::Core`] from
/// [`modeling_error_from_feet`].
pub fn modeling_error_of(
    built: &Shape,
    face_map: &[Option<u32>],
    design: &Design,
    engine: &DeviationModel,
    r: &asbuilt_core::rebuild::Rebuild,
    points: &[nalgebra::Point3<f64>],
    progress: &Progress,
) -> Result<ModelingError, InspectError> {
    let t = std::time::Instant::now();
    // The model as the bridge was given it, when it built every face in order: the bridge keeps
    // the faces' B-spline surfaces and pcurves and builds one edge per design edge, so that is
    // the built shape's geometry, face for face (`rust/synth/tests/issue_20_modeling_error_cost.rs`
    // compares it with the shape's export; only the edges' numbering differs). Otherwise the
    // shape's export (0.16-0.25 s for the 50-face machined part, most of it re-deriving pcurves).
    let in_order = face_map.len() == r.design.faces.len() && face_map.iter().enumerate().all(|(k, j)| *j == Some(k as u32));
    let exported = if in_order {
        None
    } else {
        Some(export_design(built, &ExportOptions { mesh_deflection: 0.0, ..Default::default() })?)
    };
    let model = exported.as_ref().unwrap_or(&r.design);
    let export_seconds = t.elapsed().as_secs_f64();
    // Model face j is design face f when the bridge built r.design's face k (design face f)
    // as j.
    let mut face_of = vec![None; design.faces.len()];
    for (k, fit) in r.faces.iter().enumerate() {
        if let (Some(Some(j)), Some(slot)) = (face_map.get(k), face_of.get_mut(fit.face)) {
            *slot = Some(*j as usize).filter(|&j| j < model.faces.len());
        }
    }
    let mp = ModelingParams { max_distance: r.segmentation.band.max_distance(), sample_spacing: r.spacing };
    let mut m = modeling_error_from_feet(model, engine, &face_of, &r.segmentation.feet, points, &mp, progress)?;
    let mut design_of = vec![None; model.faces.len()];
    for (f, j) in face_of.iter().enumerate() {
        if let Some(j) = j {
            design_of[*j] = Some(f);
        }
    }
    for f in &mut m.faces {
        if let Some(Some(d)) = design_of.get(f.face) {
            f.face = *d;
        }
    }
    m.seconds.insert("model data".to_string(), export_seconds);
    Ok(m)
}
