//! Cloud coordinates back to source coordinates, the inverse of what [`finish`](super::finish)
//! does at load (`mm = source · k − shift`).
//!
//! For a value the reader made, `x = fl(s · k)`, the division `fl(x / k)` gives back a float
//! whose product with `k` is `x` again (tested below for every unit), so a cloud read in feet,
//! written in feet and read again is the same cloud bit for bit. For other `x`, no float
//! `y` may have `fl(y · k) = x` at all; division is then the nearest there is.
use nalgebra::{Point3, Vector3};

/// Source coordinates of a cloud point: `(p + shift) / k`, leaving a coordinate untouched when
/// its shift is 0 and `k` is 1 (keeps `-0.0`).
pub(crate) fn output_point(p: &Point3<f64>, shift: &Vector3<f64>, k: f64) -> [f64; 3] {
    let mut o = [p.x, p.y, p.z];
    for (c, s) in o.iter_mut().zip(shift.iter()) {
        if *s != 0.0 {
            *c += s;
        }
        if k != 1.0 {
            *c /= k;
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::SourceUnits;

    #[test]
    fn values_read_in_a_unit_come_back_exactly() {
        for u in [SourceUnits::Foot, SourceUnits::UsSurveyFoot, SourceUnits::Inch, SourceUnits::Metre] {
            let k = u.to_mm();
            for i in 0..200_000 {
                let src = (i as f64 * 0.731).sin() * 10f64.powi(i % 9 - 3);
                let mm = src * k;
                let back = output_point(&Point3::new(mm, 0.0, 0.0), &Vector3::zeros(), k)[0];
                assert_eq!((back * k).to_bits(), mm.to_bits(), "{u:?}, source value {src:e}");
            }
        }
    }
}
