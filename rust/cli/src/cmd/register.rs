//! `asbuilt register --design D --scan S [--pose INIT] [--out POSE]`: fine registration of a
//! scan on its design (point-to-plane ICP against the exact faces). Prints a JSON summary with
//! the per-iteration log; writes the pose as `{"matrix": [16 numbers]}`, which
//! `asbuilt inspect --pose` reads. Exit 0 converged, 1 not converged, 2 error.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::register::Dof;
use asbuilt_core::Progress;
use asbuilt_occt::{refine_pose, RegisterParams, Shape};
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
    /// Write the refined pose here (JSON `{"matrix": ...}`).
    #[arg(long)]
    pub out: Option<PathBuf>,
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
    /// Degrees of freedom to lock, comma-separated from rx, ry, rz, tx, ty, tz (design frame).
    #[arg(long, value_delimiter = ',')]
    pub lock: Vec<String>,
    /// Use only points on these faces (datum faces, FreeCAD numbering: Face3 or 3).
    #[arg(long, value_delimiter = ',')]
    pub faces: Vec<String>,
}

fn face_id(s: &str) -> Result<usize, String> {
    super::face_id(s).ok_or_else(|| format!("--faces `{s}`: expected Face3 or 3 (FreeCAD's numbering starts at 1)"))
}

/// Runs the registration and prints its summary.
pub fn run(args: &RegisterArgs) -> super::CmdResult {
    if let Some(out) = &args.out {
        if out.exists() && !args.overwrite {
            return Err(format!("{} exists (pass --overwrite to replace it)", out.display()).into());
        }
    }
    let mut params = RegisterParams::default();
    params.icp.max_distance = args.max_distance;
    params.icp.max_iterations = args.max_iterations;
    let mut dof = Dof::default();
    for l in &args.lock {
        match l.trim() {
            "rx" => dof.rotate[0] = false,
            "ry" => dof.rotate[1] = false,
            "rz" => dof.rotate[2] = false,
            "tx" => dof.translate[0] = false,
            "ty" => dof.translate[1] = false,
            "tz" => dof.translate[2] = false,
            other => return Err(format!("--lock `{other}`: expected rx, ry, rz, tx, ty or tz").into()),
        }
    }
    params.icp.dof = dof;
    params.icp.faces = args.faces.iter().map(|s| face_id(s)).collect::<Result<_, _>>()?;
    if let Some(p) = &args.pose {
        params.pose = Some(super::read_pose_file(p)?);
    }
    let mut pair_residuals = None;
    if let Some(p) = &args.pairs {
        let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        let list = |key: &str| -> Result<Vec<nalgebra::Point3<f64>>, String> {
            let rows = v[key].as_array().ok_or_else(|| format!("{}: no `{key}` list of [x, y, z]", p.display()))?;
            rows.iter()
                .enumerate()
                .map(|(i, r)| {
                    let c: Vec<f64> = r.as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
                    (c.len() == 3)
                        .then(|| nalgebra::Point3::new(c[0], c[1], c[2]))
                        .ok_or_else(|| format!("{}: `{key}`[{i}] is not [x, y, z]", p.display()))
                })
                .collect()
        };
        let (pose, res) = asbuilt_core::register::pose_from_pairs(&list("scan")?, &list("design")?)
            .map_err(|e| format!("{}: {e}", p.display()))?;
        params.pose = Some(asbuilt_core::transform::to_row_major(&pose));
        pair_residuals = Some(res);
    }
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let shape = Shape::read(&args.design)?;
    let loaded = read_cloud(&args.scan, &ReadParams { units, ..Default::default() })?;
    let r = refine_pose(&shape, &loaded.cloud, &params, &Progress::new())?;
    let matrix = asbuilt_core::transform::to_row_major(&r.pose);
    if let Some(out) = &args.out {
        let tmp = out.with_extension("json.partial");
        std::fs::write(&tmp, serde_json::to_string_pretty(&json!({"matrix": matrix}))?)
            .map_err(|e| format!("{}: {e}", tmp.display()))?;
        std::fs::rename(&tmp, out).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    let faces: Vec<_> = r
        .face_residuals
        .iter()
        .map(|f| json!({"face": format!("Face{}", f.face + 1), "count": f.count, "mean": f.mean, "rms": f.rms}))
        .collect();
    let summary = json!({
        "converged": r.converged,
        "pose": matrix,
        "rms": r.rms,
        "overlap": r.overlap,
        "iterations": r.iterations,
        "faces": faces,
        "pair_residuals": pair_residuals,
        "warnings": loaded.warnings,
        "out": args.out,
    });
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(if r.converged { ExitCode::SUCCESS } else { ExitCode::from(1) })
}
