//! Scan simulation on an exported design: stations, visibility, deformation, noise, outliers,
//! sphere targets and the overall pose. Pure Rust on [`Design`] data (no OCCT).
//!
//! Per station, every face is sampled uniformly by area on its tessellation (a face of area A
//! gets `floor(A / spacing² + U)` candidates; triangle by cumulative area, uniform barycentric
//! point), the barycentric (u, v) is mapped to the exact NURBS point S(u, v) and outward normal
//! n (flipped when [`DesignFace::reversed`]), and the candidate is kept when (u, v) lies inside
//! the trimmed face (the tessellation overhangs the trim by its chord sag along concave
//! boundaries such as holes, and a point there would have a foot off the face) and the scanner
//! sees it (see [`Visibility`]). The as-built point is `p = S + d(S) n`, the measured one
//! `p + e n` with `e ~ N(0, σ²)`. Then sphere targets (not deformed) are sampled the same way
//! and the outliers are added. Every random draw comes from a ChaCha8 stream keyed by
//! (seed, purpose, station, face), so the result does not depend on the thread count.
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, UnitSphere};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use asbuilt_core::design::{Design, DesignFace};
use asbuilt_core::deviation::trim::TrimRegion;

use crate::bvh::TriangleBvh;
use crate::field::DeformationField;
use crate::params::CaseParams;
use crate::{Error, Result};

/// What a scan point is, in the truth.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum PointKind {
    /// A point of the (deformed) part: `face`, `uv`, `distance` and `noise` are set.
    Surface = 0,
    /// A point on a sphere target: `target` and `noise` are set (`distance` = 0).
    Target = 1,
    /// Scattered far outlier: no face, `distance` NaN.
    FarOutlier = 2,
    /// Near-surface outlier: a surface point moved 1 mm+ along its normal; `distance` is the
    /// true signed distance along that normal (d + offset), `noise` 0.
    NearOutlier = 3,
    /// Point of a gaussian blob off the surface (a bird, a cable, a passer-by; `cluster_offset`,
    /// `cluster_sigma`): no face, `distance` NaN; its blob in [`PointTruth::blob`].
    ClusterOutlier = 4,
}

impl PointKind {
    /// Code written to the PLY/CSV `kind` column.
    pub fn code(self) -> u8 {
        self as u8
    }
    /// True for the three outlier kinds.
    pub fn is_outlier(self) -> bool {
        matches!(self, PointKind::FarOutlier | PointKind::NearOutlier | PointKind::ClusterOutlier)
    }
}

/// Ground truth of every point of one station (structure of arrays, same order as the points).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointTruth {
    /// Kind of each point.
    pub kind: Vec<PointKind>,
    /// Source design face (MapShapes index), -1 when none.
    pub face: Vec<i32>,
    /// Source sphere target, -1 when none.
    pub target: Vec<i32>,
    /// (u, v) on the face's NURBS (`Design::faces[face].surface`); for a target (polar,
    /// azimuth) angles on its sphere; NaN when none.
    pub uv: Vec<[f64; 2]>,
    /// True signed distance (mm) of the noise-free point from the design along `normal` at
    /// `uv` (d(S) for a surface point); NaN when undefined (far and cluster outliers).
    pub distance: Vec<f64>,
    /// Noise added along `normal` (mm).
    pub noise: Vec<f64>,
    /// Outward unit normal at the foot point (design frame); zero when none.
    pub normal: Vec<Vector3<f64>>,
    /// Noise-free point (design frame).
    pub clean: Vec<Point3<f64>>,
    /// Measured point in the design frame (= `pose * points[i]`).
    pub measured: Vec<Point3<f64>>,
    /// Index of a cluster outlier's blob in [`StationScan::blobs`], -1 for every other point.
    pub blob: Vec<i32>,
}

impl PointTruth {
    fn push(&mut self, s: &Sample) {
        self.kind.push(s.kind);
        self.face.push(s.face);
        self.target.push(s.target);
        self.uv.push(s.uv);
        self.distance.push(s.distance);
        self.noise.push(s.noise);
        self.normal.push(s.normal);
        self.clean.push(s.clean);
        self.measured.push(s.measured);
        self.blob.push(s.blob);
    }
    /// Number of points.
    pub fn len(&self) -> usize {
        self.kind.len()
    }
    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.kind.is_empty()
    }
    /// Number of points of `kind`.
    pub fn count(&self, kind: PointKind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }
}

/// One scanner set-up.
#[derive(Clone, Debug, PartialEq)]
pub struct StationScan {
    /// `station_00`, `station_01`, ...
    pub name: String,
    /// Scanner origin in the design frame (mm).
    pub origin: Point3<f64>,
    /// Maps station (scanner) coordinates into the design frame: `pose = scan_pose * pose_in_scan`.
    pub pose: Isometry3<f64>,
    /// Maps station coordinates into the scan frame (the frame of the registered scan).
    pub pose_in_scan: Isometry3<f64>,
    /// Measured points in the station frame.
    pub points: Vec<Point3<f64>>,
    /// Truth per point.
    pub truth: PointTruth,
    /// The station's blobs of cluster outliers, in the order of [`PointTruth::blob`].
    pub blobs: Vec<Blob>,
}

/// One gaussian blob of cluster outliers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// Centre in the design frame (mm).
    pub centre: [f64; 3],
    /// Distance of the centre from the surface point it was placed over, along that point's
    /// outward normal (mm).
    pub offset: f64,
    /// Distance of the centre from the design's tessellation (mm): the offset, or less where
    /// the normal meets the part again (see `cluster_clearance`).
    pub clearance: f64,
    /// σ of its points about the centre, per axis (mm).
    pub sigma: f64,
    /// Number of its points.
    pub points: usize,
}

/// A sphere target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Target {
    /// Centre in the design frame (mm).
    pub centre: [f64; 3],
    /// Radius (mm).
    pub radius: f64,
}

/// The simulated scan of one case.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanSim {
    /// The deformation field.
    pub field: DeformationField,
    /// Maps the scan frame into the design frame (the pose a registration must recover).
    pub scan_pose: Isometry3<f64>,
    /// Stations in order.
    pub stations: Vec<StationScan>,
    /// Sphere targets.
    pub targets: Vec<Target>,
    /// Bounding box of the design tessellation: min, max (mm).
    pub bbox: [[f64; 3]; 2],
}

/// One generated point before it is stored.
#[derive(Clone, Copy, Debug)]
struct Sample {
    kind: PointKind,
    face: i32,
    target: i32,
    uv: [f64; 2],
    distance: f64,
    noise: f64,
    normal: Vector3<f64>,
    clean: Point3<f64>,
    measured: Point3<f64>,
    blob: i32,
}

/// Purposes of the random streams.
const STREAM_LAYOUT: u64 = 1;
const STREAM_FACE: u64 = 2;
const STREAM_TARGET: u64 = 3;
const STREAM_OUTLIER: u64 = 4;
/// The bumps of the deformation: a stream of their own, so that cases without bumps draw
/// exactly what they drew before bumps existed.
const STREAM_BUMPS: u64 = 5;

/// The ChaCha8 stream for (seed, purpose, a, b).
fn stream(seed: u64, purpose: u64, a: u64, b: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream((purpose << 56) | ((a & 0xff_ffff) << 32) | (b & 0xffff_ffff));
    r
}

/// What a scanner at `origin` sees.
///
/// A point with foot S and outward normal n is visible when the angle between n and the
/// direction to the scanner is below `max_incidence_deg` and, with occlusion on, the segment
/// from S to the origin crosses no triangle of the design tessellation and no target sphere
/// beyond `eps` from S. The test runs on the design (not the deformed part): the deformation
/// is small against the features. `eps = max(0.5 mm, 3 · deflection / cos(max_incidence))`
/// skips the face's own triangles, which lie within the deflection of S.
struct Visibility<'a> {
    origin: Point3<f64>,
    cos_max: f64,
    eps: f64,
    occlusion: bool,
    bvh: &'a TriangleBvh,
    targets: &'a [Target],
}

impl Visibility<'_> {
    fn sees(&self, foot: &Point3<f64>, n: &Vector3<f64>, skip_target: Option<usize>) -> bool {
        let v = self.origin - foot;
        let dist = v.norm();
        if !(dist > self.eps) || n.dot(&v) < self.cos_max * dist {
            return false;
        }
        if !self.occlusion {
            return true;
        }
        let dir = v / dist;
        if self.bvh.segment_hits(foot, &dir, self.eps, dist) {
            return false;
        }
        !self.targets.iter().enumerate().any(|(i, t)| Some(i) != skip_target && segment_hits_sphere(foot, &dir, dist, t))
    }
}

fn segment_hits_sphere(o: &Point3<f64>, dir: &Vector3<f64>, len: f64, t: &Target) -> bool {
    let c = Point3::from(t.centre);
    let s = (c - o).dot(dir).clamp(0.0, len);
    (o + dir * s - c).norm() < t.radius
}

/// Bounding box of all tessellation vertices.
fn design_bbox(design: &Design) -> Result<[[f64; 3]; 2]> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for f in &design.faces {
        let mesh = f.mesh.as_ref().ok_or_else(|| Error::Design(format!("face {} has no tessellation", f.id)))?;
        for p in &mesh.vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
    }
    if !(lo[0] <= hi[0]) {
        return Err(Error::Design("the design has no tessellated face".into()));
    }
    Ok([lo, hi])
}

/// Simulates the scan of the deformed `design` for `case` (see the module doc).
///
/// # Errors
/// [`Error::InvalidParam`] from [`CaseParams::validate`]; [`Error::Design`] when a face's NURBS
/// fails `BSplineSurface::validate`, a face has no tessellation, its tessellation lacks (u, v), or the design is empty.
pub fn simulate(design: &Design, case: &CaseParams, seed: u64) -> Result<ScanSim> {
    case.validate()?;
    let sp = &case.scan;
    for f in &design.faces {
        f.surface.validate().map_err(|e| Error::Design(format!("face {}: {e}", f.id)))?;
        let m = f.mesh.as_ref().ok_or_else(|| Error::Design(format!("face {} has no tessellation", f.id)))?;
        if m.uv.len() != m.vertices.len() {
            return Err(Error::Design(format!(
                "face {}: tessellation has {} vertices but {} (u, v) pairs",
                f.id,
                m.vertices.len(),
                m.uv.len()
            )));
        }
        if let Some(t) = m.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= m.vertices.len())) {
            return Err(Error::Design(format!("face {}: triangle {t:?} indexes past {} vertices", f.id, m.vertices.len())));
        }
    }
    let bbox = design_bbox(design)?;
    let lo = Point3::from(bbox[0]);
    let hi = Point3::from(bbox[1]);
    let centre = nalgebra::center(&lo, &hi);
    let diag = (hi - lo).norm();

    // Layout: field, scan pose, stations, targets (one stream, fixed draw order).
    let mut rng = stream(seed, STREAM_LAYOUT, 0, 0);
    let mut field = DeformationField::random(&case.deformation, diag, &mut rng);
    field.add_bumps(&case.deformation, design, &mut stream(seed, STREAM_BUMPS, 0, 0));
    let random_pose = random_isometry(&mut rng, sp.pose_rotation_deg.to_radians(), sp.pose_translation);
    let scan_pose = match &sp.pose {
        Some(m) => asbuilt_core::transform::from_row_major(m)?,
        None => random_pose,
    };
    let origins: Vec<Point3<f64>> = if sp.origins.is_empty() {
        let dist = if sp.station_distance > 0.0 { sp.station_distance } else { 1.2 * diag };
        (0..sp.stations)
            .map(|s| {
                let az = std::f64::consts::TAU * (s as f64 + 0.125) / sp.stations as f64 + rng.random_range(-0.15..0.15);
                let el = sp.elevations_deg[s % sp.elevations_deg.len()].to_radians();
                centre + dist * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
            })
            .collect()
    } else {
        sp.origins.iter().map(|o| Point3::from(*o)).collect()
    };
    let station_rotations: Vec<UnitQuaternion<f64>> = origins
        .iter()
        .map(|_| {
            let yaw = rng.random_range(0.0..std::f64::consts::TAU);
            let tilt = 1f64.to_radians();
            UnitQuaternion::from_euler_angles(rng.random_range(-tilt..tilt), rng.random_range(-tilt..tilt), yaw)
        })
        .collect();
    let radius = if sp.target_radius > 0.0 { sp.target_radius } else { (0.05 * diag).max(5.0) };
    let targets: Vec<Target> = if sp.target_centres.is_empty() {
        let ring = 0.5 * diag + 3.0 * radius;
        (0..sp.targets)
            .map(|t| {
                let az = std::f64::consts::TAU * (t as f64 + 0.5) / sp.targets as f64;
                let dz = if t % 2 == 0 { -0.2 } else { 0.2 } * (hi.z - lo.z);
                let c = centre + Vector3::new(ring * az.cos(), ring * az.sin(), dz);
                Target { centre: c.into(), radius }
            })
            .collect()
    } else {
        sp.target_centres.iter().map(|c| Target { centre: *c, radius }).collect()
    };

    let tris: Vec<[Point3<f64>; 3]> = design
        .faces
        .iter()
        .filter_map(|f| f.mesh.as_ref())
        .flat_map(|m| m.triangles.iter().map(|t| t.map(|i| m.vertices[i as usize])))
        .collect();
    let bvh = TriangleBvh::new(tris);
    let cos_max = sp.max_incidence_deg.to_radians().cos();
    let eps = (3.0 * sp.mesh_deflection / cos_max).max(0.5);
    let noise = Normal::new(0.0, sp.noise_sigma).map_err(|e| Error::param("scan.noise_sigma", sp.noise_sigma, e.to_string()))?;

    let ranges: Vec<[f64; 2]> = design.edges.iter().map(|e| e.range).collect();
    let trims: Vec<TrimRegion> = design.faces.par_iter().map(|f| TrimRegion::new(f, &ranges)).collect();
    // Surface samples: one job per (station, face), collected in order.
    let jobs: Vec<(usize, usize)> = (0..origins.len()).flat_map(|s| (0..design.faces.len()).map(move |f| (s, f))).collect();
    let face_samples: Vec<Vec<Sample>> = jobs
        .par_iter()
        .map(|&(s, f)| {
            let vis = Visibility { origin: origins[s], cos_max, eps, occlusion: sp.occlusion, bvh: &bvh, targets: &targets };
            let mut rng = stream(seed, STREAM_FACE, s as u64, f as u64);
            sample_face(&design.faces[f], &trims[f], &field, &vis, sp.spacing, &noise, &mut rng)
        })
        .collect();
    let target_samples: Vec<Vec<Sample>> = (0..origins.len())
        .flat_map(|s| (0..targets.len()).map(move |t| (s, t)))
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(s, t)| {
            let vis = Visibility { origin: origins[s], cos_max, eps, occlusion: sp.occlusion, bvh: &bvh, targets: &targets };
            let mut rng = stream(seed, STREAM_TARGET, s as u64, t as u64);
            sample_target(t, &targets[t], &vis, sp.spacing, &noise, &mut rng)
        })
        .collect();

    let nf = design.faces.len();
    let nt = targets.len();
    let grown = [lo - Vector3::repeat(0.25 * diag), hi + Vector3::repeat(0.25 * diag)];
    let stations = origins
        .iter()
        .enumerate()
        .map(|(s, origin)| {
            let mut samples: Vec<Sample> = face_samples[s * nf..(s + 1) * nf].iter().flatten().copied().collect();
            samples.extend(target_samples[s * nt..(s + 1) * nt].iter().flatten().copied());
            let mut rng = stream(seed, STREAM_OUTLIER, s as u64, 0);
            let blobs = add_outliers(&mut samples, case, &grown, &bvh, &mut rng);
            let pose_in_scan = Isometry3::from_parts(
                Translation3::from((scan_pose.inverse() * origin).coords),
                station_rotations[s],
            );
            let pose = scan_pose * pose_in_scan;
            let inv = pose.inverse();
            let mut truth = PointTruth::default();
            let mut points = Vec::with_capacity(samples.len());
            for smp in &samples {
                truth.push(smp);
                points.push(inv * smp.measured);
            }
            StationScan { name: format!("station_{s:02}"), origin: *origin, pose, pose_in_scan, points, truth, blobs }
        })
        .collect();
    Ok(ScanSim { field, scan_pose, stations, targets, bbox })
}

/// A rotation about a uniformly random axis by an angle uniform in [0, max_angle] and a
/// translation uniform in [-max_t, max_t]³.
fn random_isometry(rng: &mut ChaCha8Rng, max_angle: f64, max_t: f64) -> Isometry3<f64> {
    let axis: [f64; 3] = UnitSphere.sample(rng);
    let angle = if max_angle > 0.0 { rng.random_range(0.0..=max_angle) } else { 0.0 };
    let mut t = [0.0; 3];
    for x in &mut t {
        *x = if max_t > 0.0 { rng.random_range(-max_t..=max_t) } else { 0.0 };
    }
    Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle),
    )
}

/// Area-uniform candidates on one face, kept when visible (see the module doc).
fn sample_face(
    face: &DesignFace,
    trim: &TrimRegion,
    field: &DeformationField,
    vis: &Visibility,
    spacing: f64,
    noise: &Normal<f64>,
    rng: &mut ChaCha8Rng,
) -> Vec<Sample> {
    let Some(mesh) = face.mesh.as_ref() else { return Vec::new() };
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
        total += 0.5 * (b - a).cross(&(c - a)).norm();
        cumulative.push(total);
    }
    if !(total > 0.0) {
        return Vec::new();
    }
    let count = (total / (spacing * spacing) + rng.random::<f64>()).floor() as usize;
    let mut out = Vec::new();
    for _ in 0..count {
        let r = rng.random::<f64>() * total;
        let k = cumulative.partition_point(|&c| c <= r).min(cumulative.len() - 1);
        let (mut r1, mut r2) = (rng.random::<f64>(), rng.random::<f64>());
        if r1 + r2 > 1.0 {
            (r1, r2) = (1.0 - r1, 1.0 - r2);
        }
        let e = noise.sample(rng);
        let [ia, ib, ic] = mesh.triangles[k].map(|i| i as usize);
        let uv = mesh.uv[ia].coords * (1.0 - r1 - r2) + mesh.uv[ib].coords * r1 + mesh.uv[ic].coords * r2;
        if !trim.contains(face, [uv.x, uv.y]) {
            continue;
        }
        let s = face.surface.point(uv.x, uv.y);
        let Some(n) = face.surface.normal(uv.x, uv.y) else { continue };
        let n = if face.reversed { -n.into_inner() } else { n.into_inner() };
        if !vis.sees(&s, &n, None) {
            continue;
        }
        let d = field.value(&s);
        let clean = s + n * d;
        out.push(Sample {
            kind: PointKind::Surface,
            face: face.id as i32,
            target: -1,
            uv: [uv.x, uv.y],
            distance: d,
            noise: e,
            normal: n,
            clean,
            measured: clean + n * e,
            blob: -1,
        });
    }
    out
}

/// Area-uniform points on a target sphere, kept when visible; targets are not deformed.
fn sample_target(
    index: usize,
    t: &Target,
    vis: &Visibility,
    spacing: f64,
    noise: &Normal<f64>,
    rng: &mut ChaCha8Rng,
) -> Vec<Sample> {
    let area = 4.0 * std::f64::consts::PI * t.radius * t.radius;
    let count = (area / (spacing * spacing) + rng.random::<f64>()).floor() as usize;
    let c = Point3::from(t.centre);
    let mut out = Vec::new();
    for _ in 0..count {
        let n = Vector3::from(<UnitSphere as Distribution<[f64; 3]>>::sample(&UnitSphere, rng));
        let e = noise.sample(rng);
        let s = c + n * t.radius;
        if !vis.sees(&s, &n, Some(index)) {
            continue;
        }
        out.push(Sample {
            kind: PointKind::Target,
            face: -1,
            target: index as i32,
            uv: [n.z.clamp(-1.0, 1.0).acos(), n.y.atan2(n.x)],
            distance: 0.0,
            noise: e,
            normal: n,
            clean: s,
            measured: s + n * e,
            blob: -1,
        });
    }
    out
}

/// Appends the outliers of one station and returns its blobs. With `n` inliers and outlier
/// fractions `f_k` (sum `f`), the station ends with `N = round(n / (1 − f))` points of which
/// `round(f_k N)` are of kind k; with `cluster_points` set, the cluster fraction is left out of
/// `f` and each blob has that many points.
fn add_outliers(
    samples: &mut Vec<Sample>,
    case: &CaseParams,
    grown: &[Point3<f64>; 2],
    bvh: &TriangleBvh,
    rng: &mut ChaCha8Rng,
) -> Vec<Blob> {
    let sp = &case.scan;
    let n_in = samples.len();
    let surface: Vec<usize> = (0..n_in).filter(|&i| samples[i].kind == PointKind::Surface).collect();
    let cluster_fraction = if sp.cluster_points > 0 { 0.0 } else { sp.cluster_outlier_fraction };
    let f = sp.far_outlier_fraction + sp.near_outlier_fraction + cluster_fraction;
    let total = (n_in as f64 / (1.0 - f)).round();
    let n_far = (sp.far_outlier_fraction * total).round() as usize;
    let (n_near, n_cluster) = if surface.is_empty() {
        (0, 0)
    } else if sp.cluster_points > 0 {
        ((sp.near_outlier_fraction * total).round() as usize, sp.cluster_points * sp.clusters_per_station)
    } else {
        ((sp.near_outlier_fraction * total).round() as usize, (cluster_fraction * total).round() as usize)
    };
    let nan2 = [f64::NAN; 2];
    for _ in 0..n_far {
        let p = Point3::new(
            rng.random_range(grown[0].x..=grown[1].x),
            rng.random_range(grown[0].y..=grown[1].y),
            rng.random_range(grown[0].z..=grown[1].z),
        );
        samples.push(Sample {
            kind: PointKind::FarOutlier,
            face: -1,
            target: -1,
            uv: nan2,
            distance: f64::NAN,
            noise: 0.0,
            normal: Vector3::zeros(),
            clean: p,
            measured: p,
            blob: -1,
        });
    }
    let [near_lo, near_hi] = sp.near_outlier_offset;
    for _ in 0..n_near {
        let src = samples[surface[rng.random_range(0..surface.len())]];
        let mag = if near_hi > near_lo { rng.random_range(near_lo..=near_hi) } else { near_lo };
        let h = if rng.random::<bool>() { mag } else { -mag };
        let p = src.clean + src.normal * h;
        samples.push(Sample {
            kind: PointKind::NearOutlier,
            distance: src.distance + h,
            noise: 0.0,
            clean: p,
            measured: p,
            ..src
        });
    }
    let mut blobs = Vec::new();
    if n_cluster > 0 {
        let k = sp.clusters_per_station.max(1);
        let [lo, hi] = sp.cluster_offset;
        let [sigma_lo, sigma_hi] = sp.cluster_sigma;
        for b in 0..k {
            let (mut centre, mut h, mut clearance) = (Point3::origin(), lo, 0.0);
            for _ in 0..100 {
                let src = samples[surface[rng.random_range(0..surface.len())]];
                h = if hi > lo { rng.random_range(lo..=hi) } else { lo };
                centre = src.clean + src.normal * h;
                clearance = bvh.distance(&centre);
                if !sp.cluster_clearance || clearance >= 0.95 * h {
                    break;
                }
            }
            // Drawn only for a range, so that cases with one σ keep their points.
            let sigma = if sigma_hi > sigma_lo { rng.random_range(sigma_lo..=sigma_hi) } else { sigma_lo };
            let blob = Normal::new(0.0, sigma).unwrap_or_else(|_| unreachable!("sigma validated >= 0"));
            let m = n_cluster / k + usize::from(b < n_cluster % k);
            for _ in 0..m {
                let p = centre + Vector3::new(blob.sample(rng), blob.sample(rng), blob.sample(rng));
                samples.push(Sample {
                    kind: PointKind::ClusterOutlier,
                    face: -1,
                    target: -1,
                    uv: nan2,
                    distance: f64::NAN,
                    noise: 0.0,
                    normal: Vector3::zeros(),
                    clean: p,
                    measured: p,
                    blob: b as i32,
                });
            }
            blobs.push(Blob { centre: centre.into(), offset: h, clearance, sigma, points: m });
        }
    }
    blobs
}
