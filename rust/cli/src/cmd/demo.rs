//! `asbuilt demo [--out DIR]`: the main job on an embedded default. It makes its own design and
//! scan (the synthetic machined part, deformed and scanned from four stations), reads both back
//! as a user's files would be read, then runs the whole chain: the scan cleaned (outlier
//! filters), registered to the design with no initial pose, measured against the design
//! (deviation report folder: HTML, JSON, CSV, PLY), and rebuilt as an exact as-built model (one
//! B-spline face per design face, sewn like the design) written as `asbuilt.step`, with a
//! summary that also states how far the registration is from the generator's true pose.
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::clean::{clean, CleanParams};
use asbuilt_core::register::Verdict;
use asbuilt_occt::{rebuild_scan, register_scan, AlignRequest, RebuildRequest, Shape};
use asbuilt_synth::{generate, CaseParams};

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

/// Runs the demo; exit code 1 when the registration does not succeed or the as-built model is
/// not faithful to the design's topology.
pub fn run(args: &DemoArgs) -> super::CmdResult {
    let t0 = Instant::now();
    let case_dir = args.out.join("case");
    std::fs::create_dir_all(&case_dir).map_err(|e| format!("{}: {e}", case_dir.display()))?;

    // 1. Design + scan with known truth.
    // 1 mm spacing: dense enough for the descriptors of the registration's coarse stage.
    let mut params = CaseParams::preset(&args.case)?;
    params.scan.spacing = 1.0;
    let case = generate(&params, args.seed)?;
    case.write(&case_dir)?;
    let t_synth = t0.elapsed().as_secs_f64();

    // 2. Import both from the files, as a user's would be.
    let design_path = case_dir.join("design.step");
    let scan_path = case_dir.join("scan.ply");
    let design = Shape::read(&design_path)?;
    let scan = read_cloud(&scan_path, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() })?;

    // 3. Cleaning: the default filter stack.
    let progress = asbuilt_core::Progress::new();
    let kept = clean(&scan.cloud.points, &CleanParams::default(), &progress)?;
    let cleaned = kept.apply(&scan.cloud);
    let t_clean = t0.elapsed().as_secs_f64();

    // 4. Registration with no initial pose, judged against the generator's truth.
    let reg = register_scan(&design, &cleaned, &AlignRequest::default(), &progress)?;
    let a = &reg.alignment;
    let truth = case.scan.scan_pose;
    let rotation_error_deg = (a.pose.rotation * truth.rotation.inverse()).angle().to_degrees();
    let centroid = nalgebra::Point3::from(
        cleaned.points.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / cleaned.len().max(1) as f64,
    );
    let centroid_error_mm = (a.pose * centroid - truth * centroid).norm();
    let pose = asbuilt_core::transform::to_row_major(&a.pose);
    let t_register = t0.elapsed().as_secs_f64();

    // 5. Deviation of the scan from the design, with a report folder.
    let mut ip = asbuilt_occt::InspectParams::default();
    ip.stats.tolerance = asbuilt_core::deviation::Tolerance::symmetric(0.1);
    ip.pose = Some(pose);
    ip.sections = asbuilt_core::section::planes_along_axis(
        [0.0, 0.0, 0.5 * (case.scan.bbox[0][2] + case.scan.bbox[1][2])],
        [0.0, 0.0, 1.0],
        1.0,
        1,
    );
    let insp = asbuilt_occt::inspect(&design, &cleaned, &ip, &progress)?;
    let report_dir = args.out.join("report");
    let inputs = vec![
        asbuilt_core::report::InputFile::hash("design", &design_path)?,
        asbuilt_core::report::InputFile::hash("scan", &scan_path)?,
    ];
    let files = asbuilt_core::report::write_report(
        &report_dir,
        &asbuilt_core::report::ReportInput {
            title: format!("demo: {} (seed {})", args.case, args.seed),
            design: &insp.design,
            points: &insp.points,
            deviations: &insp.deviations,
            stats: &insp.stats,
            scale: insp.scale,
            sections: &insp.sections,
            provenance: asbuilt_core::report::Provenance::now(inputs, serde_json::to_value(&ip)?),
        },
        &asbuilt_core::report::ReportParams { overwrite: true, ..Default::default() },
    )?;
    let t_inspect = t0.elapsed().as_secs_f64();

    // 6. The as-built model: segmented by the design's faces, fitted, sewn, checked.
    let request = RebuildRequest { pose: Some(pose), ..Default::default() };
    let built = rebuild_scan(&design, &cleaned, &request, &progress)?;
    let asbuilt_path = args.out.join("asbuilt.step");
    built.shape.write(&asbuilt_path)?;
    let rb = &built.report;
    let ok = a.verdict == Verdict::Success && rb.faithful;

    let summary = serde_json::json!({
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
        "clean": { "kept": cleaned.len(), "removed": scan.cloud.len() - cleaned.len() },
        "registration": {
            "verdict": a.verdict,
            "reason": a.reason,
            "matrix": pose,
            "rms_mm": a.icp.rms,
            "rotation_error_deg": rotation_error_deg,
            "centroid_error_mm": centroid_error_mm,
        },
        "as_built": {
            "file": asbuilt_path,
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
        },
        "seconds": {
            "synthesise": t_synth,
            "clean": t_clean - t_synth,
            "register": t_register - t_clean,
            "inspect": t_inspect - t_register,
            "rebuild": t0.elapsed().as_secs_f64() - t_inspect,
            "total": t0.elapsed().as_secs_f64(),
        },
    });
    let summary_path = args.out.join("summary.json");
    asbuilt_core::io::write_bytes(&summary_path, serde_json::to_string_pretty(&summary)?.as_bytes(), true)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    eprintln!(
        "asbuilt demo: {} scan points, {} kept after cleaning; registered: {:?} ({:.4} deg, {:.4} mm from the true pose); deviation median {:+.4} mm ({:.1} % within ±0.1 mm), report {}; as-built model {} ({} faces, max gap {:.4} mm) in {}",
        scan.cloud.len(),
        cleaned.len(),
        a.verdict,
        rotation_error_deg,
        centroid_error_mm,
        insp.stats.overall.p50,
        100.0 * insp.stats.overall.within_share,
        files.html.display(),
        if rb.faithful { "faithful" } else { "NOT faithful" },
        rb.output.faces,
        rb.max_gap,
        asbuilt_path.display()
    );
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

