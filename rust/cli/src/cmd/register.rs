//! `asbuilt register --design D --scan S [--out aligned.ply | --out result.json]`: registration
//! of a scan on its design with no initial pose (coarse FPFH + RANSAC, then point-to-plane ICP
//! against the exact faces), or ICP from `--pose` / `--pairs`. Prints a JSON summary: verdict
//! and its reason, the 4x4 `matrix` (which `asbuilt inspect --pose` reads), RMS, overlap,
//! per-face residuals, alternatives of an ambiguous result, unobserved motions, the ICP log.
//! `--out` a `.json` path writes that summary; any other path writes the aligned cloud (every
//! input point, in input order, with its attributes; normals turned and oriented by the
//! design's faces) and the summary beside it (or at `--report`). Exit 0 success, 1 ambiguous, 3 failed, 2 error.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use asbuilt_core::register::{Dof, Verdict};
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use asbuilt_pipeline::{AlignRequest, Job};
use serde_json::json;

/// Arguments of `asbuilt register`.
#[derive(clap::Args)]
pub struct RegisterArgs {
    /// Design: STEP, IGES or BREP.
    #[arg(long)]
    pub design: PathBuf,
    /// Scan: any point-cloud format.
    #[arg(long)]
    pub scan: PathBuf,
    /// Initial scan → design transform: JSON 4x4 row-major (as `inspect --pose`); default identity.
    #[arg(long)]
    pub pose: Option<PathBuf>,
    /// Initial pose from three or more picked point pairs instead of --pose: JSON
    /// `{"scan": [[x, y, z], ...], "design": [[x, y, z], ...]}` (mm, scan source frame and
    /// design frame); the pair residuals are printed.
    #[arg(long, conflicts_with = "pose")]
    pub pairs: Option<PathBuf>,
    /// `result.json`: write the summary (with its `matrix`); any cloud path (.ply, .e57,
    /// .xyz, ...): write the aligned cloud there and the summary at --report or beside it
    /// (`aligned.register.json`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the summary JSON goes when --out is a cloud.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace an existing `--out` file.
    #[arg(long)]
    pub overwrite: bool,
    /// Unit of a scan file that states none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Points farther than this from the design get no correspondence (mm).
    #[arg(long, default_value_t = 5.0)]
    pub max_distance: f64,
    /// Iterations at most.
    #[arg(long, default_value_t = 60)]
    pub max_iterations: usize,
    /// Voxel of the coarse stage (mm); default: the design's bounding-box diagonal / 50.
    #[arg(long)]
    pub voxel: Option<f64>,
    /// Degrees of freedom to lock, comma-separated from rx, ry, rz, tx, ty, tz (design frame).
    #[arg(long, value_delimiter = ',')]
    pub lock: Vec<String>,
    /// Use only points on these faces (datum faces, FreeCAD numbering: Face3 or 3).
    #[arg(long, value_delimiter = ',')]
    pub faces: Vec<String>,
}

/// Where the aligned cloud and the summary go.
struct Outputs {
    cloud: Option<PathBuf>,
    summary: Option<PathBuf>,
}

fn outputs(args: &RegisterArgs) -> Result<Outputs, String> {
    let is_json = |p: &PathBuf| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let o = match &args.out {
        None => Outputs { cloud: None, summary: args.report.clone() },
        Some(p) if is_json(p) => {
            if args.report.is_some() {
                return Err("--report is for a cloud --out; a .json --out is the report itself".into());
            }
            Outputs { cloud: None, summary: Some(p.clone()) }
        }
        Some(p) => Outputs {
            cloud: Some(p.clone()),
            summary: Some(args.report.clone().unwrap_or_else(|| p.with_extension("register.json"))),
        },
    };
    for p in o.cloud.iter().chain(&o.summary) {
        if p.exists() && !args.overwrite {
            return Err(format!("{} exists (pass --overwrite to replace it)", p.display()));
        }
    }
    if o.cloud.is_some() && o.cloud == o.summary {
        return Err("--report and --out name the same file".into());
    }
    let inputs: Vec<&std::path::Path> =
        [Some(&args.design), Some(&args.scan), args.pose.as_ref(), args.pairs.as_ref()].into_iter().flatten().map(PathBuf::as_path).collect();
    super::refuse_inputs(o.cloud.iter().chain(&o.summary).map(PathBuf::as_path), &inputs)?;
    Ok(o)
}

/// The ICP's degrees of freedom with the `--lock`ed ones taken out.
fn dof_from_locks(locks: &[String]) -> Result<Dof, String> {
    let mut dof = Dof::default();
    for l in locks {
        match l.trim() {
            "rx" => dof.rotate[0] = false,
            "ry" => dof.rotate[1] = false,
            "rz" => dof.rotate[2] = false,
            "tx" => dof.translate[0] = false,
            "ty" => dof.translate[1] = false,
            "tz" => dof.translate[2] = false,
            other => return Err(format!("--lock `{other}`: expected rx, ry, rz, tx, ty or tz")),
        }
    }
    Ok(dof)
}

/// The initial pose of `--pairs` (picked point pairs) and the residual of each pair (mm).
fn pose_from_pairs_file(p: &std::path::Path) -> Result<([f64; 16], Vec<f64>), String> {
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    let list = |key: &str| -> Result<Vec<nalgebra::Point3<f64>>, String> {
        let rows = v[key].as_array().ok_or_else(|| format!("{}: no `{key}` list of [x, y, z]", p.display()))?;
        rows.iter()
            .enumerate()
            .map(|(i, r)| {
                let c: Vec<f64> =
                    r.as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
                (c.len() == 3)
                    .then(|| nalgebra::Point3::new(c[0], c[1], c[2]))
                    .ok_or_else(|| format!("{}: `{key}`[{i}] is not [x, y, z]", p.display()))
            })
            .collect()
    };
    let (pose, res) = asbuilt_core::register::pose_from_pairs(&list("scan")?, &list("design")?)
        .map_err(|e| format!("{}: {e}", p.display()))?;
    Ok((asbuilt_core::transform::to_row_major(&pose), res))
}

/// The registration's request from the options, with the pair residuals of `--pairs`.
fn request_from_args(args: &RegisterArgs) -> Result<(AlignRequest, Option<Vec<f64>>), Box<dyn std::error::Error>> {
    let mut params = AlignRequest::default();
    let icp = &mut params.align.icp;
    icp.max_distance = args.max_distance;
    icp.max_iterations = args.max_iterations;
    if let Some(v) = args.voxel {
        params.align.coarse.voxel = v;
    }
    params.align.icp.dof = dof_from_locks(&args.lock)?;
    params.align.icp.faces = args.faces.iter().map(|s| super::face_id(s).map_err(|e| format!("--faces {e}"))).collect::<Result<_, _>>()?;
    if let Some(p) = &args.pose {
        params.pose = Some(super::read_pose_file(p)?);
    }
    let mut pair_residuals = None;
    if let Some(p) = &args.pairs {
        let (pose, res) = pose_from_pairs_file(p)?;
        params.pose = Some(pose);
        pair_residuals = Some(res);
    }
    Ok((params, pair_residuals))
}

/// Runs the registration and prints its summary.
pub fn run(args: &RegisterArgs) -> super::CmdResult {
    let outs = outputs(args)?;
    let (params, pair_residuals) = request_from_args(args)?;
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let shape = Shape::read(&args.design)?;
    let loaded = read_cloud(&args.scan, &ReadParams { units, ..Default::default() })?;
    let mut job = Job::new(&shape, &params.job_options())?;
    job.set_scan(loaded.cloud, loaded.warnings);
    let registered = job.register(&params, &Progress::new())?;
    let loaded = job.take_scan().ok_or("register: the job lost its scan")?;
    let r = &registered.alignment;
    let matrix = asbuilt_core::transform::to_row_major(&r.pose);
    let faces: Vec<_> = r
        .icp
        .face_residuals
        .iter()
        .map(|f| json!({"face": format!("Face{}", f.face + 1), "count": f.count, "mean": f.mean, "rms": f.rms}))
        .collect();
    let summary = json!({
        "verdict": r.verdict,
        "reason": r.reason,
        "matrix": matrix,
        "pose": matrix,
        "score": r.score,
        "score_distance": r.score_distance,
        "converged": r.icp.converged,
        "rms": r.icp.rms,
        "overlap": r.icp.overlap,
        "faces": faces,
        "weak": r.icp.weak,
        "alternatives": r.alternatives,
        "hypotheses": r.hypotheses,
        "iterations": r.icp.iterations,
        "pair_residuals": pair_residuals,
        "warnings": loaded.warnings,
        "out": outs.cloud.as_ref().filter(|_| r.verdict != Verdict::Failed).or(outs.summary.as_ref()),
    });
    let text = serde_json::to_string_pretty(&summary)?;
    // A failed registration's pose is no pose: its cloud would be misplaced data.
    if let Some(path) = outs.cloud.as_ref().filter(|_| r.verdict != Verdict::Failed) {
        let mut aligned = loaded.cloud.transformed(&r.pose);
        if registered.normals.is_some() {
            aligned.normals = registered.normals.clone();
        }
        let units = if aligned.units == SourceUnits::Unknown { SourceUnits::Millimetre } else { aligned.units };
        write_cloud(path, &aligned, &WriteParams { units, overwrite: args.overwrite, ..Default::default() })?;
    }
    if let Some(path) = &outs.summary {
        asbuilt_core::io::write_bytes(path, text.as_bytes(), args.overwrite)?;
    }
    println!("{text}");
    Ok(ExitCode::from(match r.verdict {
        Verdict::Success => 0,
        Verdict::Ambiguous => 1,
        Verdict::Failed => 3,
    }))
}

