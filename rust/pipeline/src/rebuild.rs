//! The as-built model of the registered scan ([`asbuilt_core::rebuild`]) as an OCCT shape: the
//! rebuilt faces joined on the design's own edges and sewn, checked with `BRepCheck_Analyzer`,
//! and its modeling error both ways (seed 001 §4).
use std::collections::BTreeMap;
use std::time::Instant;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::design::{Design, Tessellation};
use asbuilt_core::deviation::{modeling_error_from_feet, DeviationModel, ModelingError, ModelingParams};
use asbuilt_core::rebuild::{rebuild, EdgeFit, FaceFit, Rebuild};
use asbuilt_core::Progress;
use asbuilt_occt::{build_shape, export_design, BuildParams, BuildReport, CheckReport, ExportOptions, Shape, ShapeInfo};
use serde::Serialize;

use crate::inspect::job_with_scan;
use crate::{Job, RebuildRequest, Result};

/// What [`Job::rebuild`] made and measured.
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
    /// ([`crate::inspect_exported`], [`crate::Job::with_design`]): `shape` exported (its own face, edge and vertex ids)
    /// with the design's tessellation carried onto its faces at the same parameters. That
    /// spares tessellating its fitted faces, which `BRepMesh` took 47-52 s to do on the
    /// validation nozzle's (0.05 mm); the deviation engine measures how far each triangle is
    /// from its face, so a mesh near the face serves as well. None when a face has no carried
    /// tessellation (then [`crate::inspect`] tessellates the shape itself).
    ///
    /// # Errors
    /// [`crate::Error::Occt`] when the shape cannot be exported.
    pub fn inspection_model(&self) -> Result<Option<Design>> {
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

/// The as-built model as the bridge built and checked it.
struct Built {
    shape: Shape,
    build: BuildReport,
    check: CheckReport,
}

impl Job<'_> {
    /// Rebuilds the as-built model of the design from the job's scan under `params.pose` (see
    /// [`asbuilt_core::rebuild`]), builds it with the design's topology and checks it.
    /// `params.mesh_deflection` is not used (the job's export is).
    ///
    /// # Errors
    /// [`crate::Error::Core`] for bad parameters, no scan or a failing stage;
    /// [`crate::Error::Occt`] when the model cannot be built.
    pub fn rebuild(&mut self, params: &RebuildRequest, progress: &Progress) -> Result<AsBuilt> {
        check_sew_tolerance(params.sew_tolerance)?;
        self.frame(params.pose.as_ref())?;
        let mut seconds = BTreeMap::from([("export".to_string(), self.export_seconds())]);
        let (model, scan) = (self.model(), self.framed());
        let r = rebuild(model, scan.points, scan.normals, &params.rebuild, progress)?;
        seconds.extend(r.seconds.iter().map(|(k, v)| (k.clone(), *v)));
        let t = Instant::now();
        let built = build_and_check(&r.design, params.sew_tolerance)?;
        seconds.insert("build".to_string(), t.elapsed().as_secs_f64());
        let modeling = if params.modeling_error {
            let t = Instant::now();
            let m = modeling_error_of(&built.shape, &built.build.face_map, self.design(), model, &r, scan.points, progress)?;
            seconds.insert("modeling error".to_string(), t.elapsed().as_secs_f64());
            Some(m)
        } else {
            None
        };
        let (design_info, output) = (self.shape().info()?, built.shape.info()?);
        let faithful = is_faithful(&built, &design_info, &output, &r, !params.rebuild.faces.is_empty());
        let carried = carried_meshes(self.design(), &r, &built.build, output.faces as usize);
        let report = RebuildReport {
            design: design_info,
            output,
            check: built.check,
            faithful,
            failures: built.build.failures.iter().map(|f| f.reason.clone()).collect(),
            max_gap: r.edges.iter().map(|e| e.gap).fold(0.0, f64::max),
            max_tangent_jump_deg: r.edges.iter().filter_map(|e| e.normal_jump_deg).fold(0.0, f64::max),
            faces: r.faces,
            edges: r.edges,
            spacing: r.spacing,
            mesh: r.mesh,
            radius: r.radius,
            assigned: r.segmentation.face.iter().filter(|f| **f >= 0).count(),
            band: r.segmentation.band.clone(),
            points: scan.points.len(),
            modeling_error: modeling,
            seconds,
        };
        Ok(AsBuilt { shape: built.shape, report, face: r.segmentation.face, carried })
    }
}

/// A sewing tolerance must be finite and > 0 mm.
fn check_sew_tolerance(t: f64) -> Result<()> {
    if t.is_finite() && t > 0.0 {
        Ok(())
    } else {
        Err(asbuilt_core::Error::param("sew_tolerance", t, "a tolerance > 0 mm").into())
    }
}

/// The rebuilt faces as an OCCT shape (shared edges, then sewing within `sew_tolerance`),
/// checked by `BRepCheck_Analyzer`.
fn build_and_check(design: &Design, sew_tolerance: f64) -> Result<Built> {
    let (shape, build) = build_shape(design, &BuildParams { sew_tolerance, share_edges: true })?;
    let check = shape.check()?;
    Ok(Built { shape, build, check })
}

/// True when the model is valid, every face was built, and it has the design's face, edge and
/// solid counts (those of the faces `selected`, with the edges they use).
fn is_faithful(built: &Built, design: &ShapeInfo, output: &ShapeInfo, r: &Rebuild, selected: bool) -> bool {
    let want = if selected {
        (r.design.faces.len() as u32, r.design.edges.len() as u32, r.design.solid_count as u32)
    } else {
        (design.faces, design.edges, design.solids)
    };
    built.check.valid && built.build.failures.is_empty() && (output.faces, output.edges, output.solids) == want
}

/// Per face of the built model (`faces` of them): the tessellation and orientation of the
/// design face it was fitted on, for [`AsBuilt::inspection_model`].
fn carried_meshes(design: &Design, r: &Rebuild, build: &BuildReport, faces: usize) -> Vec<Option<(Tessellation, bool)>> {
    let mut carried = vec![None; faces];
    for (k, fit) in r.faces.iter().enumerate() {
        if let (Some(Some(j)), Some(f)) = (build.face_map.get(k), design.faces.get(fit.face)) {
            if let (Some(slot), Some(mesh)) = (carried.get_mut(*j as usize), f.mesh.as_ref()) {
                *slot = Some((mesh.clone(), f.reversed));
            }
        }
    }
    carried
}

/// Rebuilds the as-built model of `shape` from the registered `cloud`: a job for one rebuild.
///
/// # Errors
/// As [`Job::new`] and [`Job::rebuild`]; bad parameters fail before the export.
pub fn rebuild_scan(shape: &Shape, cloud: &PointCloud, params: &RebuildRequest, progress: &Progress) -> Result<AsBuilt> {
    crate::frame::pose_of(params.pose.as_ref())?;
    crate::frame::check_deflection(params.mesh_deflection)?;
    check_sew_tolerance(params.sew_tolerance)?;
    job_with_scan(shape, cloud, &params.job_options())?.rebuild(params, progress)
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
/// [`crate::Error::Occt`] when the shape cannot be exported; [`crate::Error::Core`] from
/// [`modeling_error_from_feet`].
pub fn modeling_error_of(
    built: &Shape,
    face_map: &[Option<u32>],
    design: &Design,
    engine: &DeviationModel,
    r: &Rebuild,
    points: &[nalgebra::Point3<f64>],
    progress: &Progress,
) -> Result<ModelingError> {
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
