//! `asbuilt join-stations IN... --out JOINED`: joins the scanner stations of a scan into one
//! frame (sphere targets, pairwise ICP, pose-graph adjustment) and writes the joined cloud.
//!
//! Every station of every input is one station of the join (a multi-station E57/PTX gives
//! several), in input order. The start: when all stations come from one file whose stations
//! carry scanner poses (E57/PTX; the reader has already moved the points by them), the stations
//! start where they are; otherwise (separate files) there is no start and the sphere targets
//! (`--target-radius`) or, with `--coarse`, the geometry must give one, or the join fails and
//! says why. The joined cloud keeps
//! every input point, in input order, moved by its station's pose into station 0's frame
//! (station 0 stays where it is); it is written only when the join succeeded. A JSON summary
//! (per-station 4x4 poses, target residuals, per-pair ICP figures, verdict) goes to stdout and,
//! with `--json`, to a file. Exit 0 joined, 1 failed, 2 error.
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use asbuilt_core::cloud::{PointCloud, SourceUnits, Station};
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use asbuilt_core::register::{join_stations, JoinParams, JoinVerdict, SphereParams};
use asbuilt_core::transform::to_row_major;
use asbuilt_core::Progress;
use nalgebra::{Isometry3, Point3, Vector3};

/// Arguments of `asbuilt join-stations`.
#[derive(clap::Args)]
pub struct JoinArgs {
    /// Input clouds (E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ): one station per file, or one file
    /// holding several stations.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Joined cloud to write (.ply, .e57, .xyz/.csv), only when the join succeeds.
    #[arg(long)]
    pub out: PathBuf,
    /// Known radius of the sphere targets (mm); without it no targets are used.
    #[arg(long)]
    pub target_radius: Option<f64>,
    /// Place the stations that neither targets nor poses place from their geometry alone
    /// (multi-start ICP). Only for distinctive shapes; a symmetric one is reported ambiguous.
    #[arg(long)]
    pub coarse: bool,
    /// JoinParams as JSON, inline or a path to a .json file (e.g. '{"min_overlap":0.05}').
    #[arg(long)]
    pub params: Option<String>,
    /// Unit of the inputs for formats that state none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Also write the JSON summary to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace OUT (and the --json file) if they exist (an input file is never replaced).
    #[arg(long)]
    pub overwrite: bool,
}

fn parse_params(arg: &str) -> Result<JoinParams, String> {
    let text = if std::path::Path::new(arg).is_file() {
        std::fs::read_to_string(arg).map_err(|e| format!("--params {arg}: {e}"))?
    } else {
        arg.to_string()
    };
    serde_json::from_str(&text).map_err(|e| format!("--params: not JoinParams JSON: {e}"))
}



/// Joins, prints the summary, writes the joined cloud on success.
pub fn run(args: &JoinArgs) -> super::CmdResult {
    let t_all = Instant::now();
    let mut params = args.params.as_deref().map(parse_params).transpose()?.unwrap_or_default();
    if let Some(r) = args.target_radius {
        let base = params.targets.take().unwrap_or_default();
        params.targets = Some(SphereParams { radius: r, ..base });
    }
    if args.coarse && params.coarse.is_none() {
        params.coarse = Some(Default::default());
    }
    params.validate()?;
    let inputs: Vec<&std::path::Path> = args.inputs.iter().map(PathBuf::as_path).collect();
    super::refuse_inputs(std::iter::once(args.out.as_path()).chain(args.json.as_deref()), &inputs)?;
    if args.out.exists() && !args.overwrite {
        return Err(format!("{}: exists (use --overwrite to replace it)", args.out.display()).into());
    }
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);

    // Every station of every input, in order, in the first input's (shifted) frame.
    let t = Instant::now();
    let mut clouds = Vec::new();
    for input in &args.inputs {
        let loaded = read_cloud(input, &ReadParams { units, ..Default::default() })?;
        for w in &loaded.warnings {
            eprintln!("asbuilt: {}: {w}", input.display());
        }
        clouds.push(loaded.cloud);
    }
    let t_read = t.elapsed().as_secs_f64();
    let shift0 = clouds[0].global_shift;
    let mut joined = PointCloud::new(Vec::new());
    joined.global_shift = shift0;
    joined.units = clouds[0].units;
    joined.stations.clear();
    let all_normals = clouds.iter().all(|c| c.normals.is_some());
    let all_colors = clouds.iter().all(|c| c.colors.is_some());
    let all_intensity = clouds.iter().all(|c| c.intensity.is_some());
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    let mut intensity = Vec::new();
    let mut names = Vec::new();
    for (c, input) in clouds.iter().zip(&args.inputs) {
        let d: Vector3<f64> = c.global_shift - shift0;
        for st in &c.stations {
            let start = joined.points.len();
            joined.points.extend(c.points[st.range.clone()].iter().map(|p| p + d));
            let mut pose = st.pose;
            pose.translation.vector += d;
            let name = if c.stations.len() == 1 {
                input.file_stem().and_then(|s| s.to_str()).unwrap_or(&st.name).to_string()
            } else {
                st.name.clone()
            };
            names.push((name.clone(), input.clone()));
            joined.stations.push(Station { name, pose, range: start..joined.points.len() });
        }
        if all_normals {
            normals.extend_from_slice(c.normals.as_deref().unwrap_or_default());
        }
        if all_colors {
            colors.extend_from_slice(c.colors.as_deref().unwrap_or_default());
        }
        if all_intensity {
            intensity.extend_from_slice(c.intensity.as_deref().unwrap_or_default());
        }
    }
    joined.normals = all_normals.then_some(normals);
    joined.colors = all_colors.then_some(colors);
    joined.intensity = all_intensity.then_some(intensity);
    joined.validate()?;
    // Poses of a single multi-station file are the start; separate files share no frame.
    let posed = clouds.len() == 1 && joined.stations.iter().any(|s| s.pose != Isometry3::identity());
    let start = vec![Isometry3::identity(); joined.stations.len()];

    let t = Instant::now();
    let parts: Vec<&[Point3<f64>]> = joined.stations.iter().map(|s| &joined.points[s.range.clone()]).collect();
    let r = join_stations(&parts, posed.then_some(start.as_slice()), &params, &Progress::new())?;
    let t_join = t.elapsed().as_secs_f64();

    let ok = r.verdict == JoinVerdict::Success;
    let mut t_write = None;
    if ok {
        let t = Instant::now();
        for (st, pose) in joined.stations.iter_mut().zip(&r.poses) {
            for p in &mut joined.points[st.range.clone()] {
                *p = pose * *p;
            }
            if let Some(n) = joined.normals.as_mut() {
                for v in &mut n[st.range.clone()] {
                    *v = pose.rotation * *v;
                }
            }
            st.pose = pose * st.pose;
        }
        let out_units = if joined.units == SourceUnits::Unknown { SourceUnits::Millimetre } else { joined.units };
        write_cloud(&args.out, &joined, &WriteParams { units: out_units, overwrite: args.overwrite, ..Default::default() })?;
        t_write = Some(t.elapsed().as_secs_f64());
    }
    let stations: Vec<serde_json::Value> = names
        .iter()
        .zip(&r.poses)
        .zip(&r.stations)
        .map(|(((name, file), pose), s)| {
            serde_json::json!({
                "name": name, "file": file, "points": s.points, "used_points": s.used_points,
                "start": s.start, "pose": to_row_major(pose), "spheres": s.spheres,
                "rejected_spheres": s.rejected_spheres,
            })
        })
        .collect();
    let summary = serde_json::json!({
        "inputs": args.inputs, "output": if ok { Some(&args.out) } else { None },
        "success": ok, "verdict": r.verdict,
        "started_from": if posed { "station poses" } else { "targets" },
        "stations": stations, "edges": r.edges, "targets": r.targets,
        "graph_iterations": r.graph_iterations, "params": params,
        "seconds": { "read": t_read, "join": t_join, "write": t_write, "total": t_all.elapsed().as_secs_f64() },
    });
    let text = serde_json::to_string_pretty(&summary)?;
    if let Some(j) = &args.json {
        asbuilt_core::io::write_bytes(j, text.as_bytes(), args.overwrite)?;
    }
    println!("{text}");
    if let JoinVerdict::Failed { reason } = &r.verdict {
        eprintln!("asbuilt: join-stations failed: {reason}");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
