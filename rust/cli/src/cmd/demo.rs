//! `asbuilt demo [--out DIR]`: the main job on an embedded default. It makes its own design and
//! scan (the synthetic machined part, deformed and scanned from four stations), reads both back
//! as a user's files would be read, measures the scan against the design (deviation report
//! folder: HTML, JSON, CSV, PLY), rebuilds the design from its exact NURBS data, and writes the
//! rebuilt STEP and a summary. It grows with each capability of AsBuilt; until registration
//! lands, the scan is placed with the generator's true pose.
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::cloud::SourceUnits;
use asbuilt_occt::{roundtrip, RoundtripParams, Shape};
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

/// Runs the demo; exit code 1 when the rebuilt design is not a faithful copy.
pub fn run(args: &DemoArgs) -> super::CmdResult {
    let t0 = Instant::now();
    let case_dir = args.out.join("case");
    std::fs::create_dir_all(&case_dir).map_err(|e| format!("{}: {e}", case_dir.display()))?;

    // 1. Design + scan with known truth.
    let case = generate(&CaseParams::preset(&args.case)?, args.seed)?;
    case.write(&case_dir)?;
    let t_synth = t0.elapsed().as_secs_f64();

    // 2. Import both from the files, as a user's would be.
    let design_path = case_dir.join("design.step");
    let scan_path = case_dir.join("scan.ply");
    let design = Shape::read(&design_path)?;
    let scan = read_cloud(&scan_path, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() })?;

    // 3. Deviation of the scan from the design, with a report folder.
    let mut ip = asbuilt_occt::InspectParams::default();
    ip.stats.tolerance = asbuilt_core::deviation::Tolerance::symmetric(0.1);
    ip.pose = Some(asbuilt_core::transform::to_row_major(&case.scan.scan_pose));
    ip.sections = asbuilt_core::section::planes_along_axis(
        [0.0, 0.0, 0.5 * (case.scan.bbox[0][2] + case.scan.bbox[1][2])],
        [0.0, 0.0, 1.0],
        1.0,
        1,
    );
    let insp = asbuilt_occt::inspect(&design, &scan.cloud, &ip, &asbuilt_core::Progress::new())?;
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

    // 4. Round trip: design → exact NURBS data → rebuilt, sewn, checked.
    let (rebuilt, report) = roundtrip(&design, &RoundtripParams::default(), &asbuilt_core::Progress::new())?;
    let rebuilt_path = args.out.join("design_rebuilt.step");
    rebuilt.write(&rebuilt_path)?;

    let summary = serde_json::json!({
        "case": args.case,
        "seed": args.seed,
        "design": { "file": design_path, "info": design.info()?, "kinds": report.kinds },
        "scan": {
            "file": scan_path,
            "points": scan.cloud.len(),
            "stations": case.scan.stations.len(),
            "dropped_non_finite": scan.dropped_non_finite,
            "warnings": scan.warnings,
        },
        "deviation": {
            "report": files,
            "verdict": if insp.stats.pass { "pass" } else { "fail" },
            "tolerance_mm": 0.1,
            "measured": insp.stats.overall.count,
            "no_data": insp.stats.no_data,
            "median_mm": insp.stats.overall.p50,
            "rms_mm": insp.stats.overall.rms,
            "within_share": insp.stats.overall.within_share,
        },
        "rebuilt": {
            "file": rebuilt_path,
            "faithful": report.faithful,
            "faces": report.output.faces,
            "valid": report.output_check.valid,
            "closed_solids": report.output_check.closed_solids,
            "max_interior_deviation_mm": report.max_interior_deviation,
            "max_boundary_deviation_mm": report.max_boundary_deviation,
            "failures": report.failures,
        },
        "seconds": { "synthesise": t_synth, "inspect": t_inspect - t_synth, "total": t0.elapsed().as_secs_f64() },
    });
    let summary_path = args.out.join("summary.json");
    write_atomic(&summary_path, &serde_json::to_string_pretty(&summary)?)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    eprintln!(
        "asbuilt demo: {} scan points, deviation median {:+.4} mm ({:.1} % within ±0.1 mm), report {}; {} faces rebuilt ({}); outputs in {}",
        scan.cloud.len(),
        insp.stats.overall.p50,
        100.0 * insp.stats.overall.within_share,
        files.html.display(),
        report.output.faces,
        if report.faithful { "faithful copy" } else { "NOT faithful" },
        args.out.display()
    );
    Ok(if report.faithful { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

fn write_atomic(path: &std::path::Path, text: &str) -> Result<(), Box<dyn std::error::Error>> {
    let tmp = path.with_extension("json.partial");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(())
}
