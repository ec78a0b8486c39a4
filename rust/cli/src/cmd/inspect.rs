//! `asbuilt inspect --design D --scan S --tol T [--report DIR]`: deviation of a scan from its
//! design, with a verdict in the exit code (0 pass, 1 fail, 2 error, 3 no data) for regression runs.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::deviation::{DeviationMode, FaceTolerance, Tolerance, Verdict};
use asbuilt_core::report::{InputFile, Provenance, ReportFiles, ReportParams, ScaleKind};
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use asbuilt_pipeline::{read_job, InspectParams, Inspection, Job};
use serde_json::json;

/// Arguments of `asbuilt inspect`.
#[derive(clap::Args)]
pub struct InspectArgs {
    /// Design: STEP, IGES or BREP.
    #[arg(long)]
    pub design: PathBuf,
    /// Scan: any point-cloud format (E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ/CSV).
    #[arg(long)]
    pub scan: PathBuf,
    /// Tolerance (mm): `0.1` for ±0.1, or `+0.1/-0.05` for asymmetric limits.
    #[arg(long, default_value = "0.1", allow_hyphen_values = true)]
    pub tol: String,
    /// Tolerance of one face, as FreeCAD numbers faces: `Face3=0.05` or `3=+0.1/-0.02`
    /// (repeatable).
    #[arg(long = "face-tol", allow_hyphen_values = true)]
    pub face_tol: Vec<String>,
    /// Share of a face's points (and of all points) that must be within tolerance to pass.
    #[arg(long, default_value_t = 1.0)]
    pub min_within: f64,
    /// Share of the scan's points that must be measured (within --max-distance of a face) for
    /// the part to pass; below it the verdict is "no data" (exit 3).
    #[arg(long, default_value_t = asbuilt_core::deviation::StatsParams::default().min_measured_share)]
    pub min_measured: f64,
    /// A face with fewer measured points is "no data" (neither pass nor fail).
    #[arg(long, default_value_t = asbuilt_core::deviation::StatsParams::default().min_face_points)]
    pub min_face_points: usize,
    /// Scan → design transform: JSON file with a 4x4 row-major matrix in mm (16 numbers, rows,
    /// or `{"matrix": ...}`).
    #[arg(long)]
    pub pose: Option<PathBuf>,
    /// Unit of a scan file that states none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Points farther than this from the design are "no data" (mm); `auto`: the band the
    /// scan's surface spans, measured from the data (for a part deformed past a fixed number).
    #[arg(long, default_value = "10", value_parser = super::parse_max_distance)]
    pub max_distance: super::MaxDistance,
    /// Deviation reported: shortest, normal (component along the face normal) or axis.
    #[arg(long, default_value = "shortest")]
    pub mode: String,
    /// Direction for `--mode axis`: `x,y,z`.
    #[arg(long, allow_hyphen_values = true)]
    pub axis: Option<String>,
    /// Colour scale: banded (green inside the tolerance) or continuous.
    #[arg(long, default_value = "banded")]
    pub scale: String,
    /// Colour range `lo,hi` (mm); default ±max(2 × tolerance, P99.5 of |deviation|).
    #[arg(long, allow_hyphen_values = true)]
    pub range: Option<String>,
    /// Bands on each side of the tolerance (banded scale).
    #[arg(long, default_value_t = 5)]
    pub bands: usize,
    /// Write the report folder (HTML, JSON, CSV, PLY, pictures) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace an existing report in the folder.
    #[arg(long)]
    pub overwrite: bool,
    /// Leave out points.csv (one row per point; large for big scans).
    #[arg(long)]
    pub no_csv: bool,
    /// Cut design and scan by planes normal to this axis (`x,y,z`), for sections.
    #[arg(long, allow_hyphen_values = true)]
    pub section_axis: Option<String>,
    /// First section plane passes through this point (`x,y,z`, mm; default the origin).
    #[arg(long, allow_hyphen_values = true)]
    pub section_origin: Option<String>,
    /// Distance between section planes (mm).
    #[arg(long, default_value_t = 10.0)]
    pub section_step: f64,
    /// Number of section planes.
    #[arg(long, default_value_t = 1)]
    pub section_count: usize,
    /// Scan points within this distance of a plane make its as-built profile (mm).
    #[arg(long, default_value_t = 1.0)]
    pub section_slab: f64,
    /// Arc-length bin of the fitted as-built profile (mm).
    #[arg(long, default_value_t = 1.0)]
    pub section_bin: f64,
    /// Also measure the modeling error both ways (design tessellation nodes → nearest scan
    /// point, and scan → design), as for a fitted as-built model against its scan.
    #[arg(long)]
    pub modeling_error: bool,
}

fn parse_tol(s: &str) -> Result<Tolerance, String> {
    let bad = || format!("tolerance `{s}`: expected `0.1` or `+0.1/-0.05` (mm)");
    let num = |t: &str| t.trim().parse::<f64>().map_err(|_| bad());
    let t = match s.split_once('/') {
        Some((u, l)) => Tolerance { upper: num(u.trim().trim_start_matches('+'))?, lower: num(l)?.abs() },
        None => match num(s)? {
            t if t >= 0.0 => Tolerance::symmetric(t),
            _ => return Err(format!("tolerance `{s}`: a symmetric tolerance is >= 0 (mm); limits are written +0.1/-0.05")),
        },
    };
    if !(t.upper.is_finite() && t.lower.is_finite()) {
        return Err(bad());
    }
    Ok(t)
}

fn parse_face_tol(s: &str) -> Result<FaceTolerance, String> {
    let (face, tol) = s.split_once('=').ok_or_else(|| format!("--face-tol `{s}`: expected `Face3=0.05`"))?;
    let face = super::face_id(face).map_err(|e| format!("--face-tol `{s}`: {e}"))?;
    Ok(FaceTolerance { face, tolerance: parse_tol(tol)? })
}

fn parse_pair(what: &str, s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|t| t.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n => Ok(v),
        _ => Err(format!("{what} `{s}`: expected {n} comma-separated numbers")),
    }
}

/// The inspection's parameters from the options.
fn params_from_args(args: &InspectArgs) -> Result<InspectParams, Box<dyn std::error::Error>> {
    let mut params = InspectParams::default();
    params.stats.tolerance = parse_tol(&args.tol)?;
    params.stats.face_tolerances = args.face_tol.iter().map(|s| parse_face_tol(s)).collect::<Result<_, _>>()?;
    params.stats.min_within_share = args.min_within;
    params.stats.min_measured_share = args.min_measured;
    params.stats.min_face_points = args.min_face_points;
    match args.max_distance.0 {
        Some(m) => params.deviation.max_distance = m,
        None => params.max_distance_from_data = true,
    }
    params.deviation.mode = mode_from_args(args)?;
    params.units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    if let Some(p) = &args.pose {
        params.pose = Some(super::read_pose_file(p)?);
    }
    params.scale.kind = match args.scale.as_str() {
        "banded" => ScaleKind::Banded,
        "continuous" => ScaleKind::Continuous,
        s => return Err(format!("--scale `{s}`: expected banded or continuous").into()),
    };
    if let Some(s) = &args.range {
        let v = parse_pair("--range", s, 2)?;
        params.scale.range = Some([v[0], v[1]]);
    }
    params.scale.bands = args.bands;
    sections_from_args(args, &mut params)?;
    Ok(params)
}

/// `--mode` with `--axis`.
fn mode_from_args(args: &InspectArgs) -> Result<DeviationMode, String> {
    Ok(match (args.mode.as_str(), &args.axis) {
        ("shortest", None) => DeviationMode::Shortest,
        ("normal", None) => DeviationMode::Normal,
        ("axis", Some(a)) => {
            let v = parse_pair("--axis", a, 3)?;
            DeviationMode::Axis { axis: [v[0], v[1], v[2]] }
        }
        ("axis", None) => return Err("--mode axis needs --axis x,y,z".into()),
        (m, Some(_)) if m != "axis" => return Err("--axis goes with --mode axis".into()),
        (m, _) => return Err(format!("--mode `{m}`: expected shortest, normal or axis")),
    })
}

/// The section planes of `--section-axis` and its companions.
fn sections_from_args(args: &InspectArgs, params: &mut InspectParams) -> Result<(), String> {
    let Some(a) = &args.section_axis else { return Ok(()) };
    let axis = parse_pair("--section-axis", a, 3)?;
    let origin = match &args.section_origin {
        Some(o) => parse_pair("--section-origin", o, 3)?,
        None => vec![0.0; 3],
    };
    if !(1..=asbuilt_core::section::MAX_SECTIONS).contains(&args.section_count) {
        return Err(format!("--section-count {}: expected 1 to {}", args.section_count, asbuilt_core::section::MAX_SECTIONS));
    }
    params.sections = asbuilt_core::section::planes_along_axis(
        [origin[0], origin[1], origin[2]],
        [axis[0], axis[1], axis[2]],
        args.section_step,
        args.section_count,
    );
    params.section.slab = args.section_slab;
    params.section.bin = args.section_bin;
    Ok(())
}

/// Runs the inspection, prints a JSON summary, writes the report; exit 0 pass, 1 fail, 3 no data.
pub fn run(args: &InspectArgs) -> super::CmdResult {
    if let Some(dir) = &args.report {
        let inputs: Vec<&std::path::Path> =
            [Some(&args.design), Some(&args.scan), args.pose.as_ref()].into_iter().flatten().map(|p| p.as_path()).collect();
        super::refuse_inputs(super::report_files(dir, !args.no_csv).iter().map(|p| p.as_path()), &inputs)?;
    }
    let params = params_from_args(args)?;
    let shape = Shape::read(&args.design)?;
    let mut job = read_job(&shape, &args.scan, &params)?;
    let r = job.inspect(&params, &Progress::new())?;
    for w in &r.warnings {
        eprintln!("asbuilt: {}: {w}", args.scan.display());
    }
    warn_about_band(&r, &params);
    let mut out = summary(&r)?;
    if args.modeling_error {
        let m = job.modeling_error(&params, &Progress::new())?;
        out["modeling_error"] = serde_json::to_value(&m)?;
    }
    if let Some(dir) = &args.report {
        out["report"] = serde_json::to_value(write_report_folder(args, &job, &r, &params, dir)?)?;
    }
    println!("{out}");
    if r.stats.verdict == Verdict::NoData {
        eprintln!(
            "asbuilt: no data: {} of {} points measured ({:.1} %; at least {:.0} % needed to judge the part), {} faces measured",
            r.stats.overall.count,
            r.points.len(),
            100.0 * r.stats.measured_share,
            100.0 * params.stats.min_measured_share,
            r.stats.faces.iter().filter(|f| f.verdict != Verdict::NoData).count()
        );
    }
    Ok(ExitCode::from(match r.stats.verdict {
        Verdict::Pass => 0,
        Verdict::Fail => 1,
        Verdict::NoData => 3,
    }))
}

/// The band measured from the data, or a warning when a fixed distance lost much of the scan.
fn warn_about_band(r: &Inspection, params: &InspectParams) {
    if let Some(note) = r.band.as_ref().and_then(super::band_note) {
        eprintln!("asbuilt: {note}");
    } else if r.stats.measured_share < 0.95 && r.stats.measured_share > 0.0 {
        // A part deformed past the fixed distance loses its worst places to "no data".
        eprintln!(
            "asbuilt: {:.1} % of the points are farther than --max-distance {} mm from the design (no data); if the part is deformed that much, --max-distance auto measures the band from the data",
            100.0 * (1.0 - r.stats.measured_share),
            params.deviation.max_distance
        );
    }
}

/// The JSON summary of the inspection.
fn summary(r: &Inspection) -> Result<serde_json::Value, serde_json::Error> {
    let mut out = json!({
        "verdict": r.stats.verdict.label(),
        "points": r.points.len(), "measured": r.stats.overall.count, "no_data": r.stats.no_data,
        "measured_share": r.stats.measured_share,
        "faces_without_data": r.stats.faces.iter().filter(|f| f.verdict == Verdict::NoData).count(),
        "within_share": r.stats.overall.within_share,
        "min": r.stats.overall.min, "max": r.stats.overall.max, "mean": r.stats.overall.mean,
        "rms": r.stats.overall.rms, "p50": r.stats.overall.p50,
        "faces_failed": r.stats.faces.iter().filter(|f| f.verdict == Verdict::Fail).map(|f| f.face + 1).collect::<Vec<_>>(),
    });
    if let Some(b) = &r.band {
        out["band"] = serde_json::to_value(b)?;
    }
    if !r.sections.is_empty() {
        out["sections"] = r
            .sections
            .iter()
            .map(|s| {
                json!({
                    "origin": s.plane.origin, "normal": s.plane.normal, "points_used": s.points_used,
                    "design_area": s.design_area, "as_built_area": s.as_built_area,
                })
            })
            .collect();
    }
    Ok(out)
}

/// The report folder at `dir`, with the inputs hashed and the parameters (the scale as resolved).
fn write_report_folder(
    args: &InspectArgs,
    job: &Job<'_>,
    r: &Inspection,
    params: &InspectParams,
    dir: &std::path::Path,
) -> Result<ReportFiles, Box<dyn std::error::Error>> {
    let mut inputs = vec![InputFile::hash("design", &args.design)?, InputFile::hash("scan", &args.scan)?];
    if let Some(p) = &args.pose {
        inputs.push(InputFile::hash("pose", p)?);
    }
    let parameters = json!({ "inspect": params, "scale": r.scale });
    let title = args.design.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let rp = ReportParams { overwrite: args.overwrite, csv: !args.no_csv, ..Default::default() };
    Ok(job.write_report(dir, r, title, Provenance::now(inputs, parameters), &rp)?)
}
