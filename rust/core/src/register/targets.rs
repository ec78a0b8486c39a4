//! Sphere targets of a known radius: detection and fit in one station, and matching between
//! two stations by their mutual distances (seed 000: stations joined through >= 3 shared
//! sphere targets).
//!
//! Detection votes with point + normal samples: a point `p` with unit normal `n` on a sphere of
//! radius `R` puts the centre at `p ± R n` (the sign of a PCA normal is unknown, so both are
//! cast; the wrong one scatters over a sphere of radius 2R). Candidates that gather at least
//! `min_points` votes within `vote_tolerance · R` seed a least-squares fit of the centre with the
//! radius held at `R` (Gauss–Newton on `Σ (|p − c| − R)²`), whose inlier band is re-estimated
//! from the robust spread of the residuals (3.5 × 1.4826 · MAD), so it follows the noise. A
//! sphere is kept when it has enough support, covers a cap (not a ring: a cylinder of radius
//! `R` also gathers votes), and its inside is empty (a wall crossing the sphere is not a target).
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use crate::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation, SpatialIndex};
use crate::{Error, Progress, Result};

/// Parameters of [`detect_spheres`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SphereParams {
    /// Known target radius (mm). Default 0, which is invalid: it must be set.
    pub radius: f64,
    /// Neighbours of the PCA normals used for voting. Default 16.
    pub k: usize,
    /// Votes (and final inliers) a sphere needs at least. Default 40.
    pub min_points: usize,
    /// Votes within this fraction of the radius of a candidate count for it. Default 0.1.
    pub vote_tolerance: f64,
    /// Half-width of the first inlier band, as a fraction of the radius; the final band comes
    /// from the residuals' robust spread, at most this. Default 0.05.
    pub max_band: f64,
    /// Smallest half-angle (degrees) of the cap the inliers must cover. Default 20.
    pub min_cap_deg: f64,
    /// Points strictly inside the sphere (closer to the centre than `R − 3 band`) may be at most
    /// this fraction of the inliers. Default 0.05.
    pub max_inside_fraction: f64,
    /// Points just outside the band (radial residual between 1 and 2 bands) may be at most
    /// this fraction of the inliers: noise ends at the band, a surface that only touches the
    /// sphere (a plane, a cylinder of radius R) goes on. Default 0.15.
    pub max_shell_fraction: f64,
    /// Largest RMS of the radial residuals (mm); 0 = no limit. Default 0.
    pub max_rms: f64,
}

impl Default for SphereParams {
    fn default() -> Self {
        SphereParams {
            radius: 0.0,
            k: 16,
            min_points: 40,
            vote_tolerance: 0.1,
            max_band: 0.05,
            min_cap_deg: 20.0,
            max_inside_fraction: 0.05,
            max_shell_fraction: 0.15,
            max_rms: 0.0,
        }
    }
}

impl SphereParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(name, v, "a finite number > 0"))
            }
        };
        pos("radius", self.radius)?;
        if self.k < 3 {
            return Err(Error::param("k", self.k, ">= 3"));
        }
        if self.min_points < 4 {
            return Err(Error::param("min_points", self.min_points, ">= 4 (a sphere needs 4 points)"));
        }
        pos("vote_tolerance", self.vote_tolerance)?;
        if !(self.max_band > 0.0 && self.max_band < 1.0) {
            return Err(Error::param("max_band", self.max_band, "a fraction of the radius in (0, 1)"));
        }
        if !(self.min_cap_deg >= 0.0 && self.min_cap_deg < 90.0) {
            return Err(Error::param("min_cap_deg", self.min_cap_deg, "an angle in [0, 90) degrees"));
        }
        if !(0.0..=1.0).contains(&self.max_inside_fraction) {
            return Err(Error::param("max_inside_fraction", self.max_inside_fraction, "a fraction in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&self.max_shell_fraction) {
            return Err(Error::param("max_shell_fraction", self.max_shell_fraction, "a fraction in [0, 1]"));
        }
        if !(self.max_rms.is_finite() && self.max_rms >= 0.0) {
            return Err(Error::param("max_rms", self.max_rms, "a finite number >= 0 mm"));
        }
        Ok(())
    }
}

/// A fitted sphere target, in the frame of the points it was found in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sphere {
    /// Centre (mm).
    pub centre: Point3<f64>,
    /// RMS of the radial residuals `|p − c| − R` of the inliers (mm).
    pub rms: f64,
    /// Inlier count.
    pub points: usize,
    /// Half-width of the final inlier band (mm).
    pub band: f64,
    /// Half-angle (degrees) of the cap the inliers cover (from the mean direction's length).
    pub cap_deg: f64,
}

/// A candidate sphere (a cluster of centre votes) that was not taken for a target, and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RejectedSphere {
    /// Its centre as fitted (or the votes' mean, when the fit failed) (mm).
    pub centre: Point3<f64>,
    /// Points within its inlier band.
    pub points: usize,
    /// Why it is not a target.
    pub reason: String,
}

/// Rejected candidates kept per station, those with the most points first.
const MAX_REJECTED: usize = 10;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

/// Inliers of the sphere (`c`, `r`) within `band`, by index.
fn inliers(index: &SpatialIndex, points: &[Point3<f64>], c: &Point3<f64>, r: f64, band: f64) -> Vec<u32> {
    index
        .within(c, r + band)
        .into_iter()
        .filter(|&(i, _)| ((points[i as usize] - c).norm() - r).abs() <= band)
        .map(|(i, _)| i)
        .collect()
}

/// Gauss–Newton on the centre with the radius held at `r`; `None` when singular.
fn fit_centre(points: &[Point3<f64>], ids: &[u32], mut c: Point3<f64>, r: f64) -> Option<Point3<f64>> {
    for _ in 0..20 {
        let mut a = Matrix3::zeros();
        let mut b = Vector3::zeros();
        for &i in ids {
            let d = points[i as usize] - c;
            let len = d.norm();
            if len < 1e-12 {
                continue;
            }
            let u = d / len;
            a += u * u.transpose();
            b += u * (len - r);
        }
        let step = a.cholesky()?.solve(&b);
        c += step;
        if step.norm() < 1e-9 * r {
            break;
        }
    }
    Some(c)
}

/// Fits and checks the sphere seeded at `seed`; `Err` when it is not a target, with why.
fn fit_sphere(index: &SpatialIndex, points: &[Point3<f64>], seed: Point3<f64>, p: &SphereParams) -> Result<Sphere, RejectedSphere> {
    let r = p.radius;
    let mut band = p.max_band * r;
    let mut c = seed;
    let reject = |c: Point3<f64>, points: usize, reason: String| RejectedSphere { centre: c, points, reason };
    for _ in 0..4 {
        let ids = inliers(index, points, &c, r, band);
        if ids.len() < p.min_points {
            return Err(reject(c, ids.len(), format!("{} points on it, fewer than min_points {}", ids.len(), p.min_points)));
        }
        c = fit_centre(points, &ids, c, r)
            .ok_or_else(|| reject(c, ids.len(), "its centre fit did not converge".to_string()))?;
        let mad = median(ids.iter().map(|&i| ((points[i as usize] - c).norm() - r).abs()).collect());
        // The band follows the noise, never wider than the first one and never so narrow that
        // noise-free data loses its points.
        band = (3.5 * 1.4826 * mad).clamp(1e-6 * r, p.max_band * r);
    }
    let ids = inliers(index, points, &c, r, band);
    if ids.len() < p.min_points {
        return Err(reject(c, ids.len(), format!("{} points on it, fewer than min_points {}", ids.len(), p.min_points)));
    }
    let n = ids.len() as f64;
    let (mut s2, mut mean, mut m) = (0.0, Vector3::zeros(), Matrix3::zeros());
    for &i in &ids {
        let d = points[i as usize] - c;
        let len = d.norm();
        s2 += (len - r) * (len - r);
        let u = d / len.max(1e-12);
        mean += u;
        m += u * u.transpose();
    }
    let rms = (s2 / n).sqrt();
    // For a cap of half-angle θ (area-uniform) the mean direction has length (1 + cos θ) / 2.
    let cos = (2.0 * (mean / n).norm() - 1.0).clamp(-1.0, 1.0);
    let cap_deg = cos.acos().to_degrees();
    // Directions all in one plane (an arc or a ring, as a cylinder of radius R gives) leave the
    // second-moment matrix singular; a cap of 12° or more does not.
    let eig = SymmetricEigen::new(m / n).eigenvalues;
    let flat = eig.min();
    // All around the centre, yet thin across one direction: a band of a cylinder of radius R
    // (near a pipe's end, the shell test alone let it through), not a sphere seen whole.
    let band_of_cylinder = cap_deg > 90.0 && flat < 0.15 * eig.max();
    let inside = index.within(&c, (r - 3.0 * band).max(0.0)).len();
    let shell = inliers(index, points, &c, r, 2.0 * band).len() - ids.len();
    let why = if cap_deg < p.min_cap_deg {
        Some(format!("its points cover a cap of {cap_deg:.1}°, under min_cap_deg {}°", p.min_cap_deg))
    } else if flat < 0.01 || band_of_cylinder {
        Some("its points lie on one ring or arc (a cylinder of the radius gives that)".to_string())
    } else if inside as f64 > p.max_inside_fraction * n {
        Some(format!("{inside} points inside it: a solid, not a sphere's surface"))
    } else if shell as f64 > p.max_shell_fraction * n {
        Some(format!("{shell} points just outside its band: part of a larger surface"))
    } else if p.max_rms > 0.0 && rms > p.max_rms {
        Some(format!("residual RMS {rms:.3} mm over max_rms {}", p.max_rms))
    } else {
        None
    };
    match why {
        Some(reason) => Err(reject(c, ids.len(), reason)),
        None => Ok(Sphere { centre: c, rms, points: ids.len(), band, cap_deg }),
    }
}

/// Finds the sphere targets of radius `params.radius` among `points` (one station, any frame),
/// strongest first (most inliers); see the module doc.
///
/// Complexity: the kNN normals (O(n k log n)) and one radius query per vote.
///
/// ```
/// use asbuilt_core::register::{detect_spheres, SphereParams};
/// use nalgebra::Point3;
/// // A noise-free hemisphere of radius 10 about (1, 2, 3), 20 × 40 samples.
/// let mut pts = Vec::new();
/// for i in 0..20 {
///     for j in 0..40 {
///         let (t, f) = (0.05 + 1.5 * i as f64 / 20.0, j as f64 * std::f64::consts::TAU / 40.0);
///         pts.push(Point3::new(1.0 + 10.0 * t.sin() * f.cos(), 2.0 + 10.0 * t.sin() * f.sin(), 3.0 + 10.0 * t.cos()));
///     }
/// }
/// let found = detect_spheres(&pts, &SphereParams { radius: 10.0, ..Default::default() }, &Default::default()).unwrap();
/// assert_eq!(found.len(), 1);
/// assert!((found[0].centre - Point3::new(1.0, 2.0, 3.0)).norm() < 1e-6);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`SphereParams::validate`]; [`Error::InvalidInput`] for a
/// non-finite point; [`Error::Cancelled`].
pub fn detect_spheres(points: &[Point3<f64>], params: &SphereParams, progress: &Progress) -> Result<Vec<Sphere>> {
    Ok(detect_spheres_explained(points, params, progress)?.0)
}

/// [`detect_spheres`], with the candidates it did not take and why (at most 10, those with the
/// most points first; candidates with fewer than `min_points` points are not listed).
///
/// # Errors
/// As [`detect_spheres`].
pub fn detect_spheres_explained(
    points: &[Point3<f64>],
    params: &SphereParams,
    progress: &Progress,
) -> Result<(Vec<Sphere>, Vec<RejectedSphere>)> {
    params.validate()?;
    if points.len() < params.min_points.max(params.k + 1) {
        return Ok((Vec::new(), Vec::new()));
    }
    let nb = Neighbourhoods::build(points, &NeighbourParams { k: params.k, radius: None }, progress)?;
    let np = NormalParams { k: params.k, orientation: Orientation::None, smoothing_passes: 0, ..Default::default() };
    let normals = estimate_normals(points, &nb, &np, progress)?;
    detect_spheres_with_normals(points, &normals.normals, &normals.degenerate, params, progress)
}

/// Refuses a target radius larger than the station's extent: no such sphere can be in it, and
/// the centre votes, one radius off the points, would all count for each other (a radius of
/// 1e9 mm ran for minutes).
fn check_radius_against_extent(points: &[Point3<f64>], r: f64) -> Result<()> {
    let (lo, hi) = points.iter().fold(
        (Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY), Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    let diagonal = (hi - lo).norm();
    if diagonal.is_finite() && r > diagonal {
        return Err(Error::param(
            "radius",
            format!("{r} mm"),
            format!("a target radius within the station's extent ({diagonal:.1} mm across): is it in the scan's unit?"),
        ));
    }
    Ok(())
}

/// [`detect_spheres`] with normals already estimated (`degenerate` ones cast no vote).
pub(crate) fn detect_spheres_with_normals(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    degenerate: &[bool],
    params: &SphereParams,
    progress: &Progress,
) -> Result<(Vec<Sphere>, Vec<RejectedSphere>)> {
    let r = params.radius;
    check_radius_against_extent(points, r)?;
    let mut votes = Vec::with_capacity(2 * points.len());
    for ((p, n), &d) in points.iter().zip(normals).zip(degenerate) {
        if !d {
            votes.push(p - r * n);
            votes.push(p + r * n);
        }
    }
    if votes.len() < params.min_points {
        return Ok((Vec::new(), Vec::new()));
    }
    progress.check()?;
    let vindex = SpatialIndex::new(&votes)?;
    let tol = params.vote_tolerance * r;
    let counts: Vec<usize> = crate::local::par::map_points(votes.len(), progress, |i| vindex.within(&votes[i], tol).len())?;
    let mut order: Vec<usize> = (0..votes.len()).filter(|&i| counts[i] >= params.min_points).collect();
    order.sort_by(|&a, &b| counts[b].cmp(&counts[a]).then(a.cmp(&b)));
    let index = SpatialIndex::new(points)?;
    let mut found: Vec<Sphere> = Vec::new();
    let mut rejected: Vec<RejectedSphere> = Vec::new();
    let mut tried: Vec<Point3<f64>> = Vec::new();
    for i in order {
        let v = votes[i];
        // One try per cluster of votes: seeds near a tried one (kept or not) add nothing.
        if tried.iter().any(|t| (t - v).norm() < 2.0 * tol) || found.iter().any(|s| (s.centre - v).norm() < r) {
            continue;
        }
        tried.push(v);
        progress.check()?;
        let seed = Point3::from(
            vindex.within(&v, tol).iter().map(|&(j, _)| votes[j as usize].coords).sum::<Vector3<f64>>()
                / counts[i] as f64,
        );
        match fit_sphere(&index, points, seed, params) {
            Ok(s) if !found.iter().any(|f| (f.centre - s.centre).norm() < r) => found.push(s),
            Ok(_) => {}
            Err(why) if why.points >= params.min_points => rejected.push(why),
            Err(_) => {}
        }
    }
    found.sort_by(|a, b| b.points.cmp(&a.points));
    // A candidate that a found target explains (the same sphere, refitted) is no rejection.
    rejected.retain(|x| !found.iter().any(|f| (f.centre - x.centre).norm() < r));
    rejected.sort_by(|a, b| b.points.cmp(&a.points));
    rejected.truncate(MAX_REJECTED);
    Ok((found, rejected))
}

/// Target pairs `(index in a, index in b)` that two stations share, by their mutual distances.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetMatch {
    /// The largest set of pairs whose distances agree within the tolerance.
    pub pairs: Vec<(usize, usize)>,
    /// Other sets of the same size that give a different pose (a symmetric target layout):
    /// the match is ambiguous when this is not empty.
    pub alternatives: Vec<Vec<(usize, usize)>>,
}

/// Matches the targets of two stations (each in its own frame) by their mutual distances:
/// the largest set of pairs in which every two pairs agree, `| |a_i − a_k| − |b_j − b_l| | <=
/// tolerance` (mm), found exhaustively (target counts are small). Sets of that size that differ
/// (a symmetric layout, e.g. targets on a regular ring) are returned as alternatives.
pub fn match_targets(a: &[Point3<f64>], b: &[Point3<f64>], tolerance: f64) -> TargetMatch {
    let nodes: Vec<(usize, usize)> = (0..a.len()).flat_map(|i| (0..b.len()).map(move |j| (i, j))).collect();
    let n = nodes.len();
    let ok = |x: usize, y: usize| {
        let ((i, j), (k, l)) = (nodes[x], nodes[y]);
        i != k && j != l && ((a[i] - a[k]).norm() - (b[j] - b[l]).norm()).abs() <= tolerance
    };
    let adj: Vec<Vec<bool>> = (0..n).map(|x| (0..n).map(|y| x != y && ok(x, y)).collect()).collect();
    let mut best: Vec<Vec<usize>> = Vec::new();
    let mut size = 0;
    // Bron–Kerbosch with pivoting over the consistency graph; every maximum clique is kept.
    fn bk(r: &mut Vec<usize>, p: Vec<usize>, x: Vec<usize>, adj: &[Vec<bool>], best: &mut Vec<Vec<usize>>, size: &mut usize, budget: &mut usize) {
        if *budget == 0 {
            return;
        }
        *budget -= 1;
        if p.is_empty() && x.is_empty() {
            if r.len() > *size {
                *size = r.len();
                best.clear();
            }
            if r.len() == *size {
                best.push(r.clone());
            }
            return;
        }
        if r.len() + p.len() < *size {
            return;
        }
        let pivot = *p.iter().chain(&x).max_by_key(|&&u| p.iter().filter(|&&v| adj[u][v]).count()).unwrap_or(&0);
        let cand: Vec<usize> = p.iter().copied().filter(|&v| !adj[pivot][v]).collect();
        let (mut p, mut x) = (p, x);
        for v in cand {
            r.push(v);
            let np = p.iter().copied().filter(|&u| adj[v][u]).collect();
            let nx = x.iter().copied().filter(|&u| adj[v][u]).collect();
            bk(r, np, nx, adj, best, size, budget);
            r.pop();
            p.retain(|&u| u != v);
            x.push(v);
        }
    }
    let mut budget = 200_000;
    bk(&mut Vec::new(), (0..n).collect(), Vec::new(), &adj, &mut best, &mut size, &mut budget);
    let mut sets: Vec<Vec<(usize, usize)>> = best
        .into_iter()
        .map(|c| {
            let mut s: Vec<(usize, usize)> = c.into_iter().map(|x| nodes[x]).collect();
            s.sort();
            s
        })
        .collect();
    sets.sort();
    sets.dedup();
    if sets.is_empty() || size < 2 {
        return TargetMatch { pairs: Vec::new(), alternatives: Vec::new() };
    }
    let first = sets.remove(0);
    TargetMatch { pairs: first, alternatives: sets }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere_points(c: Point3<f64>, r: f64, count: usize, cap: f64) -> Vec<Point3<f64>> {
        // Fibonacci points on the cap about +z of half-angle `cap` (radians).
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..count)
            .map(|i| {
                let z = 1.0 - (1.0 - cap.cos()) * (i as f64 + 0.5) / count as f64;
                let s = (1.0 - z * z).sqrt();
                let f = golden * i as f64;
                c + r * Vector3::new(s * f.cos(), s * f.sin(), z)
            })
            .collect()
    }

    #[test]
    fn finds_spheres_beside_a_plane_and_rejects_a_cylinder() {
        let r = 15.0;
        let mut pts = sphere_points(Point3::new(0.0, 0.0, 0.0), r, 600, 1.4);
        pts.extend(sphere_points(Point3::new(80.0, 10.0, -5.0), r, 300, 0.9));
        // A plane and a cylinder of the same radius (a ring of votes along its axis).
        for i in 0..60 {
            for j in 0..60 {
                pts.push(Point3::new(-60.0 + 2.0 * i as f64, -60.0 + 2.0 * j as f64, -40.0));
            }
        }
        for i in 0..80 {
            for j in 0..40 {
                let f = std::f64::consts::PI * j as f64 / 40.0;
                pts.push(Point3::new(-100.0 + r * f.cos(), 50.0 + r * f.sin(), -30.0 + i as f64));
            }
        }
        let p = SphereParams { radius: r, ..Default::default() };
        let s = detect_spheres(&pts, &p, &Progress::new()).unwrap();
        assert_eq!(s.len(), 2, "{s:?}");
        assert!(s[0].centre.coords.norm() < 1e-6, "{:?}", s[0]);
        assert!((s[1].centre - Point3::new(80.0, 10.0, -5.0)).norm() < 1e-6, "{:?}", s[1]);
        assert!(s[0].rms < 1e-6 && s[0].cap_deg > 70.0);
        let e = detect_spheres(&pts, &SphereParams::default(), &Progress::new()).unwrap_err();
        assert!(e.to_string().contains("radius"), "{e}");
        assert!(detect_spheres(&pts[..3], &p, &Progress::new()).unwrap().is_empty());
    }

    #[test]
    fn matches_by_distances_and_flags_a_symmetric_layout() {
        let a = [Point3::new(0.0, 0.0, 0.0), Point3::new(100.0, 0.0, 0.0), Point3::new(0.0, 60.0, 0.0), Point3::new(30.0, 40.0, 70.0)];
        // b holds a's targets 3, 0, 1 in another order plus a stray one.
        let b = [a[3], Point3::new(500.0, 0.0, 0.0), a[0], a[1]];
        let m = match_targets(&a, &b, 0.5);
        assert_eq!(m.pairs, vec![(0, 2), (1, 3), (3, 0)]);
        assert!(m.alternatives.is_empty());
        // A square: every rotation of it matches as well.
        let sq = [Point3::new(0.0, 0.0, 0.0), Point3::new(50.0, 0.0, 0.0), Point3::new(50.0, 50.0, 0.0), Point3::new(0.0, 50.0, 0.0)];
        let m = match_targets(&sq, &sq, 0.1);
        assert_eq!(m.pairs.len(), 4);
        assert!(!m.alternatives.is_empty());
    }
}
