//! A rigid pose from point pairs (Kabsch / Umeyama without scale, SVD): the initial pose from
//! three or more picked pairs, and the transform of matched targets or correspondences.
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::{Error, Result};

/// The rigid pose minimising `Σ |pose·from_i − to_i|²`, and the residual of each pair (mm).
///
/// # Errors
/// [`Error::InvalidInput`] when the lists differ in length, hold fewer than 3 pairs, a
/// coordinate is not finite, or the `from` points are (nearly) collinear, which leaves a
/// rotation free.
pub fn pose_from_pairs(from: &[Point3<f64>], to: &[Point3<f64>]) -> Result<(Isometry3<f64>, Vec<f64>)> {
    if from.len() != to.len() {
        return Err(Error::input("point pairs", format!("{} points against {}", from.len(), to.len())));
    }
    if from.len() < 3 {
        return Err(Error::input("point pairs", format!("{} pairs: at least 3 are needed", from.len())));
    }
    if from.iter().chain(to).any(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(Error::input("point pairs", "a coordinate is not finite"));
    }
    let n = from.len() as f64;
    let cf = from.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let ct = to.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (a, b) in from.iter().zip(to) {
        h += (a.coords - cf) * (b.coords - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let s = svd.singular_values;
    let spread = from.iter().map(|p| (p.coords - cf).norm()).fold(0.0, f64::max);
    // The second singular value measures the spread across the line of the points.
    let mut sorted = [s[0], s[1], s[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if !(sorted[1] > 1e-9 * spread * spread * n) {
        return Err(Error::input(
            "point pairs",
            "the points are (nearly) collinear: a rotation about their line is free",
        ));
    }
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let r = vt.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = ct - rot * cf;
    let pose = Isometry3::from_parts(Translation3::from(t), rot);
    let residuals = from.iter().zip(to).map(|(a, b)| (pose * a - b).norm()).collect();
    Ok((pose, residuals))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_known_pose_and_rejects_bad_input() {
        let truth = Isometry3::from_parts(
            Translation3::new(10.0, -4.0, 2.5),
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(1.0, 2.0, -0.5)), 2.3),
        );
        let from = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(100.0, 0.0, 0.0),
            Point3::new(0.0, 50.0, 0.0),
            Point3::new(10.0, 20.0, 30.0),
        ];
        let to: Vec<_> = from.iter().map(|p| truth * p).collect();
        let (pose, res) = pose_from_pairs(&from, &to).unwrap();
        assert!((pose.rotation.inverse() * truth.rotation).angle() < 1e-12);
        assert!((pose.translation.vector - truth.translation.vector).norm() < 1e-10);
        assert!(res.iter().all(|r| *r < 1e-10));
        // Exactly three pairs are enough; a reflection is never returned.
        let (p3, _) = pose_from_pairs(&from[..3], &to[..3]).unwrap();
        assert!((p3.rotation.inverse() * truth.rotation).angle() < 1e-12);
        // A picked pair 1 mm off shows in its residual.
        let mut off = to.clone();
        off[3].x += 1.0;
        let (_, res) = pose_from_pairs(&from, &off).unwrap();
        assert!(res[3] > 0.5);
        assert!(pose_from_pairs(&from[..2], &to[..2]).is_err());
        assert!(pose_from_pairs(&from, &to[..3]).is_err());
        let line = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 1.0, 1.0), Point3::new(2.0, 2.0, 2.0)];
        let e = pose_from_pairs(&line, &line).unwrap_err();
        assert!(e.to_string().contains("collinear"), "{e}");
    }
}
