//! `asbuilt rebuild --design D --scan S --mesh 2x --out asbuilt.step [--faces F,..] [--override "F mesh=M degree=D"] [--report DIR]`: the exact
//! as-built model of a registered scan (seed 001): the scan segmented by the design's faces, one
//! B-spline surface per face fitted on the design's parameters, joined on the design's edges and
//! sewn into a shell or solid, written as STEP, IGES or BREP (by `--out`'s extension). Prints a
//! JSON summary: validity, face and edge counts against the design, per-face fit, edge gaps,
//! tangent-edge normal jumps, the modeling error both ways. `--report DIR` writes that summary
//! (`rebuild.json`) and the deviation report of the scan against the as-built model. Exit 0
//! when the model is faithful (valid, the design's topology), 1 when not, 2 on error.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::rebuild::FaceOverride;
use asbuilt_core::report::{InputFile, Provenance, ReportParams};
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use asbuilt_pipeline::{AsBuilt, InspectParams, Job, RebuildReport, RebuildRequest, Scan};
use serde_json::json;

/// Arguments of `asbuilt rebuild`.
#[derive(clap::Args)]
pub struct RebuildArgs {
    /// Design: STEP, IGES or BREP.
    #[arg(long)]
    pub design: PathBuf,
    /// Registered scan (any point-cloud format), in the design frame unless --pose is given.
    #[arg(long)]
    pub scan: PathBuf,
    /// Scan → design transform: JSON 4x4 row-major (as `register` writes it).
    #[arg(long)]
    pub pose: Option<PathBuf>,
    /// Grid mesh size: `2x` = 2 point spacings, or a size in mm (`0.8`).
    #[arg(long, default_value = "2x")]
    pub mesh: String,
    /// The as-built model: .step/.stp, .iges/.igs or .brep.
    #[arg(long)]
    pub out: PathBuf,
    /// Folder for `rebuild.json` and the deviation report of the scan against the model.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace existing outputs.
    #[arg(long)]
    pub overwrite: bool,
    /// Unit of a scan file that states none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Points farther than this from the design are left out (mm); `auto`: the band of
    /// distances the scan's surface spans, measured from the data and reported.
    #[arg(long, default_value = "auto", value_parser = super::parse_max_distance)]
    pub max_distance: super::MaxDistance,
    /// Fewest scan points per control value of a face's offset field.
    #[arg(long, default_value_t = 25.0)]
    pub points_per_control: f64,
    /// Largest distance between a face's B-spline and its offset surface (mm).
    #[arg(long, default_value_t = 1e-4)]
    pub surface_tolerance: f64,
    /// Degrees of the faces' B-spline surfaces, 2 to 9: `3` for both directions or `3,5` (u, v).
    #[arg(long, value_delimiter = ',', num_args = 1..=2, default_value = "3")]
    pub degree: Vec<usize>,
    /// Rebuild only these design faces, as FreeCAD names them (`Face1,Face7` or `1,7`); the
    /// model is then those faces on the edges they use. Default: every face.
    #[arg(long, value_delimiter = ',')]
    pub faces: Vec<String>,
    /// One face's own settings, `FACE mesh=M degree=D` (either or both; M as --mesh, D as
    /// --degree), e.g. `--override "Face3 mesh=1x degree=5"`; repeat for more faces.
    #[arg(long = "override", value_name = "FACE SETTINGS")]
    pub overrides: Vec<String>,
}

/// `Face3 mesh=1x degree=5,5` → the face's override.
fn parse_override(s: &str) -> Result<FaceOverride, String> {
    let mut words = s.split_whitespace();
    let face = super::face_id(words.next().unwrap_or("")).map_err(|e| format!("--override `{s}`: {e}"))?;
    let mut o = FaceOverride { face, mesh: None, mesh_spacings: None, degree: None };
    for w in words {
        match w.split_once('=') {
            Some(("mesh", m)) => match parse_mesh(m).map_err(|e| format!("--override `{s}`: {e}"))? {
                (_, Some(k)) => o.mesh_spacings = Some(k),
                (mm, None) => o.mesh = Some(mm),
            },
            Some(("degree", d)) => o.degree = Some(parse_degree(d).map_err(|e| format!("--override `{s}`: {e}"))?),
            _ => return Err(format!("--override `{s}`: `{w}`: expected mesh=M or degree=D")),
        }
    }
    if o.mesh.is_none() && o.mesh_spacings.is_none() && o.degree.is_none() {
        return Err(format!("--override `{s}`: expected a face and mesh=M and/or degree=D (`Face3 mesh=1x degree=5`)"));
    }
    Ok(o)
}

/// `5` → (5, 5); `3,5` → (3, 5).
fn parse_degree(s: &str) -> Result<[usize; 2], String> {
    let d: Vec<usize> = s.split(',').map(|t| t.trim().parse()).collect::<Result<_, _>>().map_err(|_| format!("degree `{s}`: expected `5` or `3,5`"))?;
    match d[..] {
        [d] => Ok([d, d]),
        [u, v] => Ok([u, v]),
        _ => Err(format!("degree `{s}`: expected one degree or two (`5` or `3,5`)")),
    }
}

/// `2x` → (0, 2) spacings; `0.8` → (0.8 mm, _).
fn parse_mesh(s: &str) -> Result<(f64, Option<f64>), String> {
    let bad = || format!("--mesh `{s}`: expected a multiple of the point spacing (`2x`) or a size in mm (`0.8`)");
    match s.trim().strip_suffix(['x', 'X']) {
        Some(k) => {
            let k: f64 = k.trim().parse().map_err(|_| bad())?;
            (k.is_finite() && k > 0.0).then_some((0.0, Some(k))).ok_or_else(bad)
        }
        None => {
            let mm: f64 = s.trim().parse().map_err(|_| bad())?;
            (mm.is_finite() && mm > 0.0).then_some((mm, None)).ok_or_else(bad)
        }
    }
}

fn check_free(p: &Path, overwrite: bool) -> Result<(), String> {
    if p.exists() && !overwrite {
        return Err(format!("{} exists (pass --overwrite to replace it)", p.display()));
    }
    Ok(())
}

/// A job on the as-built model for the deviation report of the scan against it: the model
/// with the design's tessellation carried onto its faces (no tessellation of its own), or
/// tessellated by OCCT when a face has none.
fn model_job<'m>(built: &'m AsBuilt, ip: &InspectParams) -> Result<Job<'m>, Box<dyn std::error::Error>> {
    Ok(match built.inspection_model()? {
        Some(model) => Job::with_design(&built.shape, model, &ip.job_options(), 0.0)?,
        None => Job::new(&built.shape, &ip.job_options())?,
    })
}

/// The rebuild's request from the options.
fn request_from_args(args: &RebuildArgs) -> Result<RebuildRequest, Box<dyn std::error::Error>> {
    let mut params = RebuildRequest::default();
    let (mm, spacings) = parse_mesh(&args.mesh)?;
    params.rebuild.mesh = mm;
    if let Some(k) = spacings {
        params.rebuild.mesh_spacings = k;
    }
    params.rebuild.segment.max_distance = args.max_distance.0;
    params.rebuild.points_per_control = args.points_per_control;
    params.rebuild.surface_tolerance = args.surface_tolerance;
    params.rebuild.degree = match args.degree[..] {
        [d] => [d, d],
        [u, v] => [u, v],
        _ => return Err("--degree: expected one degree or two (`3` or `3,5`)".into()),
    };
    params.rebuild.faces = args.faces.iter().map(|f| super::face_id(f).map_err(|e| format!("--faces {e}"))).collect::<Result<_, _>>()?;
    params.rebuild.overrides = args.overrides.iter().map(|o| parse_override(o)).collect::<Result<_, _>>()?;
    if let Some(p) = &args.pose {
        params.pose = Some(super::read_pose_file(p)?);
    }
    Ok(params)
}

/// Refuses, before any work, a bad `--out` extension, an existing output without
/// `--overwrite`, and every output that is an input; returns the extension.
fn check_outputs(args: &RebuildArgs) -> Result<String, Box<dyn std::error::Error>> {
    let ext = args.out.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    if !matches!(ext.as_str(), "step" | "stp" | "iges" | "igs" | "brep") {
        return Err(format!("--out {}: expected a .step, .iges or .brep path", args.out.display()).into());
    }
    check_free(&args.out, args.overwrite)?;
    let inputs: Vec<&Path> = [Some(&args.design), Some(&args.scan), args.pose.as_ref()].into_iter().flatten().map(PathBuf::as_path).collect();
    let report_files: Vec<PathBuf> = args.report.iter().flat_map(|d| {
        let mut v = super::report_files(d, true);
        v.push(d.join("rebuild.json"));
        v
    }).collect();
    super::refuse_inputs(std::iter::once(args.out.as_path()).chain(report_files.iter().map(PathBuf::as_path)), &inputs)?;
    Ok(ext)
}

/// Writes the model beside `--out`, then moves it there: a failed write leaves no half file
/// under the asked name.
fn write_model(shape: &Shape, out: &Path, ext: &str) -> Result<(), Box<dyn std::error::Error>> {
    let tmp = out.with_file_name(format!(
        ".{}.partial.{ext}",
        out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    ));
    shape.write(&tmp)?;
    std::fs::rename(&tmp, out).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(())
}

/// Runs the rebuild and prints its summary.
pub fn run(args: &RebuildArgs) -> super::CmdResult {
    let ext = check_outputs(args)?;
    let params = request_from_args(args)?;
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let shape = Shape::read(&args.design)?;
    let loaded = read_cloud(&args.scan, &ReadParams { units, ..Default::default() })?;
    for w in &loaded.warnings {
        eprintln!("asbuilt: {}: {w}", args.scan.display());
    }
    let mut job = Job::new(&shape, &params.job_options())?;
    job.set_scan(loaded.cloud, loaded.warnings);
    let built = job.rebuild(&params, &Progress::new())?;
    write_model(&built.shape, &args.out, &ext)?;
    if let Some(note) = super::band_note(&built.report.band) {
        eprintln!("asbuilt: {note}");
    }
    let mut summary = summary(&built.report, &args.out);
    if let Some(dir) = &args.report {
        let scan = job.take_scan().ok_or("rebuild: the job lost its scan")?;
        report_against_model(args, &params, &built, scan, dir, &mut summary)?;
    }
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(if built.report.faithful { ExitCode::SUCCESS } else { ExitCode::from(1) })
}

/// The JSON summary of the rebuild.
fn summary(r: &RebuildReport, out: &Path) -> serde_json::Value {
    let flagged: Vec<_> = r
        .faces
        .iter()
        .filter_map(|f| f.flag.as_ref().map(|why| json!({"face": format!("Face{}", f.face + 1), "why": why})))
        .collect();
    json!({
        "faithful": r.faithful,
        "valid": r.check.valid,
        "design": r.design,
        "output": r.output,
        "failures": r.failures,
        "points": r.points,
        "assigned": r.assigned,
        "band": r.band,
        "spacing": r.spacing,
        "mesh": r.mesh,
        "max_gap": r.max_gap,
        "max_tangent_jump_deg": r.max_tangent_jump_deg,
        "modeling_error": r.modeling_error,
        "flagged": flagged,
        "faces": r.faces,
        "edges": r.edges,
        "seconds": r.seconds,
        "out": out,
    })
}

/// `--report DIR`: the deviation report of the scan against the as-built model, and
/// `rebuild.json` (the summary, with the report's files and the scan → model RMS).
fn report_against_model(
    args: &RebuildArgs,
    params: &RebuildRequest,
    built: &AsBuilt,
    scan: Scan,
    dir: &Path,
    summary: &mut serde_json::Value,
) -> Result<(), Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let json_path = dir.join("rebuild.json");
    check_free(&json_path, args.overwrite)?;
    let ip = InspectParams { pose: params.pose, ..Default::default() };
    let mut model_job = model_job(built, &ip)?;
    model_job.set_scan(scan.cloud, scan.warnings);
    let dev = model_job.inspect(&ip, &Progress::new())?;
    let inputs = vec![InputFile::hash("design", &args.design)?, InputFile::hash("scan", &args.scan)?];
    let title = format!("As-built model of {}", args.design.file_name().map(|s| s.to_string_lossy()).unwrap_or_default());
    let provenance = Provenance::now(inputs, json!({ "rebuild": params }));
    let rp = ReportParams { overwrite: args.overwrite, ..Default::default() };
    let files = model_job.write_report(dir, &dev, title, provenance, &rp)?;
    summary["report"] = serde_json::to_value(&files)?;
    summary["scan_to_model_rms"] = json!(dev.stats.overall.rms);
    asbuilt_core::io::write_bytes(&json_path, serde_json::to_string_pretty(summary)?.as_bytes(), args.overwrite)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{parse_mesh, parse_override};

    #[test]
    fn mesh_in_spacings_or_mm() {
        assert_eq!(parse_mesh("2x").unwrap(), (0.0, Some(2.0)));
        assert_eq!(parse_mesh("0.8").unwrap(), (0.8, None));
        assert!(parse_mesh("x").is_err() && parse_mesh("-1").is_err() && parse_mesh("0x").is_err());
    }

    #[test]
    fn face_overrides() {
        let o = parse_override("Face3 mesh=1x degree=5").unwrap();
        assert_eq!((o.face, o.mesh, o.mesh_spacings, o.degree), (2, None, Some(1.0), Some([5, 5])));
        let o = parse_override(" 7  degree=3,5 mesh=0.5 ").unwrap();
        assert_eq!((o.face, o.mesh, o.mesh_spacings, o.degree), (6, Some(0.5), None, Some([3, 5])));
        for (bad, says) in [
            ("Face3", "mesh=M and/or degree=D"),
            ("Side3 mesh=1", "expected a face"),
            ("Face3 mesh=fine", "--mesh `fine`"),
            ("Face3 degree=3,4,5", "one degree or two"),
            ("Face3 tol=1", "`tol=1`"),
        ] {
            let e = parse_override(bad).unwrap_err();
            assert!(e.contains(says) && e.contains(bad.split_whitespace().next().unwrap()), "{bad}: {e}");
        }
    }
}
