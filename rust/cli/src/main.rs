//! `asbuilt`: the command line of AsBuilt. Every verb calls the same library code as the
//! Python API and the FreeCAD workbench, so a headless run gives the same numbers.
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

#[derive(Parser)]
#[command(name = "asbuilt", version, about = "Scan-to-CAD inspection and as-built modelling")]
struct Cli {
    /// Let OCCT print its transfer statistics (they go to stdout, mixed with JSON output).
    #[arg(long, global = true)]
    occt_verbose: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the main job on an embedded default (synthetic design + scan): writes the rebuilt
    /// STEP and a summary.
    Demo(cmd::demo::DemoArgs),
    /// Run a whole chain (clean, register, inspect, rebuild) from a job file (TOML or JSON) on
    /// one export of the design; `--print-defaults` writes a file with every default.
    Run(cmd::run::RunArgs),
    /// Rebuild a design from its exact NURBS data and report how faithful the copy is.
    Roundtrip(cmd::roundtrip::RoundtripArgs),
    /// Generate a synthetic design + scan case with its ground truth.
    Synth(cmd::synth::SynthArgs),
    /// What a file holds: sub-shapes and validity of a STEP/IGES/BREP file (JSON), or the
    /// stations, counts, fields, bounds and units of a point cloud.
    Info(cmd::info::InfoArgs),
    /// Deviation of a scan from its design: exact signed distances, statistics, verdict
    /// (exit 0 pass, 1 fail, 2 error, 3 no data: too little measured) and an optional report folder.
    Inspect(cmd::inspect::InspectArgs),
    /// Fine registration of a scan on its design (ICP against the exact faces): prints the
    /// pose and its log, writes it for `inspect --pose` (exit 0 registered, 1 ambiguous: free
    /// motions or other poses fit as well, 3 failed, 2 error).
    Register(cmd::register::RegisterArgs),
    /// Join the scanner stations of a scan into one frame (sphere targets, pairwise ICP,
    /// pose-graph adjustment): writes the joined cloud and prints the per-station poses, target
    /// residuals and verdict as JSON (exit 0 joined, 1 failed, 2 error).
    JoinStations(cmd::join::JoinArgs),
    /// The exact as-built model of a registered scan: one B-spline face per design face,
    /// trimmed and sewn like the design, written as STEP/IGES/BREP, with its fit and modeling
    /// error as JSON (exit 0 faithful, 1 not, 2 error).
    Rebuild(cmd::rebuild::RebuildArgs),
    /// Convert a point cloud (E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ) to PLY, E57 or XYZ/CSV.
    Convert(cmd::convert::ConvertArgs),
    /// Remove outliers from a point cloud (default stack, or the steps given); optionally
    /// normals and mean-shift smoothing. Prints a JSON summary.
    Clean(cmd::clean::CleanArgs),
}

/// Rust ignores SIGPIPE, so `asbuilt info --json X | head` made `println!` panic on the closed
/// pipe; a command-line tool ends quietly there instead, as `cat` does.
fn restore_sigpipe() {
    // SAFETY: called first in main, before any thread exists; SIG_DFL is a valid disposition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

fn main() -> ExitCode {
    restore_sigpipe();
    let cli = Cli::parse();
    if let Err(e) = asbuilt_occt::catch_occt_signals().and_then(|_| asbuilt_occt::set_occt_console(cli.occt_verbose)) {
        eprintln!("asbuilt: warning: {e}");
    }
    let result = match &cli.command {
        Command::Demo(a) => cmd::demo::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Roundtrip(a) => cmd::roundtrip::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Inspect(a) => cmd::inspect::run(a),
        Command::Register(a) => cmd::register::run(a),
        Command::JoinStations(a) => cmd::join::run(a),
        Command::Rebuild(a) => cmd::rebuild::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Clean(a) => cmd::clean::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("asbuilt: error: {e}");
            ExitCode::from(2)
        }
    }
}
