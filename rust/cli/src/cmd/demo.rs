//! `asbuilt demo [--out DIR]`: the main job on an embedded default. It makes its own design and
//! scan (the synthetic machined part, deformed and scanned from four stations), reads both back
//! as a user's files would be read, then runs the whole chain: the scan cleaned (outlier
//! filters), registered to the design with no initial pose, measured against the design
//! (deviation report folder: HTML, JSON, CSV, PLY), and rebuilt as an exact as-built model (one
//! B-spline face per design face, sewn like the design) written as `asbuilt.step`, with a
//! summary that also states how far the registration is from the generator's true pose.
//! The chain is a job file (`job.toml` in the output folder), run as `asbuilt run` runs it.
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::clean::CleanParams;
use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::register::Verdict;
use asbuilt_core::report::ReportParams;
use asbuilt_core::Progress;
use asbuilt_pipeline::{
    run_job, AlignRequest, InspectParams, JobFile, JobOptions, RebuildRequest, RunOutcome, ScanRegistration,
};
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
struct Truth {
    rotation_error_deg: f64,
    centroid_error_mm: f64,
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

/// The demo's chain as a job file: the default filters, registration with no initial pose,
/// deviation within ±0.1 mm with one section across the middle of the scan's height (report
/// folder replaced), the default rebuild; the design exported once, at the rebuild's deflection.
fn demo_job(args: &DemoArgs, case: &SynthCase) -> JobFile {
    let mut ip = InspectParams::default();
    ip.stats.tolerance = asbuilt_core::deviation::Tolerance::symmetric(0.1);
    ip.sections = asbuilt_core::section::planes_along_axis(
        [0.0, 0.0, 0.5 * (case.scan.bbox[0][2] + case.scan.bbox[1][2])],
        [0.0, 0.0, 1.0],
        1.0,
        1,
    );
    JobFile {
        design: PathBuf::from("case/design.step"),
        scan: PathBuf::from("case/scan.ply"),
        units: SourceUnits::Millimetre,
        out: PathBuf::from("."),
        title: format!("demo: {} (seed {})", args.case, args.seed),
        job: JobOptions { mesh_deflection: RebuildRequest::default().mesh_deflection, ..Default::default() },
        clean: Some(CleanParams::default()),
        register: Some(AlignRequest::default()),
        inspect: Some(ip),
        report: ReportParams { overwrite: true, ..Default::default() },
        rebuild: Some(RebuildRequest::default()),
    }
}

/// How far the registration is from the generator's true pose, at the cleaned scan's centroid.
fn truth_errors(reg: &ScanRegistration, case: &SynthCase, cleaned: &asbuilt_core::cloud::PointCloud) -> Truth {
    let a = &reg.alignment;
    let truth = case.scan.scan_pose;
    let rotation_error_deg = (a.pose.rotation * truth.rotation.inverse()).angle().to_degrees();
    let centroid = nalgebra::Point3::from(
        cleaned.points.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / cleaned.len().max(1) as f64,
    );
    Truth { rotation_error_deg, centroid_error_mm: (a.pose * centroid - truth * centroid).norm() }
}

/// Runs the demo; exit code 1 when the registration does not succeed or the as-built model is
/// not faithful to the design's topology.
pub fn run(args: &DemoArgs) -> super::CmdResult {
    let t0 = Instant::now();
    let case = synthesise(args, &args.out.join("case"))?;
    let synth = t0.elapsed().as_secs_f64();
    // Written, then read back and run as `asbuilt run` would.
    let job_path = args.out.join("job.toml");
    asbuilt_core::io::write_bytes(&job_path, demo_job(args, &case).to_toml()?.as_bytes(), true)?;
    let file = JobFile::read(&job_path)?;
    let (exports, models) = (asbuilt_occt::design_exports(), asbuilt_core::deviation::models_built());
    let outcome = run_job(&file, &Progress::new())?;
    let counts = json!({
        "design_exports": asbuilt_occt::design_exports() - exports,
        "models_built": asbuilt_core::deviation::models_built() - models,
    });
    let reg = outcome.registration.as_ref().ok_or("demo: no registration")?;
    let (insp, _, files) = outcome.inspection.as_ref().ok_or("demo: no inspection")?;
    let (built, asbuilt_path) = outcome.built.as_ref().ok_or("demo: no as-built model")?;
    let truth = truth_errors(reg, &case, &outcome.scan);
    let mut summary = summary(args, &case, &file, &outcome, &truth)?;
    summary["as_built"] = asbuilt_pipeline::as_built_summary(built, asbuilt_path);
    summary["counts"] = counts;
    summary["seconds"] = seconds(synth, &outcome, t0);
    asbuilt_core::io::write_bytes(&args.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes(), true)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    let rb = &built.report;
    eprintln!(
        "asbuilt demo: {} scan points, {} kept after cleaning; registered: {:?} ({:.4} deg, {:.4} mm from the true pose); deviation median {:+.4} mm ({:.1} % within ±0.1 mm), report {}; as-built model {} ({} faces, max gap {:.4} mm) in {}",
        outcome.scan_points,
        outcome.scan.len(),
        reg.alignment.verdict,
        truth.rotation_error_deg,
        truth.centroid_error_mm,
        insp.stats.overall.p50,
        100.0 * insp.stats.overall.within_share,
        files.html.display(),
        if rb.faithful { "faithful" } else { "NOT faithful" },
        rb.output.faces,
        rb.max_gap,
        asbuilt_path.display()
    );
    let ok = reg.alignment.verdict == Verdict::Success && rb.faithful;
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// The summary of the inputs, the cleaning, the registration and the deviation.
fn summary(
    args: &DemoArgs,
    case: &SynthCase,
    file: &JobFile,
    o: &RunOutcome,
    truth: &Truth,
) -> Result<Value, Box<dyn std::error::Error>> {
    let (insp, _, files) = o.inspection.as_ref().ok_or("demo: no inspection")?;
    let a = &o.registration.as_ref().ok_or("demo: no registration")?.alignment;
    Ok(json!({
        "case": args.case,
        "seed": args.seed,
        "design": { "file": file.design, "info": o.design },
        "scan": {
            "file": file.scan,
            "points": o.scan_points,
            "stations": case.scan.stations.len(),
            "dropped_non_finite": o.dropped_non_finite,
            "warnings": o.warnings,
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
        "clean": { "kept": o.scan.len(), "removed": o.scan_points - o.scan.len() },
        "registration": {
            "verdict": a.verdict,
            "reason": a.reason,
            "matrix": o.pose,
            "rms_mm": a.icp.rms,
            "rotation_error_deg": truth.rotation_error_deg,
            "centroid_error_mm": truth.centroid_error_mm,
        },
    }))
}

/// Seconds per step: the synthesis, then the job's stages (reading the files and exporting
/// the design counted with the cleaning, as before the job).
fn seconds(synth: f64, o: &RunOutcome, t0: Instant) -> Value {
    let s = asbuilt_pipeline::seconds_map(&o.seconds);
    let at = |k: &str| s.get(k).copied().unwrap_or(0.0);
    json!({
        "synthesise": synth,
        "clean": at("read") + at("clean"),
        "register": at("register"),
        "inspect": at("inspect"),
        "rebuild": at("rebuild"),
        "total": t0.elapsed().as_secs_f64(),
    })
}
