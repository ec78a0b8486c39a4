//! Cross-checks of the exported NURBS data against OCCT: the core evaluation must agree with
//! OCCT's own evaluation of the same surface, and the surface must lie on the original face.
use asbuilt_core::design::Design;
use nalgebra::Vector3;
use serde::Serialize;

use crate::{Result, Shape};

/// The worst disagreement found by [`nurbs_agreement`].
#[derive(Clone, Debug, Default, Serialize)]
pub struct Agreement {
    /// Faces checked.
    pub faces: usize,
    /// Largest relative difference between core and OCCT point/derivatives.
    pub worst_relative: f64,
    /// Face (MapShapes index) and quantity (0 point, 1 Su, 2 Sv, 3 Suu, 4 Svv, 5 Suv) of it.
    pub worst_relative_at: Option<(usize, usize, [f64; 2])>,
    /// Largest distance of core-evaluated points to the original (unconverted) surface (mm).
    pub worst_distance: f64,
    /// Face of the worst distance.
    pub worst_distance_face: Option<usize>,
    /// Faces whose NURBS data fails `BSplineSurface::validate`, with the message.
    pub invalid: Vec<(usize, String)>,
}

/// Evaluates every face of `design` (exported from `shape`) on an `(n+1)²` grid over its
/// parameter box with the core NURBS code and with OCCT, and measures the distance of the
/// core's points to the original surfaces.
///
/// Relative difference: |core − occt| / (|occt| + 1e-3·c) where c = max(|P|, 1)/h^k is the
/// conditioning scale of the k-th derivative over the width h of the knot span evaluated, so that
/// vanishing derivatives (poles) and sliver faces are judged fairly.
pub fn nurbs_agreement(shape: &Shape, design: &Design, n: usize) -> Result<Agreement> {
    let mut a = Agreement { faces: design.faces.len(), ..Default::default() };
    let n = n.max(1);
    for f in &design.faces {
        if let Err(e) = f.surface.validate() {
            a.invalid.push((f.id, e.to_string()));
            continue;
        }
        let [u0, u1, v0, v1] = f.uv_bounds;
        let mut uv = Vec::with_capacity(2 * (n + 1) * (n + 1));
        for i in 0..=n {
            for j in 0..=n {
                // Exactly on the bounds at the ends: rounding must not step outside, where
                // OCCT extrapolates and the core clamps.
                uv.push(if i == n { u1 } else { u0 + (u1 - u0) * i as f64 / n as f64 });
                uv.push(if j == n { v1 } else { v0 + (v1 - v0) * j as f64 / n as f64 });
            }
        }
        let occt = shape.eval_exported_surface(f.id as u32, &uv)?;
        let mut points = Vec::with_capacity(3 * uv.len() / 2);
        for (k, c) in uv.chunks(2).enumerate() {
            let d = f.surface.derivatives(c[0], c[1]);
            let o = &occt[18 * k..18 * k + 18];
            let v = |i: usize| Vector3::new(o[3 * i], o[3 * i + 1], o[3 * i + 2]);
            // Rounding in any evaluator grows like |P|/h^k for the k-th derivative over a
            // knot span of width h (sliver faces of 1e-4 rad exist in real files), so each
            // quantity is judged against its own size plus that conditioning scale.
            let scale = d.point.coords.norm().max(1.0);
            let (hu, hv) = (span_width(&f.surface.knots_u, c[0]), span_width(&f.surface.knots_v, c[1]));
            let floor = [scale, scale / hu, scale / hv, scale / (hu * hu), scale / (hv * hv), scale / (hu * hv)];
            for (i, q) in [d.point.coords, d.du, d.dv, d.duu, d.dvv, d.duv].iter().enumerate() {
                let r = (q - v(i)).norm() / (v(i).norm() + 1e-3 * floor[i]);
                if r > a.worst_relative {
                    a.worst_relative = r;
                    a.worst_relative_at = Some((f.id, i, [c[0], c[1]]));
                }
            }
            points.extend([d.point.x, d.point.y, d.point.z]);
        }
        for d in shape.distance_to_original_surface(f.id as u32, &points)? {
            if d > a.worst_distance {
                a.worst_distance = d;
                a.worst_distance_face = Some(f.id);
            }
        }
    }
    Ok(a)
}

/// Width of the knot span that contains `x` (the last span at the upper end).
fn span_width(knots: &[f64], x: f64) -> f64 {
    let i = knots.partition_point(|&k| k <= x).clamp(1, knots.len() - 1);
    (knots[i] - knots[i - 1]).max(1e-300)
}
