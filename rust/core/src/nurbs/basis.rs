//! B-spline basis functions on OCCT-style knot data (distinct knots + multiplicities).
//!
//! Everything here works on fixed-size stack arrays so that evaluation never allocates; the
//! expanded knot vector is never built, only the `2 * degree` knots around the span.
use crate::{Error, Result};

/// Highest degree accepted, in each direction: OCCT's `Geom_BSplineSurface::MaxDegree()`.
pub const MAX_DEGREE: usize = 25;

/// Room for `degree + 1` basis values.
const NB: usize = MAX_DEGREE + 1;

/// Non-zero basis functions (and derivatives) at one parameter.
///
/// `ders[k][r]` is the k-th derivative of `N_{first + r, p}` for `r in 0..=p`.
pub(crate) struct Basis {
    /// Index of the first pole that the span touches (`span - degree` in expanded indexing).
    pub first: usize,
    /// `ders[k][r]`, k = derivative order (0..=2).
    pub ders: [[f64; NB]; 3],
}

/// Wraps (periodic) or clamps `t` into `[t0, t1]`.
///
/// A periodic parameter is reduced modulo the span, so `t1` maps to `t0` (the same point on a
/// closed surface). NaN stays NaN, which the span search tolerates and which then propagates
/// into NaN coordinates rather than a panic; an infinite periodic parameter becomes NaN.
#[inline]
pub(crate) fn normalize_param(t: f64, t0: f64, t1: f64, periodic: bool) -> f64 {
    if t >= t0 && t <= t1 {
        return t;
    }
    if periodic {
        let w = (t - t0).rem_euclid(t1 - t0);
        // NOTE: rem_euclid can round up to exactly the period for tiny negative inputs. Not
        // `min`, which would turn NaN into t1.
        let r = t0 + w;
        if r > t1 {
            t1
        } else {
            r
        }
    } else {
        t.clamp(t0, t1)
    }
}

/// Span search (The NURBS Book A2.1, FindSpan) on distinct knots + multiplicities.
///
/// Returns `(k, s)`: `knots[k] <= t < knots[k + 1]` (the last non-empty interval when
/// `t == knots.last()`, the first when `t < knots[0]` or `t` is NaN) and `s`, the span index in
/// the expanded knot vector (`s = mults[0] + ... + mults[k] - 1`).
#[inline]
fn find_span(t: f64, knots: &[f64], mults: &[u32]) -> (usize, usize) {
    let n = knots.len();
    let (mut lo, mut hi) = (0usize, n - 1);
    // Invariant: knots[lo] <= t < knots[hi] (for finite in-range t). A NaN t makes every
    // comparison false and ends at lo = n - 2, still a valid span.
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if t < knots[mid] {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let s = mults[..=lo].iter().map(|&m| m as usize).sum::<usize>() - 1;
    (lo, s)
}

/// Fills `kn[0..2p]` with the expanded knots `U[s - p + 1 ..= s + p]` around span `(k, s)`.
#[inline]
fn local_knots(knots: &[f64], mults: &[u32], k: usize, p: usize, kn: &mut [f64; 2 * MAX_DEGREE]) {
    // Backward from U[s] = knots[k]. The clamped first knot has multiplicity p + 1, so the walk
    // never runs past knots[0] on valid data; saturating keeps invalid data from panicking.
    let (mut ki, mut left) = (k, mults[k]);
    for slot in kn[..p].iter_mut().rev() {
        *slot = knots[ki];
        left -= 1;
        if left == 0 {
            ki = ki.saturating_sub(1);
            left = mults[ki];
        }
    }
    let last = knots.len() - 1;
    let (mut ki, mut left) = (k + 1, mults[k + 1]);
    for slot in kn[p..2 * p].iter_mut() {
        *slot = knots[ki];
        left -= 1;
        if left == 0 {
            ki = (ki + 1).min(last);
            left = mults[ki];
        }
    }
}

/// Basis functions of degree `p` and their derivatives up to `order` (0, 1 or 2) at `t`.
///
/// The values are the triangular scheme of The NURBS Book A2.2 (BasisFuns); the derivatives are
/// A2.3 (DersBasisFuns) written out for orders 1 and 2: the degree `p - 1` and `p - 2` rows of
/// the triangle are kept and differenced, which needs O(p) stack instead of A2.3's (p+1)² table.
/// Derivatives of order > p are zero. `t` must already be inside the knot range (or NaN).
#[inline]
pub(crate) fn eval_basis(t: f64, p: usize, knots: &[f64], mults: &[u32], order: usize) -> Basis {
    let (k, s) = find_span(t, knots, mults);
    let mut kn = [0.0; 2 * MAX_DEGREE];
    local_knots(knots, mults, k, p, &mut kn);
    basis_on_span(t, p, &kn, s - p, order)
}

/// [`eval_basis`] on one span given by its `2p` expanded knots `kn` = `U[s - p + 1 ..= s + p]`
/// (`t` in `[kn[p - 1], kn[p])`, or past it: the span's polynomials continue), `first` being
/// the index of the span's first basis function.
#[inline]
pub(crate) fn basis_on_span(t: f64, p: usize, kn: &[f64; 2 * MAX_DEGREE], first: usize, order: usize) -> Basis {
    let mut out = Basis { first, ders: [[0.0; NB]; 3] };
    // n[r] holds N_{s-j+r, j} after step j of the triangle; snapshots of degree p-1 and p-2.
    let mut n = [0.0; NB];
    let mut n1 = [0.0; NB];
    let mut n2 = [0.0; NB];
    let mut left = [0.0; NB];
    let mut right = [0.0; NB];
    n[0] = 1.0;
    for j in 1..=p {
        if j == p && order >= 1 {
            n1[..p].copy_from_slice(&n[..p]);
        }
        if j + 1 == p && order >= 2 {
            n2[..p - 1].copy_from_slice(&n[..p - 1]);
        }
        left[j] = t - kn[p - j];
        right[j] = kn[p - 1 + j] - t;
        let mut saved = 0.0;
        for r in 0..j {
            // Denominator = U[s+r+1] - U[s+r+1-j] >= U[s+1] - U[s] > 0 on a non-empty span.
            let tmp = n[r] / (right[r + 1] + left[j - r]);
            n[r] = saved + right[r + 1] * tmp;
            saved = left[j - r] * tmp;
        }
        n[j] = saved;
    }
    out.ders[0][..=p].copy_from_slice(&n[..=p]);

    if order >= 1 && p >= 1 {
        // N'_{i,p} = p (N_{i,p-1} / (U[i+p] - U[i]) - N_{i+1,p-1} / (U[i+p+1] - U[i+1])),
        // with a[q] = N_{s-p+1+q, p-1} / (U[s+1+q] - U[s-p+1+q]), q = 0..p.
        let mut a = [0.0; NB];
        for q in 0..p {
            a[q] = n1[q] / (kn[p + q] - kn[q]);
        }
        let pf = p as f64;
        out.ders[1][0] = -pf * a[0];
        for r in 1..p {
            out.ders[1][r] = pf * (a[r - 1] - a[r]);
        }
        out.ders[1][p] = pf * a[p - 1];

        if order >= 2 && p >= 2 {
            // Same recurrence one level down: first derivatives of the degree p-1 functions
            // from the degree p-2 ones (support U[s-p+2+m] .. U[s+1+m]), then differenced again.
            let mut b = [0.0; NB];
            for m in 0..p - 1 {
                b[m] = n2[m] / (kn[p + m] - kn[m + 1]);
            }
            let pm = (p - 1) as f64;
            let mut c = [0.0; NB];
            for q in 0..p {
                let lo = if q >= 1 { b[q - 1] } else { 0.0 };
                let hi = if q < p - 1 { b[q] } else { 0.0 };
                c[q] = pm * (lo - hi) / (kn[p + q] - kn[q]);
            }
            out.ders[2][0] = -pf * c[0];
            for r in 1..p {
                out.ders[2][r] = pf * (c[r - 1] - c[r]);
            }
            out.ders[2][p] = pf * c[p - 1];
        }
    }
    out
}

/// Checks one direction's knot data: `(knots, mults)` of a clamped degree-`degree` B-spline.
///
/// Returns the number of poles in that direction. `dir` is "u", "v" or "" and ends up in the
/// field names of the messages (`knots_u[2]`, `mults[0]`).
///
/// # Errors
/// [`Error::InvalidInput`] naming the field: degree 0 or above [`MAX_DEGREE`], fewer than two
/// knots, knot/mult count mismatch, a non-finite or non-increasing knot, an end multiplicity
/// other than `degree + 1`, an interior multiplicity of 0 or above `degree`.
pub(crate) fn validate_knots(
    what: &str,
    dir: &str,
    degree: usize,
    knots: &[f64],
    mults: &[u32],
) -> Result<usize> {
    let sfx = if dir.is_empty() { String::new() } else { format!("_{dir}") };
    let err = |msg: String| Err(Error::input(what, msg));
    if degree == 0 || degree > MAX_DEGREE {
        return err(format!("degree{sfx} = {degree}: expected 1..={MAX_DEGREE}"));
    }
    if knots.len() < 2 {
        return err(format!("knots{sfx} has {} entries: expected at least 2", knots.len()));
    }
    if mults.len() != knots.len() {
        return err(format!(
            "mults{sfx} has {} entries but knots{sfx} has {}",
            mults.len(),
            knots.len()
        ));
    }
    for (i, &k) in knots.iter().enumerate() {
        if !k.is_finite() {
            return err(format!("knots{sfx}[{i}] = {k} is not finite"));
        }
        if i > 0 && k <= knots[i - 1] {
            return err(format!(
                "knots{sfx}[{i}] = {k} does not exceed knots{sfx}[{}] = {}: expected strictly increasing",
                i - 1,
                knots[i - 1]
            ));
        }
    }
    let last = knots.len() - 1;
    for (i, &m) in mults.iter().enumerate() {
        let m = m as usize;
        if i == 0 || i == last {
            if m != degree + 1 {
                return err(format!(
                    "mults{sfx}[{i}] = {m}: expected {} (clamped end, degree {degree} + 1)",
                    degree + 1
                ));
            }
        } else if m == 0 {
            return err(format!("mults{sfx}[{i}] = 0: expected 1..={degree}"));
        } else if m > degree {
            return err(format!("mults{sfx}[{i}] = {m} exceeds degree {degree}"));
        }
    }
    let total: usize = mults.iter().map(|&m| m as usize).sum();
    Ok(total - degree - 1)
}

/// Sum of multiplicities minus `degree + 1`: the pole count of valid knot data (0 if invalid).
#[inline]
pub(crate) fn pole_count(degree: usize, mults: &[u32]) -> usize {
    let total: usize = mults.iter().map(|&m| m as usize).sum();
    total.saturating_sub(degree + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cox–de Boor recursion on the expanded knot vector: slow, obviously right.
    fn cox_de_boor(i: usize, p: usize, t: f64, u: &[f64]) -> f64 {
        if p == 0 {
            // Half-open spans, except the last non-empty one which is closed at its end.
            let last_nonempty = (0..u.len() - 1).rev().find(|&k| u[k] < u[k + 1]).unwrap();
            return if (u[i] <= t && t < u[i + 1]) || (i == last_nonempty && t == u[i + 1]) {
                1.0
            } else {
                0.0
            };
        }
        let mut v = 0.0;
        if u[i + p] > u[i] {
            v += (t - u[i]) / (u[i + p] - u[i]) * cox_de_boor(i, p - 1, t, u);
        }
        if u[i + p + 1] > u[i + 1] {
            v += (u[i + p + 1] - t) / (u[i + p + 1] - u[i + 1]) * cox_de_boor(i + 1, p - 1, t, u);
        }
        v
    }

    fn expand(knots: &[f64], mults: &[u32]) -> Vec<f64> {
        knots.iter().zip(mults).flat_map(|(&k, &m)| std::iter::repeat_n(k, m as usize)).collect()
    }

    #[test]
    fn matches_cox_de_boor_and_sums_to_one() {
        let knots = [0.0, 0.5, 1.0, 2.0, 2.5, 4.0];
        for p in 1..=4usize {
            let mults: Vec<u32> = (0..knots.len())
                .map(|i| if i == 0 || i == knots.len() - 1 { p as u32 + 1 } else { (i as u32 % p as u32) + 1 })
                .collect();
            let u = expand(&knots, &mults);
            let n = pole_count(p, &mults);
            for step in 0..=80 {
                let t = 4.0 * step as f64 / 80.0;
                let b = eval_basis(t, p, &knots, &mults, 2);
                let sum: f64 = b.ders[0][..=p].iter().sum();
                assert!((sum - 1.0).abs() < 1e-14, "p={p} t={t} sum={sum}");
                let dsum: f64 = b.ders[1][..=p].iter().sum();
                let ddsum: f64 = b.ders[2][..=p].iter().sum();
                assert!(dsum.abs() < 1e-11 && ddsum.abs() < 1e-9, "p={p} t={t} {dsum} {ddsum}");
                for i in 0..n {
                    let want = cox_de_boor(i, p, t, &u);
                    let got = if i >= b.first && i <= b.first + p { b.ders[0][i - b.first] } else { 0.0 };
                    assert!((want - got).abs() < 1e-14, "p={p} t={t} i={i}: {want} vs {got}");
                }
            }
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let knots = [0.0, 0.3, 0.7, 1.0];
        let mults = [4, 1, 2, 4];
        let p = 3;
        let h = 1e-6;
        for &t in &[0.1, 0.2, 0.45, 0.6, 0.85, 0.95] {
            let b0 = eval_basis(t, p, &knots, &mults, 2);
            let bp = eval_basis(t + h, p, &knots, &mults, 1);
            let bm = eval_basis(t - h, p, &knots, &mults, 1);
            assert_eq!(bp.first, b0.first);
            assert_eq!(bm.first, b0.first);
            for r in 0..=p {
                let fd1 = (bp.ders[0][r] - bm.ders[0][r]) / (2.0 * h);
                let fd2 = (bp.ders[1][r] - bm.ders[1][r]) / (2.0 * h);
                assert!((fd1 - b0.ders[1][r]).abs() < 1e-6, "t={t} r={r}");
                assert!((fd2 - b0.ders[2][r]).abs() < 1e-4, "t={t} r={r}");
            }
        }
    }

    #[test]
    fn span_at_ends_and_nan() {
        let knots = [0.0, 1.0, 2.0];
        let mults = [3, 1, 3];
        assert_eq!(find_span(0.0, &knots, &mults), (0, 2));
        assert_eq!(find_span(1.0, &knots, &mults), (1, 3));
        assert_eq!(find_span(2.0, &knots, &mults), (1, 3));
        assert_eq!(find_span(f64::NAN, &knots, &mults), (1, 3));
        let b = eval_basis(2.0, 2, &knots, &mults, 2);
        assert_eq!(b.ders[0][2], 1.0);
    }

    #[test]
    fn normalize_wraps_and_clamps() {
        assert_eq!(normalize_param(-0.5, 0.0, 2.0, false), 0.0);
        assert_eq!(normalize_param(2.5, 0.0, 2.0, false), 2.0);
        assert!((normalize_param(2.5, 0.0, 2.0, true) - 0.5).abs() < 1e-15);
        assert!((normalize_param(-0.5, 0.0, 2.0, true) - 1.5).abs() < 1e-15);
        assert!(normalize_param(f64::NAN, 0.0, 2.0, true).is_nan());
        assert!(normalize_param(f64::NAN, 0.0, 2.0, false).is_nan());
        let tiny = normalize_param(-1e-300, 0.0, 2.0, true);
        assert!((0.0..=2.0).contains(&tiny));
    }
}
