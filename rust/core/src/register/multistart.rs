//! A geometry-only start for stations without targets or poses: multi-start ICP.
//!
//! Pairwise point-to-plane ICP converges from tens of degrees off on a distinctive shape
//! (measured on the Stanford bunny: from the raw frames, up to 80° between views). So a pair
//! (i placed, j not) is tried from 61 starts: the raw frames as they are, and the 60 rotations
//! of the icosahedral group (every rotation lies within 45° of one of them) about the two
//! stations' centroids. Each start runs a cheap ICP (a few hundred points, a few iterations, a
//! wide correspondence distance); the result with the largest overlap at the clouds' noise is
//! kept when no distinct pose comes close to it. A shape that is symmetric (a channel turned
//! by 180° about its axis looks the same) gives two such poses, and the pair is ambiguous:
//! it is not used, rather than used wrongly.
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::icp_pair::{icp_sample, IcpCloud, PairIcpParams};
use super::join_result::{Start, StationReport};
use super::JoinParams;
use crate::{Error, Progress, Result};

/// Parameters of the geometry-only start ([`super::JoinParams::coarse`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MultiStartParams {
    /// Points of the decimated copy of each station the cheap ICPs run on (source and
    /// target). Default 3000.
    pub coarse_points: usize,
    /// Source points of each cheap ICP. Default 400.
    pub points: usize,
    /// Iterations of each cheap ICP. Default 20.
    pub iterations: usize,
    /// Correspondence distance of the cheap ICPs as a fraction of the target station's
    /// bounding-box diagonal. Default 0.15.
    pub reach: f64,
    /// A start is accepted at once when its overlap (after the refining ICP) reaches this;
    /// otherwise the best pair over all placed stations is taken. Default 0.3.
    pub accept_overlap: f64,
    /// A distinct pose with at least this share of the best overlap makes the pair ambiguous.
    /// Default 0.8.
    pub ambiguity_ratio: f64,
}

impl Default for MultiStartParams {
    fn default() -> Self {
        MultiStartParams { coarse_points: 3000, points: 400, iterations: 20, reach: 0.15, accept_overlap: 0.3, ambiguity_ratio: 0.8 }
    }
}

impl MultiStartParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        if self.coarse_points < 100 {
            return Err(Error::param("coarse.coarse_points", self.coarse_points, ">= 100"));
        }
        if self.points < 20 {
            return Err(Error::param("coarse.points", self.points, ">= 20"));
        }
        if self.iterations == 0 {
            return Err(Error::param("coarse.iterations", 0, ">= 1"));
        }
        if !(self.reach > 0.0 && self.reach <= 1.0) {
            return Err(Error::param("coarse.reach", self.reach, "a fraction of the diagonal in (0, 1]"));
        }
        if !(self.accept_overlap > 0.0 && self.accept_overlap <= 1.0) {
            return Err(Error::param("coarse.accept_overlap", self.accept_overlap, "a fraction in (0, 1]"));
        }
        if !(self.ambiguity_ratio > 0.0 && self.ambiguity_ratio <= 1.0) {
            return Err(Error::param("coarse.ambiguity_ratio", self.ambiguity_ratio, "a fraction in (0, 1]"));
        }
        Ok(())
    }
}

/// The 60 rotations of the icosahedral group: the 120 unit quaternions of the binary
/// icosahedral group (the vertices of the 600-cell), one of each ± pair.
pub(crate) fn icosahedral() -> Vec<UnitQuaternion<f64>> {
    let phi = (1.0 + 5f64.sqrt()) / 2.0;
    let mut q: Vec<[f64; 4]> = Vec::with_capacity(120);
    for i in 0..4 {
        for s in [1.0, -1.0] {
            let mut v = [0.0; 4];
            v[i] = s;
            q.push(v);
        }
    }
    for k in 0..16 {
        q.push([0, 1, 2, 3].map(|b| if k >> b & 1 == 1 { -0.5 } else { 0.5 }));
    }
    // Even permutations of (±φ, ±1, ±1/φ, 0) / 2.
    let even = [[0, 1, 2, 3], [0, 2, 3, 1], [0, 3, 1, 2], [1, 0, 3, 2], [1, 2, 0, 3], [1, 3, 2, 0], [2, 0, 1, 3], [2, 1, 3, 0], [2, 3, 0, 1], [3, 0, 2, 1], [3, 1, 0, 2], [3, 2, 1, 0]];
    let base = [phi / 2.0, 0.5, 0.5 / phi, 0.0];
    for perm in even {
        for k in 0..8 {
            let s = [0, 1, 2].map(|b| if k >> b & 1 == 1 { -1.0 } else { 1.0 });
            let vals = [base[0] * s[0], base[1] * s[1], base[2] * s[2], 0.0];
            let mut v = [0.0; 4];
            for (slot, &p) in perm.iter().enumerate() {
                v[p] = vals[slot];
            }
            q.push(v);
        }
    }
    let mut out: Vec<UnitQuaternion<f64>> = Vec::with_capacity(60);
    for v in q {
        let u = UnitQuaternion::from_quaternion(Quaternion::new(v[0], v[1], v[2], v[3]));
        if !out.iter().any(|o| o.angle_to(&u) < 1e-6) {
            out.push(u);
        }
    }
    out
}

fn centroid(c: &IcpCloud) -> Point3<f64> {
    Point3::from(c.points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / c.points.len().max(1) as f64)
}

fn diagonal(c: &IcpCloud) -> f64 {
    let (lo, hi) = c.points.iter().fold((Point3::from(Vector3::repeat(f64::MAX)), Point3::from(Vector3::repeat(f64::MIN))), |(l, h), p| (l.inf(p), h.sup(p)));
    (hi - lo).norm()
}

/// The outcome of [`start_pair`].
pub(crate) enum PairStart {
    /// `pose`: j's frame → i's frame, `overlap` at the noise (after a full ICP).
    Found { pose: Isometry3<f64>, overlap: f64 },
    /// Two distinct poses overlap about as well.
    Ambiguous { overlaps: (f64, f64) },
    /// No start reached `min_overlap`.
    None,
}

/// Multi-start ICP of station j (`source`) onto station i (`target`); see the module doc. The
/// cheap ICPs run on the decimated copies `coarse_source`, `coarse_target` (nearest-point
/// queries from a poor start cost far less on a few thousand points), the best two are refined
/// on the full clouds.
#[allow(clippy::too_many_arguments)]
pub(crate) fn start_pair(
    coarse_source: &IcpCloud,
    coarse_target: &IcpCloud,
    source: &IcpCloud,
    target: &IcpCloud,
    raw: &Isometry3<f64>,
    params: &MultiStartParams,
    icp: &PairIcpParams,
    min_overlap: f64,
    progress: &Progress,
) -> Result<PairStart> {
    let (cs, ct) = (centroid(source), centroid(target));
    let diag = diagonal(target).max(diagonal(source));
    let mut starts = vec![*raw];
    starts.extend(icosahedral().into_iter().map(|r| Translation3::from(ct.coords) * r * Translation3::from(-cs.coords)));
    let stride = coarse_source.points.len().div_ceil(params.points).max(1);
    let sample: Vec<usize> = (0..coarse_source.points.len()).step_by(stride).collect();
    let cheap = PairIcpParams { max_iterations: params.iterations, max_distance: params.reach * diag, ..icp.clone() };
    let results: Vec<Option<(Isometry3<f64>, f64)>> = starts
        .par_iter()
        .map(|z| {
            if progress.is_cancelled() {
                return None;
            }
            icp_sample(coarse_source, &sample, coarse_target, z, &cheap, progress).ok().map(|r| (r.pose, r.overlap))
        })
        .collect();
    progress.check()?;
    let mut found: Vec<(Isometry3<f64>, f64)> = results.into_iter().flatten().filter(|r| r.1 > 0.0).collect();
    found.sort_by(|a, b| b.1.total_cmp(&a.1));
    // Distinct poses: the sample moved apart by more than 2 % of the diagonal.
    let moved = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
        sample.iter().map(|&i| (a * coarse_source.points[i] - b * coarse_source.points[i]).norm()).fold(0.0, f64::max)
    };
    let mut distinct: Vec<(Isometry3<f64>, f64)> = Vec::new();
    for f in found {
        if !distinct.iter().any(|d| moved(&d.0, &f.0) < 0.02 * diag) {
            distinct.push(f);
        }
        if distinct.len() == 4 {
            break;
        }
    }
    // Refine the best two on a larger sample; their overlaps decide (the join refines the
    // chosen one fully afterwards).
    let stride = source.points.len().div_ceil(4 * params.points).max(1);
    let larger: Vec<usize> = (0..source.points.len()).step_by(stride).collect();
    let medium = PairIcpParams { max_iterations: 2 * params.iterations, ..icp.clone() };
    let mut refined: Vec<(Isometry3<f64>, f64)> = Vec::new();
    for (z, _) in distinct.iter().take(2) {
        progress.check()?;
        if let Ok(r) = icp_sample(source, &larger, target, z, &medium, progress) {
            if !refined.iter().any(|d| moved(&d.0, &r.pose) < 0.02 * diag) {
                refined.push((r.pose, r.overlap));
            }
        }
    }
    refined.sort_by(|a, b| b.1.total_cmp(&a.1));
    match refined.as_slice() {
        [] => Ok(PairStart::None),
        [best, ..] if best.1 < min_overlap => Ok(PairStart::None),
        [best, second, ..] if second.1 >= params.ambiguity_ratio * best.1 => Ok(PairStart::Ambiguous { overlaps: (best.1, second.1) }),
        [best, ..] => Ok(PairStart::Found { pose: best.0, overlap: best.1 }),
    }
}

/// Places the stations still without a start by multi-start ICP against placed ones, one at a
/// time: the first pair that overlaps by `accept_overlap`, else the best pair found.
pub(crate) fn place_by_geometry(
    clouds: &[IcpCloud],
    poses: &mut [Isometry3<f64>],
    reports: &mut [StationReport],
    cp: &MultiStartParams,
    params: &JoinParams,
    notes: &mut Vec<String>,
    progress: &Progress,
) -> Result<()> {
    let n = clouds.len();
    let coarse: Vec<IcpCloud> = clouds
        .iter()
        .map(|c| {
            let stride = c.points.len().div_ceil(cp.coarse_points).max(1);
            let pts: Vec<Point3<f64>> = c.points.iter().step_by(stride).copied().collect();
            IcpCloud::new(pts, params.normal_k, cp.points, progress)
        })
        .collect::<Result<_>>()?;
    let mut order: Vec<usize> = (0..n).filter(|&k| reports[k].start != Start::None).collect();
    let mut tried = vec![vec![false; n]; n];
    // Pairs found but not yet used: (j, i, j → i, overlap).
    let mut found: Vec<(usize, usize, Isometry3<f64>, f64)> = Vec::new();
    loop {
        let unplaced: Vec<usize> = (0..n).filter(|&k| reports[k].start == Start::None).collect();
        if unplaced.is_empty() || order.is_empty() {
            return Ok(());
        }
        let mut accepted = None;
        'search: for &j in &unplaced {
            for &i in &order {
                if tried[i][j] {
                    continue;
                }
                tried[i][j] = true;
                let raw = poses[i].inverse() * poses[j];
                match start_pair(&coarse[j], &coarse[i], &clouds[j], &clouds[i], &raw, cp, &params.icp, params.min_overlap, progress)? {
                    PairStart::Found { pose, overlap } => {
                        found.push((j, i, pose, overlap));
                        if overlap >= cp.accept_overlap {
                            accepted = Some(found.len() - 1);
                            break 'search;
                        }
                    }
                    PairStart::Ambiguous { overlaps } => notes.push(format!(
                        "stations {i} and {j}: two distinct poses overlap {:.3} and {:.3}, the shape is ambiguous",
                        overlaps.0, overlaps.1
                    )),
                    PairStart::None => {}
                }
            }
        }
        let pick = accepted.or_else(|| {
            (0..found.len()).filter(|&k| reports[found[k].0].start == Start::None).max_by(|&a, &b| found[a].3.total_cmp(&found[b].3))
        });
        let Some(k) = pick else { return Ok(()) };
        let (j, i, pose, _) = found[k];
        poses[j] = poses[i] * pose;
        reports[j].start = Start::Coarse;
        order.push(j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_icosahedral_group_has_60_rotations_and_covers_so3() {
        let g = icosahedral();
        assert_eq!(g.len(), 60);
        // Closed under composition.
        for a in &g {
            for b in &g {
                let c = a * b;
                assert!(g.iter().any(|x| x.angle_to(&c) < 1e-9));
            }
        }
        // Every rotation lies within 45° of one of them (sampled; the largest gap is about 44.5°).
        let mut seed = 7u64;
        let mut u = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let q = UnitQuaternion::from_quaternion(Quaternion::new(u(), u(), u(), u()));
            let near = g.iter().map(|x| x.angle_to(&q)).fold(f64::INFINITY, f64::min);
            assert!(near.to_degrees() < 45.0, "{}", near.to_degrees());
        }
    }
}
