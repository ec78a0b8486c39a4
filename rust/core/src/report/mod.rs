//! The inspection report folder: what a deviation run measured, for people and for machines.
//!
//! [`write_report`] writes, into one folder:
//! - `report.html`: self-contained (pictures embedded): verdict, summary, the colour map from
//!   the standard views with call-outs at the worst points, legend, histogram, per-face table,
//!   worst points, the sections (profiles with magnified deviation whiskers, areas and
//!   centroids), parameters and provenance (input files with SHA-256, software version);
//! - `summary.json`: the same numbers for regression runs;
//! - `points.csv`: one row per scan point in input order;
//! - `deviation.ply`: the points with the deviation and face id as scalars and the map colours;
//! - `views/<name>.png`: the pictures of the HTML.
//!
//! Every file is written atomically; existing report files are replaced only when asked.
use std::path::{Path, PathBuf};

use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::cloud::PointCloud;
use crate::deviation::{DeviationStats, PointDeviations, Tolerance};
use crate::design::Design;
use crate::io::{write_cloud, WriteParams};
use crate::{Error, Result};

pub mod colormap;
mod html;
pub mod render;

pub use colormap::{ColorScale, LegendEntry, ScaleKind, NO_DATA};

/// An input file of the run, identified by its content.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    /// What it is (`design`, `scan`, `pose`).
    pub role: String,
    /// Path as given.
    pub path: PathBuf,
    /// Size in bytes.
    pub bytes: u64,
    /// SHA-256 of the content, hex.
    pub sha256: String,
}

impl InputFile {
    /// Hashes `path`.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be read.
    pub fn hash(role: &str, path: &Path) -> Result<InputFile> {
        let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let mut h = Sha256::new();
        let bytes = std::io::copy(&mut f, &mut h).map_err(|e| Error::io(path, e))?;
        let sha256 = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Ok(InputFile { role: role.into(), path: path.to_path_buf(), bytes, sha256 })
    }
}

/// Where the numbers came from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// Input files.
    pub inputs: Vec<InputFile>,
    /// `asbuilt <version>`.
    pub software: String,
    /// Every parameter of the run, as used.
    pub parameters: serde_json::Value,
    /// When the report was made (UTC, RFC 3339).
    pub created: String,
}

impl Provenance {
    /// Provenance of a run of this build now, with `inputs` and `parameters`.
    pub fn now(inputs: Vec<InputFile>, parameters: serde_json::Value) -> Provenance {
        Provenance {
            inputs,
            software: format!("asbuilt {}", env!("CARGO_PKG_VERSION")),
            parameters,
            created: utc_now(),
        }
    }
}

/// Everything a report shows.
pub struct ReportInput<'a> {
    /// Title (e.g. the design's file name).
    pub title: String,
    /// The design (its tessellation is drawn).
    pub design: &'a Design,
    /// The measured points, design frame (mm), in input order.
    pub points: &'a [Point3<f64>],
    /// Their deviations.
    pub deviations: &'a PointDeviations,
    /// The statistics.
    pub stats: &'a DeviationStats,
    /// The colour scale.
    pub scale: ColorScale,
    /// Sections (may be empty).
    pub sections: &'a [crate::section::SectionProfile],
    /// Where it all came from.
    pub provenance: Provenance,
}

/// Options of [`write_report`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReportParams {
    /// Replace report files already in the folder. Default false.
    pub overwrite: bool,
    /// Write `points.csv` (large for big scans). Default true.
    pub csv: bool,
    /// Picture size in pixels. Default 960 × 720.
    pub image_size: [usize; 2],
    /// Worst points called out in the pictures. Default 10.
    pub callouts: usize,
}

impl Default for ReportParams {
    fn default() -> Self {
        ReportParams { overwrite: false, csv: true, image_size: [960, 720], callouts: 10 }
    }
}

/// The files [`write_report`] wrote.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ReportFiles {
    /// `report.html`.
    pub html: PathBuf,
    /// `summary.json`.
    pub json: PathBuf,
    /// `points.csv`, if written.
    pub csv: Option<PathBuf>,
    /// `deviation.ply`.
    pub ply: PathBuf,
    /// `views/*.png`.
    pub images: Vec<PathBuf>,
}

impl ReportFiles {
    /// The files [`write_report`] writes into `dir` with `params`.
    pub fn in_dir(dir: &Path, params: &ReportParams) -> ReportFiles {
        ReportFiles {
            html: dir.join("report.html"),
            json: dir.join("summary.json"),
            csv: params.csv.then(|| dir.join("points.csv")),
            ply: dir.join("deviation.ply"),
            images: crate::report::render::STANDARD_VIEWS
                .iter()
                .map(|v| dir.join("views").join(format!("{}.png", v.name)))
                .collect(),
        }
    }

    /// Every file, in writing order: views, summary, CSV, PLY, and the page last.
    pub fn all(&self) -> Vec<&Path> {
        let mut all: Vec<&Path> = self.images.iter().map(PathBuf::as_path).collect();
        all.push(&self.json);
        all.extend(self.csv.as_deref());
        all.push(&self.ply);
        all.push(&self.html);
        all
    }
}

/// The machine-readable summary (`summary.json`).
#[derive(Clone, Debug, Serialize)]
pub struct SummaryJson<'a> {
    /// `"pass"`, `"fail"` or `"no_data"`.
    pub verdict: &'static str,
    /// Title.
    pub title: &'a str,
    /// Points in the scan.
    pub points: usize,
    /// The statistics (overall, per face, histogram, worst).
    pub stats: &'a DeviationStats,
    /// Worst points with their coordinates and feet.
    pub worst: Vec<WorstDetail>,
    /// The colour scale and its legend.
    pub scale: ColorScale,
    /// Legend entries.
    pub legend: Vec<LegendEntry>,
    /// Sections: planes, both profiles, deviation along them, areas and centroids.
    pub sections: &'a [crate::section::SectionProfile],
    /// Provenance.
    pub provenance: &'a Provenance,
}

/// One of the worst places of the scan, with where it is: the report's worst list and its
/// pictures' call-outs (see [`worst_details`]).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct WorstDetail {
    /// Rank (1 = worst).
    pub rank: usize,
    /// Index in the scan.
    pub index: usize,
    /// Signed deviation (mm).
    pub deviation: f64,
    /// Face id (MapShapes index; FreeCAD `Face<id+1>`).
    pub face: u32,
    /// The point (design frame, mm).
    pub point: [f64; 3],
    /// Its foot on the design.
    pub foot: [f64; 3],
}

/// Points the worst places are chosen from: the largest |deviation| first.
const PLACE_CANDIDATES: usize = 5000;
/// Share of the measured points' bounding-box diagonal that separates two worst places.
const PLACE_SEPARATION: f64 = 0.04;

/// The worst places of the scan, as many as the inspection's worst list holds: from the
/// largest |deviation| down (ties by index, as the statistics sort), a point is kept when it
/// lies at least [`PLACE_SEPARATION`] of the measured points' diagonal from every place kept
/// before it. The worst points cluster (the real pawn's ten worst lie within a few mm of each
/// other on a 200 mm part, and their call-outs printed over one another); a reader wants the
/// distinct spots. Rank 1 is the worst point.
fn worst_details(input: &ReportInput<'_>) -> Vec<WorstDetail> {
    let d = input.deviations;
    worst_places(input.points, d, input.stats.worst.len())
        .into_iter()
        .enumerate()
        .map(|(k, i)| {
            let (p, f) = (input.points[i], d.foot[i]);
            WorstDetail {
                rank: k + 1,
                index: i,
                deviation: d.distance[i],
                face: d.face[i],
                point: [p.x, p.y, p.z],
                foot: [f.x, f.y, f.z],
            }
        })
        .collect()
}

/// The indices of [`worst_details`]' places: at most `count`, worst first.
fn worst_places(points: &[Point3<f64>], d: &PointDeviations, count: usize) -> Vec<usize> {
    let measured = |i: &usize| d.has_data(*i) && d.distance[*i].is_finite() && points[*i].iter().all(|c| c.is_finite());
    let mut order: Vec<usize> = (0..points.len()).filter(measured).collect();
    let separation = PLACE_SEPARATION * bounding_diagonal(order.iter().map(|&i| &points[i]));
    let worse = |a: &usize, b: &usize| d.distance[*b].abs().total_cmp(&d.distance[*a].abs()).then(a.cmp(b));
    if order.len() > PLACE_CANDIDATES {
        order.select_nth_unstable_by(PLACE_CANDIDATES - 1, worse);
        order.truncate(PLACE_CANDIDATES);
    }
    order.sort_by(worse);
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        if kept.len() == count {
            break;
        }
        if kept.iter().all(|&j| (points[i] - points[j]).norm() >= separation) {
            kept.push(i);
        }
    }
    kept
}

/// Diagonal of the bounding box of `points` (0 for none).
fn bounding_diagonal<'p>(points: impl Iterator<Item = &'p Point3<f64>>) -> f64 {
    let mut b: Option<(Point3<f64>, Point3<f64>)> = None;
    for p in points {
        b = Some(b.map_or((*p, *p), |(lo, hi)| (lo.inf(p), hi.sup(p))));
    }
    b.map_or(0.0, |(lo, hi)| (hi - lo).norm())
}

/// Writes the report folder `dir` (created if missing).
///
/// # Errors
/// [`Error::InvalidInput`] when the arrays disagree in length; [`Error::InvalidParam`] for a bad
/// colour scale; [`Error::Io`] when a report file would replace one of the provenance's input
/// files (whatever `overwrite` says), when `dir` holds report files and `overwrite` is false, or on
/// any write failure (files already complete stay; none is left half-written).
pub fn write_report(dir: &Path, input: &ReportInput<'_>, params: &ReportParams) -> Result<ReportFiles> {
    let n = input.points.len();
    if input.deviations.len() != n {
        return Err(Error::input("report", format!("{} deviations for {n} points", input.deviations.len())));
    }
    input.scale.validate()?;
    let files = ReportFiles::in_dir(dir, params);
    let all = files.all();
    // The files the report is about are never among those it replaces, whatever `overwrite`
    // says (a scan read from an earlier report's deviation.ply, say).
    let inputs: Vec<&Path> = input.provenance.inputs.iter().map(|f| f.path.as_path()).collect();
    for p in &all {
        crate::io::refuse_input(p, &inputs)?;
    }
    if !params.overwrite {
        if let Some(p) = all.into_iter().find(|p| p.exists()) {
            return Err(Error::io(
                p,
                std::io::Error::new(std::io::ErrorKind::AlreadyExists, "a report is already there (use overwrite)"),
            ));
        }
    }
    std::fs::create_dir_all(dir.join("views")).map_err(|e| Error::io(dir, e))?;
    let mut staged = Staged { files: Vec::new() };

    let colors = input.scale.colors(&input.deviations.distance);
    let worst = worst_details(input);

    // Pictures.
    let extent = {
        let r = input.scale.max - input.scale.min;
        let (lo, hi) = input.points.iter().fold(
            (Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY), Point3::new(-f64::INFINITY, -f64::INFINITY, -f64::INFINITY)),
            |(lo, hi), p| if p.iter().all(|c| c.is_finite()) { (lo.inf(p), hi.sup(p)) } else { (lo, hi) },
        );
        let diag = if lo.x.is_finite() { (hi - lo).norm() } else { 1.0 };
        (3.0 * r).max(2e-3 * diag)
    };
    let [w, h] = params.image_size;
    let mut views = Vec::new();
    for (view, path) in crate::report::render::STANDARD_VIEWS.iter().zip(&files.images) {
        let r = render::render(input.design, input.points, &colors, view, w, h, extent);
        let png = r.image.to_png();
        staged.file(path, &png)?;
        let callouts: Vec<[f64; 2]> = worst.iter().take(params.callouts).map(|d| r.pixel(&Point3::from(d.point))).collect();
        views.push(html::ViewPicture { name: view.name, png, callouts });
    }

    // summary.json
    let summary = SummaryJson {
        verdict: input.stats.verdict.label(),
        title: &input.title,
        points: n,
        stats: input.stats,
        worst: worst.clone(),
        scale: input.scale,
        legend: input.scale.legend(),
        sections: input.sections,
        provenance: &input.provenance,
    };
    let json = serde_json::to_vec_pretty(&summary).map_err(|e| Error::input("report", e.to_string()))?;
    staged.file(&files.json, &json)?;

    // points.csv
    if let Some(csv) = &files.csv {
        let tol: Vec<Tolerance> = input.stats.faces.iter().map(|f| f.tolerance).collect();
        staged.csv(csv, input, &tol)?;
    }

    // deviation.ply
    let mut cloud = PointCloud::new(input.points.to_vec());
    cloud.colors = Some(colors);
    cloud.scalars.push(("deviation".into(), input.deviations.distance.clone()));
    cloud.scalars.push((
        "face".into(),
        input.deviations.face.iter().map(|&f| if f == crate::deviation::NO_FACE { -1.0 } else { f as f64 }).collect(),
    ));
    staged.cloud(&files.ply, &cloud)?;

    // report.html
    let page = html::page(input, &worst, &views);
    staged.file(&files.html, page.as_bytes())?;
    staged.commit()?;
    Ok(files)
}

/// Report files written under temporary names beside their targets and renamed over them
/// together once all are written, so a failure (a full disk) leaves no half report: the folder
/// holds the previous report or none, never pictures without their page. Dropped uncommitted,
/// it removes what it wrote.
struct Staged {
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staged {
    fn temp(path: &Path) -> PathBuf {
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        // The extension is kept: the cloud writer picks the format by it.
        path.with_file_name(format!(".partial-{}-{name}", std::process::id()))
    }

    fn file(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        self.stage(path, |tmp| crate::io::write_bytes(tmp, bytes, true))
    }

    fn csv(&mut self, path: &Path, input: &ReportInput<'_>, tol: &[Tolerance]) -> Result<()> {
        self.stage(path, |tmp| write_csv(tmp, input, tol))
    }

    fn cloud(&mut self, path: &Path, cloud: &PointCloud) -> Result<()> {
        self.stage(path, |tmp| write_cloud(tmp, cloud, &WriteParams { overwrite: true, ..Default::default() }))
    }

    fn stage(&mut self, path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let tmp = Staged::temp(path);
        write(&tmp).map_err(|e| match e {
            Error::Io { source, .. } => Error::io(path, source),
            e => e,
        })?;
        self.files.push((tmp, path.to_path_buf()));
        Ok(())
    }

    /// Renames every file over its target (renames take no space).
    fn commit(mut self) -> Result<()> {
        for (tmp, path) in std::mem::take(&mut self.files) {
            std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))?;
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

fn write_csv(path: &Path, input: &ReportInput<'_>, tol: &[Tolerance]) -> Result<()> {
    use std::fmt::Write as _;
    let dev = input.deviations;
    crate::io::write_atomic(path, &[], true, |w| {
        w.write_all(b"index,x,y,z,deviation,face,foot_x,foot_y,foot_z,u,v,location,within\n")?;
        let mut line = String::with_capacity(256);
        for (i, p) in input.points.iter().enumerate() {
            line.clear();
            if dev.has_data(i) {
                let f = dev.foot[i];
                let face = dev.face[i] as usize;
                let within = tol.get(face).is_some_and(|t| t.contains(dev.distance[i]));
                let loc = match dev.location[i] {
                    Some(crate::deviation::Location::Face) => "face".to_string(),
                    Some(crate::deviation::Location::Edge(e)) => format!("edge{e}"),
                    Some(crate::deviation::Location::Vertex(v)) => format!("vertex{v}"),
                    None => String::new(),
                };
                let _ = writeln!(
                    line,
                    "{i},{},{},{},{},{face},{},{},{},{},{},{loc},{}",
                    p.x,
                    p.y,
                    p.z,
                    dev.distance[i],
                    f.x,
                    f.y,
                    f.z,
                    dev.uv[i][0],
                    dev.uv[i][1],
                    u8::from(within)
                );
            } else {
                let _ = writeln!(line, "{i},{},{},{},,,,,,,,no_data,", p.x, p.y, p.z);
            }
            w.write_all(line.as_bytes())?;
        }
        Ok(())
    })
}

/// Current UTC time as RFC 3339 (`2026-12-13T11:22:33Z`), from the system clock.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn worst_places_are_the_worst_points_spread_apart() {
        // A line of 101 points 1 mm apart (diagonal 100 mm: places 4 mm apart). A cluster of
        // the five worst at x = 50..54 mm, a lesser spot at x = 10, one more at x = 90, and a
        // worse point that was not measured.
        let points: Vec<Point3<f64>> = (0..=100).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        let mut distance = vec![0.01; points.len()];
        for (x, v) in [(50, -0.9), (51, 0.85), (52, 0.8), (53, -0.75), (54, 0.7), (10, 0.5), (90, -0.4), (30, 5.0)] {
            distance[x] = v;
        }
        let mut face = vec![0; points.len()];
        face[30] = crate::deviation::NO_FACE;
        let n = points.len();
        let d = PointDeviations { distance, face, foot: points.clone(), uv: vec![[0.0; 2]; n], location: vec![None; n] };
        let kept = worst_places(&points, &d, 4);
        // The worst first; its cluster-mates (1-4 mm off) give way to the other spots.
        assert_eq!(kept[..3], [50, 54, 10]);
        assert_eq!(kept.len(), 4);
        assert!(kept.iter().all(|&i| i != 30));
        for (a, &i) in kept.iter().enumerate() {
            for &j in &kept[a + 1..] {
                assert!((points[i] - points[j]).norm() >= 4.0 - 1e-12, "{i} {j}");
            }
        }
    }

    #[test]
    fn utc_now_is_well_formed() {
        let s = super::utc_now();
        assert_eq!(s.len(), 20, "{s}");
        assert!(s.starts_with("20") && s.ends_with('Z') && &s[10..11] == "T", "{s}");
    }
}
