//! `asbuilt info FILE`: what a CAD file or a point-cloud file holds.
use std::path::PathBuf;
use std::process::ExitCode;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, Format, Loaded, ReadParams};
use asbuilt_occt::{CadFormat, Shape};
use serde_json::json;

/// Arguments of `asbuilt info`.
#[derive(clap::Args)]
pub struct InfoArgs {
    /// STEP, IGES or BREP file, or a point cloud (E57, PLY, PCD, LAS/LAZ, PTX, PTS, XYZ/CSV).
    pub input: PathBuf,
    /// Unit of a point cloud whose format states none: mm, m, in, ft, us_ft.
    #[arg(long)]
    pub units: Option<String>,
    /// Print JSON instead of text (CAD files always print JSON).
    #[arg(long)]
    pub json: bool,
}

/// Prints the summary: JSON `{info, check}` for CAD; stations, counts, fields, bounds and
/// units for a cloud.
pub fn run(args: &InfoArgs) -> super::CmdResult {
    // A CAD extension is CAD; anything else is a cloud, its format sniffed from the content
    // when the extension does not say (as `convert` reads it).
    if Format::from_path(&args.input).is_none() && CadFormat::from_path(&args.input).is_ok() {
        let shape = Shape::read(&args.input)?;
        let out = json!({ "file": args.input, "info": shape.info()?, "check": shape.check()? });
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    let units = args.units.as_deref().map(str::parse::<SourceUnits>).transpose()?.unwrap_or(SourceUnits::Unknown);
    let loaded = read_cloud(&args.input, &ReadParams { units, ..Default::default() })?;
    let summary = cloud_summary(&args.input, &loaded);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", cloud_text(&summary));
    }
    Ok(ExitCode::SUCCESS)
}

/// Bounds of the points in `range`, in the source frame (shift added back), mm, as JSON.
fn bounds_json(c: &asbuilt_core::cloud::PointCloud, range: std::ops::Range<usize>) -> serde_json::Value {
    match c.bounds(range) {
        Some((lo, hi)) => {
            let (lo, hi) = (lo + c.global_shift, hi + c.global_shift);
            json!({"min": [lo.x, lo.y, lo.z], "max": [hi.x, hi.y, hi.z]})
        }
        None => serde_json::Value::Null,
    }
}

fn cloud_summary(path: &std::path::Path, l: &Loaded) -> serde_json::Value {
    let c = &l.cloud;
    let mut fields = vec!["x".to_string(), "y".into(), "z".into()];
    if c.normals.is_some() {
        fields.extend(["nx".into(), "ny".into(), "nz".into()]);
    }
    if c.colors.is_some() {
        fields.extend(["red".into(), "green".into(), "blue".into()]);
    }
    if c.intensity.is_some() {
        fields.push("intensity".into());
    }
    fields.extend(c.scalars.iter().map(|(n, _)| n.clone()));
    let k = c.units.to_mm();
    let stations: Vec<_> = c
        .stations
        .iter()
        .map(|s| {
            let o = s.pose.translation.vector + c.global_shift;
            json!({
                "name": s.name, "points": s.range.len(), "first_point": s.range.start,
                "origin_mm": [o.x, o.y, o.z],
                "rotation_deg": s.pose.rotation.angle().to_degrees(),
                "bounds_mm": bounds_json(c, s.range.clone()),
            })
        })
        .collect();
    json!({
        "file": path, "units": c.units.name(), "mm_per_unit": k,
        "records": l.records, "points": c.len(),
        "dropped_invalid": l.dropped_invalid, "dropped_non_finite": l.dropped_non_finite,
        "fields": fields, "global_shift_mm": [c.global_shift.x, c.global_shift.y, c.global_shift.z],
        "bounds_mm": bounds_json(c, 0..c.len()),
        "stations": stations, "warnings": l.warnings,
    })
}

/// The summary as aligned text; counts are plain integers (no separators), for scripts too.
fn cloud_text(s: &serde_json::Value) -> String {
    use std::fmt::Write as _;
    let xyz = |v: &serde_json::Value| {
        let a: Vec<String> = (0..3).map(|i| format!("{:.3}", v[i].as_f64().unwrap_or(f64::NAN))).collect();
        a.join(" ")
    };
    let mut t = String::new();
    let _ = writeln!(t, "file      {}", s["file"].as_str().unwrap_or(""));
    let _ = writeln!(t, "units     {} (the cloud is held in mm)", s["units"].as_str().unwrap_or(""));
    let _ = writeln!(t, "records   {}", s["records"]);
    let _ = writeln!(t, "points    {}", s["points"]);
    let _ = writeln!(t, "invalid   {}", s["dropped_invalid"]);
    let _ = writeln!(t, "nonfinite {}", s["dropped_non_finite"]);
    let fields: Vec<&str> = s["fields"].as_array().into_iter().flatten().filter_map(|f| f.as_str()).collect();
    let _ = writeln!(t, "fields    {}", fields.join(" "));
    let _ = writeln!(t, "shift mm  {}", xyz(&s["global_shift_mm"]));
    if !s["bounds_mm"].is_null() {
        let _ = writeln!(t, "min mm    {}", xyz(&s["bounds_mm"]["min"]));
        let _ = writeln!(t, "max mm    {}", xyz(&s["bounds_mm"]["max"]));
    }
    let stations = s["stations"].as_array().cloned().unwrap_or_default();
    let _ = writeln!(t, "stations  {}", stations.len());
    for (i, st) in stations.iter().enumerate() {
        let _ = writeln!(
            t,
            "  {i:>3}  {:>10}  origin mm {}  rotation {:.3} deg  {}",
            st["points"].as_u64().unwrap_or(0),
            xyz(&st["origin_mm"]),
            st["rotation_deg"].as_f64().unwrap_or(0.0),
            st["name"].as_str().unwrap_or("")
        );
    }
    for w in s["warnings"].as_array().into_iter().flatten() {
        let _ = writeln!(t, "warning   {}", w.as_str().unwrap_or(""));
    }
    t
}
