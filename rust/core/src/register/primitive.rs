//! Coarse poses from a fitted primitive, for scans that local descriptors cannot place.
//!
//! A band scanned around one cylinder (a turned part seen through a ring) has the same
//! descriptor everywhere, and the design's descriptors there include the faces beyond the
//! band, so FPFH matching finds nothing reliable. Its geometry is still plain: fit a cylinder
//! to the scan (RANSAC on point + normal pairs), and put its axis on the axis of every design
//! cylinder of about the same radius (both directions), the band's middle at the face's middle.
//! The spin about the axis is arbitrary (the scan cannot fix it); ICP does the rest.
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::design::{Design, SurfaceKind};

/// A cylinder fitted to points: axis through `point` along `axis`, `radius`, share of inliers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderFit {
    /// A point on the axis.
    pub point: Point3<f64>,
    /// Unit axis.
    pub axis: Vector3<f64>,
    /// Radius (mm).
    pub radius: f64,
    /// Share of the points within the tolerance of it.
    pub inliers: f64,
}

/// Fits a cylinder to `points` with unit `normals` (any sign) by RANSAC: two points and their
/// normals give the axis (the normals' cross product) and, in the plane across it, the centre
/// (where the normal lines meet) and the radius. Inliers lie within `tol` of the surface with a
/// normal within 15° of radial. None for fewer than 10 points or no consistent pair.
pub fn fit_cylinder(points: &[Point3<f64>], normals: &[Vector3<f64>], tol: f64, seed: u64) -> Option<CylinderFit> {
    let n = points.len();
    if n < 10 {
        return None;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let cos15 = 15f64.to_radians().cos();
    let mut best: Option<(usize, CylinderFit)> = None;
    for _ in 0..300 {
        let (i, j) = (rng.random_range(0..n), rng.random_range(0..n));
        let axis = normals[i].cross(&normals[j]);
        if axis.norm() < 0.2 {
            continue;
        }
        let axis = axis.normalize();
        // In the plane across the axis: p_i + s n_i = p_j + t n_j (least squares, 2 unknowns).
        let flat = |v: Vector3<f64>| v - axis * axis.dot(&v);
        let (ni, nj) = (flat(normals[i]).normalize(), flat(normals[j]).normalize());
        let d = flat(points[j] - points[i]);
        let c = ni.dot(&nj);
        let det = 1.0 - c * c;
        if det < 1e-6 {
            continue;
        }
        let s = (d.dot(&ni) - c * d.dot(&nj)) / det;
        let centre = points[i] + ni * s;
        let radius = flat(points[i] - centre).norm();
        if !(radius.is_finite() && radius > tol) {
            continue;
        }
        let count = points
            .iter()
            .zip(normals)
            .filter(|(p, nm)| {
                let r = flat(*p - centre);
                let l = r.norm();
                (l - radius).abs() < tol && l > 0.0 && (r / l).dot(nm).abs() > cos15
            })
            .count();
        if best.as_ref().is_none_or(|b| count > b.0) {
            best = Some((count, CylinderFit { point: centre, axis, radius, inliers: count as f64 / n as f64 }));
        }
    }
    best.map(|b| b.1)
}

/// Least-squares refinement of a cylinder `fit` (axis, point and radius all free) on `points`
/// within `tol` of it: Gauss–Newton on the radial residuals `|(p − c) × a| − r`, the axis
/// perturbed in the plane across it. The radius is the data's own, so a part whose real radius
/// differs from the design's still gives its true axis.
pub fn refine_cylinder(points: &[Point3<f64>], fit: &CylinderFit, tol: f64, iterations: usize) -> CylinderFit {
    let mut f = *fit;
    let residual = |f: &CylinderFit, p: &Point3<f64>| (p - f.point).cross(&f.axis).norm() - f.radius;
    let inliers: Vec<Point3<f64>> = points.iter().filter(|p| residual(fit, p).abs() < tol).copied().collect();
    if inliers.len() < 10 {
        return f;
    }
    for _ in 0..iterations {
        let across = if f.axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let u = f.axis.cross(&across).normalize();
        let v = f.axis.cross(&u);
        // Parameters: axis tilt (α, β), axis shift (γ, δ), radius change ρ.
        let moved = |x: &[f64; 5]| CylinderFit {
            axis: (f.axis + u * x[0] + v * x[1]).normalize(),
            point: f.point + u * x[2] + v * x[3],
            radius: f.radius + x[4],
            inliers: f.inliers,
        };
        let mut jtj = nalgebra::Matrix5::<f64>::zeros();
        let mut jtr = nalgebra::Vector5::<f64>::zeros();
        let h = 1e-7;
        for p in &inliers {
            let r0 = residual(&f, p);
            let mut j = nalgebra::Vector5::<f64>::zeros();
            for k in 0..5 {
                let mut x = [0.0; 5];
                x[k] = if k < 2 { h } else { h * f.radius.max(1.0) };
                j[k] = (residual(&moved(&x), p) - r0) / x[k];
            }
            jtj += j * j.transpose();
            jtr += j * r0;
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else { break };
        f = moved(&[step[0], step[1], step[2], step[3], step[4]]);
        if step.norm() < 1e-12 * f.radius.max(1.0) {
            break;
        }
    }
    // Keep the axis point nearest the points' centroid, so it stays meaningful.
    let c = inliers.iter().map(|p| p.coords).sum::<Vector3<f64>>() / inliers.len() as f64;
    f.point += f.axis * f.axis.dot(&(c - f.point.coords));
    f
}

/// Poses (scan → design) that put the scan's cylinder `fit` on each design cylinder whose
/// radius is within `radius_tol` of it, axis both ways, the scan's axial middle at the face's.
pub fn cylinder_poses(
    design: &Design,
    points: &[Point3<f64>],
    fit: &CylinderFit,
    radius_tol: f64,
) -> Vec<Isometry3<f64>> {
    // The scan's axial middle, on its axis.
    let t: Vec<f64> = points.iter().map(|p| fit.axis.dot(&(p - fit.point))).collect();
    let (lo, hi) = t.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let scan_mid = fit.point + fit.axis * (0.5 * (lo + hi));
    let mut out = Vec::new();
    for f in &design.faces {
        let SurfaceKind::Cylinder { frame, radius } = &f.kind else { continue };
        if (radius - fit.radius).abs() > radius_tol {
            continue;
        }
        let Some(mesh) = &f.mesh else { continue };
        let z = frame.z.normalize();
        let (zl, zh) = mesh
            .vertices
            .iter()
            .map(|v| z.dot(&(v - frame.origin)))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        if !(zl.is_finite() && zh.is_finite()) {
            continue;
        }
        let design_mid = frame.origin + z * (0.5 * (zl + zh));
        for dir in [z, -z] {
            let rot = Rotation3::rotation_between(&fit.axis, &dir).unwrap_or_else(|| {
                // Opposite: a half turn about any axis across.
                let across = if fit.axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
                Rotation3::from_axis_angle(
                    &nalgebra::Unit::new_normalize(fit.axis.cross(&across)),
                    std::f64::consts::PI,
                )
            });
            let rot = UnitQuaternion::from_rotation_matrix(&rot);
            let tr = design_mid.coords - rot * scan_mid.coords;
            out.push(Isometry3::from_parts(Translation3::from(tr), rot));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_band_of_a_cylinder_is_fitted() {
        // A 120° arc of a band of radius 40 about the axis (1, 1, 0) through (5, -3, 2).
        let axis = Vector3::new(1.0, 1.0, 0.0).normalize();
        let u = Vector3::z();
        let v = axis.cross(&u);
        let c = Point3::new(5.0, -3.0, 2.0);
        let (mut p, mut n) = (Vec::new(), Vec::new());
        for i in 0..60 {
            for k in 0..30 {
                let a = 2.0 * std::f64::consts::PI / 3.0 * i as f64 / 60.0;
                let r = u * a.cos() + v * a.sin();
                p.push(c + r * 40.0 + axis * k as f64);
                n.push(if i % 2 == 0 { r } else { -r });
            }
        }
        let fit = fit_cylinder(&p, &n, 0.1, 1).unwrap();
        assert!((fit.radius - 40.0).abs() < 1e-9, "{fit:?}");
        assert!(fit.axis.dot(&axis).abs() > 1.0 - 1e-12);
        assert!((fit.point - c).cross(&axis).norm() < 1e-9);
        assert!(fit.inliers > 0.999);
        // Refined from 2° and 0.5 mm off with a radius 1 % off, on noisy points.
        let mut seed = 9u64;
        let mut noise = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02
        };
        let noisy: Vec<_> = p.iter().zip(&n).map(|(p, n)| p + n * noise()).collect();
        let off = CylinderFit { axis: (axis + u * 0.035).normalize(), point: c + v * 0.5, radius: 40.4, inliers: 1.0 };
        let r = refine_cylinder(&noisy, &off, 2.0, 20);
        assert!(r.axis.angle(&axis).to_degrees() < 0.01, "{r:?}");
        assert!((r.point - c).cross(&axis).norm() < 0.01 && (r.radius - 40.0).abs() < 0.01, "{r:?}");
    }
}
