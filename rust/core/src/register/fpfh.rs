//! Fast point feature histograms (FPFH, Rusu et al. 2009): a 33-bin descriptor of the shape
//! around a point, invariant to rigid motion, the descriptor coarse registration matches.
//!
//! For a point `p` and each neighbour `q` within the radius, the Darboux frame of the pair gives
//! three angles (α, φ, θ) binned 11 ways each: the simplified histogram (SPFH). The FPFH of `p`
//! is its SPFH plus the distance-weighted mean of its neighbours' SPFHs, each 11-bin block then
//! scaled to sum 100. A global flip of every normal negates θ and φ's partner α, so it mirrors
//! the first and last blocks ([`mirrored`]): a scan whose normals are consistent but of unknown
//! sign is matched both ways at no extra cost.
use nalgebra::{Point3, Vector3};

use crate::local::par::map_points;
use crate::local::SpatialIndex;
use crate::{Progress, Result};

/// Bins per angle.
const BINS: usize = 11;
/// Length of a descriptor.
pub const FPFH_LEN: usize = 3 * BINS;
/// A descriptor.
pub type Fpfh = [f32; FPFH_LEN];

/// Bin of `x` in `[lo, hi]` split into [`BINS`].
fn bin(x: f64, lo: f64, hi: f64) -> usize {
    (((x - lo) / (hi - lo) * BINS as f64) as isize).clamp(0, BINS as isize - 1) as usize
}

/// The three pair angles of (p, n_p) and (q, n_q), as PCL and Open3D define them: the source of
/// the Darboux frame is the point whose normal makes the smaller angle with the line joining them.
fn pair_angles(p: &Point3<f64>, np: &Vector3<f64>, q: &Point3<f64>, nq: &Vector3<f64>) -> Option<[f64; 3]> {
    let d = q - p;
    let len = d.norm();
    if len <= 0.0 {
        return None;
    }
    let d = d / len;
    let (a1, a2) = (np.dot(&d), nq.dot(&d));
    let (n1, n2, d, theta) = if a1.abs().acos() > a2.abs().acos() { (nq, np, -d, -a2) } else { (np, nq, d, a1) };
    let v = d.cross(n1);
    let vl = v.norm();
    if vl <= 1e-12 {
        return None;
    }
    let v = v / vl;
    let w = n1.cross(&v);
    Some([w.dot(n2).atan2(n1.dot(n2)), v.dot(n2), theta])
}

/// FPFH of every point from its neighbours within `radius` (at most `max_nn`, nearest first).
/// `normals` must be unit and consistently oriented for the descriptors of two clouds to compare.
///
/// # Errors
/// [`crate::Error::InvalidInput`] for non-finite points; [`crate::Error::Cancelled`].
pub fn fpfh(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    radius: f64,
    max_nn: usize,
    progress: &Progress,
) -> Result<Vec<Fpfh>> {
    let n = points.len();
    let index = SpatialIndex::new(points)?;
    progress.start(2 * n as u64);
    let nbrs: Vec<Vec<(u32, f64)>> = map_points(n, progress, |i| {
        let mut v = index.within(&points[i], radius);
        v.retain(|&(j, _)| j as usize != i);
        v.truncate(max_nn);
        v
    })?;
    let spfh: Vec<[f64; FPFH_LEN]> = map_points(n, progress, |i| {
        let mut h = [0.0; FPFH_LEN];
        let mut count = 0.0;
        for &(j, _) in &nbrs[i] {
            let j = j as usize;
            if let Some([alpha, phi, theta]) = pair_angles(&points[i], &normals[i], &points[j], &normals[j]) {
                h[bin(alpha, -std::f64::consts::PI, std::f64::consts::PI)] += 1.0;
                h[BINS + bin(phi, -1.0, 1.0)] += 1.0;
                h[2 * BINS + bin(theta, -1.0, 1.0)] += 1.0;
                count += 1.0;
            }
        }
        if count > 0.0 {
            h.iter_mut().for_each(|x| *x *= 100.0 / count);
        }
        h
    })?;
    let floor = 0.1 * radius;
    Ok(nbrs
        .iter()
        .enumerate()
        .map(|(i, nb)| {
            let mut h = spfh[i];
            if !nb.is_empty() {
                let k = nb.len() as f64;
                for &(j, d2) in nb {
                    let w = 1.0 / (k * d2.sqrt().max(floor) / radius);
                    for (a, b) in h.iter_mut().zip(&spfh[j as usize]) {
                        *a += w * b;
                    }
                }
            }
            let mut out = [0.0f32; FPFH_LEN];
            for block in 0..3 {
                let r = block * BINS..(block + 1) * BINS;
                let s: f64 = h[r.clone()].iter().sum();
                for b in r {
                    out[b] = if s > 0.0 { (h[b] * 100.0 / s) as f32 } else { 0.0 };
                }
            }
            out
        })
        .collect())
}

/// The descriptor the same point has when every normal is flipped (α and θ change sign).
pub fn mirrored(h: &Fpfh) -> Fpfh {
    let mut out = *h;
    for b in 0..BINS {
        out[b] = h[BINS - 1 - b];
        out[2 * BINS + b] = h[3 * BINS - 1 - b];
    }
    out
}

/// Squared Euclidean distance between two descriptors.
pub fn distance2(a: &Fpfh, b: &Fpfh) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn sphere_and_plane() -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        // A hemisphere of radius 10 on a plane, on a 0.7 mm lattice.
        for i in -40..=40 {
            for j in -40..=40 {
                let (x, y) = (i as f64 * 0.7, j as f64 * 0.7);
                let r2 = x * x + y * y;
                if r2 < 100.0 {
                    let z = (100.0 - r2).sqrt();
                    p.push(Point3::new(x, y, z));
                    n.push(Vector3::new(x, y, z) / 10.0);
                } else {
                    p.push(Point3::new(x, y, 0.0));
                    n.push(Vector3::z());
                }
            }
        }
        (p, n)
    }

    #[test]
    fn descriptors_are_rigid_invariant_and_mirror_under_a_normal_flip() {
        let (p, n) = sphere_and_plane();
        let h = fpfh(&p, &n, 3.0, 100, &Progress::new()).unwrap();
        let m = Isometry3::from_parts(
            Translation3::new(5.0, -3.0, 20.0),
            UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0),
        );
        let (pm, nm): (Vec<_>, Vec<_>) = p.iter().zip(&n).map(|(p, n)| (m * p, m * n)).unzip();
        let hm = fpfh(&pm, &nm, 3.0, 100, &Progress::new()).unwrap();
        let flipped: Vec<_> = n.iter().map(|n| -n).collect();
        let hf = fpfh(&p, &flipped, 3.0, 100, &Progress::new()).unwrap();
        for i in (0..p.len()).step_by(97) {
            assert!(distance2(&h[i], &hm[i]) < 1e-6, "{i}: {:?} vs {:?}", h[i], hm[i]);
            assert!(distance2(&mirrored(&h[i]), &hf[i]) < 1e-6, "{i}");
            let blocks: Vec<f32> = (0..3).map(|b| h[i][b * BINS..(b + 1) * BINS].iter().sum()).collect();
            assert!(blocks.iter().all(|s| (s - 100.0).abs() < 1e-3), "{blocks:?}");
        }
        // The plane far from the sphere, the sphere's top and the rim differ.
        let at = |x: f64, y: f64| p.iter().position(|q| (q.x - x).abs() < 0.36 && (q.y - y).abs() < 0.36).unwrap();
        let (flat, top, rim) = (at(25.0, 25.0), at(0.0, 0.0), at(10.5, 0.0));
        assert!(distance2(&h[flat], &h[top]) > 100.0);
        assert!(distance2(&h[rim], &h[top]) > 100.0);
        assert!(distance2(&h[rim], &h[flat]) > 100.0);
    }
}
