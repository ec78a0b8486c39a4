//! `asbuilt roundtrip IN OUT`
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_occt::{roundtrip, RoundtripParams, Shape};

/// Arguments of `asbuilt roundtrip`.
#[derive(clap::Args)]
pub struct RoundtripArgs {
    /// Design to rebuild: STEP, IGES or BREP.
    pub input: PathBuf,
    /// Where to write the rebuilt shape (.step, .iges or .brep).
    pub output: PathBuf,
    /// Sewing tolerance (mm).
    #[arg(long, default_value_t = RoundtripParams::default().build.sew_tolerance)]
    pub sew_tolerance: f64,
    /// Give every face its own edges and join them by sewing alone, as for independently
    /// fitted faces (default: one edge per design edge, shared by its faces).
    #[arg(long)]
    pub sew_only: bool,
    /// Also run OCCT's own BRepBuilderAPI_NurbsConvert on the input and report its BRepCheck.
    #[arg(long)]
    pub baseline: bool,
    /// Largest interior deviation still called faithful (mm).
    #[arg(long, default_value_t = RoundtripParams::default().interior_tolerance)]
    pub interior_tolerance: f64,
    /// Replace OUT if it exists (never the input).
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs the round trip, writes the result, prints the JSON report; exit code 1 when the
/// copy is not faithful or not valid.
pub fn run(args: &RoundtripArgs) -> super::CmdResult {
    super::refuse_inputs([args.output.as_path()], &[args.input.as_path()])?;
    if args.output.exists() && !args.overwrite {
        return Err(format!("{} exists (pass --overwrite to replace it)", args.output.display()).into());
    }
    let input = Shape::read(&args.input)?;
    let mut params = RoundtripParams::default();
    params.build.sew_tolerance = args.sew_tolerance;
    params.build.share_edges = !args.sew_only;
    params.baseline = args.baseline;
    params.interior_tolerance = args.interior_tolerance;
    let (output, report) = roundtrip(&input, &params, &asbuilt_core::Progress::new())?;
    output.write(&args.output)?;
    let out = serde_json::json!({ "input": args.input, "output": args.output, "report": report });
    println!("{}", serde_json::to_string_pretty(&out)?);
    // A faithful copy of an invalid shape is still an invalid shape: not a success.
    if report.faithful && !report.output_check.valid {
        eprintln!("asbuilt: {}: the input is not a valid shape (BRepCheck), nor is its faithful copy", args.input.display());
    }
    Ok(if report.faithful && report.output_check.valid { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

