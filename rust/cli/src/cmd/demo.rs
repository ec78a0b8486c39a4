//! `asbuilt demo [--out DIR]`: the main job on an embedded default. It makes its own design and
//! scan (the synthetic machined part, deformed and scanned from four stations), reads both back
//! as a user's files would be read, rebuilds the design from its exact NURBS data, and writes
//! the rebuilt STEP and a summary. It grows with each capability of AsBuilt.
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

    // 3. Round trip: design → exact NURBS data → rebuilt, sewn, checked.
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
        "seconds": { "synthesise": t_synth, "total": t0.elapsed().as_secs_f64() },
    });
    let summary_path = args.out.join("summary.json");
    write_atomic(&summary_path, &serde_json::to_string_pretty(&summary)?)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    eprintln!(
        "asbuilt demo: {} faces rebuilt ({}), {} scan points; outputs in {}",
        report.output.faces,
        if report.faithful { "faithful copy" } else { "NOT faithful" },
        scan.cloud.len(),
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
