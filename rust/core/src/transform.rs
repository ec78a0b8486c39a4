//! The one transform convention: a row-major 4x4 matrix in millimetres that maps scan
//! coordinates into the design frame (the same as the FreeCAD Placement given to the scan).
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::{Error, Result};

/// Row-major 4x4 (16 numbers) from an isometry.
pub fn to_row_major(iso: &Isometry3<f64>) -> [f64; 16] {
    let m = iso.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

/// Isometry from a row-major 4x4; fails unless the matrix is rigid (orthonormal rotation with
/// determinant +1 to 1e-9, last row 0 0 0 1).
pub fn from_row_major(m: &[f64; 16]) -> Result<Isometry3<f64>> {
    let h = Matrix4::from_row_slice(m);
    if m.iter().any(|x| !x.is_finite()) {
        return Err(Error::input("transform", "contains NaN or infinity"));
    }
    let last = [h[(3, 0)], h[(3, 1)], h[(3, 2)], h[(3, 3)]];
    if last != [0.0, 0.0, 0.0, 1.0] {
        return Err(Error::input("transform", format!("last row must be 0 0 0 1, got {last:?}")));
    }
    let r: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into();
    let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
    if ortho > 1e-9 || (r.determinant() - 1.0).abs() > 1e-9 {
        return Err(Error::input(
            "transform",
            format!("rotation part is not a proper rotation (|RᵀR−I| = {ortho:.2e}, det = {:.9})", r.determinant()),
        ));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::new(h[(0, 3)], h[(1, 3)], h[(2, 3)]), rot))
}

/// `q` as a unit quaternion: taken as it is when already unit to rounding (so that a written
/// pose reads back bit for bit), normalised otherwise; `None` for a zero or non-finite `q`.
pub fn unit_quaternion(q: nalgebra::Quaternion<f64>) -> Option<nalgebra::UnitQuaternion<f64>> {
    let n = q.norm();
    if !n.is_finite() || n < 1e-6 {
        None
    } else if (n - 1.0).abs() < 1e-14 {
        Some(nalgebra::UnitQuaternion::new_unchecked(q))
    } else {
        Some(nalgebra::UnitQuaternion::from_quaternion(q))
    }
}

/// A pose as JSON: 16 numbers row-major, a 4x4 array of rows, or an object holding either
/// under `"matrix"` (or `"pose"`); checked to be rigid as [`from_row_major`] does.
///
/// # Errors
/// [`Error::InvalidInput`] naming what is wrong (shape, a non-number, not rigid).
pub fn pose_from_json(v: &serde_json::Value) -> Result<[f64; 16]> {
    let v = match v {
        serde_json::Value::Object(o) => o
            .get("matrix")
            .or_else(|| o.get("pose"))
            .ok_or_else(|| Error::input("pose", "an object needs a `matrix` (4x4, row-major, mm)"))?,
        v => v,
    };
    let flat: Vec<&serde_json::Value> = match v.as_array() {
        Some(rows) if rows.len() == 4 && rows.iter().all(|r| r.is_array()) => {
            rows.iter().flat_map(|r| r.as_array().into_iter().flatten()).collect()
        }
        Some(items) => items.iter().collect(),
        None => return Err(Error::input("pose", "expected 16 numbers or a 4x4 array")),
    };
    if flat.len() != 16 {
        return Err(Error::input("pose", format!("{} numbers, expected 16 (4x4 row-major)", flat.len())));
    }
    let mut m = [0.0; 16];
    for (k, x) in flat.iter().enumerate() {
        m[k] = x.as_f64().ok_or_else(|| Error::input("pose", format!("entry {k} is not a number: {x}")))?;
    }
    from_row_major(&m)?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    #[test]
    fn round_trip_and_rejects_scale() {
        let iso = Isometry3::new(Vector3::new(1.0, -2.0, 3.5), Vector3::new(0.3, -0.2, 1.1));
        let back = from_row_major(&to_row_major(&iso)).unwrap();
        assert!((back.to_homogeneous() - iso.to_homogeneous()).abs().max() < 1e-12);
        let mut scaled = to_row_major(&iso);
        scaled[0] *= 2.0;
        assert!(from_row_major(&scaled).is_err());
    }

    #[test]
    fn pose_json_shapes() {
        let flat = serde_json::json!([1, 0, 0, 5, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
        let rows = serde_json::json!({"matrix": [[1, 0, 0, 5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]});
        assert_eq!(pose_from_json(&flat).unwrap(), pose_from_json(&rows).unwrap());
        let short = serde_json::json!([1, 2, 3]);
        assert!(pose_from_json(&short).unwrap_err().to_string().contains("3 numbers"));
        let scaled = serde_json::json!([2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);
        assert!(pose_from_json(&scaled).unwrap_err().to_string().contains("not a proper rotation"));
    }
}
