//! `asbuilt-bench`: the benchmark of shared/DESIGN.md § Testing (separate from the tests).
//!
//! Generates its data deterministically under `--work` (default `target/bench-data`), then runs
//! every measurement in a child process (`asbuilt-bench one JOB ...`, and the Python peers in
//! their own processes), so each peak memory is separate. Peak memory is the growth of VmHWM over
//! VmRSS just before the timed call, after resetting VmHWM (`/proc/self/clear_refs` = 5), read
//! from `/proc/self/status`; it is reported in bytes and as a multiple of the raw array size
//! (N·3·8 bytes). Prints one JSON document and writes it to `--out`.
//!
//! Jobs (N = 1M, and 10M with `--big`):
//! - I/O: binary PLY written by `asbuilt_core::io::write_cloud`, E57 written with the `e57` crate
//!   (independent of asbuilt's own E57 writer), read with `read_cloud`; peers Open3D `read_point_cloud`
//!   and `pye57`; plus repeated reads of the real `pumpAVisualReferenceImage.e57`.
//! - Cleaning on a noisy synthetic surface with 1 % outliers: statistical (k 20, 2σ), radius,
//!   PCA normals (k 20), voxel downsampling; peers the same Open3D calls.
//! - Deviation: points near the generator's machined part against its exact faces; peer Open3D
//!   `RaycastingScene::compute_signed_distance` on the design tessellated at 0.01 mm, and
//!   FreeCAD's `Inspection::Feature` (Debian's FreeCAD as a library) on the first
//!   `--freecad-points` points of the same file, and CloudCompare's `-C2M_DIST` on the same
//!   points and mesh as Open3D; each compared per point with asbuilt's exact distances.
//! - Registration (`--only register`): a ~1M-point scan of the same part (σ 0.02 mm, 2 % outliers,
//!   2 stations) from `--register-poses` seeded random poses with no initial guess: asbuilt's
//!   `register::align` (DesignSamples built once) against Open3D's tutorial pipeline (FPFH +
//!   RANSAC + point-to-plane ICP) on a dense exact sampling of the design; both judged by the
//!   same rotation / centroid error test against the generating pose.
mod rebuild;

use std::collections::HashMap;
use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use asbuilt_core::clean::{
    downsample_voxel, remove_radius_outliers, remove_statistical_outliers, RadiusParams, StatisticalParams, VoxelMode,
    VoxelParams,
};
use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::deviation::{measure, DeviationModel, DeviationParams, EngineParams};
use asbuilt_core::io::{read_cloud, write_cloud, GlobalShift, ReadParams, WriteParams};
use asbuilt_core::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation};
use asbuilt_core::register::{align, AlignParams, DesignSamples};
use asbuilt_core::Progress;
use clap::{Parser, Subcommand};
use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::{json, Value};

type Res<T> = std::result::Result<T, Box<dyn std::error::Error>>;

const SOR_K: usize = 20;
const SOR_STD: f64 = 2.0;
const RADIUS_MM: f64 = 2.0;
const RADIUS_MIN: usize = 4;
const NORMAL_K: usize = 20;
const VOXEL_MM: f64 = 2.0;
const FINE_DEFLECTION_MM: f64 = 0.01;
/// Default poses of the registration benchmark: 100 poses of both tools took more than
/// 10 minutes here (2 shared cores), so the default run does 20; `--register-poses 100` is the
/// issue's full run.
const REGISTER_POSES: usize = 20;
/// Noise σ of the registration scan (mm); success = rotation < 0.01° and centroid < 0.2 σ.
const REGISTER_SIGMA: f64 = 0.02;
const REGISTER_MAX_DEG: f64 = 0.01;
const REGISTER_MAX_SIGMAS: f64 = 0.2;
/// Spacing of the exact design samples given to Open3D as its target cloud (mm). At the scan's
/// own spacing (~0.15 mm, 1.6M points) one ICP iteration of Open3D took 10.8 s instead of 0.9 s
/// (KD-tree build and the denser radius search), which made 100 poses take hours; at 0.5 mm
/// (~150k points, a sixth of the voxel, exact normals) point-to-plane ICP loses nothing on the
/// planes; on curved faces the tangent plane of a sample ~0.25 mm away is off by ~d²/2R
/// (0.016 mm on the Ø4 holes).
const OPEN3D_TARGET_SPACING_MM: f64 = 0.5;
const REAL_E57: &str = "../shared/data/real/e57/pumpAVisualReferenceImage.e57";

#[derive(Parser)]
#[command(name = "asbuilt-bench", about = "AsBuilt benchmark: JSON out, peers in the same run")]
struct Cli {
    /// Directory for the generated data (temporary files).
    #[arg(long, default_value = "target/bench-data")]
    work: PathBuf,
    /// Also write the JSON document here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Add the 10M-point sizes.
    #[arg(long)]
    big: bool,
    /// Override the sizes (comma-separated point counts), e.g. for a quick check.
    #[arg(long, value_delimiter = ',')]
    sizes: Option<Vec<usize>>,
    /// Repetitions of each timed job (asbuilt and peer interleaved); the minimum is reported.
    #[arg(long, default_value_t = 2)]
    reps: usize,
    /// Python with the peers (Open3D, pye57) installed.
    #[arg(long, default_value = "python3")]
    python: String,
    /// Directory of the peer scripts (open3d_jobs.py, pye57_read.py).
    #[arg(long, default_value = "tests/bench")]
    scripts: PathBuf,
    /// The real E57 file read repeatedly.
    #[arg(long, default_value = REAL_E57)]
    real_e57: PathBuf,
    /// Skip the deviation benchmark.
    #[arg(long)]
    no_deviation: bool,
    /// Run only these parts (comma-separated: io, real_e57, clean, deviation, register, rebuild);
    /// default all.
    #[arg(long, value_delimiter = ',')]
    only: Option<Vec<String>>,
    /// Python that imports FreeCAD (the FreeCAD Inspection peer of the deviation job).
    #[arg(long, default_value = "/usr/bin/python3")]
    freecad_python: String,
    /// Points given to FreeCAD Inspection (it does one OCCT extrema query per point; its time
    /// is reported per point); 0 skips it.
    #[arg(long, default_value_t = 2000)]
    freecad_points: usize,
    /// Random poses of the registration benchmark (the same, seeded, for asbuilt and Open3D).
    #[arg(long, default_value_t = REGISTER_POSES)]
    register_poses: usize,
    /// Points of the registration benchmark's scan (about: the generator's spacing is set for it).
    #[arg(long, default_value_t = 1_000_000)]
    register_points: usize,
    /// Points of each case of the rebuild speed job (machined 50 faces, nozzle); 0 skips it.
    #[arg(long, default_value_t = 1_000_000)]
    rebuild_points: usize,
    /// Point spacing = noise σ of the Table 1 nozzle (mm); 0 skips Table 1.
    #[arg(long, default_value_t = 1.0)]
    table1_spacing: f64,
    #[command(subcommand)]
    cmd: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs one measurement in this process and prints its JSON (used by the parent).
    #[command(hide = true)]
    One {
        /// read | sor | radius | normals | normals_default | voxel | deviation | register
        job: String,
        /// Job arguments (files).
        args: Vec<String>,
    },
}

// ---------------------------------------------------------------- memory and timing helpers

fn status_bytes(key: &str) -> Option<u64> {
    let s = fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(key))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Resets VmHWM to the current RSS (Linux `clear_refs` 5); false when not allowed.
fn reset_hwm() -> bool {
    fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// Times `f`, with VmRSS before and VmHWM after (HWM reset first).
fn timed<T>(f: impl FnOnce() -> T) -> (T, Value) {
    let reset = reset_hwm();
    let rss0 = status_bytes("VmRSS:").unwrap_or(0);
    let t = Instant::now();
    let r = f();
    let secs = t.elapsed().as_secs_f64();
    let hwm = status_bytes("VmHWM:").unwrap_or(0);
    (r, json!({"seconds": secs, "rss_before": rss0, "hwm_after": hwm, "hwm_reset": reset}))
}

fn read_mm(path: &Path) -> Res<PointCloud> {
    let p = ReadParams { units: SourceUnits::Millimetre, global_shift: GlobalShift::Off, ..Default::default() };
    Ok(read_cloud(path, &p)?.cloud)
}

// ---------------------------------------------------------------- child jobs

fn run_one(job: &str, args: &[String]) -> Res<Value> {
    let arg = |i: usize| -> Res<&str> { args.get(i).map(String::as_str).ok_or_else(|| format!("{job}: missing argument {i}").into()) };
    let prog = Progress::new();
    let mut v = match job {
        "read" => {
            let path = PathBuf::from(arg(0)?);
            let p = ReadParams { units: SourceUnits::Millimetre, global_shift: GlobalShift::Off, ..Default::default() };
            let (r, mut m) = timed(|| read_cloud(&path, &p));
            let l = r?;
            m["points"] = json!(l.cloud.len());
            m["records"] = json!(l.records);
            m
        }
        "read_repeat" => {
            let path = PathBuf::from(arg(0)?);
            let reps: usize = arg(1)?.parse()?;
            let p = ReadParams::default();
            let mut times = Vec::new();
            let mut n = 0;
            let (_, mut m) = timed(|| -> Res<()> {
                for _ in 0..reps {
                    let t = Instant::now();
                    let l = read_cloud(&path, &p)?;
                    times.push(t.elapsed().as_secs_f64());
                    n = l.cloud.len();
                }
                Ok(())
            });
            m["points"] = json!(n);
            m["times"] = json!(times);
            m
        }
        "sor" => {
            let c = read_mm(Path::new(arg(0)?))?;
            let (r, mut m) = timed(|| -> Res<usize> {
                let nb = Neighbourhoods::build(&c.points, &NeighbourParams { k: SOR_K, radius: None }, &prog)?;
                let s = remove_statistical_outliers(&c.points, &nb, &StatisticalParams { k: SOR_K, std_ratio: SOR_STD }, &prog)?;
                Ok(s.kept_count())
            });
            m["kept"] = json!(r?);
            m["points"] = json!(c.len());
            m
        }
        "radius" => {
            let c = read_mm(Path::new(arg(0)?))?;
            let (r, mut m) = timed(|| -> Res<usize> {
                // NeighbourParams needs k >= 1: the 1-NN lists are built too (small next to the radius lists).
                let nb = Neighbourhoods::build(&c.points, &NeighbourParams { k: 1, radius: Some(RADIUS_MM) }, &prog)?;
                let s = remove_radius_outliers(&c.points, &nb, &RadiusParams { min_neighbours: RADIUS_MIN })?;
                Ok(s.kept_count())
            });
            m["kept"] = json!(r?);
            m["points"] = json!(c.len());
            m
        }
        "normals" | "normals_default" => {
            let c = read_mm(Path::new(arg(0)?))?;
            let params = if job == "normals" {
                NormalParams { k: NORMAL_K, orientation: Orientation::None, smoothing_passes: 0, ..Default::default() }
            } else {
                NormalParams { k: NORMAL_K, ..Default::default() }
            };
            let (r, mut m) = timed(|| -> Res<usize> {
                let nb = Neighbourhoods::build(&c.points, &NeighbourParams { k: NORMAL_K, radius: None }, &prog)?;
                let n = estimate_normals(&c.points, &nb, &params, &prog)?;
                Ok(n.normals.len())
            });
            m["normals"] = json!(r?);
            m["points"] = json!(c.len());
            m
        }
        "voxel" => {
            let c = read_mm(Path::new(arg(0)?))?;
            let (r, mut m) = timed(|| -> Res<usize> {
                let v = downsample_voxel(&c.points, &VoxelParams { size: VOXEL_MM, mode: VoxelMode::Centroid }, &prog)?;
                Ok(v.points.len())
            });
            m["voxels"] = json!(r?);
            m["points"] = json!(c.len());
            m
        }
        "deviation" => {
            let c = read_mm(Path::new(arg(0)?))?;
            let out = PathBuf::from(arg(1)?);
            let t = Instant::now();
            let design = machined_design(None)?;
            let design_secs = t.elapsed().as_secs_f64();
            let params = DeviationParams::default();
            let (model, build) = timed(|| DeviationModel::new(&design, &params.engine));
            let model = model?;
            let (r, mut m) = timed(|| measure(&model, &c.points, &params, &prog));
            let r = r?;
            let mut w = BufWriter::new(fs::File::create(&out)?);
            for d in &r.distance {
                w.write_all(&d.to_le_bytes())?;
            }
            w.flush()?;
            m["points"] = json!(c.len());
            m["no_data"] = json!(r.distance.iter().filter(|d| d.is_nan()).count());
            m["model_build"] = build;
            m["design_export_seconds"] = json!(design_secs);
            m["faces"] = json!(design.faces.len());
            m["triangles"] = json!(model.triangle_count());
            m
        }
        "rebuild" => rebuild::speed_job(arg(0)?, arg(1)?.parse()?, Path::new(arg(2)?))?,
        "rebuild_table1" => rebuild::table1_job(arg(0)?.parse()?, arg(1)?.parse()?)?,
        "rebuild_face" => rebuild::face_job(Path::new(arg(0)?))?,
        "register" => {
            // Design-frame points (every station, outliers included) and the generating poses
            // (scan frame → design frame); each pose's scan is truth⁻¹ · points, made untimed
            // in a buffer allocated once, then aligned with no initial guess.
            let design_pts = read_mm(Path::new(arg(0)?))?.points;
            let poses = read_poses(Path::new(arg(1)?))?;
            let t = Instant::now();
            let design = machined_design(None)?;
            let design_secs = t.elapsed().as_secs_f64();
            let (model, model_build) = timed(|| DeviationModel::new(&design, &EngineParams::default()));
            let model = model?;
            let params = AlignParams::default();
            let (samples, samples_build) = timed(|| DesignSamples::new(&design, &params.coarse, &prog));
            let samples = samples?;
            let mut scan = design_pts.clone();
            let mut per = Vec::with_capacity(poses.len());
            for (k, truth) in poses.iter().enumerate() {
                let inv = truth.inverse();
                for (s, p) in scan.iter_mut().zip(&design_pts) {
                    *s = inv * p;
                }
                let (r, m) = timed(|| align(&model, &samples, &scan, &params, &Progress::new()));
                let r = r?;
                let peak = m["hwm_after"].as_f64().zip(m["rss_before"].as_f64()).map(|(h, r)| h - r);
                eprintln!("asbuilt-bench: register pose {k}: {:?} in {:.2} s", r.verdict, m["seconds"].as_f64().unwrap_or(f64::NAN));
                per.push(json!({"seconds": m["seconds"], "peak_extra_bytes": peak, "hwm_after": m["hwm_after"],
                    "verdict": r.verdict, "pose": row_major(&r.pose), "score": r.score, "rms": r.icp.rms,
                    "overlap": r.icp.overlap, "weak_motions": r.icp.weak.len(), "alternatives": r.alternatives.len(),
                    "hypotheses": r.hypotheses, "reason": r.reason}));
            }
            json!({"points": design_pts.len(), "poses": per, "model_build": model_build, "design_samples_build": samples_build,
                "design_samples": samples.samples.len(), "voxel": samples.voxel, "design_export_seconds": design_secs,
                "faces": design.faces.len(), "hwm_reset": reset_hwm()})
        }
        _ => return Err(format!("unknown job {job}").into()),
    };
    v["threads"] = json!(rayon_threads());
    Ok(v)
}

// ---------------------------------------------------------------- registration helpers

/// Row-major 4x4 of a pose.
fn row_major(p: &Isometry3<f64>) -> Vec<f64> {
    let m = p.to_homogeneous();
    (0..16).map(|i| m[(i / 4, i % 4)]).collect()
}

/// A pose from a row-major 4x4 (the rotation made orthonormal: Open3D's matrices are close
/// to it already).
fn from_row_major(v: &[f64]) -> Option<Isometry3<f64>> {
    if v.len() != 16 || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let r = Matrix3::from_fn(|i, j| v[4 * i + j]);
    let q = UnitQuaternion::from_matrix(&r);
    Some(Isometry3::from_parts(Translation3::new(v[3], v[7], v[11]), q))
}

/// The poses file: a list of {"quaternion": [w, x, y, z], "translation": [x, y, z], "matrix": [16]}.
fn read_poses(path: &Path) -> Res<Vec<Isometry3<f64>>> {
    let v: Value = serde_json::from_str(&fs::read_to_string(path)?)?;
    let f = |x: &Value, i: usize| x.get(i).and_then(Value::as_f64).ok_or("poses: bad number");
    v.as_array()
        .ok_or("poses: not a list")?
        .iter()
        .map(|p| -> Res<Isometry3<f64>> {
            let (q, t) = (&p["quaternion"], &p["translation"]);
            let q = UnitQuaternion::from_quaternion(Quaternion::new(f(q, 0)?, f(q, 1)?, f(q, 2)?, f(q, 3)?));
            Ok(Isometry3::from_parts(Translation3::new(f(t, 0)?, f(t, 1)?, f(t, 2)?), q))
        })
        .collect()
}

/// A uniformly random rotation (a normalised 4D Gaussian) and a translation uniform in
/// [-max_mm, max_mm] per axis.
fn random_pose(rng: &mut ChaCha8Rng, max_mm: f64) -> Isometry3<f64> {
    let g = Normal::new(0.0, 1.0).expect("sigma");
    let q = Quaternion::new(g.sample(rng), g.sample(rng), g.sample(rng), g.sample(rng));
    let t = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * max_mm;
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_quaternion(q))
}

/// Rotation error (degrees) of `est` against `truth`, and the displacement (mm) of the scan
/// centroid between them (`centroid` in the design frame: truth⁻¹ · centroid in the scan).
fn pose_error(est: &Isometry3<f64>, truth: &Isometry3<f64>, centroid: &Point3<f64>) -> (f64, f64) {
    let c_scan = truth.inverse() * centroid;
    ((est.rotation.inverse() * truth.rotation).angle().to_degrees(), (est * c_scan - centroid).norm())
}

/// Exact samples of the design's faces at about one per `spacing`² of area, with outward
/// normals, as a binary PLY with normals (Open3D's target cloud). Returns the count.
fn write_design_cloud(path: &Path, design: &asbuilt_core::design::Design, spacing: f64) -> Res<usize> {
    let density = 1.0 / (spacing * spacing);
    let out: Vec<(Point3<f64>, Vector3<f64>)> = design.faces.iter().flat_map(|f| f.sample_by_area(density, 3)).collect();
    let mut w = BufWriter::new(fs::File::create(path)?);
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty double nx\nproperty double ny\nproperty double nz\nend_header\n",
        out.len()
    )?;
    for (p, n) in &out {
        for c in [p.x, p.y, p.z, n.x, n.y, n.z] {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    w.flush()?;
    Ok(out.len())
}

fn design_bbox(design: &asbuilt_core::design::Design) -> (Vector3<f64>, Vector3<f64>) {
    let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    for v in design.faces.iter().filter_map(|f| f.mesh.as_ref()).flat_map(|m| &m.vertices) {
        lo = lo.inf(&v.coords);
        hi = hi.sup(&v.coords);
    }
    (lo, hi)
}

/// The registration case: the 50-face machined part, undeformed, noise σ, 2 stations, no
/// targets, the generator's outliers (0.5 % far, 0.5 % near, 1 % clustered), at `spacing`.
fn register_case(spacing: f64) -> Res<asbuilt_synth::CaseParams> {
    let mut p = bench_case()?;
    p.deformation.amplitude = 0.0;
    p.scan.noise_sigma = REGISTER_SIGMA;
    p.scan.stations = 2;
    p.scan.targets = 0;
    p.scan.spacing = spacing;
    Ok(p)
}

fn quantile(sorted: &[f64], q: f64) -> Value {
    if sorted.is_empty() {
        return Value::Null;
    }
    json!(sorted[((sorted.len() - 1) as f64 * q).round() as usize])
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.retain(|x| x.is_finite());
    v.sort_by(f64::total_cmp);
    v
}

/// Per-pose errors and the summary of one tool's run (`per` = its "poses" list).
fn register_summary(per: &[Value], truths: &[Isometry3<f64>], centroid: &Point3<f64>) -> (Value, Vec<bool>) {
    let (mut deg, mut mm, mut secs, mut peaks, mut right) = (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (p, truth) in per.iter().zip(truths) {
        let est = p["pose"].as_array().and_then(|a| from_row_major(&a.iter().filter_map(Value::as_f64).collect::<Vec<_>>()));
        let (d, m) = est.map_or((f64::NAN, f64::NAN), |e| pose_error(&e, truth, centroid));
        deg.push(d);
        mm.push(m);
        right.push(d < REGISTER_MAX_DEG && m < REGISTER_MAX_SIGMAS * REGISTER_SIGMA);
        secs.push(p["seconds"].as_f64().unwrap_or(f64::NAN));
        peaks.push(p["peak_extra_bytes"].as_f64().unwrap_or(f64::NAN));
    }
    let ok = right.iter().filter(|&&r| r).count();
    let pick = |v: &[f64], sel: &dyn Fn(usize) -> bool| sorted(v.iter().enumerate().filter(|(i, _)| sel(*i)).map(|(_, x)| *x).collect());
    let errs = |sel: &dyn Fn(usize) -> bool| {
        let (d, m) = (pick(&deg, sel), pick(&mm, sel));
        json!({"poses": d.len(), "median_rotation_deg": quantile(&d, 0.5), "max_rotation_deg": d.last(),
            "median_translation_mm": quantile(&m, 0.5), "max_translation_mm": m.last()})
    };
    let s = sorted(secs.clone());
    let p = sorted(peaks);
    let n = per.len();
    (
        json!({"poses": n, "succeeded": ok, "success_rate": if n > 0 { json!(ok as f64 / n as f64) } else { Value::Null },
            "seconds_per_pose": {"median": quantile(&s, 0.5), "p90": quantile(&s, 0.9), "min": s.first(), "max": s.last(),
                "total": s.iter().sum::<f64>()},
            "peak_extra_bytes_max": p.last(), "peak_extra_bytes_median": quantile(&p, 0.5),
            "errors_all": errs(&|_| true), "errors_successful": errs(&|i| right[i]),
            "per_pose": {"rotation_deg": deg.iter().map(|x| json!(x)).collect::<Vec<_>>(),
                "translation_mm": mm.iter().map(|x| json!(x)).collect::<Vec<_>>(),
                "seconds": secs.iter().map(|x| json!(x)).collect::<Vec<_>>()}}),
        right,
    )
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// The generator's machined block with 15 more chamfered through holes Ø4 (50 faces: the
/// issue's "machined part with 50+ faces"); everything else as the preset.
fn bench_case() -> Res<asbuilt_synth::CaseParams> {
    let mut case = asbuilt_synth::CaseParams::preset("machined")?;
    if let asbuilt_synth::params::DesignParams::Machined(m) = &mut case.design {
        for (x, y) in [(-46.0, -26.0), (-46.0, -8.0), (-46.0, 8.0), (-46.0, 26.0), (-22.0, -26.0), (-22.0, -8.0), (-22.0, 8.0),
            (-22.0, 26.0), (-8.0, -26.0), (-8.0, -8.0), (-8.0, 8.0), (-8.0, 26.0), (20.0, -26.0), (20.0, -8.0), (20.0, 8.0)]
        {
            m.holes.push(asbuilt_synth::params::Hole { x, y, diameter: 4.0, depth: 0.0 });
        }
    }
    case.name = "machined_50_faces".into();
    Ok(case)
}

/// The benchmark case's design as `asbuilt_synth::generate` exports it (`deflection` None), or
/// tessellated at another deflection.
fn machined_design(deflection: Option<f64>) -> Res<asbuilt_core::design::Design> {
    let case = bench_case()?;
    let shape = asbuilt_synth::design::build_design(&case.design)?;
    let options = asbuilt_occt::ExportOptions {
        mesh_deflection: deflection.unwrap_or(case.scan.mesh_deflection),
        mesh_angle: case.scan.mesh_angle,
        ..asbuilt_occt::ExportOptions::default()
    };
    asbuilt_occt::export_design(&shape, &options).map_err(|e| format!("export_design: {}", e.message).into())
}

// ---------------------------------------------------------------- data generation

/// Height field z = 5 sin(x/40) cos(y/30) on a jittered 1 mm grid, N(0, 0.05) noise along z,
/// and 1 % outliers uniform in the box widened by ±30 mm in z. Deterministic (seed 42).
fn surface(n: usize) -> Vec<Point3<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let noise = Normal::new(0.0, 0.05).expect("sigma");
    let n_out = n / 100;
    let n_surf = n - n_out;
    let side = (n_surf as f64).sqrt().ceil() as usize;
    let h = |x: f64, y: f64| 5.0 * (x / 40.0).sin() * (y / 30.0).cos();
    let mut pts = Vec::with_capacity(n);
    for i in 0..n_surf {
        let (gx, gy) = ((i % side) as f64, (i / side) as f64);
        let x = gx + rng.random_range(-0.3..0.3);
        let y = gy + rng.random_range(-0.3..0.3);
        pts.push(Point3::new(x, y, h(x, y) + noise.sample(&mut rng)));
    }
    let ext = side as f64;
    for _ in 0..n_out {
        let x = rng.random_range(0.0..ext);
        let y = rng.random_range(0.0..ext);
        pts.push(Point3::new(x, y, h(x, y) + rng.random_range(-30.0..30.0)));
    }
    pts
}

fn write_e57(path: &Path, pts: &[Point3<f64>]) -> Res<()> {
    use e57::{E57Writer, Record, RecordDataType, RecordName, RecordValue};
    let tmp = path.with_extension("e57.tmp");
    {
        let mut w = E57Writer::from_file(&tmp, "asbuilt-bench-e57")?;
        let dt = RecordDataType::Double { min: None, max: None };
        let proto = vec![
            Record { name: RecordName::CartesianX, data_type: dt.clone() },
            Record { name: RecordName::CartesianY, data_type: dt.clone() },
            Record { name: RecordName::CartesianZ, data_type: dt },
        ];
        let mut pc = w.add_pointcloud("asbuilt-bench-scan0", proto)?;
        for p in pts {
            // E57 is in metres.
            pc.add_point(vec![
                RecordValue::Double(p.x / 1000.0),
                RecordValue::Double(p.y / 1000.0),
                RecordValue::Double(p.z / 1000.0),
            ])?;
        }
        pc.finalize()?;
        w.finalize()?;
    }
    fs::rename(&tmp, path)?;
    Ok(())
}

/// Points near the machined part: area-weighted samples of its tessellation, offset along the
/// triangle normal by N(0, 0.3 mm). Deterministic (seed 7).
fn machined_points(design: &asbuilt_core::design::Design, n: usize) -> Vec<Point3<f64>> {
    let mut tris: Vec<[Point3<f64>; 3]> = Vec::new();
    for f in &design.faces {
        if let Some(m) = &f.mesh {
            for t in &m.triangles {
                tris.push([m.vertices[t[0] as usize], m.vertices[t[1] as usize], m.vertices[t[2] as usize]]);
            }
        }
    }
    let mut cum = Vec::with_capacity(tris.len());
    let mut total = 0.0;
    for t in &tris {
        total += 0.5 * (t[1] - t[0]).cross(&(t[2] - t[0])).norm();
        cum.push(total);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let off = Normal::new(0.0, 0.3).expect("sigma");
    (0..n)
        .map(|_| {
            let a = rng.random_range(0.0..total);
            let i = cum.partition_point(|&c| c < a).min(tris.len() - 1);
            let t = &tris[i];
            let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let p = t[0] + (t[1] - t[0]) * u + (t[2] - t[0]) * v;
            let nrm = (t[1] - t[0]).cross(&(t[2] - t[0]));
            let nrm = if nrm.norm() > 0.0 { nrm.normalize() } else { Vector3::z() };
            p + nrm * off.sample(&mut rng)
        })
        .collect()
}

/// Writes the tessellation of every face as one binary PLY mesh, vertices welded on a 1e-6 mm grid.
fn write_mesh_ply(path: &Path, design: &asbuilt_core::design::Design) -> Res<(usize, usize)> {
    let mut verts: Vec<Point3<f64>> = Vec::new();
    let mut map: HashMap<[i64; 3], u32> = HashMap::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    for f in &design.faces {
        let Some(m) = &f.mesh else { continue };
        let ids: Vec<u32> = m
            .vertices
            .iter()
            .map(|p| {
                let key = [(p.x * 1e6).round() as i64, (p.y * 1e6).round() as i64, (p.z * 1e6).round() as i64];
                *map.entry(key).or_insert_with(|| {
                    verts.push(*p);
                    (verts.len() - 1) as u32
                })
            })
            .collect();
        for t in &m.triangles {
            let (a, b, c) = (ids[t[0] as usize], ids[t[1] as usize], ids[t[2] as usize]);
            if a != b && b != c && a != c {
                // Design meshes are counter-clockwise seen from outside (orientation applied).
                faces.push([a, b, c]);
            }
        }
    }
    let mut w = BufWriter::new(fs::File::create(path)?);
    write!(
        w,
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        verts.len(),
        faces.len()
    )?;
    for p in &verts {
        for c in [p.x, p.y, p.z] {
            w.write_all(&c.to_le_bytes())?;
        }
    }
    for t in &faces {
        w.write_all(&[3u8])?;
        for &i in t {
            w.write_all(&(i as i32).to_le_bytes())?;
        }
    }
    w.flush()?;
    Ok((verts.len(), faces.len()))
}

fn write_ply_points(path: &Path, pts: Vec<Point3<f64>>) -> Res<()> {
    let wp = WriteParams { overwrite: true, ..Default::default() };
    write_cloud(path, &PointCloud::new(pts), &wp)?;
    Ok(())
}

// ---------------------------------------------------------------- orchestration

struct Runner {
    exe: PathBuf,
    python: String,
    scripts: PathBuf,
    reps: usize,
    open3d: Option<String>,
    pye57: Option<String>,
}

fn last_json(out: &[u8]) -> Option<Value> {
    String::from_utf8_lossy(out).lines().rev().find_map(|l| serde_json::from_str::<Value>(l.trim()).ok().filter(Value::is_object))
}

fn run_cmd(mut c: Command) -> Value {
    match c.output() {
        Ok(o) if o.status.success() => last_json(&o.stdout).unwrap_or_else(|| json!({"error": "no JSON on stdout"})),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            let tail: String = err.lines().rev().take(5).collect::<Vec<_>>().into_iter().rev().collect::<Vec<_>>().join(" | ");
            json!({"error": format!("exit {:?}: {tail}", o.status.code())})
        }
        Err(e) => json!({"error": e.to_string()}),
    }
}

impl Runner {
    fn ours(&self, job: &str, args: &[&str]) -> Value {
        let mut c = Command::new(&self.exe);
        c.arg("one").arg(job).args(args);
        run_cmd(c)
    }
    fn py(&self, script: &str, args: &[&str]) -> Value {
        let mut c = Command::new(&self.python);
        c.arg(self.scripts.join(script)).args(args);
        run_cmd(c)
    }
    /// Runs ours and the peer `reps` times, interleaved, and keeps the fastest of each.
    fn pair(&self, job: &str, args: &[&str], peer: Option<(&str, Vec<&str>)>) -> (Value, Option<Value>) {
        let mut best: Option<Value> = None;
        let mut best_peer: Option<Value> = None;
        let mut all = Vec::new();
        let mut all_peer = Vec::new();
        for _ in 0..self.reps.max(1) {
            let v = self.ours(job, args);
            all.push(v["seconds"].clone());
            keep_best(&mut best, v);
            if let Some((script, pargs)) = &peer {
                let v = self.py(script, pargs);
                all_peer.push(v["seconds"].clone());
                keep_best(&mut best_peer, v);
            }
        }
        let mut b = best.unwrap_or(Value::Null);
        b["all_seconds"] = json!(all);
        b["loadavg_after"] = json!(loadavg());
        let bp = best_peer.map(|mut v| {
            v["all_seconds"] = json!(all_peer);
            v
        });
        (b, bp)
    }
}

fn keep_best(best: &mut Option<Value>, v: Value) {
    let s = v["seconds"].as_f64();
    let better = match (best.as_ref().and_then(|b| b["seconds"].as_f64()), s) {
        (_, None) => best.is_none(),
        (None, Some(_)) => true,
        (Some(a), Some(b)) => b < a,
    };
    if better {
        *best = Some(v);
    }
}

/// Adds rates and memory multiples to a measurement.
fn enrich(v: &mut Value, n: usize, file_bytes: Option<u64>) {
    let Some(s) = v["seconds"].as_f64() else { return };
    let raw = (n * 24) as f64;
    v["points_per_s"] = json!(n as f64 / s);
    v["us_per_point"] = json!(s * 1e6 / n as f64);
    if let Some(b) = file_bytes {
        v["mb_per_s"] = json!(b as f64 / 1e6 / s);
    }
    if let (Some(h), Some(r)) = (v["hwm_after"].as_f64(), v["rss_before"].as_f64()) {
        v["peak_extra_bytes"] = json!(h - r);
        v["peak_multiple_of_raw"] = json!((h - r) / raw);
        v["peak_total_multiple_of_raw"] = json!(h / raw);
    }
}

fn ratio(a: &Value, b: &Option<Value>) -> Value {
    match (a["seconds"].as_f64(), b.as_ref().and_then(|b| b["seconds"].as_f64())) {
        (Some(x), Some(y)) if y > 0.0 => json!(x / y),
        _ => Value::Null,
    }
}

fn probe(python: &str, module: &str) -> Option<String> {
    let o = Command::new(python)
        .args(["-c", &format!("import {module} as m; v = getattr(m, '__version__', '?'); print(v if isinstance(v, str) else getattr(v, '__version__', '?'))")])
        .output()
        .ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn loadavg() -> String {
    fs::read_to_string("/proc/loadavg").unwrap_or_default().trim().to_string()
}

fn run_all(cli: &Cli) -> Res<Value> {
    let started = Instant::now();
    let load_start = loadavg();
    fs::create_dir_all(&cli.work)?;
    let work = fs::canonicalize(&cli.work)?;
    let mut notes: Vec<String> = vec![
        "each measurement runs in its own process (asbuilt-bench one JOB, python SCRIPT JOB); peak = VmHWM after − VmRSS before the timed call, VmHWM reset via /proc/self/clear_refs; multiples are of the raw array N·3·8 bytes".into(),
        "files are read from the page cache (written just before); times are the minimum over the repetitions, all listed in all_seconds".into(),
        "ratio = asbuilt seconds / peer seconds (< 1: asbuilt faster)".into(),
        "the synthetic E57 (double cartesian, one scan) is written with the e57 crate directly, independent of asbuilt's own writer".into(),
        "asbuilt cleaning times include building its neighbourhoods (kNN / radius lists), as Open3D's calls include their KD-tree searches".into(),
        format!("normals: asbuilt 'normals' = plain PCA (orientation none, no smoothing) to match Open3D estimate_normals(KNN {NORMAL_K}); 'normals_default' = asbuilt defaults (1 smoothing pass + consistent orientation), no peer"),
    ];
    let runner = Runner {
        exe: std::env::current_exe()?,
        python: cli.python.clone(),
        scripts: fs::canonicalize(&cli.scripts).unwrap_or(cli.scripts.clone()),
        reps: cli.reps,
        open3d: probe(&cli.python, "open3d"),
        pye57: probe(&cli.python, "pye57"),
    };
    if runner.open3d.is_none() {
        notes.push(format!("peer open3d not installed for {}: skipped", cli.python));
    }
    if runner.pye57.is_none() {
        notes.push(format!("peer pye57 not installed for {}: skipped", cli.python));
    }
    let o3d = runner.open3d.is_some();
    let pe57 = runner.pye57.is_some();
    let sizes = cli.sizes.clone().unwrap_or_else(|| if cli.big { vec![1_000_000, 10_000_000] } else { vec![1_000_000] });

    let mut io = Vec::new();
    let mut clean = Vec::new();
    let part = |name: &str| cli.only.as_ref().is_none_or(|o| o.iter().any(|x| x == name));
    for &n in sizes.iter().filter(|_| part("io") || part("clean")) {
        eprintln!("asbuilt-bench: data for N = {n}");
        let ply = work.join(format!("surface_{n}.ply"));
        let e57 = work.join(format!("surface_{n}.e57"));
        let pts = surface(n);
        if !e57.exists() {
            write_e57(&e57, &pts)?;
        }
        write_ply_points(&ply, pts)?;
        let (plys, e57s) = (ply.to_string_lossy().to_string(), e57.to_string_lossy().to_string());
        for (fmt, file, peer_name) in [("ply", &plys, "open3d"), ("e57", &e57s, "pye57")].into_iter().filter(|_| part("io")) {
            eprintln!("asbuilt-bench: read {fmt} N = {n}");
            let bytes = fs::metadata(file)?.len();
            let peer = match fmt {
                "ply" if o3d => Some(("open3d_jobs.py", vec!["read", file.as_str()])),
                "e57" if pe57 => Some(("pye57_read.py", vec![file.as_str(), "1"])),
                _ => None,
            };
            let (mut a, mut p) = runner.pair("read", &[file], peer);
            enrich(&mut a, n, Some(bytes));
            if let Some(p) = p.as_mut() {
                enrich(p, n, Some(bytes));
            }
            io.push(json!({"format": fmt, "n": n, "file_bytes": bytes, "raw_bytes": n * 24,
                "asbuilt": a, peer_name: p.clone().unwrap_or(json!("skipped: not installed")),
                "ratio_vs_peer": ratio(&a, &p)}));
        }
        let jobs: [(&str, Vec<&str>, &str); 5] = [
            ("sor", vec!["sor", plys.as_str(), "20", "2.0"], "statistical outlier removal k=20 std=2"),
            ("radius", vec!["radius", plys.as_str(), "4", "2.0"], "radius outlier removal r=2 mm, >= 4 other points (Open3D nb_points=4)"),
            ("normals", vec!["normals", plys.as_str(), "20"], "normals kNN 20, PCA"),
            ("normals_default", vec![], "normals kNN 20, asbuilt defaults (smoothing + consistent orientation)"),
            ("voxel", vec!["voxel", plys.as_str(), "2.0"], "voxel downsampling 2 mm, centroids"),
        ];
        for (job, pargs, what) in jobs.into_iter().filter(|_| part("clean")) {
            eprintln!("asbuilt-bench: {job} N = {n}");
            let peer = (o3d && !pargs.is_empty()).then(|| ("open3d_jobs.py", pargs.clone()));
            let has_peer = peer.is_some();
            let (mut a, mut p) = runner.pair(job, &[&plys], peer);
            enrich(&mut a, n, None);
            if let Some(p) = p.as_mut() {
                enrich(p, n, None);
            }
            let peer_v = match (&p, pargs.is_empty(), has_peer) {
                (Some(p), _, _) => p.clone(),
                (None, true, _) => json!("no peer for this job"),
                _ => json!("skipped: not installed"),
            };
            clean.push(json!({"job": job, "what": what, "n": n, "asbuilt": a, "open3d": peer_v, "ratio_vs_open3d": ratio(&a, &p)}));
        }
    }

    // Real E57, repeated reads.
    let mut real = Value::Null;
    if !part("real_e57") {
    } else if cli.real_e57.exists() {
        eprintln!("asbuilt-bench: real E57");
        let f = fs::canonicalize(&cli.real_e57)?.to_string_lossy().to_string();
        let reps = "10";
        let peer = pe57.then(|| ("pye57_read.py", vec![f.as_str(), reps]));
        let (a, p) = runner.pair("read_repeat", &[&f, reps], peer);
        let per = |v: &Value| -> Value {
            let ts: Vec<f64> = v["times"].as_array().map(|a| a.iter().filter_map(Value::as_f64).collect()).unwrap_or_default();
            let min = ts.iter().copied().fold(f64::INFINITY, f64::min);
            if ts.is_empty() { Value::Null } else { json!(min) }
        };
        let (am, pm) = (per(&a), p.as_ref().map(per).unwrap_or(Value::Null));
        let bytes = fs::metadata(&f)?.len();
        let r = match (am.as_f64(), pm.as_f64()) {
            (Some(x), Some(y)) => json!(x / y),
            _ => Value::Null,
        };
        let n = a["points"].as_u64().unwrap_or(0);
        real = json!({"file": f, "file_bytes": bytes, "valid_points": n, "reads": 10,
            "asbuilt_min_read_seconds": am, "asbuilt_points_per_s": am.as_f64().map(|s| n as f64 / s),
            "asbuilt_mb_per_s": am.as_f64().map(|s| bytes as f64 / 1e6 / s),
            "pye57_min_read_seconds": pm, "ratio_vs_pye57": r,
            "asbuilt": a, "pye57": p.unwrap_or(json!("skipped: not installed"))});
    } else {
        notes.push(format!("real E57 {} not found: skipped", cli.real_e57.display()));
    }

    // Deviation.
    let mut dev = Vec::new();
    if !cli.no_deviation && part("deviation") {
        eprintln!("asbuilt-bench: machined part");
        let t = Instant::now();
        let case = asbuilt_synth::generate(&bench_case()?, 1)?;
        let gen_secs = t.elapsed().as_secs_f64();
        let mesh = work.join("machined_fine_0.01mm.ply");
        let t = Instant::now();
        let fine = machined_design(Some(FINE_DEFLECTION_MM))?;
        let (nv, nt) = write_mesh_ply(&mesh, &fine)?;
        let fine_secs = t.elapsed().as_secs_f64();
        let fine_sag = mesh_sag(&fine)?;
        let brep = work.join("machined_design.brep");
        asbuilt_synth::design::build_design(&bench_case()?.design)?
            .write(&brep)
            .map_err(|e| format!("write {}: {}", brep.display(), e.message))?;
        let freecad = (cli.freecad_points > 0).then(|| probe_freecad(&cli.freecad_python)).flatten();
        let cloudcompare = probe_cloudcompare();
        if cloudcompare.is_none() {
            notes.push("peer CloudCompare (`CloudCompare -SILENT`) not installed: skipped (Debian package cloudcompare)".into());
        } else {
            notes.push(format!("CloudCompare -C2M_DIST gets the same points and the same {FINE_DEFLECTION_MM} mm mesh as Open3D; its seconds are its own distance timers, without file loading"));
        }
        if cli.freecad_points > 0 && freecad.is_none() {
            notes.push(format!("peer FreeCAD Inspection: `import FreeCAD, Inspection` fails for {}: skipped", cli.freecad_python));
        }
        notes.push(format!("deviation: points are area-weighted samples of the machined design's tessellation (generate(machined + 15 holes, 1), {} faces) offset along the triangle normal by N(0, 0.3 mm); the child rebuilds the same design (build_design + export_design with generate's options) untimed; Open3D gets the design tessellated at {FINE_DEFLECTION_MM} mm ({nv} vertices, {nt} triangles, welded), float32; Open3D's error is against asbuilt's exact distances", case.design.faces.len()));
        for &n in &sizes {
            eprintln!("asbuilt-bench: deviation N = {n}");
            let pf = work.join(format!("machined_points_{n}.ply"));
            write_ply_points(&pf, machined_points(&case.design, n))?;
            let pfs = pf.to_string_lossy().to_string();
            let ours_out = work.join(format!("dist_asbuilt_{n}.f64"));
            let peer_out = work.join(format!("dist_open3d_{n}.f32"));
            let (oo, po) = (ours_out.to_string_lossy().to_string(), peer_out.to_string_lossy().to_string());
            let ms = mesh.to_string_lossy().to_string();
            let peer = o3d.then(|| ("open3d_jobs.py", vec!["raycast", ms.as_str(), pfs.as_str(), po.as_str()]));
            let (mut a, mut p) = runner.pair("deviation", &[&pfs, &oo], peer);
            enrich(&mut a, n, None);
            let mut accuracy = Value::Null;
            if let Some(p) = p.as_mut() {
                enrich(p, n, None);
                accuracy = compare(&ours_out, &peer_out).unwrap_or_else(|e| json!({"error": e.to_string()}));
            }
            let total_ratio = match (
                a["seconds"].as_f64().zip(a["model_build"]["seconds"].as_f64()),
                p.as_ref().and_then(|p| p["seconds"].as_f64().zip(p["build"]["seconds"].as_f64())),
            ) {
                (Some((x, xb)), Some((y, yb))) => json!((x + xb) / (y + yb)),
                _ => Value::Null,
            };
            // FreeCAD Inspection on the first points of the same file (once: it is slow and
            // its time per point does not depend on n), per point against ours.
            let mut fc = json!("skipped: not installed");
            let mut fc_ratio = Value::Null;
            let mut fc_error = Value::Null;
            if let (Some(version), true) = (&freecad, n == sizes[0]) {
                let count = cli.freecad_points.min(n).to_string();
                let fc_out = work.join("dist_freecad.f64");
                let fos = fc_out.to_string_lossy().to_string();
                let mut c = Command::new(&cli.freecad_python);
                c.arg(runner.scripts.join("freecad_inspection.py"))
                    .args(["inspect", &brep.to_string_lossy(), &pfs, &count, &fos]);
                let mut v = run_cmd(c);
                v["freecad_version"] = json!(version);
                if let (Some(fs_), Some(np)) = (v["seconds"].as_f64(), v["points"].as_u64()) {
                    let fc_per = fs_ / np as f64;
                    v["seconds_per_point"] = json!(fc_per);
                    if let Some(ours) = a["seconds"].as_f64() {
                        fc_ratio = json!((ours / n as f64) / fc_per);
                    }
                    fc_error = compare_f64_prefix(&ours_out, &fc_out).unwrap_or_else(|e| json!({"error": e.to_string()}));
                }
                fc = v;
            }
            let (cc, cc_ratio) = match &cloudcompare {
                Some(version) => {
                    let mut v = cloudcompare_c2m(&pf, &mesh, &work.join("dist_cloudcompare.asc"), &ours_out);
                    v["version"] = json!(version);
                    let r = a["seconds"].as_f64().zip(v["seconds"].as_f64()).map(|(x, y)| x / y);
                    (v, json!(r))
                }
                None => (json!("skipped: not installed"), Value::Null),
            };
            dev.push(json!({"n": n, "design_faces": case.design.faces.len(), "generate_seconds": gen_secs,
                "cloudcompare_c2m": cc, "ratio_vs_cloudcompare_c2m": cc_ratio,
                "freecad_inspection": fc, "ratio_per_point_vs_freecad_inspection": fc_ratio,
                "freecad_difference_vs_asbuilt": fc_error,
                "fine_mesh": {"deflection_mm": FINE_DEFLECTION_MM, "vertices": nv, "triangles": nt, "export_seconds": fine_secs,
                    "max_sag_mm": fine_sag},
                "asbuilt": a, "open3d": p.clone().unwrap_or(json!("skipped: not installed")),
                "ratio_vs_open3d_query": ratio(&a, &p), "ratio_vs_open3d_build_plus_query": total_ratio,
                "open3d_error_vs_exact": accuracy}));
        }
    }

    // Registration: scan → design with no initial guess from random poses.
    let mut reg = Value::Null;
    if part("register") && cli.register_poses > 0 {
        reg = register_bench(cli, &runner, &work, &mut notes)?;
    }

    // Reverse modeling: speed per stage, and seed 001's Table 1.
    let mut rebuild_part = Value::Null;
    if part("rebuild") {
        let mut speed = Vec::new();
        for case in ["machined", "nozzle"].into_iter().filter(|_| cli.rebuild_points > 0) {
            eprintln!("asbuilt-bench: rebuild {case}, {} points", cli.rebuild_points);
            let out = work.join(format!("asbuilt_{case}.step"));
            let mut v = runner.ours("rebuild", &[case, &cli.rebuild_points.to_string(), &out.to_string_lossy()]);
            v["peak_extra_bytes"] = json!(v["hwm_after"].as_f64().zip(v["rss_before"].as_f64()).map(|(h, r)| h - r));
            v["peak_over_raw"] = json!(v["peak_extra_bytes"].as_f64().zip(v["raw_bytes"].as_f64()).map(|(p, r)| p / r));
            speed.push(v);
        }
        let table1 = if cli.table1_spacing > 0.0 {
            let scans: Vec<Value> = rebuild::TABLE_1_SEEDS
                .iter()
                .map(|seed| {
                    eprintln!("asbuilt-bench: rebuild table 1 (nozzle, spacing = sigma = {} mm, scan {seed})", cli.table1_spacing);
                    runner.ours("rebuild_table1", &[&cli.table1_spacing.to_string(), &seed.to_string()])
                })
                .collect();
            json!({"worst": rebuild::table1_worst(&scans), "scans": scans})
        } else {
            Value::Null
        };
        // One planar face of the bent part: ours against FreeCAD's approxSurface.
        eprintln!("asbuilt-bench: rebuild one face against FreeCAD approxSurface");
        let mut face = runner.ours("rebuild_face", &[&work.to_string_lossy()]);
        if let (Some(pf), Some(cf)) = (face["points_file"].as_str(), face["clean_file"].as_str()) {
            let mut c = Command::new(&cli.freecad_python);
            c.arg(runner.scripts.join("freecad_approx.py")).args(["approx", pf, cf]);
            let fc = run_cmd(c);
            let ours = face["seconds"].as_f64();
            let ratio = |k: &str| fc[k]["seconds"].as_f64().zip(ours).map(|(f, o)| o / f);
            let (rd, rb) = (ratio("default"), ratio("best"));
            face["time_ratio_vs_freecad_default"] = json!(rd);
            face["time_ratio_vs_freecad_best"] = json!(rb);
            face["freecad"] = fc;
        }
        rebuild_part = json!({"speed": speed, "table1": table1, "face_vs_freecad": face, "target_seconds": 20.0});
    }

    Ok(json!({
        "benchmark": "asbuilt-bench",
        "machine": {
            "cores": rayon_threads(),
            "cpu": fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| s.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())),
            "loadavg_start": load_start,
            "loadavg_end": loadavg(),
            "OPENBLAS_CORETYPE": std::env::var("OPENBLAS_CORETYPE").ok(),
        },
        "peers": {"python": cli.python, "open3d": runner.open3d, "pye57": runner.pye57},
        "sizes": sizes,
        "reps": cli.reps,
        "io": io,
        "real_e57": real,
        "clean": clean,
        "deviation": dev,
        "register": reg,
        "rebuild": rebuild_part,
        "notes": notes,
        "wall_seconds": started.elapsed().as_secs_f64(),
    }))
}

/// The registration part: the scan (design frame), the poses and Open3D's design cloud are
/// written under `work`; ours and Open3D's pipeline each run every pose in one child process.
fn register_bench(cli: &Cli, runner: &Runner, work: &Path, notes: &mut Vec<String>) -> Res<Value> {
    eprintln!("asbuilt-bench: registration case");
    let t = Instant::now();
    // The generator's count goes as 1 / spacing²: a small trial run sets the spacing.
    let trial_spacing = 1.0;
    let trial = asbuilt_synth::generate(&register_case(trial_spacing)?, 11)?;
    let trial_n: usize = trial.scan.stations.iter().map(|s| s.truth.measured.len()).sum();
    let spacing = trial_spacing * (trial_n as f64 / cli.register_points as f64).sqrt();
    let case = asbuilt_synth::generate(&register_case(spacing)?, 11)?;
    let gen_secs = t.elapsed().as_secs_f64();
    let design_pts: Vec<Point3<f64>> = case.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect();
    let per_station: Vec<usize> = case.scan.stations.iter().map(|s| s.truth.measured.len()).collect();
    let n = design_pts.len();
    let centroid = Point3::from(design_pts.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n as f64);
    let scan_file = work.join("register_scan.ply");
    write_ply_points(&scan_file, design_pts)?;
    let (lo, hi) = design_bbox(&case.design);
    let size = (hi - lo).max();
    let diagonal = (hi - lo).norm();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let truths: Vec<Isometry3<f64>> = (0..cli.register_poses).map(|_| random_pose(&mut rng, size)).collect();
    let poses_file = work.join(format!("register_poses_{}.json", truths.len()));
    let poses_json: Vec<Value> = truths
        .iter()
        .map(|p| {
            let q = p.rotation.quaternion();
            json!({"quaternion": [q.w, q.i, q.j, q.k], "translation": [p.translation.x, p.translation.y, p.translation.z],
                "matrix": row_major(p)})
        })
        .collect();
    fs::write(&poses_file, serde_json::to_string(&poses_json)?)?;
    let cloud_file = work.join("register_design_cloud.ply");
    let t = Instant::now();
    let cloud_n = write_design_cloud(&cloud_file, &case.design, OPEN3D_TARGET_SPACING_MM)?;
    let cloud_secs = t.elapsed().as_secs_f64();
    let (sf, pf, cf) = (scan_file.to_string_lossy().to_string(), poses_file.to_string_lossy().to_string(), cloud_file.to_string_lossy().to_string());

    eprintln!("asbuilt-bench: register {} poses, {n} points (asbuilt)", truths.len());
    let mut ours = runner.ours("register", &[&sf, &pf]);
    ours["loadavg_after"] = json!(loadavg());
    let voxel = ours["voxel"].as_f64().unwrap_or(diagonal / 50.0);
    let empty = Vec::new();
    let ours_per = ours["poses"].as_array().unwrap_or(&empty).clone();
    let (mut ours_sum, ours_right) = register_summary(&ours_per, &truths, &centroid);
    let verdicts: Vec<&str> = ours_per.iter().map(|p| p["verdict"].as_str().unwrap_or("?")).collect();
    let count = |v: &str| verdicts.iter().filter(|&&x| x == v).count();
    let wrong_success = verdicts.iter().zip(&ours_right).filter(|(v, r)| **v == "success" && !**r).count();
    let right_not_success = verdicts.iter().zip(&ours_right).filter(|(v, r)| **v != "success" && **r).count();
    ours_sum["verdicts"] = json!({"success": count("success"), "ambiguous": count("ambiguous"), "failed": count("failed")});
    ours_sum["wrong_pose_reported_success"] = json!(wrong_success);
    ours_sum["right_pose_not_reported_success"] = json!(right_not_success);
    ours_sum["per_pose"]["verdict"] = json!(verdicts);
    ours_sum["per_pose"]["reason"] = json!(ours_per.iter().map(|p| p["reason"].clone()).collect::<Vec<_>>());
    for k in ["model_build", "design_samples_build", "design_samples", "voxel", "design_export_seconds", "faces", "threads", "error"] {
        if !ours[k].is_null() {
            ours_sum[k] = ours[k].clone();
        }
    }
    ours_sum["loadavg_after"] = ours["loadavg_after"].clone();
    if let Some(p) = ours_per.iter().zip(&ours_right).find(|(p, r)| !**r && p["verdict"] != "failed") {
        ours_sum["first_unsuccessful_pose_reason"] = p.0["reason"].clone();
    }

    let mut peer = json!("skipped: not installed");
    let mut time_ratio = Value::Null;
    if runner.open3d.is_some() {
        eprintln!("asbuilt-bench: register {} poses, {n} points (Open3D)", truths.len());
        let mut o = runner.py("open3d_jobs.py", &["register", &sf, &cf, &pf, &voxel.to_string(), "1"]);
        o["loadavg_after"] = json!(loadavg());
        let per = o["poses"].as_array().unwrap_or(&empty).clone();
        let (mut s, right) = register_summary(&per, &truths, &centroid);
        let fit = |sel: bool| sorted(per.iter().zip(&right).filter(|(_, r)| **r == sel).filter_map(|(p, _)| p["fitness"].as_f64()).collect());
        let (fr, fw) = (fit(true), fit(false));
        s["fitness"] = json!({"note": "Open3D's only verdict is its ICP fitness (share of source points within the ICP threshold) and inlier RMSE: no success/failure",
            "min_of_right_poses": fr.first(), "max_of_wrong_poses": fw.last(), "median_of_wrong_poses": quantile(&fw, 0.5)});
        let stage = |k: &str| sorted(per.iter().filter_map(|p| p[k].as_f64()).collect());
        s["stage_seconds_median"] = json!({"preprocess": quantile(&stage("preprocess_seconds"), 0.5),
            "ransac": quantile(&stage("ransac_seconds"), 0.5), "icp": quantile(&stage("icp_seconds"), 0.5)});
        s["per_pose"]["fitness"] = json!(per.iter().map(|p| p["fitness"].clone()).collect::<Vec<_>>());
        for k in ["version", "design_build", "design_points", "design_down_points", "error", "seed_note"] {
            if !o[k].is_null() {
                s[k] = o[k].clone();
            }
        }
        s["loadavg_after"] = o["loadavg_after"].clone();
        time_ratio = match (ours_sum["seconds_per_pose"]["median"].as_f64(), s["seconds_per_pose"]["median"].as_f64()) {
            (Some(a), Some(b)) if b > 0.0 => json!(a / b),
            _ => Value::Null,
        };
        peer = s;
    }
    let full = truths.len() >= 100;
    notes.push(format!(
        "register: {} poses (default {REGISTER_POSES}: 100 poses of both tools take more than 10 min on 2 cores{}); each tool runs all poses once in one process (no repetitions), ours first; seconds per pose exclude the design's preprocessing (asbuilt: DeviationModel + DesignSamples, Open3D: the target's voxel_down_sample + normals + FPFH), reported apart; peak = the largest VmHWM − VmRSS over the poses, each pose's scan made before the reset",
        truths.len(),
        if full { "" } else { "; `--register-poses 100` for the issue's full run" }
    ));
    notes.push(format!("register: success = rotation error < {REGISTER_MAX_DEG}° and the scan centroid within {REGISTER_MAX_SIGMAS} σ = {:.4} mm of where the generating pose puts it, the same test for both tools", REGISTER_MAX_SIGMAS * REGISTER_SIGMA));
    Ok(json!({
        "case": {"design": "machined part + 15 holes (bench_case, 50 faces), undeformed", "faces": case.design.faces.len(),
            "noise_sigma_mm": REGISTER_SIGMA, "stations": per_station.len(), "points_per_station": per_station, "points": n,
            "spacing_mm": spacing, "outliers": "generator defaults: 0.5 % far, 0.5 % near-surface, 1 % clustered",
            "generate_seconds": gen_secs, "bbox_size_mm": [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z],
            "poses": truths.len(), "pose_seed": 5, "max_translation_mm_per_axis": size,
            "rotation": "uniform (normalised 4D Gaussian quaternion)", "voxel_mm": voxel},
        "open3d_target": {"points": cloud_n, "file": cf, "write_seconds": cloud_secs,
            "spacing_mm": OPEN3D_TARGET_SPACING_MM,
            "what": "exact samples of the design's faces (one per spacing² of area, outward normals from the NURBS); coarser than the scan (~0.15 mm) because at the scan's spacing (1.6M points) Open3D's ICP was ~10x slower per iteration (10.8 s vs 0.9 s measured) and 100 poses would have taken hours"},
        "open3d_pipeline": "its 'Global registration' tutorial: voxel_down_sample(v); estimate_normals(hybrid 2v, 30); compute_fpfh_feature(hybrid 5v, 100); registration_ransac_based_on_feature_matching(mutual_filter True, 1.5v, PointToPoint, 3, [EdgeLength(0.9), Distance(1.5v)], RANSACConvergenceCriteria(100000, 0.999)); registration_icp(full scan, full target cloud, 0.4v, point-to-plane, default criteria); v = the same voxel as asbuilt's",
        "asbuilt": ours_sum,
        "open3d": peer,
        "ratio_median_seconds_vs_open3d": time_ratio,
    }))
}

/// CloudCompare's version when its command line runs here (Qt offscreen, no display needed).
fn probe_cloudcompare() -> Option<String> {
    let o = Command::new("CloudCompare").env("QT_QPA_PLATFORM", "offscreen").args(["-SILENT", "-AUTO_SAVE", "OFF"]).output().ok()?;
    o.status.success().then(|| {
        let v = Command::new("dpkg-query").args(["-W", "-f=${Version}", "cloudcompare"]).output().ok();
        v.map(|v| String::from_utf8_lossy(&v.stdout).trim().to_string()).filter(|v| !v.is_empty()).unwrap_or("?".into())
    })
}

/// CloudCompare `-C2M_DIST` (signed cloud-to-mesh distances) of `points` to `mesh`, the
/// distances saved as ASCII and compared with asbuilt's (`ours`). The time is CloudCompare's
/// own for the distance computation (its `[computeApproxDistances]` and `[ComputeDistances]`
/// timers), not its file loading; `process_seconds` is the whole run.
fn cloudcompare_c2m(points: &Path, mesh: &Path, out: &Path, ours: &Path) -> Value {
    let t = Instant::now();
    let o = Command::new("CloudCompare")
        .env("QT_QPA_PLATFORM", "offscreen")
        .args(["-SILENT", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "ASC", "-PREC", "12", "-O"])
        .arg(points)
        .arg("-O")
        .arg(mesh)
        .args(["-C2M_DIST", "-SAVE_CLOUDS", "FILE"])
        .arg(out)
        .output();
    let process = t.elapsed().as_secs_f64();
    let o = match o {
        Ok(o) if o.status.success() => o,
        Ok(o) => return json!({"error": format!("exit {:?}: {}", o.status.code(), String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or(""))}),
        Err(e) => return json!({"error": e.to_string()}),
    };
    let log = String::from_utf8_lossy(&o.stdout);
    let timer = |key: &str| -> f64 {
        log.lines()
            .filter(|l| l.contains(key))
            .filter_map(|l| l.split("Time:").nth(1)?.trim().trim_end_matches('.').trim_end_matches('s').trim().parse::<f64>().ok())
            .sum()
    };
    let seconds = timer("[computeApproxDistances]") + timer("[ComputeDistances]");
    let d: Vec<f64> = match fs::read_to_string(out) {
        Ok(text) => text.lines().filter_map(|l| l.split_whitespace().nth(3)?.parse::<f64>().ok()).collect(),
        Err(e) => return json!({"error": format!("{}: {e}", out.display())}),
    };
    let _ = fs::remove_file(out);
    let error = compare_values(ours, &d).unwrap_or_else(|e| json!({"error": e.to_string()}));
    json!({"peer": "cloudcompare_c2m", "seconds": seconds, "process_seconds": process, "points": d.len(), "error_vs_exact": error})
}

/// FreeCAD's version when `python` imports FreeCAD and its Inspection module.
fn probe_freecad(python: &str) -> Option<String> {
    let o = Command::new(python)
        .args(["-c", "import sys; sys.path.append('/usr/lib/freecad-python3/lib'); import FreeCAD, Inspection; print('.'.join(FreeCAD.Version()[:3]))"])
        .output()
        .ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).lines().last().unwrap_or("?").trim().to_string())
}

/// |FreeCAD − asbuilt| over the points FreeCAD measured (the first ones of `ours`), both f64;
/// FreeCAD's NaN (no distance within its search radius) are counted apart.
fn compare_f64_prefix(ours: &Path, freecad: &Path) -> Res<Value> {
    let read = |p: &Path| -> Res<Vec<f64>> {
        Ok(fs::read(p)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect())
    };
    let (a, b) = (read(ours)?, read(freecad)?);
    let (mut max, mut both, mut missing) = (0.0f64, 0usize, 0usize);
    for (x, y) in a.iter().zip(&b) {
        match (x.is_finite(), y.is_finite()) {
            (true, true) => {
                both += 1;
                max = max.max((x - y).abs());
            }
            (true, false) => missing += 1,
            _ => {}
        }
    }
    Ok(json!({"points_compared": both, "max_abs_difference_mm": max, "freecad_no_distance_where_asbuilt_has_one": missing,
        "note": "FreeCAD stores points as float32: differences up to ~1e-5 mm are its rounding"}))
}

/// Largest exact distance from the tessellation's triangle centroids and edge midpoints to the
/// exact faces: how far the mesh given to the peer is from the design.
fn mesh_sag(design: &asbuilt_core::design::Design) -> Res<f64> {
    let model = DeviationModel::new(design, &Default::default())?;
    let mut worst = 0.0f64;
    for f in &design.faces {
        let Some(m) = &f.mesh else { continue };
        for t in &m.triangles {
            let [a, b, c] = t.map(|k| m.vertices[k as usize]);
            for q in [Point3::from((a.coords + b.coords + c.coords) / 3.0), nalgebra::center(&a, &b), nalgebra::center(&b, &c), nalgebra::center(&c, &a)] {
                if let Some(cp) = model.closest_point(&q, 1.0) {
                    worst = worst.max(cp.distance.abs());
                }
            }
        }
    }
    Ok(worst)
}

fn compare(ours: &Path, peer: &Path) -> Res<Value> {
    let b: Vec<f64> = fs::read(peer)?.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64).collect();
    compare_values(ours, &b)
}

/// |peer − asbuilt| per point (asbuilt's f64 distances in `ours`, input order).
fn compare_values(ours: &Path, b: &[f64]) -> Res<Value> {
    let a: Vec<f64> = fs::read(ours)?.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    if a.len() != b.len() {
        return Err(format!("length {} vs {}", a.len(), b.len()).into());
    }
    let mut err: Vec<f64> = a.iter().zip(b).filter(|(x, y)| x.is_finite() && y.is_finite()).map(|(x, y)| (x - y).abs()).collect();
    let sign = a.iter().zip(b).filter(|(x, y)| x.is_finite() && y.is_finite() && x.abs() > 1e-3 && x.signum() != y.signum()).count();
    let same_sign = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite() && (x.abs() <= 1e-3 || x.signum() == y.signum()))
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f64, f64::max);
    err.sort_by(f64::total_cmp);
    let q = |f: f64| err.get(((err.len() as f64 - 1.0) * f) as usize).copied();
    Ok(json!({"compared": err.len(), "max_abs_mm": err.last(), "p99_abs_mm": q(0.99), "median_abs_mm": q(0.5),
        "sign_disagreements": sign, "max_abs_mm_where_signs_agree": same_sign}))
}

fn main() {
    let cli = Cli::parse();
    let result = match &cli.cmd {
        Some(Cmd::One { job, args }) => run_one(job, args),
        None => run_all(&cli),
    };
    match result {
        Ok(v) => {
            let s = serde_json::to_string_pretty(&v).expect("json");
            if cli.cmd.is_none() {
                if let Some(out) = &cli.out {
                    if let Some(d) = out.parent() {
                        let _ = fs::create_dir_all(d);
                    }
                    if let Err(e) = fs::write(out, &s) {
                        eprintln!("asbuilt-bench: cannot write {}: {e}", out.display());
                    }
                }
                println!("{s}");
            } else {
                println!("{}", serde_json::to_string(&v).expect("json"));
            }
        }
        Err(e) => {
            eprintln!("asbuilt-bench: {e}");
            std::process::exit(1);
        }
    }
}
