//! Design data across the bridge: OCCT shape → [`Design`] and [`Design`] → OCCT shape.
use asbuilt_core::design::{
    Design, DesignEdge, DesignFace, DesignVertex, EdgeContinuity, EdgeUse, Frame, SurfaceKind,
    Tessellation, Wire,
};
use asbuilt_core::nurbs::{BSplineCurve, BSplineSurface};
use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::ffi::ffi;
use crate::{OcctError, Result, Shape};

/// What [`export_design`] computes besides the exact geometry.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExportOptions {
    /// Linear deflection of the per-face tessellation (mm); 0 = no tessellation. Default 0.1.
    pub mesh_deflection: f64,
    /// Angular deflection of the tessellation (rad). Default 0.5.
    pub mesh_angle: f64,
    /// Target 3-D accuracy of pcurves recomputed on the NURBS form of analytic faces (mm).
    /// Default 1e-9.
    pub pcurve_tolerance: f64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions { mesh_deflection: 0.1, mesh_angle: 0.5, pcurve_tolerance: 1e-9 }
    }
}

/// How [`build_shape`] joins the rebuilt faces.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BuildParams {
    /// `BRepBuilderAPI_Sewing` tolerance (mm), for what the faces do not already share.
    /// Default 1e-4.
    pub sew_tolerance: f64,
    /// Build one edge per design edge, carrying the pcurves of all its faces (the design's
    /// topology; exact when the faces meet on the edge curve). False: every face gets its own
    /// edges and sewing joins them (independently fitted faces). Default true.
    pub share_edges: bool,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams { sew_tolerance: 1e-4, share_edges: true }
    }
}

/// A face that could not be rebuilt (or reproduced faithfully), and why.
#[derive(Clone, Debug, Serialize)]
pub struct FaceFailure {
    /// MapShapes index (FreeCAD `Face{face+1}`).
    pub face: u32,
    /// What went wrong, starting with `FaceN:`.
    pub reason: String,
}

/// Faces that could not be rebuilt, and where each input face went.
#[derive(Clone, Debug, Serialize)]
pub struct BuildReport {
    /// For input face i: its MapShapes index in the result, or None.
    pub face_map: Vec<Option<u32>>,
    /// Each face that failed, with the OCCT or bridge message.
    pub failures: Vec<FaceFailure>,
}

/// Every face of `shape` as exact NURBS with trim loops, tessellation and adjacency.
///
/// # Errors
/// A face or edge OCCT cannot convert, named as `FaceN`/`EdgeN` (1-based, as FreeCAD).
pub fn export_design(shape: &Shape, options: &ExportOptions) -> Result<Design> {
    DESIGN_EXPORTS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let opts = ffi::ExportOptions {
        mesh_deflection: options.mesh_deflection,
        mesh_angle: options.mesh_angle,
        pcurve_tolerance: options.pcurve_tolerance,
    };
    let d = ffi::export_design(shape.raw(), &opts).map_err(|e| OcctError::from_cxx("export design", e))?;
    Ok(design_from_ffi(d))
}

/// Calls of [`export_design`] in this process: for the tests that a job exports its design once.
static DESIGN_EXPORTS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many times this process has called [`export_design`] so far (any shape, any options).
pub fn design_exports() -> usize {
    DESIGN_EXPORTS.load(std::sync::atomic::Ordering::Relaxed)
}

/// Rebuilds a shape from design data: one face per design face from its NURBS surface and
/// trim loops, joined per solid (shared edges and/or sewing, see [`BuildParams`]); closed
/// shells of solids become solids again.
pub fn build_shape(design: &Design, params: &BuildParams) -> Result<(Shape, BuildReport)> {
    let data = design_to_ffi(design);
    let mut rep = ffi::BuildReport::default();
    let shape = ffi::build_shape(&data, params.sew_tolerance, params.share_edges, &mut rep)
        .map_err(|e| OcctError::from_cxx("build shape", e))?;
    let report = BuildReport {
        face_map: rep.face_map.iter().map(|&i| u32::try_from(i).ok()).collect(),
        failures: rep
            .failed_faces
            .iter()
            .zip(rep.failures.iter())
            .map(|(&face, reason)| FaceFailure { face, reason: reason.to_string() })
            .collect(),
    };
    Ok((Shape::from_ptr(shape), report))
}

fn points3(v: &[f64]) -> Vec<Point3<f64>> {
    v.chunks_exact(3).map(|c| Point3::new(c[0], c[1], c[2])).collect()
}

fn points2(v: &[f64]) -> Vec<Point2<f64>> {
    v.chunks_exact(2).map(|c| Point2::new(c[0], c[1])).collect()
}

fn surface_from_ffi(s: ffi::NurbsSurfaceData) -> BSplineSurface {
    BSplineSurface {
        degree_u: s.degree_u as usize,
        degree_v: s.degree_v as usize,
        knots_u: s.knots_u,
        mults_u: s.mults_u,
        knots_v: s.knots_v,
        mults_v: s.mults_v,
        poles: points3(&s.poles),
        weights: s.weights,
        periodic_u: s.periodic_u,
        periodic_v: s.periodic_v,
    }
}

fn curve_from_ffi<P>(c: ffi::NurbsCurveData, poles: impl Fn(&[f64]) -> Vec<P>) -> BSplineCurve<P> {
    BSplineCurve {
        degree: c.degree as usize,
        knots: c.knots,
        mults: c.mults,
        poles: poles(&c.poles),
        weights: c.weights,
        periodic: c.periodic,
    }
}

fn frame_from(v: &[f64]) -> Option<Frame> {
    (v.len() == 12).then(|| Frame {
        origin: Point3::new(v[0], v[1], v[2]),
        x: Vector3::new(v[3], v[4], v[5]),
        y: Vector3::new(v[6], v[7], v[8]),
        z: Vector3::new(v[9], v[10], v[11]),
    })
}

fn kind_from(f: &ffi::FaceData) -> SurfaceKind {
    let p = |i: usize| f.params.get(i).copied().unwrap_or(f64::NAN);
    let frame = frame_from(&f.frame);
    match (f.kind.as_str(), frame) {
        ("plane", Some(frame)) => SurfaceKind::Plane { frame },
        ("cylinder", Some(frame)) => SurfaceKind::Cylinder { frame, radius: p(0) },
        ("cone", Some(frame)) => SurfaceKind::Cone { frame, ref_radius: p(0), semi_angle: p(1) },
        ("sphere", Some(frame)) => SurfaceKind::Sphere { frame, radius: p(0) },
        ("torus", Some(frame)) => SurfaceKind::Torus { frame, major_radius: p(0), minor_radius: p(1) },
        ("bspline", _) => SurfaceKind::BSpline,
        _ => SurfaceKind::Other { occt_type: f.occt_type.clone() },
    }
}

fn design_from_ffi(d: ffi::DesignData) -> Design {
    let edges = d
        .edges
        .into_iter()
        .map(|e| DesignEdge {
            id: e.id as usize,
            curve: e.has_curve.then(|| curve_from_ffi(e.curve, points3)),
            range: [e.first, e.last],
            tolerance: e.tolerance,
            degenerate: e.degenerate,
            vertices: [e.v0 as usize, e.v1 as usize],
            faces: e.faces.iter().map(|&f| f as usize).collect(),
            continuity: match e.continuity {
                0 => EdgeContinuity::Sharp,
                1 => EdgeContinuity::Tangent,
                _ => EdgeContinuity::Boundary,
            },
        })
        .collect();
    let faces = d
        .faces
        .into_iter()
        .map(|f| {
            let kind = kind_from(&f);
            let mesh = (!f.mesh_triangles.is_empty()).then(|| Tessellation {
                vertices: points3(&f.mesh_vertices),
                uv: points2(&f.mesh_uv),
                triangles: f.mesh_triangles.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            });
            let b = &f.uv_bounds;
            DesignFace {
                id: f.id as usize,
                kind,
                reversed: f.reversed,
                nurbs_tolerance: f.nurbs_tolerance,
                uv_bounds: [b[0], b[1], b[2], b[3]],
                wires: f
                    .wires
                    .into_iter()
                    .map(|w| Wire {
                        edges: w
                            .edges
                            .into_iter()
                            .map(|u| EdgeUse {
                                edge: u.edge as usize,
                                reversed: u.reversed,
                                seam: u.seam,
                                pcurve: curve_from_ffi(u.pcurve, points2),
                                pcurve_error: u.pcurve_error,
                                recomputed: u.recomputed,
                                source_gap: u.source_gap,
                                pcurve_deviation: u.pcurve_deviation,
                            })
                            .collect(),
                    })
                    .collect(),
                solid: usize::try_from(f.solid).ok(),
                tolerance: f.tolerance,
                mesh,
                surface: surface_from_ffi(f.surface),
            }
        })
        .collect();
    let vertices = d
        .vertices
        .into_iter()
        .map(|v| DesignVertex { point: Point3::new(v.x, v.y, v.z), tolerance: v.tolerance })
        .collect();
    Design { faces, edges, vertices, solid_count: d.solid_count as usize }
}

fn flat3(p: &[Point3<f64>]) -> Vec<f64> {
    p.iter().flat_map(|q| [q.x, q.y, q.z]).collect()
}

fn flat2(p: &[Point2<f64>]) -> Vec<f64> {
    p.iter().flat_map(|q| [q.x, q.y]).collect()
}

fn curve_to_ffi<P>(c: &BSplineCurve<P>, dim: u32, flat: impl Fn(&[P]) -> Vec<f64>) -> ffi::NurbsCurveData {
    ffi::NurbsCurveData {
        dim,
        degree: c.degree as u32,
        knots: c.knots.clone(),
        mults: c.mults.clone(),
        poles: flat(&c.poles),
        weights: c.weights.clone(),
        periodic: c.periodic,
    }
}

fn design_to_ffi(d: &Design) -> ffi::DesignData {
    ffi::DesignData {
        faces: d
            .faces
            .iter()
            .map(|f| ffi::FaceData {
                id: f.id as u32,
                reversed: f.reversed,
                surface: ffi::NurbsSurfaceData {
                    degree_u: f.surface.degree_u as u32,
                    degree_v: f.surface.degree_v as u32,
                    knots_u: f.surface.knots_u.clone(),
                    mults_u: f.surface.mults_u.clone(),
                    knots_v: f.surface.knots_v.clone(),
                    mults_v: f.surface.mults_v.clone(),
                    poles: flat3(&f.surface.poles),
                    weights: f.surface.weights.clone(),
                    periodic_u: f.surface.periodic_u,
                    periodic_v: f.surface.periodic_v,
                },
                uv_bounds: f.uv_bounds.to_vec(),
                wires: f
                    .wires
                    .iter()
                    .map(|w| ffi::WireData {
                        edges: w
                            .edges
                            .iter()
                            .map(|u| ffi::EdgeUseData {
                                edge: u.edge as u32,
                                reversed: u.reversed,
                                seam: u.seam,
                                pcurve: curve_to_ffi(&u.pcurve, 2, flat2),
                                pcurve_error: u.pcurve_error,
                                recomputed: u.recomputed,
                                source_gap: u.source_gap,
                                pcurve_deviation: u.pcurve_deviation,
                            })
                            .collect(),
                    })
                    .collect(),
                solid: f.solid.map_or(-1, |s| s as i32),
                tolerance: f.tolerance,
                ..Default::default()
            })
            .collect(),
        edges: d
            .edges
            .iter()
            .map(|e| ffi::EdgeData {
                id: e.id as u32,
                has_curve: e.curve.is_some(),
                curve: e.curve.as_ref().map(|c| curve_to_ffi(c, 3, flat3)).unwrap_or_default(),
                first: e.range[0],
                last: e.range[1],
                tolerance: e.tolerance,
                degenerate: e.degenerate,
                v0: e.vertices[0] as u32,
                v1: e.vertices[1] as u32,
                faces: e.faces.iter().map(|&f| f as u32).collect(),
                continuity: match e.continuity {
                    EdgeContinuity::Sharp => 0,
                    EdgeContinuity::Tangent => 1,
                    EdgeContinuity::Boundary => 2,
                },
            })
            .collect(),
        vertices: d
            .vertices
            .iter()
            .map(|v| ffi::VertexData { x: v.point.x, y: v.point.y, z: v.point.z, tolerance: v.tolerance })
            .collect(),
        solid_count: d.solid_count as u32,
    }
}
