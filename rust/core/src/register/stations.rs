//! Station to station: joining the scanner set-ups of one scan into one frame (seed 000).
//!
//! [`join_stations`] runs, in order:
//! 1. per station: an even-stride sample of at most `max_points` points, PCA normals, a kd-tree;
//!    sphere targets of the known radius ([`super::detect_spheres`], on all the station's points) when `targets` is set;
//! 2. per pair of stations: targets matched by their mutual distances ([`super::match_targets`]); with
//!    >= 3 shared targets, their Kabsch pose ([`super::pose_from_pairs`]) is a measurement of the pair's
//!    relative pose. A symmetric target layout gives several such poses; the one the points
//!    overlap best at wins when it is clearly better, otherwise the pair is ambiguous;
//! 3. the starting poses: the given ones (E57/PTX station poses, see [`join_cloud`]), or a
//!    spanning tree of target poses from station 0, then, when `coarse` is set, multi-start ICP
//!    for the stations still without one ([`MultiStartParams`]). A station that shares fewer
//!    than 3 targets with the others and has no given pose is otherwise not placed: a channel
//!    is (nearly) two-fold symmetric, so geometry alone may join it turned by 180°; the result
//!    says so (failed);
//! 4. pairwise point-to-plane ICP ([`super::icp_pair`]) of every pair that overlaps at the start;
//! 5. the pose graph ([`super::adjust_poses`]) over the ICP and target edges, station 0 pinned at its
//!    starting pose; an edge that disagrees with the adjusted poses by more than
//!    `max_edge_residual` is dropped (worst first) as long as the rest still joins every
//!    station, else the join fails;
//! 6. the joint refinement of all poses on all the kept overlaps at once, the target edges as
//!    priors (`joint_iterations`, see the `joint` module).
use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::icp_pair::{icp_clouds, overlap_at, IcpCloud, PairIcpParams};
use super::multistart::{place_by_geometry, MultiStartParams};
pub use super::join_result::{EdgeIcp, EdgeReport, JoinResult, JoinVerdict, Start, StationReport, TargetResidual};
use super::joint::refine_jointly;
use super::pose_graph::{adjust_poses, PoseEdge, PoseGraphParams};
use super::targets::{detect_spheres_explained, detect_spheres_with_normals, match_targets, SphereParams};
use super::pose_from_pairs;
use crate::cloud::PointCloud;
use crate::local::check_points;
use crate::{Error, Progress, Result};

pub(crate) fn row_major<S: serde::Serializer>(pose: &Isometry3<f64>, s: S) -> std::result::Result<S::Ok, S::Error> {
    crate::transform::to_row_major(pose).serialize(s)
}


/// Parameters of [`join_stations`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JoinParams {
    /// Sphere targets (their known radius and detection settings); `None` uses none. Default `None`.
    pub targets: Option<SphereParams>,
    /// Geometry-only start for the stations that neither targets nor given poses place
    /// (multi-start ICP, see [`MultiStartParams`]); `None` leaves them unplaced, and the join
    /// fails. Only for distinctive shapes: a symmetric one is reported ambiguous. Default `None`.
    pub coarse: Option<MultiStartParams>,
    /// Two target distances agree when they differ by at most this (mm). Default 1.
    pub target_tolerance: f64,
    /// Neighbours of the PCA normals. Default 16.
    pub normal_k: usize,
    /// Points per station used at most (an even stride; every point keeps its pose). Default 60000.
    pub max_points: usize,
    /// Pairwise ICP.
    pub icp: PairIcpParams,
    /// A pair joins the graph by ICP when at least this share of the source sample overlaps.
    /// Default 0.1.
    pub min_overlap: f64,
    /// Global adjustment.
    pub graph: PoseGraphParams,
    /// Iterations of the joint (multi-view) refinement after the pose graph; 0 skips it.
    /// Default 20.
    pub joint_iterations: usize,
    /// An edge whose measurement moves its overlap centre farther than this (mm) from where
    /// the adjusted poses put it is inconsistent. Default 1.
    pub max_edge_residual: f64,
}

impl Default for JoinParams {
    fn default() -> Self {
        JoinParams {
            targets: None,
            coarse: None,
            target_tolerance: 1.0,
            normal_k: 16,
            max_points: 60_000,
            icp: PairIcpParams::default(),
            min_overlap: 0.1,
            graph: PoseGraphParams::default(),
            joint_iterations: 20,
            max_edge_residual: 1.0,
        }
    }
}

impl JoinParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        if let Some(t) = &self.targets {
            t.validate()?;
        }
        if let Some(c) = &self.coarse {
            c.validate()?;
        }
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(name, v, "a finite number > 0"))
            }
        };
        pos("target_tolerance", self.target_tolerance)?;
        pos("max_edge_residual", self.max_edge_residual)?;
        if self.normal_k < 3 {
            return Err(Error::param("normal_k", self.normal_k, ">= 3"));
        }
        if self.max_points < 100 {
            return Err(Error::param("max_points", self.max_points, ">= 100"));
        }
        if !(self.min_overlap > 0.0 && self.min_overlap <= 1.0) {
            return Err(Error::param("min_overlap", self.min_overlap, "a fraction in (0, 1]"));
        }
        self.icp.validate()?;
        self.graph.validate()
    }
}

/// An ICP edge whose RMS exceeds this many times the median of the pairs' is not used.
const ICP_RMS_RATIO: f64 = 3.0;

/// Target-derived relative pose of a pair.
struct TargetEdge {
    pairs: Vec<(usize, usize)>,
    pose: Isometry3<f64>,
    residuals: Vec<f64>,
    ambiguous: bool,
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

fn connected(n: usize, links: impl Iterator<Item = (usize, usize)>) -> Vec<usize> {
    let mut parent: Vec<usize> = (0..n).collect();
    for (a, b) in links {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        parent[ra.max(rb)] = ra.min(rb);
    }
    (0..n).map(|k| find(&mut parent, k)).collect()
}

/// Information of a target edge: point-to-point on each shared centre, frame i.
fn target_information(ci: &[Point3<f64>], sigma: &[f64]) -> Matrix6<f64> {
    let mut info = Matrix6::zeros();
    for (c, s) in ci.iter().zip(sigma) {
        let mut j = nalgebra::Matrix3x6::<f64>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&-c.coords.cross_matrix());
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        info += j.transpose() * j / (s * s);
    }
    info
}

fn failed(reason: String, poses: Vec<Isometry3<f64>>, stations: Vec<StationReport>, edges: Vec<EdgeReport>) -> JoinResult {
    JoinResult { poses, stations, edges, targets: Vec::new(), graph_iterations: 0, joint_iterations: 0, verdict: JoinVerdict::Failed { reason } }
}

/// Joins `stations` (each one's points in its own frame) into the frame of station 0; see the
/// module doc. `initial`, when given, holds one starting pose per station (station frame →
/// joined frame), e.g. the scanner poses of an E57 file; station 0 stays at its pose.
///
/// A join that cannot be done (no targets and no poses, too few shared targets, no overlap, an
/// inconsistent loop) is `Ok` with [`JoinVerdict::Failed`] and the reason; errors are for bad
/// input.
///
/// # Errors
/// [`Error::InvalidParam`]; [`Error::InvalidInput`] for no stations, a wrong number of initial
/// poses or a non-finite point (naming the station); [`Error::TooFewPoints`] for a station of
/// fewer than `normal_k + 1` points; [`Error::Cancelled`].
pub fn join_stations(
    stations: &[&[Point3<f64>]],
    initial: Option<&[Isometry3<f64>]>,
    params: &JoinParams,
    progress: &Progress,
) -> Result<JoinResult> {
    params.validate()?;
    let n = stations.len();
    if n == 0 {
        return Err(Error::input("stations", "no station to join"));
    }
    if let Some(init) = initial {
        if init.len() != n {
            return Err(Error::input("stations", format!("{} initial poses for {n} stations", init.len())));
        }
    }
    let mut clouds = Vec::with_capacity(n);
    let mut reports = Vec::with_capacity(n);
    for (s, pts) in stations.iter().enumerate() {
        check_points(pts).map_err(|e| Error::input(format!("station {s}"), e.to_string()))?;
        let stride = pts.len().div_ceil(params.max_points).max(1);
        let used: Vec<Point3<f64>> = pts.iter().step_by(stride).copied().collect();
        let cloud = IcpCloud::new(used, params.normal_k, params.icp.max_source_points, progress).map_err(|e| match e {
            Error::TooFewPoints { need, got, .. } => Error::TooFewPoints { stage: "join stations", need, got },
            e => e,
        })?;
        // Targets at the station's full resolution: a distant sphere holds few points, and
        // the ICP's even-stride sample left some under `min_points` (seed 000's channel: one
        // station saw six targets and three were found). The sample is for the ICP alone.
        let (spheres, rejected_spheres) = match &params.targets {
            Some(tp) if stride > 1 => detect_spheres_explained(pts, tp, progress)?,
            Some(tp) => detect_spheres_with_normals(&cloud.points, &cloud.normals, &cloud.degenerate, tp, progress)?,
            None => (Vec::new(), Vec::new()),
        };
        reports.push(StationReport {
            points: pts.len(),
            used_points: cloud.points.len(),
            spheres,
            rejected_spheres,
            start: Start::None,
        });
        clouds.push(cloud);
    }
    let mut poses: Vec<Isometry3<f64>> = match initial {
        Some(p) => p.to_vec(),
        None => vec![Isometry3::identity(); n],
    };
    if n == 1 {
        reports[0].start = if initial.is_some() { Start::Given } else { Start::Pinned };
        return Ok(JoinResult { poses, stations: reports, edges: Vec::new(), targets: Vec::new(), graph_iterations: 0, joint_iterations: 0, verdict: JoinVerdict::Success });
    }

    // Target measurements of every pair (j's frame → i's frame).
    let mut tedges: Vec<Vec<Option<TargetEdge>>> = (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
    for i in 0..n {
        for j in i + 1..n {
            progress.check()?;
            let ci: Vec<Point3<f64>> = reports[i].spheres.iter().map(|s| s.centre).collect();
            let cj: Vec<Point3<f64>> = reports[j].spheres.iter().map(|s| s.centre).collect();
            if ci.len() < 3 || cj.len() < 3 {
                continue;
            }
            let m = match_targets(&ci, &cj, params.target_tolerance);
            if m.pairs.len() < 3 {
                continue;
            }
            let kabsch = |pairs: &[(usize, usize)]| {
                let from: Vec<_> = pairs.iter().map(|&(_, b)| cj[b]).collect();
                let to: Vec<_> = pairs.iter().map(|&(a, _)| ci[a]).collect();
                pose_from_pairs(&from, &to).ok()
            };
            // Only a rigid fit is a pose: distances agree for a mirror image too, and its Kabsch
            // residuals (tens of mm) say so. A candidate off by more than the tolerance is refused.
            let rigid = |r: &[f64]| r.iter().all(|&x| x <= params.target_tolerance);
            let mut cands: Vec<(Vec<(usize, usize)>, Isometry3<f64>, Vec<f64>)> = Vec::new();
            for set in std::iter::once(&m.pairs).chain(&m.alternatives) {
                if let Some((p, r)) = kabsch(set).filter(|(_, r)| rigid(r)) {
                    if !cands.iter().any(|(_, q, _)| cj.iter().all(|c| (p * c - q * c).norm() <= params.target_tolerance)) {
                        cands.push((set.clone(), p, r));
                    }
                }
            }
            if cands.is_empty() {
                continue;
            }
            let ambiguous = if let (true, Some(init)) = (cands.len() > 1, initial) {
                // A symmetric layout and the file's own poses: the candidate they agree with,
                // when it is clearly the nearest.
                let given = init[i].inverse() * init[j];
                let mut scored: Vec<(f64, usize)> = cands
                    .iter()
                    .enumerate()
                    .map(|(k, c)| (cj.iter().map(|x| (c.1 * x - given * x).norm()).fold(0.0, f64::max), k))
                    .collect();
                scored.sort_by(|a, b| a.0.total_cmp(&b.0));
                cands.swap(0, scored[0].1);
                !(scored[1].0 > 4.0 * scored[0].0.max(params.target_tolerance))
            } else if cands.len() > 1 {
                // A symmetric layout: let the points decide, clearly or not at all.
                let mut scored: Vec<(f64, usize)> =
                    cands.iter().enumerate().map(|(k, c)| (overlap_at(&clouds[j], &clouds[i], &c.1, &params.icp), k)).collect();
                scored.sort_by(|a, b| b.0.total_cmp(&a.0));
                let best = scored[0].1;
                cands.swap(0, best);
                !(scored[0].0 > 1.25 * scored[1].0 && scored[0].0 >= params.min_overlap)
            } else {
                false
            };
            let (pairs, pose, residuals) = cands.swap_remove(0);
            tedges[i][j] = Some(TargetEdge { pairs, pose, residuals, ambiguous });
        }
    }

    // Starting poses.
    match initial {
        Some(_) => reports.iter_mut().for_each(|r| r.start = Start::Given),
        None => {
            reports[0].start = Start::Pinned;
            let mut queue = vec![0usize];
            while let Some(i) = queue.pop() {
                for j in 0..n {
                    if reports[j].start != Start::None {
                        continue;
                    }
                    let (a, b) = (i.min(j), i.max(j));
                    let Some(te) = tedges[a][b].as_ref().filter(|t| !t.ambiguous) else { continue };
                    // te.pose: b's frame → a's frame.
                    poses[j] = if a == i { poses[i] * te.pose } else { poses[i] * te.pose.inverse() };
                    reports[j].start = Start::Targets;
                    queue.push(j);
                }
            }
        }
    }
    let mut edges: Vec<EdgeReport> = Vec::new();
    let edge_report = |i: usize, j: usize, te: Option<&TargetEdge>| EdgeReport {
        from: i,
        to: j,
        target_residuals: te.map(|t| t.residuals.clone()).unwrap_or_default(),
        ambiguous: te.is_some_and(|t| t.ambiguous),
        start_overlap: 0.0,
        icp: None,
        note: None,
        used: false,
        residual_mm: f64::NAN,
        residual_deg: f64::NAN,
    };
    let mut notes: Vec<String> = Vec::new();
    if let Some(cp) = &params.coarse {
        place_by_geometry(&clouds, &mut poses, &mut reports, cp, params, &mut notes, progress)?;
    }
    let unplaced: Vec<usize> = (0..n).filter(|&k| reports[k].start == Start::None).collect();
    if !unplaced.is_empty() && params.coarse.is_some() {
        return Ok(failed(
            format!(
                "stations {unplaced:?} could not be placed: no target or given pose places them, and the geometry does not either{}",
                if notes.is_empty() { String::new() } else { format!(" ({})", notes.join("; ")) }
            ),
            poses,
            reports,
            edges_of_targets(n, &tedges),
        ));
    }
    if !unplaced.is_empty() {
        for i in 0..n {
            for j in i + 1..n {
                if let Some(te) = &tedges[i][j] {
                    edges.push(edge_report(i, j, Some(te)));
                }
            }
        }
        let why = if params.targets.is_none() {
            "no sphere targets were asked for and no station poses were given".to_string()
        } else {
            // Per station, what was found and why the likeliest other candidates were not taken.
            let found: Vec<String> = unplaced
                .iter()
                .map(|&k| {
                    let r = &reports[k];
                    let why: Vec<String> = r.rejected_spheres.iter().take(3).map(|x| format!("{} points: {}", x.points, x.reason)).collect();
                    if why.is_empty() {
                        format!("station {k}: {} spheres", r.spheres.len())
                    } else {
                        format!("station {k}: {} spheres; not taken: {}", r.spheres.len(), why.join("; "))
                    }
                })
                .collect();
            format!(
                "stations {unplaced:?} share fewer than 3 unambiguous sphere targets with the joined stations ({})",
                found.join(", ")
            )
        };
        return Ok(failed(
            format!("targets missing: {why}. Without targets or station poses a (nearly) symmetric scene such as a channel cannot be joined reliably: place at least 3 sphere targets seen by each pair of neighbouring stations, give the stations' poses, or (for a distinctive shape only) enable the geometry-only start `coarse`"),
            poses,
            reports,
            edges,
        ));
    }

    // Pairwise ICP of every overlapping pair (j onto i).
    let mut gedges: Vec<(usize, PoseEdge, Point3<f64>, bool)> = Vec::new();
    let mut icp_edges: Vec<(usize, PoseEdge, Point3<f64>, f64)> = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            progress.check()?;
            let te = tedges[i][j].as_ref().filter(|t| !t.ambiguous);
            let mut rep = edge_report(i, j, tedges[i][j].as_ref());
            let z0 = poses[i].inverse() * poses[j];
            rep.start_overlap = overlap_at(&clouds[j], &clouds[i], &z0, &params.icp);
            if rep.start_overlap >= 0.5 * params.min_overlap {
                match icp_clouds(&clouds[j], &clouds[i], &z0, &params.icp, progress) {
                    Ok(r) => {
                        rep.icp = Some(EdgeIcp { rms: r.rms, overlap: r.overlap, pairs: r.pairs, converged: r.converged, iterations: r.iterations });
                        if r.overlap >= params.min_overlap {
                            icp_edges.push((edges.len(), PoseEdge { from: i, to: j, measured: r.pose, information: r.information }, r.centroid, r.rms));
                        } else {
                            rep.note = Some(format!("ICP not used: overlap {:.3} below min_overlap {}", r.overlap, params.min_overlap));
                        }
                    }
                    Err(Error::Cancelled) => return Err(Error::Cancelled),
                    Err(e) => rep.note = Some(format!("ICP failed: {e}")),
                }
            } else {
                rep.note = Some(format!("overlap {:.3} at the start", rep.start_overlap));
            }
            if let Some(te) = te {
                let ci: Vec<Point3<f64>> = te.pairs.iter().map(|&(a, _)| reports[i].spheres[a].centre).collect();
                let sigma: Vec<f64> = te
                    .pairs
                    .iter()
                    .map(|&(a, b)| {
                        let (sa, sb) = (&reports[i].spheres[a], &reports[j].spheres[b]);
                        (sa.rms.powi(2) / sa.points as f64 + sb.rms.powi(2) / sb.points as f64).sqrt().max(1e-4)
                    })
                    .collect();
                let c = Point3::from(ci.iter().map(|c| c.coords).sum::<Vector3<f64>>() / ci.len() as f64);
                gedges.push((edges.len(), PoseEdge { from: i, to: j, measured: te.pose, information: target_information(&ci, &sigma) }, c, false));
            }
            if rep.icp.is_some() || te.is_some() || !rep.target_residuals.is_empty() {
                edges.push(rep);
            }
        }
    }

    // An ICP whose RMS is far above the others' (the noise) did not find the same surface: no evidence.
    let mut rms: Vec<f64> = icp_edges.iter().map(|e| e.3).collect();
    rms.sort_by(f64::total_cmp);
    let typical = rms.get(rms.len() / 2).copied().unwrap_or(0.0);
    for (k, e, c, r) in icp_edges {
        if r <= ICP_RMS_RATIO * typical {
            gedges.push((k, e, c, true));
        } else {
            edges[k].note = Some(format!("ICP not used: RMS {r:.3} mm, over {ICP_RMS_RATIO} times the pairs' median {typical:.3} mm"));
        }
    }
    let target_only: Vec<usize> = gedges.iter().filter(|g| !g.3).map(|g| g.0).filter(|&k| !gedges.iter().any(|g| g.3 && g.0 == k)).collect();
    for k in target_only {
        if edges[k].icp.is_some() && edges[k].note.is_none() {
            edges[k].note = Some("joined by its targets alone".to_string());
        }
    }

    // Global adjustment; inconsistent edges dropped, worst first, while every station stays joined.
    let mut graph_iterations = 0;
    loop {
        let comp = connected(n, gedges.iter().map(|(_, e, _, _)| (e.from, e.to)));
        if comp.iter().any(|&c| c != comp[0]) {
            let alone: Vec<usize> = (0..n).filter(|&k| comp[k] != comp[0]).collect();
            return Ok(failed(
                format!("stations {alone:?} neither overlap the others (min_overlap {}) nor share 3 targets with them", params.min_overlap),
                poses,
                reports,
                edges,
            ));
        }
        let pinned = poses[0];
        let pg = adjust_poses(&poses, &gedges.iter().map(|(_, e, _, _)| e.clone()).collect::<Vec<_>>(), 0, &params.graph)?;
        graph_iterations += pg.iterations;
        // Residual of each edge: the overlap centre moved by the measurement vs the result.
        let res = edge_residuals(&gedges, &pg.poses);
        let worst = (0..gedges.len()).max_by(|&a, &b| res[a].0.total_cmp(&res[b].0));
        if let Some(w) = worst.filter(|&w| res[w].0 > params.max_edge_residual) {
            let rest = connected(n, gedges.iter().enumerate().filter(|&(k, _)| k != w).map(|(_, (_, e, _, _))| (e.from, e.to)));
            if !gedges[w].3 && res[w].0 > 10.0 * params.max_edge_residual {
                // Target matches that contradict each other by far more than any measurement
                // error: some are wrong correspondences of a (nearly) symmetric layout.
                return Ok(failed(
                    format!(
                        "ambiguous targets: the target match of stations {} and {} contradicts the others by {:.1} mm; the target layout is (nearly) symmetric and its matches cannot be told apart. Give the stations' poses or place the targets irregularly",
                        gedges[w].1.from, gedges[w].1.to, res[w].0
                    ),
                    poses,
                    reports,
                    edges,
                ));
            }
            if rest.iter().all(|&c| c == rest[0]) {
                let (k, _, _, _) = gedges.remove(w);
                edges[k].note = Some(format!("dropped: {:.3} mm from the adjusted poses", res[w].0));
                continue;
            }
            poses = pg.poses;
            return Ok(failed(
                format!(
                    "the measurements of stations {} and {} disagree with the others by {:.3} mm (max_edge_residual {}) and cannot be dropped",
                    gedges[w].1.from, gedges[w].1.to, res[w].0, params.max_edge_residual
                ),
                poses,
                reports,
                edges,
            ));
        }
        poses = pinned_first(pg.poses, pinned);
        break;
    }
    // Multi-view refinement on the data itself, the target measurements as priors.
    let icp_pairs: Vec<(usize, usize)> = gedges.iter().filter(|g| g.3).map(|g| (g.1.from, g.1.to)).collect();
    let priors: Vec<PoseEdge> = gedges.iter().filter(|g| !g.3).map(|g| g.1.clone()).collect();
    let joint_iterations = refine_jointly(&clouds, &mut poses, &icp_pairs, &priors, 0, &params.icp, params.joint_iterations, progress)?;
    let res = edge_residuals(&gedges, &poses);
    for (k, (ei, _, _, is_icp)) in gedges.iter().enumerate() {
        let e = &mut edges[*ei];
        e.used = true;
        // The ICP measurement speaks for the pair when there is one.
        if *is_icp || e.icp.is_none() {
            e.residual_mm = res[k].0;
            e.residual_deg = res[k].1;
        }
    }

    // Target residuals: tracks of matched spheres, each view against the track's mean.
    let offs: Vec<usize> = reports.iter().scan(0, |o, r| { let s = *o; *o += r.spheres.len(); Some(s) }).collect();
    let total = offs.last().map_or(0, |o| o + reports[n - 1].spheres.len());
    let mut links = Vec::new();
    for e in edges.iter().filter(|e| e.used && !e.ambiguous) {
        if let Some(te) = &tedges[e.from][e.to] {
            links.extend(te.pairs.iter().map(|&(a, b)| (offs[e.from] + a, offs[e.to] + b)));
        }
    }
    let comp = connected(total, links.into_iter());
    let mut targets = Vec::new();
    let roots: Vec<usize> = {
        let mut r: Vec<usize> = comp.clone();
        r.sort();
        r.dedup();
        r
    };
    for (track, &root) in roots.iter().enumerate() {
        let views: Vec<(usize, usize, Point3<f64>)> = (0..n)
            .flat_map(|s| (0..reports[s].spheres.len()).map(move |k| (s, k)))
            .filter(|&(s, k)| comp[offs[s] + k] == root)
            .map(|(s, k)| (s, k, poses[s] * reports[s].spheres[k].centre))
            .collect();
        if views.len() < 2 {
            continue;
        }
        let mean = Point3::from(views.iter().map(|v| v.2.coords).sum::<Vector3<f64>>() / views.len() as f64);
        for &(station, sphere, c) in &views {
            targets.push(TargetResidual { station, sphere, track, seen_by: views.len(), residual: (c - mean).norm() });
        }
    }
    Ok(JoinResult { poses, stations: reports, edges, targets, graph_iterations, joint_iterations, verdict: JoinVerdict::Success })
}

fn edges_of_targets(n: usize, tedges: &[Vec<Option<TargetEdge>>]) -> Vec<EdgeReport> {
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if let Some(te) = &tedges[i][j] {
                out.push(EdgeReport {
                    from: i,
                    to: j,
                    target_residuals: te.residuals.clone(),
                    ambiguous: te.ambiguous,
                    start_overlap: 0.0,
                    icp: None,
                    note: None,
                    used: false,
                    residual_mm: f64::NAN,
                    residual_deg: f64::NAN,
                });
            }
        }
    }
    out
}

/// Per graph edge: displacement (mm) of its overlap centre between the measurement and
/// `poses`, and their rotation difference (degrees).
fn edge_residuals(gedges: &[(usize, PoseEdge, Point3<f64>, bool)], poses: &[Isometry3<f64>]) -> Vec<(f64, f64)> {
    gedges
        .iter()
        .map(|(_, e, c, _)| {
            let m = poses[e.from].inverse() * poses[e.to] * e.measured.inverse();
            ((m * c - c).norm(), m.rotation.angle().to_degrees())
        })
        .collect()
}

/// Station 0 is pinned: its pose is exactly the starting one.
fn pinned_first(mut poses: Vec<Isometry3<f64>>, pinned: Isometry3<f64>) -> Vec<Isometry3<f64>> {
    poses[0] = pinned;
    poses
}

/// [`join_stations`] on the stations of one cloud. Its points are already in the cloud frame
/// (each station moved by its scanner pose at load), so when any station has a pose other than
/// the identity, those poses are the start (every station starts where it is); otherwise there
/// is no start and the targets must give one. The result's poses map the cloud-frame points of
/// each station into the joined frame (station 0 stays where it is).
///
/// # Errors
/// As [`join_stations`], and [`Error::InvalidInput`] for a cloud that fails
/// [`PointCloud::validate`].
pub fn join_cloud(cloud: &PointCloud, params: &JoinParams, progress: &Progress) -> Result<JoinResult> {
    cloud.validate()?;
    let parts: Vec<&[Point3<f64>]> = cloud.stations.iter().map(|s| &cloud.points[s.range.clone()]).collect();
    let posed = cloud.stations.iter().any(|s| s.pose != Isometry3::identity());
    let start = vec![Isometry3::identity(); parts.len()];
    join_stations(&parts, posed.then_some(start.as_slice()), params, progress)
}
