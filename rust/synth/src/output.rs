//! Writing a case to a folder.
//!
//! | file | content |
//! |---|---|
//! | `design.step`, `design.brep` | the design part |
//! | `deformed.step` | the deformed part: faces interpolating S + d n, rebuilt and sewn (see [`crate::deformed`]; fit errors and gaps in `truth.json`) |
//! | `station_NN.ply` | one per station, points in the station (scanner) frame, binary PLY, with scalars `kind face target distance noise` |
//! | `scan.ply` | all stations in the scan frame (`pose_in_scan` applied), scalars `station kind face target distance noise u v` |
//! | `truth.csv` | one row per point of every station: measured and noise-free design-frame points, normal, (u, v), distance, noise, kind |
//! | `truth.json` | case, seed, parameters, field, poses, origins, targets, summary statistics |
//!
//! `kind`: 0 surface, 1 target, 2 far outlier, 3 near-surface outlier, 4 cluster outlier.
//! `distance` is the true signed distance of the noise-free point from the design along the
//! outward normal at (u, v) of face `face` (NaN for far and cluster outliers).
use std::fmt::Write as _;
use std::path::Path;

use asbuilt_core::cloud::{PointCloud, Station};
use asbuilt_core::io::{write_cloud, WriteParams};
use asbuilt_core::transform::to_row_major;
use serde::Serialize;

use crate::scan::{PointKind, StationScan};
use crate::{Error, Result, SynthCase};

/// `truth.json`.
#[derive(Serialize)]
pub struct TruthJson<'a> {
    /// Format version of this file.
    pub version: u32,
    /// Case name.
    pub case: &'a str,
    /// Seed.
    pub seed: u64,
    /// All parameters (defaults filled in).
    pub params: &'a crate::CaseParams,
    /// The deformation field.
    pub deformation: &'a crate::DeformationField,
    /// Row-major 4x4, scan frame → design frame.
    pub scan_pose: [f64; 16],
    /// Per station.
    pub stations: Vec<StationJson<'a>>,
    /// Sphere targets (design frame).
    pub targets: &'a [crate::Target],
    /// Bounding box of the design tessellation [min, max].
    pub bbox: [[f64; 3]; 2],
    /// Number of design faces.
    pub faces: usize,
    /// Kind codes used in the per-point files.
    pub kinds: [(&'static str, u8); 5],
    /// Totals over all stations.
    pub summary: Summary,
    /// Deformed CAD fit, when built.
    pub deformed_cad: Option<&'a crate::deformed::DeformedReport>,
}

/// One station in `truth.json`.
#[derive(Serialize)]
pub struct StationJson<'a> {
    /// Station name (also the PLY file stem).
    pub name: String,
    /// Scanner origin, design frame (mm).
    pub origin: [f64; 3],
    /// Row-major 4x4, station → design frame.
    pub pose: [f64; 16],
    /// Row-major 4x4, station → scan frame.
    pub pose_in_scan: [f64; 16],
    /// Statistics of its points.
    pub stats: Summary,
    /// Targets with at least one point in this station.
    pub targets_seen: Vec<usize>,
    /// Its blobs of cluster outliers (centre in the design frame, offset, σ, points), in the
    /// order of their index (the per-point blob index is in memory only, `PointTruth::blob`).
    pub blobs: &'a [crate::Blob],
}

/// Point counts and distance statistics.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// All points.
    pub points: usize,
    /// Surface points.
    pub surface: usize,
    /// Target points.
    pub target: usize,
    /// Far outliers.
    pub far_outliers: usize,
    /// Near-surface outliers.
    pub near_outliers: usize,
    /// Cluster outliers.
    pub cluster_outliers: usize,
    /// Smallest true distance d of surface points (mm).
    pub distance_min: f64,
    /// Largest true distance d of surface points (mm).
    pub distance_max: f64,
    /// RMS of d over surface points (mm).
    pub distance_rms: f64,
    /// RMS of the noise over surface and target points (mm).
    pub noise_rms: f64,
    /// Surface points per face (index = face id).
    pub per_face: Vec<usize>,
}

impl Summary {
    fn of(stations: &[&StationScan], faces: usize) -> Summary {
        let mut s = Summary {
            distance_min: f64::INFINITY,
            distance_max: f64::NEG_INFINITY,
            per_face: vec![0; faces],
            ..Default::default()
        };
        let (mut d2, mut e2, mut ne) = (0.0, 0.0, 0usize);
        for st in stations {
            let t = &st.truth;
            s.points += t.len();
            for i in 0..t.len() {
                match t.kind[i] {
                    PointKind::Surface => {
                        s.surface += 1;
                        s.distance_min = s.distance_min.min(t.distance[i]);
                        s.distance_max = s.distance_max.max(t.distance[i]);
                        d2 += t.distance[i] * t.distance[i];
                        if let Some(c) = usize::try_from(t.face[i]).ok().and_then(|f| s.per_face.get_mut(f)) {
                            *c += 1;
                        }
                    }
                    PointKind::Target => s.target += 1,
                    PointKind::FarOutlier => s.far_outliers += 1,
                    PointKind::NearOutlier => s.near_outliers += 1,
                    PointKind::ClusterOutlier => s.cluster_outliers += 1,
                }
                if matches!(t.kind[i], PointKind::Surface | PointKind::Target) {
                    e2 += t.noise[i] * t.noise[i];
                    ne += 1;
                }
            }
        }
        if s.surface > 0 {
            s.distance_rms = (d2 / s.surface as f64).sqrt();
        } else {
            s.distance_min = 0.0;
            s.distance_max = 0.0;
        }
        if ne > 0 {
            s.noise_rms = (e2 / ne as f64).sqrt();
        }
        s
    }
}

fn codes(st: &StationScan) -> [(&'static str, Vec<f64>); 5] {
    let t = &st.truth;
    [
        ("kind", t.kind.iter().map(|k| f64::from(k.code())).collect()),
        ("face", t.face.iter().map(|&f| f64::from(f)).collect()),
        ("target", t.target.iter().map(|&f| f64::from(f)).collect()),
        ("distance", t.distance.clone()),
        ("noise", t.noise.clone()),
    ]
}

fn ply_params() -> WriteParams {
    WriteParams { overwrite: true, ..WriteParams::default() }
}

/// Writes every file of the table in the module doc into `dir` (created if missing).
pub(crate) fn write_case(case: &SynthCase, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let occt = |op: &'static str| move |e: asbuilt_occt::OcctError| Error::Occt { op, message: e.message };
    case.shape.write(dir.join("design.step")).map_err(occt("write design.step"))?;
    case.shape.write(dir.join("design.brep")).map_err(occt("write design.brep"))?;
    if let Some(d) = &case.deformed_shape {
        d.write(dir.join("deformed.step")).map_err(occt("write deformed.step"))?;
    }
    let scan = &case.scan;
    // One file per station, in its own frame.
    for st in &scan.stations {
        let mut cloud = PointCloud::new(st.points.clone());
        cloud.normals = Some(st.truth.normal.iter().map(|n| st.pose.inverse_transform_vector(n)).collect());
        cloud.scalars = codes(st).into_iter().map(|(n, v)| (n.to_string(), v)).collect();
        cloud.stations = vec![Station { name: st.name.clone(), pose: st.pose, range: 0..st.points.len() }];
        write_cloud(dir.join(format!("{}.ply", st.name)), &cloud, &ply_params())?;
    }
    // All stations in the scan frame.
    let mut all = PointCloud::new(Vec::new());
    all.stations.clear();
    let mut station_col = Vec::new();
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    let (mut us, mut vs) = (Vec::new(), Vec::new());
    for (s, st) in scan.stations.iter().enumerate() {
        let start = all.points.len();
        all.points.extend(st.points.iter().map(|p| st.pose_in_scan * p));
        station_col.extend(std::iter::repeat_n(s as f64, st.points.len()));
        for (k, (name, v)) in codes(st).into_iter().enumerate() {
            if cols.len() <= k {
                cols.push((name.to_string(), Vec::new()));
            }
            cols[k].1.extend(v);
        }
        us.extend(st.truth.uv.iter().map(|uv| uv[0]));
        vs.extend(st.truth.uv.iter().map(|uv| uv[1]));
        all.stations.push(Station { name: st.name.clone(), pose: st.pose_in_scan, range: start..all.points.len() });
    }
    all.scalars = std::iter::once(("station".to_string(), station_col))
        .chain(cols)
        .chain([("u".to_string(), us), ("v".to_string(), vs)])
        .collect();
    write_cloud(dir.join("scan.ply"), &all, &ply_params())?;

    write_text(&dir.join("truth.csv"), &truth_csv(case))?;
    let json = serde_json::to_string_pretty(&truth_json(case)).map_err(|e| Error::Design(format!("truth.json: {e}")))?;
    write_text(&dir.join("truth.json"), &json)
}

/// The `truth.json` content.
pub(crate) fn truth_json(case: &SynthCase) -> TruthJson<'_> {
    let nf = case.design.faces.len();
    let scan = &case.scan;
    let stations = scan
        .stations
        .iter()
        .map(|st| {
            let mut seen: Vec<usize> =
                st.truth.target.iter().filter_map(|&t| usize::try_from(t).ok()).collect();
            seen.sort_unstable();
            seen.dedup();
            StationJson {
                name: st.name.clone(),
                origin: st.origin.into(),
                pose: to_row_major(&st.pose),
                pose_in_scan: to_row_major(&st.pose_in_scan),
                stats: Summary::of(&[st], nf),
                targets_seen: seen,
                blobs: &st.blobs,
            }
        })
        .collect();
    TruthJson {
        version: 1,
        case: &case.params.name,
        seed: case.seed,
        params: &case.params,
        deformation: &scan.field,
        scan_pose: to_row_major(&scan.scan_pose),
        stations,
        targets: &scan.targets,
        bbox: scan.bbox,
        faces: nf,
        kinds: [("surface", 0), ("target", 1), ("far_outlier", 2), ("near_outlier", 3), ("cluster_outlier", 4)],
        summary: Summary::of(&scan.stations.iter().collect::<Vec<_>>(), nf),
        deformed_cad: case.deformed.as_ref(),
    }
}

fn truth_csv(case: &SynthCase) -> String {
    let mut out = String::from(
        "station,index,kind,face,target,u,v,distance,noise,x,y,z,clean_x,clean_y,clean_z,nx,ny,nz\n",
    );
    for (s, st) in case.scan.stations.iter().enumerate() {
        let t = &st.truth;
        for i in 0..t.len() {
            let (m, c, n) = (t.measured[i], t.clean[i], t.normal[i]);
            // `{}` on f64 prints the shortest string that parses back to the same value.
            let _ = writeln!(
                out,
                "{s},{i},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                t.kind[i].code(),
                t.face[i],
                t.target[i],
                t.uv[i][0],
                t.uv[i][1],
                t.distance[i],
                t.noise[i],
                m.x,
                m.y,
                m.z,
                c.x,
                c.y,
                c.z,
                n.x,
                n.y,
                n.z
            );
        }
    }
    out
}

/// Writes `text` atomically (temporary sibling, then rename).
fn write_text(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, text).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}
