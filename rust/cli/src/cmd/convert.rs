//! `asbuilt convert IN OUT`: read any supported point-cloud format, write PLY or XYZ/CSV.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};

/// Arguments of `asbuilt convert`.
#[derive(clap::Args)]
pub struct ConvertArgs {
    /// Input: E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ/ASC/TXT/CSV.
    pub input: PathBuf,
    /// Output: .ply (binary, every field, stations), .e57 (a scan per station) or .xyz/.asc/.txt/.csv.
    pub output: PathBuf,
    /// Unit of the input for formats that state none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Unit of the output coordinates (default: the input's unit, so values keep their meaning).
    #[arg(long)]
    pub out_units: Option<String>,
    /// Replace OUT if it exists (the input file is never replaced).
    #[arg(long)]
    pub overwrite: bool,
}


/// Converts and prints a one-line JSON summary (points, records, per-station counts, warnings).
pub fn run(args: &ConvertArgs) -> super::CmdResult {
    super::refuse_inputs([args.output.as_path()], &[args.input.as_path()])?;
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let loaded = read_cloud(&args.input, &ReadParams { units, ..Default::default() })?;
    for w in &loaded.warnings {
        eprintln!("asbuilt: {}: {w}", args.input.display());
    }
    let cloud = &loaded.cloud;
    let out_units = match args.out_units.as_deref().map(str::parse::<SourceUnits>).transpose()? {
        Some(u) => u,
        // A unit the input does not state is not written as if it were known: the output
        // states none either (its numbers are the input's).
        None => cloud.units,
    };
    write_cloud(&args.output, cloud, &WriteParams { units: out_units, overwrite: args.overwrite, ..Default::default() })?;
    let stations: Vec<_> =
        cloud.stations.iter().map(|s| serde_json::json!({ "name": s.name, "points": s.range.len() })).collect();
    let out = serde_json::json!({
        "input": args.input, "output": args.output, "points": cloud.len(), "records": loaded.records,
        "dropped_invalid": loaded.dropped_invalid, "dropped_non_finite": loaded.dropped_non_finite,
        "units": out_units.name(), "stations": stations,
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}
