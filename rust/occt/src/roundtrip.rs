//! The first end-to-end slice: design → Rust NURBS data → rebuilt shape, and how faithful the
//! copy is.
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::convert::{build_shape, export_design, BuildParams, ExportOptions, FaceFailure};
use crate::ffi::ffi;
use crate::shape::{CheckReport, ShapeInfo};
use crate::{OcctError, Result, Shape};
use asbuilt_core::Progress;

/// Parameters of [`roundtrip`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RoundtripParams {
    /// Export settings (no tessellation is needed for the round trip).
    pub export: ExportOptions,
    /// Sewing of the rebuilt faces.
    pub build: BuildParams,
    /// Samples per parameter direction and per edge when comparing faces. Default 12.
    pub samples: u32,
    /// Largest interior deviation still called faithful (mm). Default 1e-7.
    pub interior_tolerance: f64,
    /// Also convert with OCCT's `BRepBuilderAPI_NurbsConvert` and check that. Default false.
    pub baseline: bool,
}

impl Default for RoundtripParams {
    fn default() -> Self {
        RoundtripParams {
            export: ExportOptions { mesh_deflection: 0.0, ..ExportOptions::default() },
            build: BuildParams::default(),
            samples: 12,
            interior_tolerance: 1e-7,
            baseline: false,
        }
    }
}

/// What [`roundtrip`] did and measured.
#[derive(Clone, Debug, Serialize)]
pub struct RoundtripReport {
    /// Sub-shapes of the input.
    pub input: ShapeInfo,
    /// Sub-shapes of the rebuilt shape.
    pub output: ShapeInfo,
    /// BRepCheck of the input.
    pub input_check: CheckReport,
    /// BRepCheck of the output.
    pub output_check: CheckReport,
    /// Faces by surface type in the input (plane, cylinder, ...).
    pub kinds: std::collections::BTreeMap<String, u32>,
    /// Pcurves that had to be recomputed (analytic faces) and their largest 3-D error (mm).
    pub pcurves_recomputed: u32,
    /// Largest gap between a rebuilt pcurve (on the NURBS) and its edge curve (mm); includes
    /// what the source already had (see `max_source_pcurve_gap`).
    pub max_pcurve_error: f64,
    /// Largest gap between a source pcurve (on its own surface) and its edge curve (mm).
    pub max_source_pcurve_gap: f64,
    /// Largest distance between a rebuilt pcurve on its NURBS and the source pcurve on the
    /// source surface (mm): the error the export itself adds.
    pub max_pcurve_added_error: f64,
    /// Largest gap between an original surface and its NURBS form (mm).
    pub max_nurbs_tolerance: f64,
    /// Largest distance of rebuilt face interiors to the original surfaces (mm).
    pub max_interior_deviation: f64,
    /// Largest distance of rebuilt boundaries to the original edges (mm).
    pub max_boundary_deviation: f64,
    /// Largest boundary deviation in excess of the original edge tolerance (mm, <= 0 is fine).
    pub max_boundary_excess: f64,
    /// Faces not reproduced faithfully.
    pub failures: Vec<FaceFailure>,
    /// True when every face came through within tolerance, the face count is kept, closed
    /// solids stay closed and the output is no less valid than the input.
    pub faithful: bool,
    /// The baseline: BRepCheck of OCCT's own `BRepBuilderAPI_NurbsConvert` of the input (None
    /// when not requested or when it threw; the message is in `baseline_error`).
    pub baseline_nurbs_convert: Option<CheckReport>,
    /// Why the baseline conversion failed, when it did.
    pub baseline_error: Option<String>,
    /// Wall time of each step (s): export, build, check, compare.
    pub seconds: std::collections::BTreeMap<String, f64>,
}

/// Design → [`asbuilt_core::design::Design`] → rebuilt shape, compared with the original.
///
/// `progress` advances through the four steps (export, build, check, compare) and is polled
/// between them: a cancel stops the run with an error before the next step.
///
/// # Errors
/// When the export or build fails as a whole, or on cancellation; face-level problems are
/// reported in [`RoundtripReport::failures`] and make `faithful` false.
pub fn roundtrip(input: &Shape, params: &RoundtripParams, progress: &Progress) -> Result<(Shape, RoundtripReport)> {
    if !(params.interior_tolerance > 0.0) || !(params.build.sew_tolerance > 0.0) {
        return Err(OcctError::new("roundtrip", "tolerances must be > 0"));
    }
    let cancelled = || OcctError::new("roundtrip", "cancelled");
    let step = |p: &Progress| {
        p.advance(1);
        p.check().map_err(|_| cancelled())
    };
    progress.start(4);
    progress.check().map_err(|_| cancelled())?;
    let mut seconds = std::collections::BTreeMap::new();
    let mut lap = {
        let mut t = Instant::now();
        move |name: &str, seconds: &mut std::collections::BTreeMap<String, f64>| {
            seconds.insert(name.to_string(), t.elapsed().as_secs_f64());
            t = Instant::now();
        }
    };
    let design = export_design(input, &params.export)?;
    lap("export", &mut seconds);
    step(progress)?;
    let (output, build) = build_shape(&design, &params.build)?;
    lap("build", &mut seconds);
    step(progress)?;
    let input_check = input.check()?;
    let output_check = output.check()?;
    lap("check", &mut seconds);
    step(progress)?;
    let map: Vec<i32> = build.face_map.iter().map(|f| f.map_or(-1, |i| i as i32)).collect();
    let devs = ffi::compare_faces(input.raw(), output.raw(), &map, params.samples)
        .map_err(|e| OcctError::from_cxx("compare faces", e))?;
    lap("compare", &mut seconds);
    progress.advance(1);

    let mut failures: Vec<FaceFailure> = build.failures.clone();
    for (i, m) in build.face_map.iter().enumerate() {
        if m.is_none() && !failures.iter().any(|f| f.face == i as u32) {
            failures.push(FaceFailure { face: i as u32, reason: "lost in sewing".into() });
        }
    }
    let mut report_dev = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    for d in &devs {
        report_dev.0 = report_dev.0.max(d.interior);
        report_dev.1 = report_dev.1.max(d.boundary);
        report_dev.2 = report_dev.2.max(d.boundary - d.edge_tolerance);
        if d.interior > params.interior_tolerance {
            failures.push(FaceFailure {
                face: d.face,
                reason: format!("interior deviates {:.3e} mm from the original surface", d.interior),
            });
        }
        if d.boundary > d.edge_tolerance {
            failures.push(FaceFailure {
                face: d.face,
                reason: format!(
                    "boundary deviates {:.3e} mm from the original edges (edge tolerance {:.1e})",
                    d.boundary, d.edge_tolerance
                ),
            });
        }
    }
    // Validity no worse than the input's: every face BRepCheck flags in the output must
    // come from a face it flags in the input.
    let bad_in: std::collections::HashSet<u32> = input_check.invalid_faces.iter().copied().collect();
    for (i, m) in build.face_map.iter().enumerate() {
        let Some(out_face) = m else { continue };
        if output_check.invalid_faces.contains(out_face) && !bad_in.contains(&(i as u32)) {
            let msg = output_check
                .messages
                .iter()
                .find(|l| l.starts_with(&format!("Face{}:", out_face + 1)))
                .cloned()
                .unwrap_or_default();
            failures.push(FaceFailure { face: i as u32, reason: format!("invalid after rebuild: {msg}") });
        }
    }
    failures.sort_by_key(|f| f.face);

    let mut kinds = std::collections::BTreeMap::new();
    let mut recomputed = 0;
    let mut max_pcurve_error: f64 = 0.0;
    let mut max_source_pcurve_gap: f64 = 0.0;
    let mut max_pcurve_added_error: f64 = 0.0;
    let mut max_nurbs_tolerance: f64 = 0.0;
    for f in &design.faces {
        let name = match &f.kind {
            asbuilt_core::design::SurfaceKind::Plane { .. } => "plane",
            asbuilt_core::design::SurfaceKind::Cylinder { .. } => "cylinder",
            asbuilt_core::design::SurfaceKind::Cone { .. } => "cone",
            asbuilt_core::design::SurfaceKind::Sphere { .. } => "sphere",
            asbuilt_core::design::SurfaceKind::Torus { .. } => "torus",
            asbuilt_core::design::SurfaceKind::BSpline => "bspline",
            asbuilt_core::design::SurfaceKind::Other { .. } => "other",
        };
        *kinds.entry(name.to_string()).or_insert(0) += 1;
        max_nurbs_tolerance = max_nurbs_tolerance.max(f.nurbs_tolerance);
        for u in f.wires.iter().flat_map(|w| &w.edges) {
            max_pcurve_error = max_pcurve_error.max(u.pcurve_error);
            max_source_pcurve_gap = max_source_pcurve_gap.max(u.source_gap);
            max_pcurve_added_error = max_pcurve_added_error.max(u.pcurve_deviation);
            recomputed += u32::from(u.recomputed);
        }
    }
    let (baseline_nurbs_convert, baseline_error) = if params.baseline {
        match input.occt_nurbs_convert().and_then(|s| s.check()) {
            Ok(c) => (Some(c), None),
            Err(e) => (None, Some(e.to_string())),
        }
    } else {
        (None, None)
    };
    let input_info = input.info()?;
    let output_info = output.info()?;
    let faithful = failures.is_empty()
        && output_info.faces == input_info.faces
        && output_check.closed_solids >= input_check.closed_solids
        && (output_check.valid || !input_check.valid);
    let report = RoundtripReport {
        input: input_info,
        output: output_info,
        input_check,
        output_check,
        kinds,
        pcurves_recomputed: recomputed,
        max_pcurve_error,
        max_source_pcurve_gap,
        max_pcurve_added_error,
        max_nurbs_tolerance,
        max_interior_deviation: report_dev.0,
        max_boundary_deviation: report_dev.1,
        max_boundary_excess: if devs.is_empty() { 0.0 } else { report_dev.2 },
        failures,
        faithful,
        baseline_nurbs_convert,
        baseline_error,
        seconds,
    };
    Ok((output, report))
}
