//! A job file: the design, the scan, each stage's parameters and the outputs of a whole chain
//! (clean → register → inspect → rebuild), read from TOML or JSON and run on one [`Job`].
//! `asbuilt run JOB.toml` runs it; `asbuilt demo` writes the one it runs.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use asbuilt_core::clean::CleanParams;
use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::report::{InputFile, Provenance, ReportFiles, ReportParams};
use asbuilt_core::Progress;
use asbuilt_occt::{Shape, ShapeInfo};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::{AlignRequest, AsBuilt, CleanRun, InspectParams, Inspection, Job, JobOptions, RebuildRequest, Result, ScanRegistration};

/// A whole chain in one file. Relative paths are taken from the file's folder. A stage runs
/// when its table is present; a registration's pose is then the pose of inspection and rebuild.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JobFile {
    /// Design: STEP, IGES or BREP.
    pub design: PathBuf,
    /// Scan: any point-cloud format.
    pub scan: PathBuf,
    /// Unit of a scan file that states none. Default unknown (mm).
    pub units: SourceUnits,
    /// Output folder: `report/` (the deviation report), `asbuilt.step`, `summary.json`.
    pub out: PathBuf,
    /// Title of the report.
    pub title: String,
    /// The design's export and closest-point model, shared by every stage.
    pub job: JobOptions,
    /// The filter stack.
    pub clean: Option<CleanParams>,
    /// Registration on the design (no initial pose unless `register.pose`).
    pub register: Option<AlignRequest>,
    /// Deviation of the scan from the design, with its report folder.
    pub inspect: Option<InspectParams>,
    /// The report folder's options.
    pub report: ReportParams,
    /// The as-built model.
    pub rebuild: Option<RebuildRequest>,
}

impl Default for JobFile {
    fn default() -> Self {
        JobFile {
            design: PathBuf::from("design.step"),
            scan: PathBuf::from("scan.ply"),
            units: SourceUnits::Unknown,
            out: PathBuf::from("out"),
            title: String::new(),
            job: JobOptions::default(),
            clean: None,
            register: None,
            inspect: None,
            report: ReportParams::default(),
            rebuild: None,
        }
    }
}

impl JobFile {
    /// Every stage with its defaults: what `asbuilt run --print-defaults` writes.
    pub fn with_every_stage() -> Self {
        JobFile {
            clean: Some(CleanParams::default()),
            register: Some(AlignRequest::default()),
            inspect: Some(InspectParams::default()),
            rebuild: Some(RebuildRequest::default()),
            ..Default::default()
        }
    }

    /// Reads a job file (`.toml`, or `.json`), its relative paths taken from its folder.
    ///
    /// # Errors
    /// [`asbuilt_core::Error::Parse`]-like input errors naming the file and, for a key no
    /// stage knows, the key's full path (`rebuild.rebuild.mesh_spacngs`).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| asbuilt_core::Error::input(path.display().to_string(), e.to_string()))?;
        let json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let mut file = Self::parse(&text, json).map_err(|m| asbuilt_core::Error::input(path.display().to_string(), m))?;
        let base = path.parent().unwrap_or(Path::new(""));
        for p in [&mut file.design, &mut file.scan, &mut file.out] {
            if p.is_relative() {
                *p = base.join(&*p);
            }
        }
        Ok(file)
    }

    /// Parses a job file's text (TOML, or JSON when `json`), refusing any key no stage knows.
    ///
    /// # Errors
    /// The parser's message, or `unknown key `…``.
    pub fn parse(text: &str, json: bool) -> Result<Self, String> {
        let value: Value = if json {
            serde_json::from_str(text).map_err(|e| e.to_string())?
        } else {
            let t: toml::Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
            serde_json::to_value(t).map_err(|e| e.to_string())?
        };
        let file: JobFile = serde_json::from_value(value.clone()).map_err(|e| e.to_string())?;
        let known = serde_json::to_value(&file).map_err(|e| e.to_string())?;
        match unknown_keys(&value, &known, "").first() {
            Some(k) => Err(format!("unknown key `{k}` (see `asbuilt run --print-defaults` for every key)")),
            None => Ok(file),
        }
    }

    /// The file as TOML.
    ///
    /// # Errors
    /// A value TOML cannot hold.
    pub fn to_toml(&self) -> Result<String, String> {
        toml::to_string(self).map_err(|e| e.to_string())
    }
}

/// The keys of `given` that `known` (the parsed file written back) does not hold, by path:
/// the nested structs that take unknown keys silently are caught here.
fn unknown_keys(given: &Value, known: &Value, at: &str) -> Vec<String> {
    let (Value::Object(g), Value::Object(k)) = (given, known) else {
        if let (Value::Array(g), Value::Array(k)) = (given, known) {
            return g.iter().zip(k).enumerate().flat_map(|(i, (g, k))| unknown_keys(g, k, &format!("{at}[{i}]"))).collect();
        }
        return Vec::new();
    };
    g.iter()
        .flat_map(|(key, v)| {
            let path = if at.is_empty() { key.clone() } else { format!("{at}.{key}") };
            match k.get(key) {
                Some(kv) => unknown_keys(v, kv, &path),
                None => vec![path],
            }
        })
        .collect()
}

/// What [`run_job`] read, made and measured.
pub struct RunOutcome {
    /// Sub-shapes of the design.
    pub design: ShapeInfo,
    /// Points the scan file gave, its reader's warnings and the non-finite points it dropped.
    pub scan_points: usize,
    /// See `scan_points`.
    pub warnings: Vec<String>,
    /// See `scan_points`.
    pub dropped_non_finite: usize,
    /// The scan after the stages (cleaned), source frame less its shift.
    pub scan: PointCloud,
    /// The cleaning, when run.
    pub clean: Option<CleanRun>,
    /// The registration, when run.
    pub registration: Option<ScanRegistration>,
    /// The scan → design pose inspection and rebuild used (row-major 4x4).
    pub pose: Option<[f64; 16]>,
    /// The inspection, its parameters as run and its report folder, when run.
    pub inspection: Option<(Inspection, InspectParams, ReportFiles)>,
    /// The as-built model and where it was written, when run.
    pub built: Option<(AsBuilt, PathBuf)>,
    /// Wall time of each stage (s), in the order run.
    pub seconds: Vec<(String, f64)>,
}

/// Runs `file`'s chain on one job: the design read and exported once.
///
/// # Errors
/// The readers', the stages' and the writers' errors.
pub fn run_job(file: &JobFile, progress: &Progress) -> Result<RunOutcome> {
    let mut clock = Clock(Instant::now(), Vec::new());
    let shape = Shape::read(&file.design)?;
    let loaded = read_cloud(&file.scan, &ReadParams { units: file.units, ..Default::default() })?;
    let (scan_points, dropped_non_finite) = (loaded.cloud.len(), loaded.dropped_non_finite);
    let mut job = Job::new(&shape, &file.job)?;
    job.set_scan(loaded.cloud, loaded.warnings.clone());
    clock.mark("read");
    let clean = file.clean.as_ref().map(|c| job.clean(c, progress)).transpose()?;
    clock.mark("clean");
    let registration = file.register.as_ref().map(|r| job.register(r, progress)).transpose()?;
    let pose = registration.as_ref().map(|r| asbuilt_core::transform::to_row_major(&r.alignment.pose));
    clock.mark("register");
    let inspection = file.inspect.as_ref().map(|ip| inspect_and_report(&mut job, file, ip, pose, progress)).transpose()?;
    clock.mark("inspect");
    let built = file.rebuild.as_ref().map(|rq| rebuild_and_write(&mut job, file, rq, pose, progress)).transpose()?;
    clock.mark("rebuild");
    Ok(RunOutcome {
        design: shape.info()?,
        scan_points,
        warnings: loaded.warnings,
        dropped_non_finite,
        scan: job.take_scan().map(|s| s.cloud).unwrap_or_else(|| PointCloud::new(Vec::new())),
        clean,
        pose: pose.or_else(|| file.inspect.as_ref().and_then(|i| i.pose)),
        registration,
        inspection,
        built,
        seconds: clock.1,
    })
}

/// Seconds per stage since the last mark.
struct Clock(Instant, Vec<(String, f64)>);

impl Clock {
    fn mark(&mut self, stage: &str) {
        self.1.push((stage.to_string(), self.0.elapsed().as_secs_f64()));
        self.0 = Instant::now();
    }
}

/// The inspection under the registered pose (or its own) and its report folder `out/report`.
fn inspect_and_report(
    job: &mut Job<'_>,
    file: &JobFile,
    ip: &InspectParams,
    pose: Option<[f64; 16]>,
    progress: &Progress,
) -> Result<(Inspection, InspectParams, ReportFiles)> {
    let ip = InspectParams { pose: pose.or(ip.pose), ..ip.clone() };
    let insp = job.inspect(&ip, progress)?;
    let inputs = vec![InputFile::hash("design", &file.design)?, InputFile::hash("scan", &file.scan)?];
    let parameters = serde_json::to_value(&ip).map_err(|e| asbuilt_core::Error::input("inspect", e.to_string()))?;
    let files =
        job.write_report(&file.out.join("report"), &insp, file.title.clone(), Provenance::now(inputs, parameters), &file.report)?;
    Ok((insp, ip, files))
}

/// The as-built model under the registered pose (or its own), written as `out/asbuilt.step`.
fn rebuild_and_write(
    job: &mut Job<'_>,
    file: &JobFile,
    rq: &RebuildRequest,
    pose: Option<[f64; 16]>,
    progress: &Progress,
) -> Result<(AsBuilt, PathBuf)> {
    let rq = RebuildRequest { pose: pose.or(rq.pose), ..rq.clone() };
    let built = job.rebuild(&rq, progress)?;
    let path = file.out.join("asbuilt.step");
    built.shape.write(&path)?;
    Ok((built, path))
}

impl RunOutcome {
    /// The figures of the run as JSON: registration, deviation, as-built model, seconds.
    pub fn summary(&self) -> Value {
        let mut s = serde_json::json!({
            "design": self.design,
            "scan": { "points": self.scan_points, "dropped_non_finite": self.dropped_non_finite, "warnings": self.warnings },
            "pose": self.pose,
        });
        if let Some(c) = &self.clean {
            s["clean"] = serde_json::json!({ "kept": c.selection.kept_count(), "removed": self.scan_points - c.selection.kept_count() });
        }
        if let Some(r) = &self.registration {
            let a = &r.alignment;
            s["registration"] = serde_json::json!({ "verdict": a.verdict, "reason": a.reason, "rms_mm": a.icp.rms });
        }
        if let Some((insp, ip, files)) = &self.inspection {
            let o = &insp.stats.overall;
            s["deviation"] = serde_json::json!({
                "report": files, "verdict": insp.stats.verdict.label(), "tolerance": ip.stats.tolerance,
                "measured": o.count, "no_data": insp.stats.no_data, "median_mm": o.p50, "rms_mm": o.rms,
                "within_share": o.within_share,
            });
        }
        if let Some((b, path)) = &self.built {
            s["as_built"] = as_built_summary(b, path);
        }
        s["seconds"] = Value::Object(self.seconds.iter().map(|(k, v)| (k.clone(), serde_json::json!(v))).collect());
        s
    }
}

/// The as-built model's figures.
pub fn as_built_summary(built: &AsBuilt, path: &Path) -> Value {
    let rb = &built.report;
    serde_json::json!({
        "file": path,
        "faithful": rb.faithful,
        "valid": rb.check.valid,
        "faces": rb.output.faces,
        "edges": rb.output.edges,
        "design_faces": rb.design.faces,
        "design_edges": rb.design.edges,
        "closed_solids": rb.check.closed_solids,
        "max_gap_mm": rb.max_gap,
        "max_tangent_jump_deg": rb.max_tangent_jump_deg,
        "modeling_error": rb.modeling_error,
        "flagged_faces": rb.faces.iter().filter(|f| f.flag.is_some()).map(|f| f.face + 1).collect::<Vec<_>>(),
        "failures": rb.failures,
    })
}

/// Seconds per stage as a map (for summaries).
pub fn seconds_map(seconds: &[(String, f64)]) -> BTreeMap<String, f64> {
    seconds.iter().cloned().collect()
}
