//! `asbuilt run JOB.toml|JOB.json [--out DIR]`: a whole chain from one job file (the design,
//! the scan, each stage's parameters, the outputs), on one job: the design read and exported
//! once. `asbuilt run --print-defaults` writes a complete file with every default. Prints the
//! run's figures as JSON and writes them as `summary.json` in the output folder. Exit 0 when
//! every stage run succeeded (registration a success, the as-built model faithful), 1 when
//! not, 2 on error.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::register::Verdict;
use asbuilt_core::Progress;
use asbuilt_pipeline::{run_job, JobFile};

/// Arguments of `asbuilt run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The job file: TOML (`.toml`) or JSON (`.json`); relative paths are from its folder.
    #[arg(required_unless_present = "print_defaults")]
    pub job: Option<PathBuf>,
    /// Output folder instead of the file's `out` (relative to the current folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print a job file with every stage and every default (TOML) and exit.
    #[arg(long)]
    pub print_defaults: bool,
}

/// Runs the job file, or prints the defaults.
pub fn run(args: &RunArgs) -> super::CmdResult {
    if args.print_defaults {
        print!("{}", JobFile::with_every_stage().to_toml()?);
        return Ok(ExitCode::SUCCESS);
    }
    let path = args.job.as_ref().ok_or("run: no job file given")?;
    let mut file = JobFile::read(path)?;
    if let Some(out) = &args.out {
        file.out = out.clone();
    }
    std::fs::create_dir_all(&file.out).map_err(|e| format!("{}: {e}", file.out.display()))?;
    let (exports, models) = (asbuilt_occt::design_exports(), asbuilt_core::deviation::models_built());
    let outcome = run_job(&file, &Progress::new())?;
    let mut summary = outcome.summary();
    summary["counts"] = serde_json::json!({
        "design_exports": asbuilt_occt::design_exports() - exports,
        "models_built": asbuilt_core::deviation::models_built() - models,
    });
    let text = serde_json::to_string_pretty(&summary)?;
    asbuilt_core::io::write_bytes(&file.out.join("summary.json"), text.as_bytes(), true)?;
    println!("{text}");
    let registered = outcome.registration.as_ref().is_none_or(|r| r.alignment.verdict == Verdict::Success);
    let faithful = outcome.built.as_ref().is_none_or(|(b, _)| b.report.faithful);
    Ok(if registered && faithful { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
