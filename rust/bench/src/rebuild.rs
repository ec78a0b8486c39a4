//! `--only rebuild`: reverse modeling with the CAD prior (issue 7).
//!
//! - **Speed**: the 50-face machined part and the nozzle, about `--rebuild-points` points each
//!   (registered, design frame), from the scan to the sewn STEP with the defaults (the modeling
//!   error included): time per stage, total, peak memory (child process per case), and the
//!   modeling error's share, split and working memory.
//! - **Table 1** of seed 001 on the nozzle with noise σ equal to the point spacing, on three
//!   scans (the worst row by row is the table): each scan denoised by mean shift on normals
//!   facing its stations' scanners, then rebuilt at mesh sizes 0.4, 2, 4, ..., 20 spacings; per size
//!   the paper's modeling error (largest distance from the model's samples to the nearest
//!   denoised point, in spacings, over the part the scan covers: samples within a spacing of
//!   the face's data; also within 3), the error against the true deformed surface, and the time
//!   of the paper's scope (grid points, nearest points, surfaces: after registration and
//!   segmentation), of the core rebuild, and of the whole rebuild as `rebuild_scan` runs it
//!   (core, OCCT build, the default modeling error).
//! - **One face against FreeCAD**: the top face of the bent machined part (about 37k points,
//!   σ 0.02 mm) rebuilt from its own points, against `ReverseEngineering.approxSurface` on the
//!   same points (its defaults and a sweep of its settings, `tests/bench/freecad_approx.py`):
//!   distance from the true points to each fitted surface, and time (ours: that face alone, as
//!   `RebuildParams::faces` selects it; the whole part from the same points is timed too).
use std::path::Path;
use std::time::Instant;

use asbuilt_core::clean::{mean_shift, MeanShiftParams};
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::project::project_surface;
use asbuilt_core::deviation::{modeling_error, DeviationModel, DeviationParams, EngineParams};
use asbuilt_core::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation, SpatialIndex, Viewpoint};
use asbuilt_core::rebuild::{rebuild, RebuildParams};
use asbuilt_core::Progress;
use asbuilt_occt::{BuildParams, ExportOptions};
use asbuilt_pipeline::{rebuild_scan, RebuildRequest};
use asbuilt_synth::{CaseParams, PointKind, SynthCase};
use nalgebra::Point3;
use serde_json::{json, Value};

use crate::Res;

/// The paper's Table 1 (mesh size and maximum error in point spacings, time in s).
pub const PAPER_TABLE_1: [(f64, f64, f64); 10] = [
    (0.4, 1.36, 91.03),
    (2.0, 1.56, 42.72),
    (4.0, 2.18, 30.88),
    (6.0, 2.97, 27.16),
    (8.0, 4.02, 24.71),
    (10.0, 4.70, 23.72),
    (12.0, 5.31, 23.22),
    (14.0, 5.62, 22.46),
    (16.0, 5.66, 22.14),
    (18.0, 5.73, 23.65),
];
/// Mesh sizes of Table 1 (spacings); the paper failed at 20.
pub const TABLE_1_MESH: [f64; 11] = [0.4, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 18.0, 20.0];
/// Generator seeds of Table 1's scans: the table is the worst of them, row by row.
pub const TABLE_1_SEEDS: [u64; 3] = [7, 8, 9];
/// Neighbours of Table 1's PCA normals and of its mean shift.
const TABLE_1_NORMAL_K: usize = 100;
const TABLE_1_SHIFT_K: usize = 40;

/// A case of the speed job: the preset (the 50-face machined part or the nozzle) at the
/// spacing that gives about `points` points.
pub fn speed_case(name: &str, points: usize) -> Res<SynthCase> {
    let base = |spacing: f64| -> Res<CaseParams> {
        let mut c = match name {
            "machined" => crate::bench_case()?,
            _ => CaseParams::preset(name)?,
        };
        c.scan.spacing = spacing;
        c.scan.noise_sigma = 0.02;
        c.scan.stations = 3;
        c.scan.targets = 0;
        c.deformed_cad.enabled = false;
        Ok(c)
    };
    // The generator's count goes as 1 / spacing²: a small trial sets the spacing.
    let trial = asbuilt_synth::generate(&base(2.0)?, 3)?;
    let n: usize = trial.scan.stations.iter().map(|s| s.truth.measured.len()).sum();
    let spacing = 2.0 * (n as f64 / points as f64).sqrt();
    Ok(asbuilt_synth::generate(&base(spacing)?, 3)?)
}

fn measured(case: &SynthCase) -> Vec<Point3<f64>> {
    case.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect()
}

/// Normals facing each station's scanner, over the points of [`measured`].
fn viewpoints(case: &SynthCase) -> Orientation {
    let mut start = 0;
    let v = case.scan.stations.iter().map(|s| {
        let range = start..start + s.truth.measured.len();
        start = range.end;
        Viewpoint { start: range.start, end: range.end, origin: s.origin.coords.into() }
    });
    Orientation::Viewpoints(v.collect())
}

/// Child job `rebuild CASE POINTS OUT.step`: registered scan → sewn STEP, timed.
pub fn speed_job(name: &str, points: usize, out: &Path) -> Res<Value> {
    let t = Instant::now();
    let case = speed_case(name, points)?;
    let generate = t.elapsed().as_secs_f64();
    let cloud = PointCloud::new(measured(&case));
    // The defaults, as `asbuilt rebuild` runs them (the modeling error included).
    let request = RebuildRequest::default();
    let (r, mut m) = crate::timed(|| -> Res<_> {
        let built = rebuild_scan(&case.shape, &cloud, &request, &Progress::new())?;
        let t = Instant::now();
        built.shape.write(out)?;
        Ok((built, t.elapsed().as_secs_f64()))
    });
    let (built, write) = r?;
    let mut stages = built.report.seconds.clone();
    stages.insert("write step".into(), write);
    m["case"] = json!(name);
    m["points"] = json!(cloud.len());
    m["faces"] = json!(built.report.design.faces);
    m["faithful"] = json!(built.report.faithful);
    m["valid"] = json!(built.report.check.valid);
    m["max_gap"] = json!(built.report.max_gap);
    m["max_tangent_jump_deg"] = json!(built.report.max_tangent_jump_deg);
    m["spacing"] = json!(built.report.spacing);
    m["mesh"] = json!(built.report.mesh);
    m["stages"] = json!(stages);
    m["generate_seconds"] = json!(generate);
    m["raw_bytes"] = json!(cloud.len() * 24);
    if let Some(me) = &built.report.modeling_error {
        let secs = built.report.seconds.get("modeling error").copied().unwrap_or(0.0);
        m["modeling_error"] = json!({
            "seconds": secs,
            "share_of_rebuild": m["seconds"].as_f64().map(|t| secs / t),
            "split_seconds": me.seconds,
            "samples": me.samples,
            "sample_spacing": me.sample_spacing,
            "coverage": me.coverage,
            "bytes": me.bytes,
            "bytes_over_raw": me.bytes as f64 / (cloud.len() * 24) as f64,
            "model_to_scan": me.model_to_scan,
            "scan_to_model": me.scan_to_model,
        });
    }
    Ok(m)
}

/// Child job `rebuild_table1 SPACING SEED`: seed 001's Table 1 on the nozzle (σ = spacing),
/// on the scan the generator makes from `seed`.
pub fn table1_job(spacing: f64, seed: u64) -> Res<Value> {
    let mut c = CaseParams::preset("nozzle")?;
    c.scan.spacing = spacing;
    c.scan.noise_sigma = spacing;
    c.scan.stations = 3;
    c.scan.targets = 0;
    c.deformed_cad.enabled = false;
    let case = asbuilt_synth::generate(&c, seed)?;
    let pts = measured(&case);
    let prog = Progress::new();
    // Denoising (seed 000): PCA normals, then mean shift along them. With the noise as large as
    // the spacing, the normals need a wide neighbourhood (100 points: at 20 the slab of noise is
    // as thick as the patch is wide), and the shift 40 neighbours. The nozzle's 4 mm wall is
    // seen from both sides: normals facing each station's scanner keep the sides apart.
    let t = Instant::now();
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: TABLE_1_NORMAL_K, radius: None }, &prog)?;
    let np = NormalParams { k: TABLE_1_NORMAL_K, orientation: viewpoints(&case), ..Default::default() };
    let normals = estimate_normals(&pts, &nb, &np, &prog)?;
    let msp = MeanShiftParams { k: TABLE_1_SHIFT_K, oriented: true, ..Default::default() };
    let ms = mean_shift(&pts, &normals.normals, &nb, &msp, &prog)?;
    let denoised = ms.points;
    let denoise_seconds = t.elapsed().as_secs_f64();
    let truth_rms = |p: &[Point3<f64>]| {
        let (mut s, mut n) = (0.0, 0usize);
        for (k, q) in p.iter().enumerate() {
            if let Some((clean, _)) = clean_of(&case, k) {
                s += (q - clean).norm_squared();
                n += 1;
            }
        }
        (s / n.max(1) as f64).sqrt()
    };
    // The same along the true surface's normal (the design normal at the true parameters;
    // the deformation tilts it by well under a degree): what denoising along normals removes.
    let normal_rms = |p: &[Point3<f64>]| {
        let (mut s, mut n, mut k) = (0.0, 0usize, 0usize);
        for st in &case.scan.stations {
            let t = &st.truth;
            for i in 0..t.len() {
                if t.kind[i] == PointKind::Surface && t.face[i] >= 0 {
                    if let Some(m) = case.design.faces[t.face[i] as usize].surface.normal(t.uv[i][0], t.uv[i][1]) {
                        s += (p[k] - t.clean[i]).dot(&m).powi(2);
                        n += 1;
                    }
                }
                k += 1;
            }
        }
        (s / n.max(1) as f64).sqrt()
    };
    let model = DeviationModel::new(&case.design, &EngineParams::default())?;
    let denoised_index = SpatialIndex::new(&denoised)?;
    let mut rows = Vec::new();
    for &k in &TABLE_1_MESH {
        let params = RebuildParams {
            mesh: k * spacing,
            segment: asbuilt_core::segment::SegmentParams { max_distance: Some(4.0 * spacing), ..Default::default() },
            ..Default::default()
        };
        let t = Instant::now();
        let r = rebuild(&model, &denoised, None, &params, &prog);
        let core_seconds = t.elapsed().as_secs_f64();
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                rows.push(json!({"mesh_spacings": k, "error": e.to_string()}));
                continue;
            }
        };
        let t = Instant::now();
        let built = asbuilt_occt::build_shape(&r.design, &BuildParams { sew_tolerance: 0.01, share_edges: true });
        let build_seconds = t.elapsed().as_secs_f64();
        let (shape, report) = match built {
            Ok(b) => b,
            Err(e) => {
                rows.push(json!({"mesh_spacings": k, "error": e.to_string()}));
                continue;
            }
        };
        let check = shape.check()?;
        // What `rebuild_scan` does next by default: the modeling error both ways, timed.
        let t = Instant::now();
        let default_me = asbuilt_pipeline::modeling_error_of(&shape, &report.face_map, &case.design, &model, &r, &denoised, &prog)?;
        let modeling_seconds = t.elapsed().as_secs_f64();
        // The paper's modeling error: model samples → nearest denoised point, largest.
        let sampled = asbuilt_occt::export_design(&shape, &ExportOptions { mesh_deflection: 0.1 * spacing, ..Default::default() })?;
        let me = modeling_error(&sampled, &denoised, &DeviationParams { max_distance: 5.0 * spacing, ..Default::default() }, &prog)?;
        // Covered: within a spacing of the face's data; and, looser, within 3 spacings (which
        // takes in the rims of the scan's holes, where the nearest point is as far as the rim).
        let nodes = node_errors(&case, &r, &sampled, &report.face_map, &denoised_index);
        let covered = covered_modeling_error(&nodes, spacing);
        let loose = covered_modeling_error(&nodes, 3.0 * spacing);
        // Against the truth: every true surface point of a face with data, to its rebuilt face.
        let mut d = Vec::new();
        let mut per_face = vec![(0.0, 0usize); r.faces.len()];
        for s in &case.scan.stations {
            let t = &s.truth;
            for i in 0..t.len() {
                let f = t.face[i];
                if t.kind[i] == PointKind::Surface && f >= 0 && r.faces[f as usize].points > 0 {
                    let e = project_surface(&r.design.faces[f as usize].surface, &t.clean[i], t.uv[i], 1e-12).dist2.sqrt();
                    d.push(e);
                    per_face[f as usize].0 += e * e;
                    per_face[f as usize].1 += 1;
                }
            }
        }
        let per_face: Vec<f64> = per_face.iter().map(|&(s, n)| (s / n.max(1) as f64).sqrt() / spacing).collect();
        let truth_rms_model = (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt();
        let truth_max = d.iter().copied().fold(0.0, f64::max);
        let paper = PAPER_TABLE_1.iter().find(|p| (p.0 - k).abs() < 1e-9);
        let scope: f64 = ["grid+fit", "tangent edges", "edges", "surfaces"].iter().filter_map(|s| r.seconds.get(*s)).sum();
        rows.push(json!({
            "mesh_spacings": k,
            "mesh_mm": k * spacing,
            "max_modeling_error_spacings": covered.0 / spacing,
            "covered_samples": covered.1,
            "p99_modeling_error_spacings": covered.3 / spacing,
            "p999_modeling_error_spacings": covered.4 / spacing,
            "uncovered_samples": covered.2,
            "max_modeling_error_within_3_spacings": loose.0 / spacing,
            "covered_samples_within_3_spacings": loose.1,
            "max_modeling_error_all_samples_capped_spacings": me.model_to_scan.max / spacing,
            "modeling_error_mm": me.model_to_scan,
            "scan_to_model_mm": me.scan_to_model,
            "truth_rms_spacings": truth_rms_model / spacing,
            "truth_max_spacings": truth_max / spacing,
            "truth_rms_per_face_spacings": per_face,
            "seconds_paper_scope": scope,
            "seconds_rebuild": core_seconds,
            "seconds_build": build_seconds,
            "seconds_modeling_error": modeling_seconds,
            "seconds_whole": core_seconds + build_seconds + modeling_seconds,
            "default_modeling_error_mm": {"model_to_scan": default_me.model_to_scan, "scan_to_model": default_me.scan_to_model, "coverage": default_me.coverage, "samples": default_me.samples},
            "valid": check.valid,
            "faces": report.face_map.iter().filter(|f| f.is_some()).count(),
            "spans": r.faces.iter().map(|f| f.spans).collect::<Vec<_>>(),
            "paper": paper.map(|p| json!({"max_error_spacings": p.1, "seconds": p.2})),
            "beats_paper_error": paper.map(|p| covered.0 / spacing < p.1),
        }));
        eprintln!("asbuilt-bench: table 1 mesh {k}: max error {:.2} spacings, truth rms {:.3}, {:.2} s", covered.0 / spacing, truth_rms_model / spacing, scope);
    }
    Ok(json!({
        "case": "nozzle",
        "seed": seed,
        "spacing_mm": spacing,
        "noise_sigma_mm": spacing,
        "points": pts.len(),
        "denoise_seconds": denoise_seconds,
        "noise_rms_before_mm": truth_rms(&pts),
        "noise_rms_after_mean_shift_mm": truth_rms(&denoised),
        "normal_noise_rms_before_mm": normal_rms(&pts),
        "normal_noise_rms_after_mean_shift_mm": normal_rms(&denoised),
        "rows": rows,
    }))
}

/// Table 1 over several scans: per mesh size, the largest modeling error and truth RMS of any
/// scan, the slowest time, and whether that still beats the paper.
pub fn table1_worst(scans: &[Value]) -> Value {
    let rows = TABLE_1_MESH.iter().map(|&k| {
        let rows: Vec<&Value> = scans
            .iter()
            .filter_map(|s| s["rows"].as_array()?.iter().find(|r| r["mesh_spacings"].as_f64() == Some(k)))
            .collect();
        let worst = |key: &str| rows.iter().filter_map(|r| r[key].as_f64()).fold(f64::NAN, f64::max);
        let failed = rows.len() < scans.len() || rows.iter().any(|r| r.get("error").is_some() || r["valid"] != json!(true));
        let max_error = worst("max_modeling_error_spacings");
        let paper = PAPER_TABLE_1.iter().find(|p| (p.0 - k).abs() < 1e-9);
        json!({
            "mesh_spacings": k,
            "max_modeling_error_spacings": max_error,
            "p99_modeling_error_spacings": worst("p99_modeling_error_spacings"),
            "p999_modeling_error_spacings": worst("p999_modeling_error_spacings"),
            "truth_rms_spacings": worst("truth_rms_spacings"),
            "seconds_paper_scope": worst("seconds_paper_scope"),
            "seconds_rebuild": worst("seconds_rebuild"),
            "seconds_whole": worst("seconds_whole"),
            "failed_or_invalid": failed,
            "paper": paper.map(|p| json!({"max_error_spacings": p.1, "seconds": p.2})),
            "beats_paper_error": paper.map(|p| !failed && max_error < p.1),
        })
    });
    Value::Array(rows.collect())
}

/// Per tessellation node of the model: the distance from its design position (the model keeps
/// the design's parameters) to the nearest assigned point of the same face, and from the node
/// to the nearest denoised point (the paper's modeling error). Faces without data are left out.
fn node_errors(
    case: &SynthCase,
    r: &asbuilt_core::rebuild::Rebuild,
    sampled: &asbuilt_core::design::Design,
    face_map: &[Option<u32>],
    denoised: &SpatialIndex,
) -> Vec<(f64, f64)> {
    let mut per_face: Vec<Vec<Point3<f64>>> = vec![Vec::new(); case.design.faces.len()];
    for c in r.segmentation.feet.iter().flatten() {
        per_face[c.face as usize].push(c.foot);
    }
    let mut out = Vec::new();
    for (i, m) in face_map.iter().enumerate() {
        let (Some(k), false) = (m, per_face[i].is_empty()) else { continue };
        let Ok(index) = SpatialIndex::new(&per_face[i]) else { continue };
        let Some(mesh) = &sampled.faces[*k as usize].mesh else { continue };
        for (q, uv) in mesh.vertices.iter().zip(&mesh.uv) {
            let on_design = case.design.faces[i].surface.point(uv.x, uv.y);
            let (Some(&(_, gap2)), Some(&(_, d2))) = (index.nearest_n(&on_design, 1).first(), denoised.nearest_n(q, 1).first())
            else {
                continue;
            };
            out.push((gap2.sqrt(), d2.sqrt()));
        }
    }
    out
}

/// The paper's modeling error over the part the scan covers, the nodes of [`node_errors`]
/// within `reach` (mm) of their face's data: the largest, the covered and uncovered node counts,
/// and the 99th and 99.9th percentiles.
fn covered_modeling_error(nodes: &[(f64, f64)], reach: f64) -> (f64, usize, usize, f64, f64) {
    let mut all: Vec<f64> = nodes.iter().filter(|n| n.0 <= reach).map(|n| n.1).collect();
    all.sort_by(f64::total_cmp);
    let q = |f: f64| all.get(((all.len().max(1) - 1) as f64 * f) as usize).copied().unwrap_or(f64::NAN);
    (all.last().copied().unwrap_or(0.0), all.len(), nodes.len() - all.len(), q(0.99), q(0.999))
}

/// The clean (true) position of the k-th point of all stations, for a surface point.
fn clean_of(case: &SynthCase, mut k: usize) -> Option<(Point3<f64>, i32)> {
    for s in &case.scan.stations {
        let t = &s.truth;
        if k < t.len() {
            return (t.kind[k] == PointKind::Surface).then(|| (t.clean[k], t.face[k]));
        }
        k -= t.len();
    }
    None
}

/// Child job `rebuild_face DIR`: one planar face of the bent machined part (the top face, about
/// 37k points, σ 0.02 mm) rebuilt from its own points alone (`RebuildParams::faces`; the whole
/// part's rebuild from the same points is timed too); writes the face's measured and
/// true points (float64 triples) under DIR for the FreeCAD `approxSurface` peer and reports
/// the time and the distance from the true points to the rebuilt face.
pub fn face_job(dir: &Path) -> Res<Value> {
    let make = |spacing: f64| -> Res<SynthCase> {
        let mut c = CaseParams::preset("machined")?;
        c.scan.spacing = spacing;
        c.scan.noise_sigma = 0.02;
        c.scan.stations = 3;
        c.scan.targets = 0;
        c.deformed_cad.enabled = false;
        Ok(asbuilt_synth::generate(&c, 9)?)
    };
    // The top face's measured points, true points and true parameters.
    type FacePoints = (Vec<Point3<f64>>, Vec<Point3<f64>>, Vec<[f64; 2]>);
    let top = |case: &SynthCase| -> FacePoints {
        let (mut m, mut c, mut uv) = (Vec::new(), Vec::new(), Vec::new());
        for s in &case.scan.stations {
            let t = &s.truth;
            for i in 0..t.len() {
                if t.kind[i] == PointKind::Surface && t.face[i] == 0 {
                    m.push(t.measured[i]);
                    c.push(t.clean[i]);
                    uv.push(t.uv[i]);
                }
            }
        }
        (m, c, uv)
    };
    let trial = top(&make(1.0)?).0.len();
    let case = make((trial as f64 / 37_000.0).sqrt())?;
    let (pts, clean, uv) = top(&case);
    let write = |name: &str, p: &[Point3<f64>]| -> Res<String> {
        let path = dir.join(name);
        let bytes: Vec<u8> = p.iter().flat_map(|q| [q.x, q.y, q.z]).flat_map(f64::to_le_bytes).collect();
        std::fs::write(&path, bytes)?;
        Ok(path.to_string_lossy().into_owned())
    };
    let (pf, cf) = (write("face_points.f64", &pts)?, write("face_clean.f64", &clean)?);
    let model = DeviationModel::new(&case.design, &EngineParams::default())?;
    // The face alone (the scan still segmented by the whole design), as approxSurface fits it;
    // and, for reference, the whole part from the same points.
    let one = RebuildParams { faces: vec![0], ..Default::default() };
    let (r, mut m) = crate::timed(|| rebuild(&model, &pts, None, &one, &Progress::new()));
    let r = r?;
    let t = Instant::now();
    rebuild(&model, &pts, None, &RebuildParams::default(), &Progress::new())?;
    m["seconds_whole_part"] = json!(t.elapsed().as_secs_f64());
    // The face as a design of its own (a one-face STEP, say): no other face to segment by.
    let face_design = case.design.subset(&[0])?.design;
    let face_model = DeviationModel::new(&face_design, &EngineParams::default())?;
    let t = Instant::now();
    let alone = rebuild(&face_model, &pts, None, &RebuildParams::default(), &Progress::new())?;
    m["seconds_face_design"] = json!(t.elapsed().as_secs_f64());
    m["stages_face_design"] = json!(alone.seconds);
    let d: Vec<f64> = clean.iter().zip(&uv).map(|(c, w)| project_surface(&r.design.faces[0].surface, c, *w, 1e-12).dist2.sqrt()).collect();
    m["points"] = json!(pts.len());
    m["rms"] = json!((d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt());
    m["max"] = json!(d.iter().copied().fold(0.0, f64::max));
    m["face"] = json!(r.faces[0]);
    m["stages"] = json!(r.seconds);
    m["points_file"] = json!(pf);
    m["clean_file"] = json!(cf);
    Ok(m)
}
