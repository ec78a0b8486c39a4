//! `asbuilt demo [--out DIR]`: the main job on an embedded default. It makes its own design and
//! scan (the synthetic machined part, deformed and scanned from four stations), reads both back
//! as a user's files would be read, then runs the whole chain: the scan cleaned (outlier
//! filters), registered to the design with no initial pose, measured against the design
//! (deviation report folder: HTML, JSON, CSV, PLY), and rebuilt as an exact as-built model (one
//! B-spline face per design face, sewn like the design) written as `asbuilt.step`, with a
//! summary that also states how far the registration is from the generator's true pose.
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::clean::CleanParams;
use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, Loaded, ReadParams};
use asbuilt_core::register::Verdict;
use asbuilt_core::report::{InputFile, Provenance, ReportFiles, ReportParams};
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use asbuilt_pipeline::{AlignRequest, AsBuilt, InspectParams, Inspection, Job, JobOptions, RebuildRequest, ScanRegistration};
use asbuilt_synth::{generate, CaseParams, SynthCase};
use serde_json::{json, Value};

/// Arguments of `asbuilt demo`.
#[derive(clap::Args)]
pub struct DemoArgs {
    /// Output folder (created if missing).
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Synthetic case to run on: machined, nozzle or inlet.
    #[arg(long, default_value = "machined")]
    pub case: String,
    /// Seed of the synthetic case.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The registration judged against the generator's truth.
struct Registered {
    reg: ScanRegistration,
    pose: [f64; 16],
    rotation_error_deg: f64,
    centroid_error_mm: f64,
}

/// Wall-clock marks of the steps (s from the start).
struct Marks {
    synth: f64,
    clean: f64,
    register: f64,
    inspect: f64,
}

/// The design and scan with known truth, written as a user's files (1 mm spacing: dense
/// enough for the descriptors of the registration's coarse stage).
fn synthesise(args: &DemoArgs, case_dir: &Path) -> Result<SynthCase, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(case_dir).map_err(|e| format!("{}: {e}", case_dir.display()))?;
    let mut params = CaseParams::preset(&args.case)?;
    params.scan.spacing = 1.0;
    let case = generate(&params, args.seed)?;
    case.write(case_dir)?;
    Ok(case)
}

/// Registration with no initial pose, and how far it is from the generator's true pose.
fn register(job: &mut Job<'_>, case: &SynthCase, progress: &Progress) -> Result<Registered, Box<dyn std::error::Error>> {
    let reg = job.register(&AlignRequest::default(), progress)?;
    let a = &reg.alignment;
    let truth = case.scan.scan_pose;
    let rotation_error_deg = (a.pose.rotation * truth.rotation.inverse()).angle().to_degrees();
    let points = &job.scan().ok_or("demo: the job lost its scan")?.cloud.points;
    let centroid = nalgebra::Point3::from(
        points.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / points.len().max(1) as f64,
    );
    let centroid_error_mm = (a.pose * centroid - truth * centroid).norm();
    let pose = asbuilt_core::transform::to_row_major(&a.pose);
    Ok(Registered { reg, pose, rotation_error_deg, centroid_error_mm })
}

/// Deviation of the scan from the design under `pose` (±0.1 mm, one section across the middle
/// of the scan's height), with its report folder.
fn inspect(
    job: &mut Job<'_>,
    args: &DemoArgs,
    case: &SynthCase,
    pose: [f64; 16],
    inputs: [&Path; 2],
    progress: &Progress,
) -> Result<(Inspection, ReportFiles), Box<dyn std::error::Error>> {
    let mut ip = InspectParams::default();
    ip.stats.tolerance = asbuilt_core::deviation::Tolerance::symmetric(0.1);
    ip.pose = Some(pose);
    ip.sections = asbuilt_core::section::planes_along_axis(
        [0.0, 0.0, 0.5 * (case.scan.bbox[0][2] + case.scan.bbox[1][2])],
        [0.0, 0.0, 1.0],
        1.0,
        1,
    );
    let insp = job.inspect(&ip, progress)?;
    let hashed = vec![InputFile::hash("design", inputs[0])?, InputFile::hash("scan", inputs[1])?];
    let title = format!("demo: {} (seed {})", args.case, args.seed);
    let provenance = Provenance::now(hashed, serde_json::to_value(&ip)?);
    let rp = ReportParams { overwrite: true, ..Default::default() };
    let files = job.write_report(&args.out.join("report"), &insp, title, provenance, &rp)?;
    Ok((insp, files))
}

/// Runs the demo; exit code 1 when the registration does not succeed or the as-built model is
/// not faithful to the design's topology.
pub fn run(args: &DemoArgs) -> super::CmdResult {
    let t0 = Instant::now();
    let case_dir = args.out.join("case");
    let case = synthesise(args, &case_dir)?;
    let synth = t0.elapsed().as_secs_f64();
    // Both read back from the files, as a user's would be; the design exported once, at the
    // rebuild's deflection, for every stage.
    let (design_path, scan_path) = (case_dir.join("design.step"), case_dir.join("scan.ply"));
    let (exports, models) = (asbuilt_occt::design_exports(), asbuilt_core::deviation::models_built());
    let design = Shape::read(&design_path)?;
    let scan = read_cloud(&scan_path, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() })?;
    let mut job = Job::new(&design, &JobOptions { mesh_deflection: RebuildRequest::default().mesh_deflection, ..Default::default() })?;
    job.set_scan(scan.cloud.clone(), scan.warnings.clone());
    let progress = Progress::new();
    job.clean(&CleanParams::default(), &progress)?;
    let clean = t0.elapsed().as_secs_f64();
    let registered = register(&mut job, &case, &progress)?;
    let register = t0.elapsed().as_secs_f64();
    let (insp, files) = inspect(&mut job, args, &case, registered.pose, [&design_path, &scan_path], &progress)?;
    let inspect = t0.elapsed().as_secs_f64();
    let built = job.rebuild(&RebuildRequest { pose: Some(registered.pose), ..Default::default() }, &progress)?;
    let asbuilt_path = args.out.join("asbuilt.step");
    built.shape.write(&asbuilt_path)?;
    let marks = Marks { synth, clean, register, inspect };
    let counts = json!({
        "design_exports": asbuilt_occt::design_exports() - exports,
        "models_built": asbuilt_core::deviation::models_built() - models,
    });
    let kept = job.scan().map_or(0, |s| s.cloud.len());
    let mut summary = summary(args, &case, [&design_path, &scan_path], &design, &scan, kept, &registered, &insp, &files)?;
    summary["as_built"] = as_built_summary(&built, &asbuilt_path);
    summary["counts"] = counts;
    summary["seconds"] = seconds(&marks, t0);
    let summary_path = args.out.join("summary.json");
    asbuilt_core::io::write_bytes(&summary_path, serde_json::to_string_pretty(&summary)?.as_bytes(), true)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    let ok = registered.reg.alignment.verdict == Verdict::Success && built.report.faithful;
    eprintln!("{}", one_line(scan.cloud.len(), kept, &registered, &insp, &files, &built, &asbuilt_path));
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// The summary of the inputs, the cleaning, the registration and the deviation.
#[allow(clippy::too_many_arguments)]
fn summary(
    args: &DemoArgs,
    case: &SynthCase,
    [design_path, scan_path]: [&Path; 2],
    design: &Shape,
    scan: &Loaded,
    kept: usize,
    r: &Registered,
    insp: &Inspection,
    files: &ReportFiles,
) -> Result<Value, Box<dyn std::error::Error>> {
    let a = &r.reg.alignment;
    Ok(json!({
        "case": args.case,
        "seed": args.seed,
        "design": { "file": design_path, "info": design.info()? },
        "scan": {
            "file": scan_path,
            "points": scan.cloud.len(),
            "stations": case.scan.stations.len(),
            "dropped_non_finite": scan.dropped_non_finite,
            "warnings": scan.warnings,
        },
        "deviation": {
            "report": files,
            "verdict": insp.stats.verdict.label(),
            "tolerance_mm": 0.1,
            "measured": insp.stats.overall.count,
            "no_data": insp.stats.no_data,
            "median_mm": insp.stats.overall.p50,
            "rms_mm": insp.stats.overall.rms,
            "within_share": insp.stats.overall.within_share,
        },
        "clean": { "kept": kept, "removed": scan.cloud.len() - kept },
        "registration": {
            "verdict": a.verdict,
            "reason": a.reason,
            "matrix": r.pose,
            "rms_mm": a.icp.rms,
            "rotation_error_deg": r.rotation_error_deg,
            "centroid_error_mm": r.centroid_error_mm,
        },
    }))
}

/// The as-built model's part of the summary.
fn as_built_summary(built: &AsBuilt, path: &Path) -> Value {
    let rb = &built.report;
    json!({
        "file": path,
        "faithful": rb.faithful,
        "valid": rb.check.valid,
        "faces": rb.output.faces,
        "edges": rb.output.edges,
        "design_faces": rb.design.faces,
        "design_edges": rb.design.edges,
        "closed_solids": rb.check.closed_solids,
        "max_gap_mm": rb.max_gap,
        "max_tangent_jump_deg": rb.max_tangent_jump_deg,
        "modeling_error": rb.modeling_error,
        "flagged_faces": rb.faces.iter().filter(|f| f.flag.is_some()).map(|f| f.face + 1).collect::<Vec<_>>(),
        "failures": rb.failures,
    })
}

/// Seconds per step from the marks.
fn seconds(m: &Marks, t0: Instant) -> Value {
    let end = t0.elapsed().as_secs_f64();
    json!({
        "synthesise": m.synth,
        "clean": m.clean - m.synth,
        "register": m.register - m.clean,
        "inspect": m.inspect - m.register,
        "rebuild": end - m.inspect,
        "total": end,
    })
}

/// The one-line account on stderr.
fn one_line(
    points: usize,
    kept: usize,
    r: &Registered,
    insp: &Inspection,
    files: &ReportFiles,
    built: &AsBuilt,
    path: &Path,
) -> String {
    let rb = &built.report;
    format!(
        "asbuilt demo: {} scan points, {} kept after cleaning; registered: {:?} ({:.4} deg, {:.4} mm from the true pose); deviation median {:+.4} mm ({:.1} % within ±0.1 mm), report {}; as-built model {} ({} faces, max gap {:.4} mm) in {}",
        points,
        kept,
        r.reg.alignment.verdict,
        r.rotation_error_deg,
        r.centroid_error_mm,
        insp.stats.overall.p50,
        100.0 * insp.stats.overall.within_share,
        files.html.display(),
        if rb.faithful { "faithful" } else { "NOT faithful" },
        rb.output.faces,
        rb.max_gap,
        path.display()
    )
}
