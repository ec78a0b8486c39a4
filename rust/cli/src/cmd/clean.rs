//! `asbuilt clean IN OUT`: outlier filters (and on request normals and mean-shift smoothing)
//! on any readable point cloud; the kept points go to OUT, a JSON summary to stdout.
//!
//! With no step option the default stack of [`CleanParams`] runs (floating clusters, small
//! clusters, then the surface residual, at a radius derived from the measured spacing).
//! `--k/--std-ratio`, `--radius` and `--voxel` replace the stack by the steps given, in that
//! order; `--floating MIN` puts the floating-cluster step first (with that many points at
//! least) and `--no-floating` takes it out. Filters keep coordinates unchanged; only
//! `--mean-shift` moves points.
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::clean::{
    CleanParams, Filter, FloatingParams, MeanShiftParams, RadiusParams, StatisticalParams, VoxelMode, VoxelParams,
};
use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::local::{NormalParams, Orientation};
use asbuilt_core::Progress;
use asbuilt_pipeline::{clean_scan, estimate_scan_normals, removed_counts};


/// Arguments of `asbuilt clean`.
#[derive(clap::Args)]
pub struct CleanArgs {
    /// Input: E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ/ASC/TXT/CSV.
    pub input: PathBuf,
    /// Output: .ply (binary, every field) or .xyz/.asc/.txt/.csv.
    pub output: PathBuf,
    /// Filter stack as CleanParams JSON, inline or a path to a .json file
    /// (e.g. '{"steps":[{"filter":"statistical","k":20,"std_ratio":2.0}]}').
    /// Step options below replace its steps.
    #[arg(long)]
    pub params: Option<String>,
    /// Statistical filter: neighbours (default 20 when only --std-ratio is given).
    #[arg(long)]
    pub k: Option<usize>,
    /// Statistical filter: a point goes when its mean neighbour distance exceeds
    /// mean + X·σ (default 2 when only --k is given).
    #[arg(long)]
    pub std_ratio: Option<f64>,
    /// Radius filter: `R` or `R,MIN` (mm; a point needs MIN other points within R, default 4).
    #[arg(long)]
    pub radius: Option<String>,
    /// Voxel downsampling (nearest-to-centroid point kept), voxel edge in mm.
    #[arg(long)]
    pub voxel: Option<f64>,
    /// Floating clusters (volumetric blobs off the surface: birds, cables, people; in the
    /// default stack) with at least MIN enclosed points (default 40), run first. Its other
    /// parameters (k, margin, band, noise_ratio) through --params.
    #[arg(long, value_name = "MIN", conflicts_with = "no_floating")]
    pub floating: Option<usize>,
    /// Without the floating-cluster step (keeps volumetric structure such as vegetation).
    #[arg(long)]
    pub no_floating: bool,
    /// Mean-shift smoothing of the kept points along their normals (moves points; computes normals).
    #[arg(long)]
    pub mean_shift: bool,
    /// With --mean-shift: at a sharp feature (the neighbours' normals disagreeing with the
    /// point's and the neighbours far off its plane) a point moves at most this many noise σ,
    /// so edges are not rounded off. Default 1.
    #[arg(long, value_name = "SIGMAS", conflicts_with = "no_feature_cap")]
    pub feature_cap: Option<f64>,
    /// With --mean-shift: no cap at sharp features (they are smoothed, and rounded, like the
    /// rest).
    #[arg(long)]
    pub no_feature_cap: bool,
    /// Estimate normals (k = 20 PCA) on the kept points and write them.
    #[arg(long)]
    pub normals: bool,
    /// Normal orientation: consistent (default), mean-neighbour, stations (towards each
    /// station's scanner origin; the two sides of a thin wall seen from two stations are then
    /// kept apart, in the normals and in --mean-shift) or none.
    #[arg(long, default_value = "consistent")]
    pub orientation: String,
    /// Unit of the input for formats that state none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Replace OUT if it exists (the input file is never replaced).
    #[arg(long)]
    pub overwrite: bool,
}


fn parse_params(arg: &str) -> Result<CleanParams, String> {
    let text = if Path::new(arg).is_file() {
        std::fs::read_to_string(arg).map_err(|e| format!("--params {arg}: {e}"))?
    } else {
        arg.to_string()
    };
    serde_json::from_str(&text).map_err(|e| format!("--params: not CleanParams JSON: {e}"))
}

fn parse_radius(s: &str) -> Result<(f64, usize), String> {
    let bad = || format!("--radius {s}: expected R or R,MIN (R in mm > 0, MIN an integer)");
    let mut it = s.split(',');
    let r: f64 = it.next().and_then(|t| t.trim().parse().ok()).ok_or_else(bad)?;
    let min = match it.next() {
        None => RadiusParams::default().min_neighbours,
        Some(t) => t.trim().parse().map_err(|_| bad())?,
    };
    if it.next().is_some() || !(r.is_finite() && r > 0.0) {
        return Err(bad());
    }
    Ok((r, min))
}

/// The filter stack the options ask for: `--params` (or the default), with its steps replaced
/// when any step option is given.
pub fn stack_from_args(args: &CleanArgs) -> Result<CleanParams, String> {
    let mut params = args.params.as_deref().map(parse_params).transpose()?.unwrap_or_default();
    let mut steps = Vec::new();
    if args.k.is_some() || args.std_ratio.is_some() {
        let d = StatisticalParams::default();
        steps.push(Filter::Statistical(StatisticalParams {
            k: args.k.unwrap_or(d.k),
            std_ratio: args.std_ratio.unwrap_or(d.std_ratio),
        }));
    }
    if let Some(s) = &args.radius {
        let (r, min_neighbours) = parse_radius(s)?;
        params.radius = Some(r);
        steps.push(Filter::Radius(RadiusParams { min_neighbours }));
    }
    if let Some(size) = args.voxel {
        steps.push(Filter::Voxel(VoxelParams { size, mode: VoxelMode::NearestToCentroid }));
    }
    if !steps.is_empty() {
        params.steps = steps;
    }
    if args.no_floating {
        params.steps.retain(|s| !matches!(s, Filter::Floating(_)));
    }
    if let Some(min_points) = args.floating {
        match params.steps.iter_mut().find_map(|s| if let Filter::Floating(f) = s { Some(f) } else { None }) {
            Some(f) => f.min_points = min_points,
            None => params.steps.insert(0, Filter::Floating(FloatingParams { min_points, ..Default::default() })),
        }
    }
    Ok(params)
}



/// Runs the stack and prints the summary: input/kept counts, `removed` per reason, measured
/// `spacing_mm` (90th percentile of the nearest-neighbour distances of the input), the `radius_mm` the
/// radius-based steps used (null without one), the stack run, and `seconds` per phase.
/// OUT is written in the input's unit (mm when the input states none).
pub fn run(args: &CleanArgs) -> super::CmdResult {
    let t_all = Instant::now();
    super::refuse_inputs([args.output.as_path()], &[args.input.as_path()])?;
    let params = stack_from_args(args)?;
    params.validate()?;
    let orientation_name = args.orientation.to_ascii_lowercase().replace('_', "-");
    if !matches!(orientation_name.as_str(), "consistent" | "mean-neighbour" | "stations" | "none") {
        return Err(format!(
            "--orientation {}: expected consistent, mean-neighbour, stations or none",
            args.orientation
        )
        .into());
    }
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let progress = Progress::new();

    let t = Instant::now();
    let loaded = read_cloud(&args.input, &ReadParams { units, ..Default::default() })?;
    for w in &loaded.warnings {
        eprintln!("asbuilt: {}: {w}", args.input.display());
    }
    let cloud = loaded.cloud;
    let t_read = t.elapsed().as_secs_f64();

    let run = clean_scan(&cloud.points, &params, &progress)?;
    let sel = &run.selection;
    let mut kept = sel.apply(&cloud);
    let smoothing = normals_and_shift(args, &orientation_name, &mut kept, &progress)?;

    let t = Instant::now();
    let out_units = if cloud.units == SourceUnits::Unknown { SourceUnits::Millimetre } else { cloud.units };
    write_cloud(&args.output, &kept, &WriteParams { units: out_units, overwrite: args.overwrite, ..Default::default() })?;
    let t_write = t.elapsed().as_secs_f64();

    let out = serde_json::json!({
        "input": args.input, "output": args.output,
        "points": cloud.len(), "kept": kept.len(), "removed_total": cloud.len() - kept.len(),
        "removed": removed_counts(sel),
        "spacing_mm": run.spacing, "radius_mm": run.radius,
        "params": params,
        "normals": kept.normals.is_some(), "mean_shift": smoothing.summary,
        "units": out_units.name(),
        "seconds": {
            "read": t_read, "spacing": run.seconds_spacing, "clean": run.seconds_clean, "normals": smoothing.seconds_normals,
            "mean_shift": smoothing.seconds_shift, "write": t_write, "total": t_all.elapsed().as_secs_f64(),
        },
    });
    println!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// What the normals and the mean shift did, for the summary.
struct Smoothing {
    summary: serde_json::Value,
    seconds_normals: Option<f64>,
    seconds_shift: Option<f64>,
}

/// With `--normals` or `--mean-shift`: the kept points' normals (and the smoothing along
/// them) put on `kept`.
fn normals_and_shift(args: &CleanArgs, orientation: &str, kept: &mut PointCloud, progress: &Progress) -> Result<Smoothing, Box<dyn std::error::Error>> {
    if !(args.normals || args.mean_shift) {
        return Ok(Smoothing { summary: serde_json::Value::Null, seconds_normals: None, seconds_shift: None });
    }
    let np = NormalParams {
        orientation: match orientation {
            "none" => Orientation::None,
            "mean-neighbour" => Orientation::MeanNeighbour,
            "stations" => Orientation::from_stations(kept),
            _ => NormalParams::default().orientation,
        },
        ..Default::default()
    };
    let default = MeanShiftParams::default();
    let msp = MeanShiftParams {
        oriented: orientation == "stations",
        feature_shift_factor: if args.no_feature_cap { None } else { args.feature_cap.or(default.feature_shift_factor) },
        ..default
    };
    msp.validate().map_err(|e| format!("--feature-cap: {e}"))?;
    let out = estimate_scan_normals(&kept.points, &np, args.mean_shift.then_some(&msp), progress)?;
    let summary = out.mean_shift.as_ref().map_or(serde_json::Value::Null, |ms| {
        serde_json::json!({
            "iterations": ms.iterations, "unconverged": ms.unconverged, "max_shift_mm": ms.max_shift,
            "capped": ms.capped, "shift_cap_mm": if ms.shift_cap.is_finite() { Some(ms.shift_cap) } else { None },
            "feature_points": ms.feature_points,
            "feature_cap_mm": if ms.feature_cap.is_finite() { Some(ms.feature_cap) } else { None },
        })
    });
    if let Some(ms) = out.mean_shift {
        kept.points = ms.points;
    }
    kept.normals = Some(out.normals.normals);
    Ok(Smoothing { summary, seconds_normals: Some(out.seconds_normals), seconds_shift: out.seconds_shift })
}
