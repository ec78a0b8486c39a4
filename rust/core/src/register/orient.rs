//! Normals oriented by the design once the scan is registered: each normal is turned to agree
//! with the outward normal of the design face closest to its point, which no rule on the scan
//! alone gets right everywhere (thin walls, both sides of a sheet, separate patches).
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::deviation::DeviationModel;

/// Flips the `normals` of `points` (both in the design frame) that point into the design;
/// points farther than `max_distance` from it keep theirs. Returns how many were flipped.
pub fn orient_by_design(
    model: &DeviationModel,
    points: &[Point3<f64>],
    normals: &mut [Vector3<f64>],
    max_distance: f64,
) -> usize {
    let design = model.design();
    points
        .par_iter()
        .zip(normals.par_iter_mut())
        .filter(|(p, n)| {
            let Some(c) = model.closest_point(p, max_distance) else { return false };
            let f = &design.faces[c.face as usize];
            let Some(out) = f.surface.normal(c.uv[0], c.uv[1]) else { return false };
            let out = if f.reversed { -out.into_inner() } else { out.into_inner() };
            n.dot(&out) < 0.0
        })
        .map(|(_, n)| *n = -*n)
        .count()
}
