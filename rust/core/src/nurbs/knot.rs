//! Knot insertion (The NURBS Book A5.1, CurveKnotIns; surfaces row by row as in A5.3).
use nalgebra::{Point3, Vector4};

use super::curve::{BSplineCurve, ControlPoint};
use super::surface::BSplineSurface;
use crate::{Error, Result};

/// Where `t` goes in `(knots, mults)`: `(k, s, at)` with `k` the expanded span index,
/// `s` the multiplicity `t` already has and `at` its slot in the distinct knots.
///
/// # Errors
/// [`Error::InvalidParam`] if `t` is not strictly inside the domain, or `s + times` exceeds
/// the degree (the curve would split).
fn locate(name: &'static str, t: f64, times: u32, p: usize, knots: &[f64], mults: &[u32]) -> Result<(usize, usize, usize)> {
    let (t0, t1) = (knots[0], knots[knots.len() - 1]);
    if !(t > t0 && t < t1) {
        return Err(Error::param(name, t, format!("strictly inside the knot range ({t0}, {t1})")));
    }
    // First distinct knot >= t; t > knots[0] so at >= 1.
    let at = knots.partition_point(|&k| k < t);
    let s = if knots[at] == t { mults[at] as usize } else { 0 };
    if s + times as usize > p {
        return Err(Error::param(
            "times",
            times,
            format!("at most degree - existing multiplicity = {p} - {s} at {name} = {t}"),
        ));
    }
    // Span k: U[k] <= t < U[k+1] in expanded indexing.
    let below: usize = mults[..at].iter().map(|&m| m as usize).sum();
    let k = below + s - 1;
    Ok((k, s, at))
}

/// Inserts `t` `r` times into the homogeneous polygon `pw` (expanded knots `up`), A5.1.
fn insert_polygon(p: usize, up: &[f64], pw: &[Vector4<f64>], t: f64, k: usize, s: usize, r: usize) -> Vec<Vector4<f64>> {
    let np = pw.len() - 1;
    let mut qw = vec![Vector4::zeros(); pw.len() + r];
    qw[..=k - p].copy_from_slice(&pw[..=k - p]);
    qw[k - s + r..=np + r].copy_from_slice(&pw[k - s..=np]);
    let mut rw: Vec<Vector4<f64>> = pw[k - p..=k - s].to_vec();
    let mut l = k - p;
    for j in 1..=r {
        l = k - p + j;
        for i in 0..=p - j - s {
            let alpha = (t - up[l + i]) / (up[i + k + 1] - up[l + i]);
            rw[i] = alpha * rw[i + 1] + (1.0 - alpha) * rw[i];
        }
        qw[l] = rw[0];
        qw[k + r - j - s] = rw[p - j - s];
    }
    if l + 1 < k - s {
        qw[l + 1..k - s].copy_from_slice(&rw[1..k - s - l]);
    }
    qw
}

fn expand(knots: &[f64], mults: &[u32]) -> Vec<f64> {
    knots.iter().zip(mults).flat_map(|(&k, &m)| std::iter::repeat_n(k, m as usize)).collect()
}

/// The distinct knots and multiplicities after inserting `t` `times` at slot `at`.
fn new_knots(knots: &[f64], mults: &[u32], t: f64, times: u32, at: usize, s: usize) -> (Vec<f64>, Vec<u32>) {
    let (mut k, mut m) = (knots.to_vec(), mults.to_vec());
    if s > 0 {
        m[at] += times;
    } else {
        k.insert(at, t);
        m.insert(at, times);
    }
    (k, m)
}

impl<P: ControlPoint> BSplineCurve<P> {
    /// The same curve with the knot `t` inserted `times` times (The NURBS Book A5.1).
    ///
    /// The geometry and parametrisation are unchanged; poles and weights are refined.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `t` if it is not strictly inside the domain, or `times` if
    /// the resulting multiplicity would exceed the degree.
    pub fn insert_knot(&self, t: f64, times: u32) -> Result<Self> {
        if times == 0 {
            return Ok(self.clone());
        }
        let p = self.degree;
        let (k, s, at) = locate("t", t, times, p, &self.knots, &self.mults)?;
        let rational = self.is_rational();
        let pw: Vec<Vector4<f64>> = self
            .poles
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let c = q.to_xyz();
                let w = if rational { self.weights[i] } else { 1.0 };
                Vector4::new(w * c[0], w * c[1], w * c[2], w)
            })
            .collect();
        let qw = insert_polygon(p, &expand(&self.knots, &self.mults), &pw, t, k, s, times as usize);
        let (knots, mults) = new_knots(&self.knots, &self.mults, t, times, at, s);
        let (poles, weights) = if rational {
            (qw.iter().map(|h| P::point_from_xyz([h.x / h.w, h.y / h.w, h.z / h.w])).collect(), qw.iter().map(|h| h.w).collect())
        } else {
            (qw.iter().map(|h| P::point_from_xyz([h.x, h.y, h.z])).collect(), Vec::new())
        };
        Ok(BSplineCurve { degree: p, knots, mults, poles, weights, periodic: self.periodic })
    }
}

impl BSplineSurface {
    /// The same surface with the u knot `u` inserted `times` times (A5.1 on every pole column).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `u` if it is not strictly inside the u domain, or `times`
    /// if the resulting multiplicity would exceed `degree_u`.
    pub fn insert_knot_u(&self, u: f64, times: u32) -> Result<Self> {
        if times == 0 {
            return Ok(self.clone());
        }
        let p = self.degree_u;
        let (k, s, at) = locate("u", u, times, p, &self.knots_u, &self.mults_u)?;
        let (nu, nv) = (self.nu(), self.nv());
        let up = expand(&self.knots_u, &self.mults_u);
        let r = times as usize;
        let mut out = vec![Vector4::zeros(); (nu + r) * nv];
        for j in 0..nv {
            let col: Vec<_> = (0..nu).map(|i| self.homogeneous(i * nv + j)).collect();
            for (i, h) in insert_polygon(p, &up, &col, u, k, s, r).into_iter().enumerate() {
                out[i * nv + j] = h;
            }
        }
        let (knots_u, mults_u) = new_knots(&self.knots_u, &self.mults_u, u, times, at, s);
        Ok(self.rebuilt(out, knots_u, mults_u, self.knots_v.clone(), self.mults_v.clone()))
    }

    /// The same surface with the v knot `v` inserted `times` times (A5.1 on every pole row).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `v` if it is not strictly inside the v domain, or `times`
    /// if the resulting multiplicity would exceed `degree_v`.
    pub fn insert_knot_v(&self, v: f64, times: u32) -> Result<Self> {
        if times == 0 {
            return Ok(self.clone());
        }
        let p = self.degree_v;
        let (k, s, at) = locate("v", v, times, p, &self.knots_v, &self.mults_v)?;
        let (nu, nv) = (self.nu(), self.nv());
        let vp = expand(&self.knots_v, &self.mults_v);
        let r = times as usize;
        let mut out = Vec::with_capacity(nu * (nv + r));
        for i in 0..nu {
            let row: Vec<_> = (0..nv).map(|j| self.homogeneous(i * nv + j)).collect();
            out.extend(insert_polygon(p, &vp, &row, v, k, s, r));
        }
        let (knots_v, mults_v) = new_knots(&self.knots_v, &self.mults_v, v, times, at, s);
        Ok(self.rebuilt(out, self.knots_u.clone(), self.mults_u.clone(), knots_v, mults_v))
    }

    fn homogeneous(&self, idx: usize) -> Vector4<f64> {
        let p = self.poles[idx];
        let w = if self.is_rational() { self.weights[idx] } else { 1.0 };
        Vector4::new(w * p.x, w * p.y, w * p.z, w)
    }

    fn rebuilt(&self, hw: Vec<Vector4<f64>>, knots_u: Vec<f64>, mults_u: Vec<u32>, knots_v: Vec<f64>, mults_v: Vec<u32>) -> Self {
        let (poles, weights) = if self.is_rational() {
            (hw.iter().map(|h| Point3::new(h.x / h.w, h.y / h.w, h.z / h.w)).collect(), hw.iter().map(|h| h.w).collect())
        } else {
            (hw.iter().map(|h| Point3::new(h.x, h.y, h.z)).collect(), Vec::new())
        };
        BSplineSurface { knots_u, mults_u, knots_v, mults_v, poles, weights, ..self.clone() }
    }
}
